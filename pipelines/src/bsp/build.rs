//! First pass of the list-priority pipeline (FvDFH 15.5.2): the BSP tree over every polygon
//! of the world batch, view independent.
//!
//! Splitting planes are chosen by scoring a sample of candidates, `splits * SPLIT_WEIGHT +
//! |front - back|`: evenly spaced polygons' own planes, plus the three axis planes through
//! the middle of the polygons (a convex mesh has no balanced polygon plane: without them a
//! sphere's tree is a chain). Polygons straddling the plane are cut, with positions, normals
//! (renormalised) and texture coordinates interpolated at the new vertices; polygons within
//! the tolerance of the plane stay in the node.

use std::time::Instant;

use foley_engine::batch::WorldBatch;
use glam::Vec3;

use super::{BspNode, BspPolygon, BspStats, BspTree, NO_NODE, Plane};

/// Polygon-plane candidates scored per node.
pub const CANDIDATES: usize = 12;
/// Cost of one split against one polygon of imbalance.
pub const SPLIT_WEIGHT: i64 = 8;
/// Classification tolerance relative to the scene's bounding-box diagonal.
pub const RELATIVE_TOLERANCE: f32 = 1e-5;
/// Axis-plane candidates are offered only above this depth (along a path, polygon planes are
/// each used at most once, so the tree is finite).
const AXIS_DEPTH_LIMIT: u32 = 48;
/// Candidates are scored over at most this many of a node's polygons (evenly spaced): the
/// score only ranks them, and scoring every polygon made the build quadratic-ish in depth.
pub const SCORE_SAMPLE: usize = 64;

/// A polygon while the tree is built.
#[derive(Clone, Debug)]
struct Work {
    corners: Vec<u32>,
    source: u32,
    plane: Plane,
}

/// Where a polygon lies relative to a plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    Coplanar,
    Front,
    Back,
    Straddling,
}

fn classify(positions: &[Vec3], corners: &[u32], plane: &Plane, eps: f32) -> Side {
    let (mut front, mut back) = (false, false);
    for &c in corners {
        let d = plane.distance(positions[c as usize]);
        front |= d > eps;
        back |= d < -eps;
    }
    match (front, back) {
        (false, false) => Side::Coplanar,
        (true, false) => Side::Front,
        (false, true) => Side::Back,
        (true, true) => Side::Straddling,
    }
}

/// Score of `plane` over every `stride`-th polygon (lower is better), with the front, back and
/// split counts of that sample.
fn score(
    positions: &[Vec3],
    polys: &[Work],
    stride: usize,
    plane: &Plane,
    eps: f32,
) -> (i64, i64, i64, i64) {
    let (mut front, mut back, mut splits) = (0i64, 0i64, 0i64);
    for p in polys.iter().step_by(stride) {
        match classify(positions, &p.corners, plane, eps) {
            Side::Coplanar => {}
            Side::Front => front += 1,
            Side::Back => back += 1,
            Side::Straddling => {
                splits += 1;
                front += 1;
                back += 1;
            }
        }
    }
    (
        splits * SPLIT_WEIGHT + (front - back).abs(),
        front,
        back,
        splits,
    )
}

/// The vertex arrays the build appends split vertices to.
struct Vertices<'a> {
    tree: &'a mut BspTree,
}

impl Vertices<'_> {
    /// The vertex where edge (a, b) crosses `plane`; interpolated from the lower index so the
    /// two polygons sharing the edge make bit-identical points (no crack; each makes its own
    /// copy, cheaper than looking the other's up).
    fn split_vertex(&mut self, a: u32, b: u32, plane: &Plane, fallback_normal: Vec3) -> u32 {
        let (a, b) = (a.min(b), a.max(b));
        let t = &mut *self.tree;
        let (pa, pb) = (t.positions[a as usize], t.positions[b as usize]);
        let (da, db) = (plane.distance(pa), plane.distance(pb));
        let s = (da / (da - db)).clamp(0.0, 1.0);
        let (na, nb) = (t.normals[a as usize], t.normals[b as usize]);
        let (ua, ub) = (t.uvs[a as usize], t.uvs[b as usize]);
        let v = t.positions.len() as u32;
        t.positions.push(pa + s * (pb - pa));
        t.normals
            .push((na + s * (nb - na)).normalize_or(fallback_normal));
        t.uvs.push(ua + s * (ub - ua));
        v
    }

    /// Cuts a straddling convex polygon into its front and back parts (Sutherland-Hodgman
    /// against one plane; corners within `eps` of the plane go to both parts).
    fn split(&mut self, p: Work, plane: &Plane, eps: f32) -> (Work, Work) {
        let n = p.corners.len();
        let d: Vec<f32> = p
            .corners
            .iter()
            .map(|&c| plane.distance(self.tree.positions[c as usize]))
            .collect();
        let side = |x: f32| {
            if x > eps {
                1
            } else if x < -eps {
                -1
            } else {
                0
            }
        };
        let (mut front, mut back) = (Vec::with_capacity(n + 1), Vec::with_capacity(n + 1));
        for i in 0..n {
            let j = (i + 1) % n;
            let (si, sj) = (side(d[i]), side(d[j]));
            if si >= 0 {
                front.push(p.corners[i]);
            }
            if si <= 0 {
                back.push(p.corners[i]);
            }
            if si * sj < 0 {
                let v = self.split_vertex(p.corners[i], p.corners[j], plane, p.plane.normal);
                front.push(v);
                back.push(v);
            }
        }
        (
            Work {
                corners: front,
                source: p.source,
                plane: p.plane,
            },
            Work {
                corners: back,
                source: p.source,
                plane: p.plane,
            },
        )
    }
}

/// Picks the splitting plane for `polys` (non-empty) at `depth`.
fn choose_plane(positions: &[Vec3], polys: &[Work], depth: u32, eps: f32) -> Plane {
    let k = polys.len().min(CANDIDATES);
    let mut candidates: Vec<Plane> = (0..k).map(|i| polys[i * polys.len() / k].plane).collect();
    let polygon_candidates = candidates.len();
    if depth < AXIS_DEPTH_LIMIT && polys.len() > 4 {
        let (lo, hi) = polys
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                let c = positions[p.corners[0] as usize];
                (lo.min(c), hi.max(c))
            });
        let mid = 0.5 * (lo + hi);
        for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
            candidates.push(Plane {
                normal: axis,
                offset: -axis.dot(mid),
            });
        }
    }
    let stride = polys.len().div_ceil(SCORE_SAMPLE);
    let sampled = polys.len().div_ceil(stride) as i64;
    let scores: Vec<(i64, i64, i64, i64)> = candidates
        .iter()
        .map(|c| score(positions, polys, stride, c, eps))
        .collect();
    let mut best = 0;
    for (i, s) in scores.iter().enumerate() {
        // An axis plane must separate something, or the build would not progress.
        let usable = i < polygon_candidates || (s.1 > 0 && s.2 > 0 && s.3 < sampled);
        if usable && s.0 < scores[best].0 {
            best = i;
        }
    }
    candidates[best]
}

/// Builds the tree over `world`'s triangles (first pass: view independent).
#[must_use]
pub fn build_tree(world: &WorldBatch) -> BspTree {
    let start = Instant::now();
    let mut tree = BspTree {
        positions: world.positions.clone(),
        normals: world.normals.clone(),
        uvs: world.uvs.clone(),
        generation: world.generation,
        ..BspTree::default()
    };
    tree.uvs.resize(tree.positions.len(), glam::Vec2::ZERO);
    let (lo, hi) = world
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let diagonal = if lo.x <= hi.x {
        (hi - lo).length()
    } else {
        0.0
    };
    let eps = (RELATIVE_TOLERANCE * diagonal).max(f32::MIN_POSITIVE);
    tree.tolerance = eps;
    let mut stats = BspStats::default();

    // The database: every triangle of non-zero area, with its own plane.
    let mut polys = Vec::with_capacity(world.triangles.len());
    for (t, tri) in world.triangles.iter().enumerate() {
        let n = world.face_normal(t as u32);
        let centroid = tri
            .iter()
            .map(|&i| world.positions[i as usize])
            .sum::<Vec3>()
            / 3.0;
        let Some(normal) = n.try_normalize().filter(|_| n.length() > eps * eps) else {
            stats.degenerate += 1;
            continue;
        };
        polys.push(Work {
            corners: tri.to_vec(),
            source: t as u32,
            plane: Plane {
                normal,
                offset: -normal.dot(centroid),
            },
        });
    }

    // Partition depth first: (parent, is front child, depth, polygons).
    let mut vertices = Vertices { tree: &mut tree };
    let mut stack: Vec<(u32, bool, u32, Vec<Work>)> = vec![(NO_NODE, false, 1, polys)];
    while let Some((parent, is_front, depth, polys)) = stack.pop() {
        if polys.is_empty() {
            continue;
        }
        let t = &mut *vertices.tree;
        let node = t.nodes.len() as u32;
        if parent != NO_NODE {
            let p = &mut t.nodes[parent as usize];
            if is_front {
                p.front = node;
            } else {
                p.back = node;
            }
        }
        stats.depth = stats.depth.max(u64::from(depth));
        // Choose the splitting plane, then classify every polygon against it.
        let plane = choose_plane(&t.positions, &polys, depth, eps);
        let (mut coplanar, mut front, mut back) = (Vec::new(), Vec::new(), Vec::new());
        for p in polys {
            match classify(&vertices.tree.positions, &p.corners, &plane, eps) {
                Side::Coplanar => coplanar.push(p),
                Side::Front => front.push(p),
                Side::Back => back.push(p),
                Side::Straddling => {
                    // Split the straddling polygon, shading data made at the new vertices.
                    stats.splits += 1;
                    let (f, b) = vertices.split(p, &plane, eps);
                    if f.corners.len() >= 3 {
                        front.push(f);
                    }
                    if b.corners.len() >= 3 {
                        back.push(b);
                    }
                }
            }
        }
        let t = &mut *vertices.tree;
        let first = t.polygons.len() as u32;
        for p in coplanar {
            let c0 = t.corners.len() as u32;
            t.corners.extend_from_slice(&p.corners);
            t.polygons.push(BspPolygon {
                corners: c0..t.corners.len() as u32,
                source: p.source,
                normal: p.plane.normal,
            });
        }
        t.nodes.push(BspNode {
            plane,
            polygons: first..t.polygons.len() as u32,
            front: NO_NODE,
            back: NO_NODE,
            bounds: (Vec3::INFINITY, Vec3::NEG_INFINITY),
        });
        stack.push((node, false, depth + 1, back));
        stack.push((node, true, depth + 1, front));
    }

    // Bounds bottom up (children come after their parents).
    for i in (0..tree.nodes.len()).rev() {
        let n = &tree.nodes[i];
        let mut b = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for p in &tree.polygons[n.polygons.start as usize..n.polygons.end as usize] {
            for &c in tree.polygon_corners(p) {
                let q = tree.positions[c as usize];
                b = (b.0.min(q), b.1.max(q));
            }
        }
        for child in [n.front, n.back] {
            if child != NO_NODE {
                let cb = tree.nodes[child as usize].bounds;
                b = (b.0.min(cb.0), b.1.max(cb.1));
            }
        }
        tree.nodes[i].bounds = b;
    }
    stats.nodes = tree.nodes.len() as u64;
    stats.polygons = tree.polygons.len() as u64;
    stats.build_microseconds = start.elapsed().as_micros() as u64;
    tree.stats = stats;
    tree
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsp::BspError;
    use foley_engine::io::primitives::uv_sphere;
    use glam::Vec2;

    /// A batch of separate triangles (flat normals, no objects: the tree only reads geometry).
    pub(crate) fn batch(tris: &[[Vec3; 3]]) -> WorldBatch {
        let mut b = WorldBatch {
            generation: 1,
            ..WorldBatch::default()
        };
        for t in tris {
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
            let base = b.positions.len() as u32;
            b.positions.extend_from_slice(t);
            b.normals.extend([n; 3]);
            b.uvs.extend([Vec2::ZERO, Vec2::X, Vec2::Y]);
            b.triangles.push([base, base + 1, base + 2]);
            b.triangle_object.push(0);
        }
        b
    }

    /// xorshift64*: a fixed-seed stream in [0, 1).
    pub(crate) fn stream(seed: u64) -> impl FnMut() -> f32 {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        move || {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            ((s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
        }
    }

    /// `n` random triangles of size about `size` in the cube [-1, 1]^3 (they intersect).
    pub(crate) fn soup(n: usize, size: f32, seed: u64) -> Vec<[Vec3; 3]> {
        let mut r = stream(seed);
        let mut v = || Vec3::new(r(), r(), r()) * 2.0 - Vec3::ONE;
        (0..n)
            .map(|_| {
                let c = v();
                [c + size * v(), c + size * v(), c + size * v()]
            })
            .collect()
    }

    fn quad(corners: [Vec3; 4]) -> [[Vec3; 3]; 2] {
        [
            [corners[0], corners[1], corners[2]],
            [corners[0], corners[2], corners[3]],
        ]
    }

    fn built(b: &WorldBatch) -> BspTree {
        let tree = build_tree(b);
        assert_eq!(tree.validate(b), Ok(()));
        tree
    }

    #[test]
    fn empty_scene_gives_an_empty_valid_tree() {
        let b = batch(&[]);
        let t = built(&b);
        assert!(t.nodes.is_empty() && t.polygons.is_empty());
    }

    #[test]
    fn random_soups_with_intersections_validate() {
        for seed in 0..6 {
            let b = batch(&soup(300, 0.4, seed));
            let t = built(&b);
            assert!(
                t.stats.splits > 0,
                "seed {seed}: intersecting soup, no split"
            );
            assert_eq!(t.stats.polygons, t.polygons.len() as u64);
            assert!(t.stats.depth < 64, "seed {seed}: depth {}", t.stats.depth);
        }
    }

    #[test]
    fn stacks_of_coplanar_polygons_stay_whole_in_their_nodes() {
        // Ten overlapping quads in each of the planes z = 0 and z = 0.25, facing both ways.
        let mut tris = Vec::new();
        for k in 0..10 {
            let s = 0.1 * k as f32;
            for z in [0.0, 0.25] {
                let q = [
                    Vec3::new(-1.0 + s, -1.0, z),
                    Vec3::new(1.0, -1.0 + s, z),
                    Vec3::new(1.0 - s, 1.0, z),
                    Vec3::new(-1.0, 1.0 - s, z),
                ];
                tris.extend(quad(q));
                if k % 2 == 0 {
                    tris.extend(quad([q[3], q[2], q[1], q[0]]));
                }
            }
        }
        let b = batch(&tris);
        let t = built(&b);
        assert_eq!(t.stats.splits, 0);
        assert_eq!(t.polygons.len(), tris.len());
        // The two planes, plus at most the balanced axis plane between them.
        assert!(t.nodes.len() <= 3, "{} nodes for two planes", t.nodes.len());
    }

    #[test]
    fn polygon_exactly_on_a_splitting_plane_and_vertices_on_it() {
        // A big quad in x = 0 (the root's plane: it balances the rest), triangles straddling it
        // and triangles with one or two vertices exactly in it.
        let mut tris = quad([
            Vec3::new(0.0, -2.0, -2.0),
            Vec3::new(0.0, 2.0, -2.0),
            Vec3::new(0.0, 2.0, 2.0),
            Vec3::new(0.0, -2.0, 2.0),
        ])
        .to_vec();
        for k in 0..6 {
            let y = 0.3 * k as f32 - 0.9;
            tris.push([
                Vec3::new(-1.0, y, 0.0),
                Vec3::new(1.0, y, 0.2),
                Vec3::new(0.0, y + 0.2, 0.5),
            ]);
            tris.push([
                Vec3::new(0.0, y, -0.5),
                Vec3::new(0.0, y + 0.2, -0.7),
                Vec3::new(if k % 2 == 0 { 1.0 } else { -1.0 }, y, -0.6),
            ]);
        }
        let b = batch(&tris);
        let t = built(&b);
        // The quad's fragments all sit in nodes whose plane is x = 0.
        for n in &t.nodes {
            for p in &t.polygons[n.polygons.start as usize..n.polygons.end as usize] {
                if p.source < 2 {
                    assert_eq!(n.plane.normal.abs(), Vec3::X);
                    assert!(n.plane.offset.abs() <= t.tolerance);
                }
            }
        }
    }

    #[test]
    fn repeated_splits_make_slivers_that_neither_vanish_nor_leak() {
        // A fan of nearly parallel thin triangles crossed by many planes.
        let mut tris = Vec::new();
        for k in 0..40 {
            let a = 1e-3 * k as f32;
            tris.push([
                Vec3::new(-1.0, -1.0, a),
                Vec3::new(1.0, 1.0, a + 1e-4),
                Vec3::new(1.0, 1.0 + 1e-3, a),
            ]);
            let x = -0.95 + 0.05 * k as f32;
            tris.extend(quad([
                Vec3::new(x, -1.5, -1.0),
                Vec3::new(x, 1.5, -1.0),
                Vec3::new(x, 1.5, 1.0),
                Vec3::new(x, -1.5, 1.0),
            ]));
        }
        let b = batch(&tris);
        let t = built(&b);
        assert!(t.stats.splits > 40, "{} splits", t.stats.splits);
    }

    #[test]
    fn split_vertices_interpolate_normals_and_uvs() {
        let b = batch(&soup(200, 0.5, 42));
        let t = built(&b);
        assert!(t.positions.len() > b.positions.len());
        for v in b.positions.len()..t.positions.len() {
            assert!((t.normals[v].length() - 1.0).abs() < 1e-5);
            let uv = t.uvs[v];
            assert!(uv.x >= -1e-6 && uv.y >= -1e-6 && uv.x + uv.y <= 1.0 + 1e-5);
        }
    }

    #[test]
    fn a_sphere_gives_a_shallow_tree_with_few_splits() {
        let m = uv_sphere(1.0, 50, 100);
        let mut b = batch(&[]);
        b.positions = m.positions.clone();
        b.normals = m.normals.clone();
        b.uvs = m.uvs.clone();
        b.triangles = m
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        b.triangle_object = vec![0; b.triangles.len()];
        let t = built(&b);
        // Convex patches give chains (every polygon plane has the rest behind it).
        assert!(t.stats.depth <= 256, "depth {}", t.stats.depth);
        assert!(
            t.stats.splits < b.triangles.len() as u64,
            "{} splits for {} triangles",
            t.stats.splits,
            b.triangles.len()
        );
    }

    #[test]
    fn validate_catches_a_polygon_moved_off_its_side() {
        let b = batch(&soup(100, 0.4, 3));
        let mut t = built(&b);
        // Move a vertex of a polygon in a deep node far to the wrong side.
        let deep = t
            .nodes
            .iter()
            .rposition(|n| !n.polygons.is_empty())
            .expect("a node with polygons");
        let p = &t.polygons[t.nodes[deep].polygons.start as usize];
        let c = t.polygon_corners(p)[0] as usize;
        t.positions[c] += Vec3::splat(10.0);
        assert!(matches!(
            t.validate(&b),
            Err(BspError::NotCoplanar { .. } | BspError::WrongSide { .. })
        ));
        let mut stale = b.clone();
        stale.generation += 1;
        assert!(matches!(
            build_tree(&b).validate(&stale),
            Err(BspError::Stale { .. })
        ));
    }
}
