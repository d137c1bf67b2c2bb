//! Polygons back from triangles: glTF stores only triangles, so edge-adjacent coplanar triangles
//! of one object are merged into the polygon they were cut from. Flat shading then lights once
//! per polygon (FvDFH 16.2.1), not once per triangle: a quad wall shows no diagonal seam, and a
//! UV sphere's planar quads are its facets.

use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use crate::batch::WorldBatch;
use crate::report::RenderCounts;

/// Polygon of every triangle of the [`WorldBatch`], with each polygon's area-weighted centroid
/// and unit normal.
#[derive(Resource, Clone, Debug, Default)]
pub struct Polygons {
    /// The `WorldBatch::generation` these were built from.
    pub generation: u64,
    /// Polygon index of each triangle.
    pub of_triangle: Vec<u32>,
    /// Centroid of each polygon (origin-relative world space).
    pub centroid: Vec<Vec3>,
    /// Unit normal of each polygon.
    pub normal: Vec<Vec3>,
}

/// Cosine above which two face normals count as the same plane's.
const COPLANAR_COS: f32 = 1.0 - 1e-5;

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Groups `world`'s triangles into polygons: triangles of the same object that share an edge
/// (by vertex index) and whose planes agree.
#[must_use]
pub fn merge_coplanar(world: &WorldBatch) -> Polygons {
    let n = world.triangles.len();
    let unit: Vec<Vec3> = (0..n as u32)
        .into_par_iter()
        .map(|t| world.face_normal(t).normalize_or_zero())
        .collect();
    // Every edge as (lo, hi) vertex indices, sorted so the triangles sharing it meet.
    let mut edges: Vec<(u64, u32)> = world
        .triangles
        .par_iter()
        .enumerate()
        .flat_map_iter(|(t, v)| {
            (0..3).map(move |k| {
                let (a, b) = (v[k], v[(k + 1) % 3]);
                ((u64::from(a.min(b)) << 32) | u64::from(a.max(b)), t as u32)
            })
        })
        .collect();
    edges.par_sort_unstable();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for pair in edges.windows(2) {
        let ((ka, ta), (kb, tb)) = (pair[0], pair[1]);
        if ka != kb || world.triangle_object[ta as usize] != world.triangle_object[tb as usize] {
            continue;
        }
        let (na, nb) = (unit[ta as usize], unit[tb as usize]);
        // Same plane: parallel normals and a shared edge (so the planes coincide).
        if na.dot(nb) > COPLANAR_COS {
            let (ra, rb) = (find(&mut parent, ta), find(&mut parent, tb));
            // The smaller root wins, so the grouping does not depend on the sort's order.
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            parent[hi as usize] = lo;
        }
    }
    let mut of_triangle = vec![0u32; n];
    let mut index_of_root = vec![u32::MAX; n];
    let (mut weighted, mut normal_sum, mut area) = (Vec::new(), Vec::new(), Vec::new());
    for t in 0..n as u32 {
        let root = find(&mut parent, t) as usize;
        if index_of_root[root] == u32::MAX {
            index_of_root[root] = weighted.len() as u32;
            weighted.push(Vec3::ZERO);
            normal_sum.push(Vec3::ZERO);
            area.push(0.0f32);
        }
        let p = index_of_root[root];
        of_triangle[t as usize] = p;
        let [a, b, c] = world.triangles[t as usize].map(|i| world.positions[i as usize]);
        let face = world.face_normal(t);
        let w = 0.5 * face.length();
        weighted[p as usize] += w * (a + b + c) / 3.0;
        normal_sum[p as usize] += face;
        area[p as usize] += w;
    }
    let centroid = weighted
        .iter()
        .zip(&area)
        .zip(&of_triangle_first(&of_triangle, world, weighted.len()))
        .map(|((&s, &a), &fallback)| if a > 0.0 { s / a } else { fallback })
        .collect();
    Polygons {
        generation: world.generation,
        of_triangle,
        centroid,
        normal: normal_sum.iter().map(|n| n.normalize_or_zero()).collect(),
    }
}

/// The centroid of each polygon's first triangle (for zero-area polygons).
fn of_triangle_first(of_triangle: &[u32], world: &WorldBatch, count: usize) -> Vec<Vec3> {
    let mut out = vec![None; count];
    for (t, &p) in of_triangle.iter().enumerate() {
        if out[p as usize].is_none() {
            let [a, b, c] = world.triangles[t].map(|i| world.positions[i as usize]);
            out[p as usize] = Some((a + b + c) / 3.0);
        }
    }
    out.into_iter().map(|c| c.unwrap_or(Vec3::ZERO)).collect()
}

/// Modeling transform (flat shading): regroups triangles into polygons when the world batch
/// was rebuilt.
pub fn merge_coplanar_triangles(
    world: Res<WorldBatch>,
    mut polygons: ResMut<Polygons>,
    mut counts: ResMut<RenderCounts>,
) {
    if polygons.generation != world.generation
        || polygons.of_triangle.len() != world.triangles.len()
    {
        *polygons = merge_coplanar(&world);
    }
    counts.set("polygons", polygons.centroid.len() as u64);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lighting::LocalModel;
    use crate::scene::Material;

    fn batch(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> WorldBatch {
        let n = triangles.len();
        WorldBatch {
            normals: vec![Vec3::Y; positions.len()],
            positions,
            triangles,
            triangle_object: vec![0; n],
            materials: vec![LocalModel::from_material(&Material::default())],
            generation: 1,
            ..WorldBatch::default()
        }
    }

    #[test]
    fn a_quad_is_one_polygon_and_a_bent_one_two() {
        let flat = batch(
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, -1.0), Vec3::NEG_Z],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        let p = merge_coplanar(&flat);
        assert_eq!(p.centroid.len(), 1);
        assert!((p.centroid[0] - Vec3::new(0.5, 0.0, -0.5)).length() < 1e-6);
        assert!((p.normal[0] - Vec3::Y).length() < 1e-6);
        let bent = batch(
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.3, -1.0), Vec3::NEG_Z],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        assert_eq!(merge_coplanar(&bent).centroid.len(), 2);
    }
}
