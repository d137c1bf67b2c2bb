//! Polygons back from triangles: glTF stores only triangles, so edge-adjacent coplanar triangles
//! of one object are merged into the polygon they were cut from. Flat shading then lights once
//! per polygon (FvDFH 16.2.1), not once per triangle: a quad wall shows no diagonal seam, and a
//! UV sphere's planar quads are its facets.

use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use std::sync::Arc;

use crate::batch::{WorldBatch, robust_length, unit_normal};
use crate::report::RenderCounts;
use crate::scene::{Mesh, MeshData};

/// Polygon of every triangle of the [`WorldBatch`], with each polygon's area-weighted centroid
/// and unit normal.
#[derive(Resource, Clone, Debug, Default)]
pub struct Polygons {
    /// Polygon index of each triangle.
    pub of_triangle: Vec<u32>,
    /// Centroid of each polygon (origin-relative world space).
    pub centroid: Vec<Vec3>,
    /// Unit normal of each polygon.
    pub normal: Vec<Vec3>,
    /// Each live mesh's grouping (polygon of each local triangle, polygon count).
    pub by_mesh: Vec<(Arc<MeshData>, Arc<Grouping>)>,
}

/// A mesh's grouping: the polygon of each triangle, and the polygon count.
pub type Grouping = (Vec<u32>, u32);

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

/// Groups a mesh's triangles into polygons: triangles that share an edge (by vertex index)
/// and whose planes agree. Returns the polygon of each triangle (numbered from 0 in order of
/// first appearance) and the polygon count. Planarity survives any affine transform, so this
/// depends on the mesh alone and is cached per mesh.
#[must_use]
pub fn coplanar_groups(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<u32>, u32) {
    let n = triangles.len();
    let unit: Vec<Vec3> = triangles
        .par_iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            unit_normal((b - a).cross(c - a))
        })
        .collect();
    // Every edge as (lo, hi) vertex indices, sorted so the triangles sharing it meet.
    let mut edges: Vec<(u64, u32)> = triangles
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
        // Same plane: parallel normals and a shared edge (so the planes coincide).
        if ka == kb && unit[ta as usize].dot(unit[tb as usize]) > COPLANAR_COS {
            let (ra, rb) = (find(&mut parent, ta), find(&mut parent, tb));
            // The smaller root wins, so the grouping does not depend on the sort's order.
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            parent[hi as usize] = lo;
        }
    }
    let mut group = vec![0u32; n];
    let mut index_of_root = vec![u32::MAX; n];
    let mut count = 0u32;
    for t in 0..n as u32 {
        let root = find(&mut parent, t) as usize;
        if index_of_root[root] == u32::MAX {
            index_of_root[root] = count;
            count += 1;
        }
        group[t as usize] = index_of_root[root];
    }
    (group, count)
}

/// The polygons of the whole batch from each object's (cached) mesh grouping: area-weighted
/// centroids and normals in world space.
fn assemble(world: &WorldBatch, groups: &[(&[u32], u32)]) -> Polygons {
    let mut of_triangle = Vec::with_capacity(world.triangles.len());
    let mut total = 0u32;
    for (object, &(group, count)) in world.objects.iter().zip(groups) {
        debug_assert_eq!(group.len(), object.triangles.len());
        of_triangle.extend(group.iter().map(|g| g + total));
        total += count;
    }
    let (mut weighted, mut normal_sum, mut area) = (
        vec![Vec3::ZERO; total as usize],
        vec![Vec3::ZERO; total as usize],
        vec![0.0f32; total as usize],
    );
    let mut first = vec![None; total as usize];
    for (t, &p) in of_triangle.iter().enumerate() {
        let [a, b, c] = world.triangles[t].map(|i| world.positions[i as usize]);
        let face = world.face_normal(t as u32);
        let w = 0.5 * robust_length(face);
        let p = p as usize;
        weighted[p] += w * (a + b + c) / 3.0;
        normal_sum[p] += face;
        area[p] += w;
        first[p].get_or_insert((a + b + c) / 3.0);
    }
    let centroid = (0..total as usize)
        .map(|p| {
            if area[p] > 0.0 {
                weighted[p] / area[p]
            } else {
                first[p].unwrap_or(Vec3::ZERO)
            }
        })
        .collect();
    Polygons {
        of_triangle,
        centroid,
        normal: normal_sum.iter().map(|n| unit_normal(*n)).collect(),
        by_mesh: Vec::new(),
    }
}

/// Groups `world`'s triangles into polygons (uncached; see [`merge_coplanar_triangles`]).
#[must_use]
pub fn merge_coplanar(world: &WorldBatch) -> Polygons {
    let groups: Vec<(Vec<u32>, u32)> = world
        .objects
        .iter()
        .map(|o| {
            let tris: Vec<[u32; 3]> =
                world.triangles[o.triangles.start as usize..o.triangles.end as usize].to_vec();
            coplanar_groups(&world.positions, &tris)
        })
        .collect();
    let refs: Vec<(&[u32], u32)> = groups.iter().map(|(g, c)| (g.as_slice(), *c)).collect();
    assemble(world, &refs)
}

/// Modeling transform (flat shading): regroups triangles into polygons when the world batch
/// was rebuilt; each mesh's grouping is computed once and kept while the mesh lives.
pub fn merge_coplanar_triangles(
    world: Res<WorldBatch>,
    meshes: Query<&Mesh>,
    mut polygons: ResMut<Polygons>,
    mut counts: ResMut<RenderCounts>,
) {
    if world.is_changed() || polygons.of_triangle.len() != world.triangles.len() {
        let mut cache = std::mem::take(&mut polygons.by_mesh);
        // Drop groupings of meshes no longer held by anyone but the cache.
        cache.retain(|(mesh, _)| Arc::strong_count(mesh) > 1);
        let mut groups: Vec<Arc<Grouping>> = Vec::with_capacity(world.objects.len());
        for object in &world.objects {
            let Ok(mesh) = meshes.get(object.entity) else {
                groups.push(Arc::new((vec![0; object.triangles.len()], 1)));
                continue;
            };
            let hit = cache
                .iter()
                .find(|(m, _)| Arc::ptr_eq(m, &mesh.0))
                .map(|(_, g)| g.clone());
            let group = hit.unwrap_or_else(|| {
                let tris: Vec<[u32; 3]> = mesh
                    .0
                    .indices
                    .chunks_exact(3)
                    .map(|t| [t[0], t[1], t[2]])
                    .collect();
                let g = Arc::new(coplanar_groups(&mesh.0.positions, &tris));
                cache.push((mesh.0.clone(), g.clone()));
                g
            });
            groups.push(group);
        }
        let refs: Vec<(&[u32], u32)> = groups.iter().map(|g| (g.0.as_slice(), g.1)).collect();
        *polygons = assemble(&world, &refs);
        polygons.by_mesh = cache;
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
        let object = crate::batch::BatchObject {
            entity: Entity::PLACEHOLDER,
            material: 0,
            vertices: 0..positions.len() as u32,
            triangles: 0..n as u32,
            bounds: (Vec3::ZERO, Vec3::ONE),
            detail: crate::scene::DetailRank::NONE,
        };
        WorldBatch {
            objects: vec![object],
            normals: vec![Vec3::Y; positions.len()],
            positions,
            triangles,
            triangle_object: vec![0; n],
            materials: vec![LocalModel::from_material(&Material::default())],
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
