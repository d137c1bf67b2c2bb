//! Radiosity gathered at the display vertices (`--set vertex_gather=boundary` or `all`, with the
//! final pass):
//! the indirect light each vertex shows is gathered there, `X_v = rho_v sum_e F_ve X'_e`, from
//! a hemicube over the vertex whose cells record elements, instead of averaged from the
//! elements around it and extrapolated at the surface's boundary (FvDFH 16.13.1's
//! `B_b = B_1 + B_2 - B_e`). Wallace, Elmquist and Haines (1989) compute radiosities at the
//! vertices for the same reason: the display interpolates point values, not element means.
//!
//! Where the element means mislead is where the indirect light bends: at a crease the
//! extrapolation carries the ceiling's trend into the corner, which the dark wall beside it
//! darkens; at a contact line (a block on the floor) the vertex is extrapolated from the lit
//! side, while the block hides half of its hemisphere. A gather sees both.
//!
//! `X'_e = B_e - E_e` is what element e sends beyond its own emission (its direct light and
//! the indirect): the emitters' light is the final pass's per pixel, so it is not gathered.

use bevy_ecs::prelude::*;
use foley_engine::report::RenderCounts;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::HashMap;

use super::final_gather::FinalGather;
use super::hemicube::{DeltaFormFactors, HemicubeScene, HemicubeScratch, hemicube_row};
use super::meshing::PatchMesh;
use super::recipe::extent;
use super::vertex_radiosity::VertexNeighbourhood;
use super::{RadiositySettings, RadiositySolution};

/// The least a vertex's gather point moves into its elements, as a share of the scene's
/// extent: a point on a crease lies in the plane of the wall beside it, which its hemicube
/// would see edge-on (the limit from inside the surface sees that wall fill half of its
/// hemisphere).
const PULL: f32 = 1e-3;

/// `vertex_gather_inset`'s default: a fifth of the way to the elements' centroid. A vertex's
/// value is interpolated over its elements, so it should stand for them, not for a feature
/// narrower than they are (a lamp 1 cm under the ceiling darkens the ceiling within about
/// 1 cm of its outline: gathered on the outline, that dark spread over the whole element).
pub const DEFAULT_INSET: f32 = 0.2;

/// Which display vertices gather their indirect light (`vertex_gather`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VertexGather {
    /// None: the chapter's averages and extrapolations.
    Off,
    /// Those on a surface's boundary (creases, contact lines, outlines): where the chapter
    /// extrapolates. Inside, the average of the elements around stays.
    Boundary,
    /// Every vertex.
    All,
}

/// Run condition: the final pass and a `vertex_gather` other than `off`.
pub fn vertex_gather_on(settings: Res<RadiositySettings>) -> bool {
    settings.final_gather && settings.vertex_gather != VertexGather::Off
}

/// The point a vertex gathers at and its unit normal: the vertex moved `inset` of the way
/// towards the centroid of the elements around it (at least `pull`, at most all the way),
/// with their mean normal; `None` with no element.
fn gather_point(
    mesh: &PatchMesh,
    around: &VertexNeighbourhood,
    v: usize,
    (inset, pull): (f32, f32),
) -> Option<(Vec3, Vec3)> {
    let (s, e) = around.range[v];
    let elements = &around.elements[s as usize..e as usize];
    if elements.is_empty() {
        return None;
    }
    let k = elements.len() as f32;
    let centroid = elements
        .iter()
        .map(|&e| mesh.element_centre[e as usize])
        .sum::<Vec3>()
        / k;
    let normal = elements
        .iter()
        .map(|&e| mesh.element_normal(e as usize))
        .sum::<Vec3>()
        .normalize_or_zero();
    if normal == Vec3::ZERO {
        return None;
    }
    let p = mesh.positions[v];
    let to = centroid - p;
    let d = to.length();
    let t = if d > 0.0 {
        inset.max((pull / d).min(1.0))
    } else {
        0.0
    };
    Some((p + to * t, normal))
}

/// The mean of `values` over the elements around vertex `v`.
fn mean_around(around: &VertexNeighbourhood, v: usize, values: &[Vec3]) -> Vec3 {
    let (s, e) = around.range[v];
    if s == e {
        return Vec3::ZERO;
    }
    around.elements[s as usize..e as usize]
        .iter()
        .map(|&k| values[k as usize])
        .sum::<Vec3>()
        / (e - s) as f32
}

/// Per display vertex that `gathers`, the indirect radiosity gathered there,
/// `rho_v sum_e F_ve leaving_e` (`rho_v` the mean reflectance of its elements; `None` for the
/// others), one hemicube of `resolution` per distinct gather point (vertices of coplanar
/// polygons at one point share it), `inset` of the way to the elements' centroid. Also the
/// hemicubes drawn.
#[must_use]
pub fn gather_at_vertices(
    mesh: &PatchMesh,
    around: &VertexNeighbourhood,
    (reflectance, leaving): (&[Vec3], &[Vec3]),
    gathers: &dyn Fn(usize) -> bool,
    (resolution, inset): (u32, f32),
) -> (Vec<Option<Vec3>>, usize) {
    let size = extent(mesh);
    let mut slot: HashMap<[u32; 6], usize> = HashMap::new();
    let mut points: Vec<(Vec3, Vec3)> = Vec::new();
    let vertex_slot: Vec<Option<usize>> = (0..mesh.positions.len())
        .map(|v| {
            if !gathers(v) {
                return None;
            }
            let (x, n) = gather_point(mesh, around, v, (inset, PULL * size))?;
            let key = [x.x, x.y, x.z, n.x, n.y, n.z].map(f32::to_bits);
            Some(*slot.entry(key).or_insert_with(|| {
                points.push((x, n));
                points.len() - 1
            }))
        })
        .collect();
    let scene = HemicubeScene::to_elements(mesh, 1e-5 * size);
    let deltas = DeltaFormFactors::new(resolution);
    let irradiance: Vec<Vec3> = points
        .par_iter()
        .map_init(
            || {
                (
                    HemicubeScratch::default(),
                    vec![0.0f32; mesh.element_count()],
                )
            },
            |(scratch, row), &(x, n)| {
                row.fill(0.0);
                // Its own polygon lies in the tangent plane and is not drawn.
                hemicube_row(&scene, &deltas, x, n, u32::MAX, scratch, row);
                row.iter()
                    .zip(leaving)
                    .filter(|(f, _)| **f > 0.0)
                    .map(|(f, b)| *f * *b)
                    .sum()
            },
        )
        .collect();
    let gathered = vertex_slot
        .iter()
        .enumerate()
        .map(|(v, at)| at.map(|k| mean_around(around, v, reflectance) * irradiance[k]))
        .collect();
    (gathered, points.len())
}

/// First pass, after the direct light is separated: the display's vertex radiances become
/// `(X_v + A_v + E_v) / pi`, `X_v` gathered at the vertex ([`gather_at_vertices`]), `A_v` the
/// ambient light its elements reflect and `E_v` their emission (means around the vertex).
/// Reports `vertex_gather_points` and `vertex_gather_microseconds`.
pub fn gather_indirect_at_vertices(
    settings: Res<RadiositySettings>,
    gather: Res<FinalGather>,
    mut solution: ResMut<RadiositySolution>,
    mut counts: ResMut<RenderCounts>,
) {
    let s = &mut *solution;
    let n = s.element_radiosity.len();
    let sizes = [
        gather.element_emission.len(),
        gather.element_direct.len(),
        s.element_emission.len(),
    ];
    let shown = s.vertex_radiance.len() == s.mesh.positions.len();
    if s.stale && shown && sizes.iter().all(|&k| k == n) {
        let start = std::time::Instant::now();
        let less = |a: &[Vec3], b: &[Vec3]| -> Vec<Vec3> {
            a.iter()
                .zip(b)
                .map(|(a, b)| (*a - *b).max(Vec3::ZERO))
                .collect()
        };
        // After `separate_direct_light` the elements hold B = E + X'.
        let leaving = less(&s.element_radiosity, &gather.element_emission);
        // The solve's emission was D plus the ambient light reflected.
        let ambient = less(&s.element_emission, &gather.element_direct);
        let all = settings.vertex_gather == VertexGather::All;
        let interior = &s.around.interior;
        let (gathered, points) = gather_at_vertices(
            &s.mesh,
            &s.around,
            (&s.element_reflectance, &leaving),
            &|v| all || !interior[v],
            (settings.hemicube_resolution, settings.vertex_gather_inset),
        );
        for (v, x) in gathered.iter().enumerate() {
            if let Some(x) = x {
                let own = mean_around(&s.around, v, &ambient)
                    + mean_around(&s.around, v, &gather.element_emission);
                s.vertex_radiance[v] = (*x + own) * std::f32::consts::FRAC_1_PI;
            }
        }
        s.seconds.vertex_gather = start.elapsed().as_secs_f64();
        s.seconds.vertex_gather_points = points as u64;
    }
    counts.set("vertex_gather_points", s.seconds.vertex_gather_points);
    counts.set(
        "vertex_gather_microseconds",
        (s.seconds.vertex_gather * 1e6) as u64,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::radiosity::form_factor::point_to_polygon;
    use crate::radiosity::meshing::mesh_surfaces;
    use crate::radiosity::meshing::tests::batch;
    use crate::radiosity::vertex_radiosity::{vertex_neighbourhood, vertex_radiosities};

    /// The six inward faces of the unit cube, counter-clockwise seen from inside, with their
    /// inward normals.
    fn cube_walls() -> Vec<([Vec3; 4], Vec3)> {
        let mut walls = Vec::new();
        for axis in 0..3 {
            for side in [0.0f32, 1.0] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut quad = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(a, b)| {
                    let mut p = [0.0f32; 3];
                    (p[axis], p[u], p[v]) = (side, a, b);
                    Vec3::from_array(p)
                });
                let mut inward = [0.0f32; 3];
                inward[axis] = 1.0 - 2.0 * side;
                let inward = Vec3::from_array(inward);
                if (quad[1] - quad[0]).cross(quad[2] - quad[0]).dot(inward) < 0.0 {
                    quad.reverse();
                }
                walls.push((quad, inward));
            }
        }
        walls
    }

    /// The cube's walls meshed at 0.25 m (each its own object), with their vertices'
    /// neighbourhoods.
    fn cube_mesh() -> (Vec<([Vec3; 4], Vec3)>, PatchMesh, VertexNeighbourhood) {
        let walls = cube_walls();
        let objects: Vec<Vec<[Vec3; 3]>> = walls
            .iter()
            .map(|(q, _)| vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        let m = mesh_surfaces(&batch(&objects), 0.25, 0.25);
        let around = vertex_neighbourhood(&m, 0.5);
        (walls, m, around)
    }

    #[test]
    fn a_vertex_gathers_the_closed_form_of_the_walls_it_sees() {
        // Inside a unit cube whose walls send 1, 2, ..., 6 (each its own object, so every edge
        // is a crease), the light gathered at each vertex is sum_w F_xw B_w, F Lambert's closed
        // form from the gather point: at the creases and corners too, where the chapter's
        // extrapolation from the elements cannot know the walls beside it.
        let (walls, m, around) = cube_mesh();
        let sends = |k: usize| 1.0 + k as f32;
        let leaving: Vec<Vec3> = (0..m.element_count())
            .map(|e| Vec3::splat(sends(m.patch_object(m.element_patch[e] as usize) as usize)))
            .collect();
        let rho = vec![Vec3::ONE; m.element_count()];
        let (gathered, points) = gather_at_vertices(
            &m,
            &around,
            (&rho, &leaving),
            &|_| true,
            (64, DEFAULT_INSET),
        );
        // One polygon a wall: no two vertices share a gather point.
        assert_eq!(points, m.positions.len());
        let size = extent(&m);
        let (mut worst, mut worst_chapter) = (0.0f32, 0.0f32);
        // The chapter's rule from the elements' own gathered light (what the display showed).
        let element_light: Vec<Vec3> = m
            .element_centre
            .iter()
            .enumerate()
            .map(|(e, c)| {
                let n = m.element_normal(e);
                let f: f32 = walls
                    .iter()
                    .enumerate()
                    .filter(|(_, (q, w))| (*c - q[0]).dot(*w) > 1e-6)
                    .map(|(k, (q, _))| point_to_polygon(*c, n, q) * sends(k))
                    .sum();
                Vec3::splat(f)
            })
            .collect();
        let chapter = vertex_radiosities(&m, &around, &element_light);
        for v in 0..m.positions.len() {
            let (x, n) =
                gather_point(&m, &around, v, (DEFAULT_INSET, PULL * size)).expect("a point");
            let want: f32 = walls
                .iter()
                .enumerate()
                .filter(|(_, (q, w))| (x - q[0]).dot(*w) > 1e-6)
                .map(|(k, (q, _))| point_to_polygon(x, n, q) * sends(k))
                .sum();
            let got = gathered[v].expect("every vertex gathers").x;
            worst = worst.max((got / want - 1.0).abs());
            worst_chapter = worst_chapter.max((chapter[v].x / want - 1.0).abs());
        }
        assert!(worst < 0.02, "gathered: worst relative error {worst}");
        assert!(
            worst_chapter > 3.0 * worst,
            "the chapter's rule: worst {worst_chapter} (gathered {worst})"
        );
    }

    #[test]
    fn a_gather_point_moves_into_its_elements() {
        let (_, m, around) = cube_mesh();
        for v in 0..m.positions.len() {
            let (x, n) = gather_point(&m, &around, v, (0.1, 1e-3)).expect("a point");
            let p = m.positions[v];
            // On the vertex's own wall, inside the cube, off every other wall.
            assert!((x - p).dot(n).abs() < 1e-6, "{p} -> {x}");
            for axis in (0..3).filter(|&a| n[a].abs() < 0.5) {
                assert!(x[axis] > 0.0 && x[axis] < 1.0, "{p} -> {x}");
            }
            assert!((x - p).length() <= 0.1 * 0.25 + 1e-6, "{p} -> {x}");
        }
    }
}
