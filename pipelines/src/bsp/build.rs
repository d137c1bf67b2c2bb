//! First pass of the list-priority pipeline (FvDFH 15.5.2): the BSP tree over every polygon
//! of the world batch, view independent.
//!
//! Splitting planes are chosen by scoring a sample of candidates, `splits * SPLIT_WEIGHT +
//! |front - back|`: evenly spaced polygons' own planes, plus the three axis planes through
//! the middle of the polygons (a convex mesh has no balanced polygon plane: without them a
//! sphere's tree is a chain). Polygons straddling the plane are cut, with positions, normals
//! (renormalised) and texture coordinates interpolated at the new vertices; polygons within
//! the tolerance of the plane stay in the node.
//!
//! The top of the tree is built in order; every subtree of at most [`TASK_POLYGONS`] polygons
//! is then built as a task of its own (in parallel, each with its own arrays) and the tasks
//! are joined in a fixed order, so the tree is the same for any thread count. Finally the
//! vertices are renumbered in order of first use, so a traversal reads them nearly in order.

use std::borrow::Cow;
use std::time::Instant;

use foley_engine::batch::{WorldBatch, robust_length, unit_normal};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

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
/// Candidates scored together: CANDIDATES polygon planes and 3 axis planes fit.
const LANES: usize = 16;
/// Subtrees of at most this many polygons are built as separate tasks.
pub const TASK_POLYGONS: usize = 1024;

/// A polygon while the tree is built: `len` corners from `start` in the builder's arena.
#[derive(Clone, Copy, Debug)]
struct Work {
    start: u32,
    len: u32,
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

#[inline]
fn side_of(front: bool, back: bool) -> Side {
    match (front, back) {
        (false, false) => Side::Coplanar,
        (true, false) => Side::Front,
        (false, true) => Side::Back,
        (true, true) => Side::Straddling,
    }
}

/// Vertex attributes: arrays shared by every task (read only), then the task's own new
/// vertices, numbered after them.
struct Vertices<'a> {
    shared_positions: &'a [Vec3],
    shared_normals: &'a [Vec3],
    shared_uvs: &'a [Vec2],
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    uvs: Vec<Vec2>,
}

impl<'a> Vertices<'a> {
    fn new(positions: &'a [Vec3], normals: &'a [Vec3], uvs: &'a [Vec2]) -> Self {
        debug_assert!(normals.len() == positions.len() && uvs.len() == positions.len());
        Self {
            shared_positions: positions,
            shared_normals: normals,
            shared_uvs: uvs,
            positions: Vec::new(),
            normals: Vec::new(),
            uvs: Vec::new(),
        }
    }

    /// Index of the first vertex of this task's own.
    fn base(&self) -> u32 {
        self.shared_positions.len() as u32
    }

    #[inline]
    fn position(&self, v: u32) -> Vec3 {
        let b = self.shared_positions.len();
        let v = v as usize;
        if v < b {
            self.shared_positions[v]
        } else {
            self.positions[v - b]
        }
    }

    #[inline]
    fn normal_and_uv(&self, v: u32) -> (Vec3, Vec2) {
        let b = self.shared_positions.len();
        let v = v as usize;
        if v < b {
            (self.shared_normals[v], self.shared_uvs[v])
        } else {
            (self.normals[v - b], self.uvs[v - b])
        }
    }

    /// The vertex where edge (a, b) crosses `plane`; interpolated from the lower index so the
    /// two polygons sharing the edge make bit-identical points (no crack; each makes its own
    /// copy, cheaper than looking the other's up).
    fn split_vertex(&mut self, a: u32, b: u32, plane: &Plane, fallback_normal: Vec3) -> u32 {
        let (a, b) = (a.min(b), a.max(b));
        let (pa, pb) = (self.position(a), self.position(b));
        let (da, db) = (plane.distance(pa), plane.distance(pb));
        let s = (da / (da - db)).clamp(0.0, 1.0);
        let ((na, ua), (nb, ub)) = (self.normal_and_uv(a), self.normal_and_uv(b));
        let v = self.base() + self.positions.len() as u32;
        self.positions.push(pa + s * (pb - pa));
        self.normals
            .push((na + s * (nb - na)).normalize_or(fallback_normal));
        self.uvs.push(ua + s * (ub - ua));
        v
    }
}

/// A subtree waiting to be built: its parent's link, depth and polygons.
struct Pending {
    parent: u32,
    is_front: bool,
    depth: u32,
    polys: Vec<Work>,
}

/// Builds (part of) a tree: nodes, their polygons and corners over [`Vertices`].
struct Builder<'a> {
    vertices: Vertices<'a>,
    /// Corners of the polygons being built ([`Work::start`]).
    arena: Vec<u32>,
    nodes: Vec<BspNode>,
    polygons: Vec<BspPolygon>,
    corners: Vec<u32>,
    depth: u32,
    splits: u64,
    eps: f32,
    /// The scoring sample's corner positions, and where each polygon's end.
    sample: Vec<Vec3>,
    sample_ends: Vec<u32>,
    /// Scratch corner lists of [`Builder::split`].
    front_corners: Vec<u32>,
    back_corners: Vec<u32>,
}

impl<'a> Builder<'a> {
    fn new(vertices: Vertices<'a>, eps: f32) -> Self {
        Self {
            vertices,
            arena: Vec::new(),
            nodes: Vec::new(),
            polygons: Vec::new(),
            corners: Vec::new(),
            depth: 0,
            splits: 0,
            eps,
            sample: Vec::new(),
            sample_ends: Vec::new(),
            front_corners: Vec::new(),
            back_corners: Vec::new(),
        }
    }

    #[inline]
    fn corners_of(&self, p: &Work) -> &[u32] {
        &self.arena[p.start as usize..(p.start + p.len) as usize]
    }

    fn classify(&self, p: &Work, plane: &Plane) -> Side {
        let (mut front, mut back) = (false, false);
        for &c in self.corners_of(p) {
            let d = plane.distance(self.vertices.position(c));
            front |= d > self.eps;
            back |= d < -self.eps;
        }
        side_of(front, back)
    }

    /// Front, back and split counts of every candidate (at most [`LANES`]) over the sample,
    /// all candidates at once per corner (lane arrays the compiler vectorises).
    fn score(&self, candidates: &[Plane]) -> [[i32; LANES]; 3] {
        debug_assert!(candidates.len() <= LANES);
        let (mut nx, mut ny, mut nz, mut offset) = (
            [0.0f32; LANES],
            [0.0f32; LANES],
            [0.0f32; LANES],
            [0.0f32; LANES],
        );
        for (j, c) in candidates.iter().enumerate() {
            (nx[j], ny[j], nz[j], offset[j]) = (c.normal.x, c.normal.y, c.normal.z, c.offset);
        }
        let eps = self.eps;
        let (mut front, mut back, mut splits) = ([0i32; LANES], [0i32; LANES], [0i32; LANES]);
        let mut start = 0;
        for &end in &self.sample_ends {
            let (mut f, mut b) = ([0i32; LANES], [0i32; LANES]);
            for p in &self.sample[start..end as usize] {
                for j in 0..LANES {
                    let d = nx[j] * p.x + ny[j] * p.y + nz[j] * p.z + offset[j];
                    f[j] |= i32::from(d > eps);
                    b[j] |= i32::from(d < -eps);
                }
            }
            start = end as usize;
            for j in 0..LANES {
                front[j] += f[j];
                back[j] += b[j];
                splits[j] += f[j] & b[j];
            }
        }
        [front, back, splits]
    }

    /// Picks the splitting plane for `polys` (non-empty) at `depth`.
    fn choose_plane(&mut self, polys: &[Work], depth: u32) -> Plane {
        // Gather the sample's corners once: every candidate is scored against them.
        let stride = polys.len().div_ceil(SCORE_SAMPLE);
        self.sample.clear();
        self.sample_ends.clear();
        for p in polys.iter().step_by(stride) {
            for k in p.start..p.start + p.len {
                let c = self.arena[k as usize];
                self.sample.push(self.vertices.position(c));
            }
            self.sample_ends.push(self.sample.len() as u32);
        }
        let sampled = self.sample_ends.len() as i64;
        let k = polys.len().min(CANDIDATES);
        let mut candidates: Vec<Plane> = (0..k).map(|i| polys[i * polys.len() / k].plane).collect();
        let polygon_candidates = candidates.len();
        if depth < AXIS_DEPTH_LIMIT && polys.len() > 4 {
            let (lo, hi) = self
                .sample
                .iter()
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &c| {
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
        // Lower is better: splits * SPLIT_WEIGHT + |front - back|.
        let [front, back, splits] = self.score(&candidates);
        let mut best = (0, i64::MAX);
        for i in 0..candidates.len() {
            let (f, b, s) = (
                i64::from(front[i]),
                i64::from(back[i]),
                i64::from(splits[i]),
            );
            // An axis plane must separate something, or the build would not progress.
            let usable = i < polygon_candidates || (f > 0 && b > 0 && s < sampled);
            let score = s * SPLIT_WEIGHT + (f - b).abs();
            if usable && score < best.1 {
                best = (i, score);
            }
        }
        candidates[best.0]
    }

    /// Cuts a straddling convex polygon into its front and back parts (Sutherland-Hodgman
    /// against one plane), appended to the arena. `eps` decided that the polygon straddles;
    /// the cut itself goes by the corners' exact sides (a corner exactly on the plane goes to
    /// both parts), since a plane at a grazing angle to the polygon can pass within `eps` of
    /// corners far from where it cuts: giving those to both parts would make them overlap.
    fn split(&mut self, p: &Work, plane: &Plane) -> (Work, Work) {
        let n = p.len as usize;
        let corner = |b: &Self, i: usize| b.arena[p.start as usize + i];
        let side = |b: &Self, i: usize| {
            let d = plane.distance(b.vertices.position(corner(b, i)));
            if d > 0.0 {
                1
            } else if d < 0.0 {
                -1
            } else {
                0
            }
        };
        let (mut front, mut back) = (
            std::mem::take(&mut self.front_corners),
            std::mem::take(&mut self.back_corners),
        );
        front.clear();
        back.clear();
        let first = side(self, 0);
        let mut si = first;
        for i in 0..n {
            let j = (i + 1) % n;
            let sj = if j == 0 { first } else { side(self, j) };
            let ci = corner(self, i);
            if si >= 0 {
                front.push(ci);
            }
            if si <= 0 {
                back.push(ci);
            }
            if si * sj < 0 {
                let v = self
                    .vertices
                    .split_vertex(ci, corner(self, j), plane, p.plane.normal);
                front.push(v);
                back.push(v);
            }
            si = sj;
        }
        let mut part = |corners: &[u32]| {
            let start = self.arena.len() as u32;
            self.arena.extend_from_slice(corners);
            Work {
                start,
                len: corners.len() as u32,
                source: p.source,
                plane: p.plane,
            }
        };
        let parts = (part(&front), part(&back));
        (self.front_corners, self.back_corners) = (front, back);
        parts
    }

    /// Builds the subtrees of `stack` depth first; pending subtrees of at most `task_limit`
    /// polygons are moved to `tasks` instead.
    fn build(&mut self, mut stack: Vec<Pending>, task_limit: usize, tasks: &mut Vec<Pending>) {
        while let Some(Pending {
            parent,
            is_front,
            depth,
            polys,
        }) = stack.pop()
        {
            if polys.is_empty() {
                continue;
            }
            if polys.len() <= task_limit {
                tasks.push(Pending {
                    parent,
                    is_front,
                    depth,
                    polys,
                });
                continue;
            }
            let node = self.nodes.len() as u32;
            if parent != NO_NODE {
                let p = &mut self.nodes[parent as usize];
                if is_front {
                    p.front = node;
                } else {
                    p.back = node;
                }
            }
            self.depth = self.depth.max(depth);
            // Choose the splitting plane, then classify every polygon against it; the
            // coplanar ones stay in the node, in order.
            let plane = self.choose_plane(&polys, depth);
            let first = self.polygons.len() as u32;
            let (mut front, mut back) = (Vec::new(), Vec::new());
            for p in &polys {
                match self.classify(p, &plane) {
                    Side::Coplanar => {
                        let c0 = self.corners.len() as u32;
                        let corners = &self.arena[p.start as usize..(p.start + p.len) as usize];
                        self.corners.extend_from_slice(corners);
                        self.polygons.push(BspPolygon {
                            corners: c0..self.corners.len() as u32,
                            source: p.source,
                            normal: p.plane.normal,
                        });
                    }
                    Side::Front => front.push(*p),
                    Side::Back => back.push(*p),
                    Side::Straddling => {
                        // Split the straddling polygon, shading data made at the new vertices.
                        self.splits += 1;
                        let (f, b) = self.split(p, &plane);
                        if f.len >= 3 {
                            front.push(f);
                        }
                        if b.len >= 3 {
                            back.push(b);
                        }
                    }
                }
            }
            self.nodes.push(BspNode {
                plane,
                polygons: first..self.polygons.len() as u32,
                front: NO_NODE,
                back: NO_NODE,
                bounds: (Vec3::INFINITY, Vec3::NEG_INFINITY),
            });
            stack.push(Pending {
                parent: node,
                is_front: false,
                depth: depth + 1,
                polys: back,
            });
            stack.push(Pending {
                parent: node,
                is_front: true,
                depth: depth + 1,
                polys: front,
            });
        }
    }
}

/// What a task built: its nodes (links local to it), polygons, corners (vertex indices from
/// the shared arrays' length on are its own new vertices) and those vertices.
struct Subtree {
    nodes: Vec<BspNode>,
    polygons: Vec<BspPolygon>,
    corners: Vec<u32>,
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    uvs: Vec<Vec2>,
    depth: u32,
    splits: u64,
}

/// Builds one task's subtree over the shared vertex arrays.
fn build_task(task: Pending, arena: &[u32], vertices: Vertices<'_>, eps: f32) -> Subtree {
    let mut b = Builder::new(vertices, eps);
    // The task's own arena: its polygons' corners, copied.
    let polys = task
        .polys
        .iter()
        .map(|p| {
            let start = b.arena.len() as u32;
            b.arena
                .extend_from_slice(&arena[p.start as usize..(p.start + p.len) as usize]);
            Work { start, ..*p }
        })
        .collect();
    let root = Pending {
        parent: NO_NODE,
        polys,
        ..task
    };
    let mut none = Vec::new();
    b.build(vec![root], 0, &mut none);
    debug_assert!(none.is_empty());
    Subtree {
        nodes: b.nodes,
        polygons: b.polygons,
        corners: b.corners,
        positions: b.vertices.positions,
        normals: b.vertices.normals,
        uvs: b.vertices.uvs,
        depth: b.depth,
        splits: b.splits,
    }
}

/// Builds the tree over `world`'s triangles (first pass: view independent).
#[must_use]
pub fn build_tree(world: &WorldBatch) -> BspTree {
    let start = Instant::now();
    let n_vertices = world.positions.len();
    let uvs: Cow<[Vec2]> = if world.uvs.len() == n_vertices {
        Cow::Borrowed(&world.uvs)
    } else {
        let mut uvs = world.uvs.clone();
        uvs.resize(n_vertices, Vec2::ZERO);
        Cow::Owned(uvs)
    };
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
    let mut stats = BspStats::default();

    // The database: every triangle of non-zero area, with its own plane.
    let mut top = Builder::new(Vertices::new(&world.positions, &world.normals, &uvs), eps);
    let mut polys = Vec::with_capacity(world.triangles.len());
    for (t, tri) in world.triangles.iter().enumerate() {
        let n = world.face_normal(t as u32);
        let centroid = tri
            .iter()
            .map(|&i| world.positions[i as usize])
            .sum::<Vec3>()
            / 3.0;
        let normal = unit_normal(n);
        let Some(normal) = (normal != Vec3::ZERO && robust_length(n) > eps * eps).then_some(normal)
        else {
            stats.degenerate += 1;
            continue;
        };
        let start = top.arena.len() as u32;
        top.arena.extend_from_slice(tri);
        polys.push(Work {
            start,
            len: 3,
            source: t as u32,
            plane: Plane {
                normal,
                offset: -normal.dot(centroid),
            },
        });
    }

    // Detail polygons (FvDFH 16.3.1) after every polygon of lower priority: partitioning
    // keeps the order, and a detail lies in its base's plane, so in the node that holds both
    // the detail follows its base in the coplanar list and is painted over it.
    if world.has_details() {
        polys.sort_by_key(|p| world.triangle_detail(p.source).priority);
    }
    // Partition the top of the tree in order, down to subtrees of TASK_POLYGONS.
    let mut tasks = Vec::new();
    let root = Pending {
        parent: NO_NODE,
        is_front: false,
        depth: 1,
        polys,
    };
    top.build(vec![root], TASK_POLYGONS, &mut tasks);
    let Builder {
        vertices,
        arena,
        nodes,
        polygons,
        corners,
        depth,
        splits,
        ..
    } = top;
    let mut tree = BspTree {
        nodes,
        polygons,
        corners,
        positions: [vertices.shared_positions, &vertices.positions].concat(),
        normals: [vertices.shared_normals, &vertices.normals].concat(),
        uvs: [vertices.shared_uvs, &vertices.uvs].concat(),
        tolerance: eps,
        ..BspTree::default()
    };
    stats.depth = u64::from(depth);
    stats.splits = splits;

    // The tasks, in parallel over the top's vertices; joined in task order.
    let links: Vec<(u32, bool)> = tasks.iter().map(|t| (t.parent, t.is_front)).collect();
    let subtrees: Vec<Subtree> = {
        let (p, n, u) = (&tree.positions, &tree.normals, &tree.uvs);
        tasks
            .into_par_iter()
            .map(|task| build_task(task, &arena, Vertices::new(p, n, u), eps))
            .collect()
    };
    let shared = tree.positions.len() as u32;
    for ((parent, is_front), s) in links.into_iter().zip(subtrees) {
        let node_base = tree.nodes.len() as u32;
        let polygon_base = tree.polygons.len() as u32;
        let corner_base = tree.corners.len() as u32;
        let vertex_shift = tree.positions.len() as u32 - shared;
        if parent != NO_NODE {
            let p = &mut tree.nodes[parent as usize];
            if is_front {
                p.front = node_base;
            } else {
                p.back = node_base;
            }
        }
        let relink = |i: u32| if i == NO_NODE { i } else { i + node_base };
        tree.nodes.extend(s.nodes.into_iter().map(|n| BspNode {
            polygons: n.polygons.start + polygon_base..n.polygons.end + polygon_base,
            front: relink(n.front),
            back: relink(n.back),
            ..n
        }));
        tree.polygons
            .extend(s.polygons.into_iter().map(|p| BspPolygon {
                corners: p.corners.start + corner_base..p.corners.end + corner_base,
                ..p
            }));
        tree.corners.extend(
            s.corners
                .iter()
                .map(|&c| if c >= shared { c + vertex_shift } else { c }),
        );
        tree.positions.extend(s.positions);
        tree.normals.extend(s.normals);
        tree.uvs.extend(s.uvs);
        stats.depth = stats.depth.max(u64::from(s.depth));
        stats.splits += s.splits;
    }

    renumber_vertices(&mut tree);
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

/// Renumbers the vertices in order of first use by the polygons (grouped by node, nodes in
/// depth-first order), dropping unused ones: a traversal then reads them nearly in order.
fn renumber_vertices(tree: &mut BspTree) {
    let mut new_index = vec![u32::MAX; tree.positions.len()];
    let mut order: Vec<u32> = Vec::with_capacity(tree.positions.len());
    for c in &mut tree.corners {
        let slot = &mut new_index[*c as usize];
        if *slot == u32::MAX {
            *slot = order.len() as u32;
            order.push(*c);
        }
        *c = *slot;
    }
    let gather = |v: &[Vec3]| order.iter().map(|&i| v[i as usize]).collect::<Vec<_>>();
    tree.positions = gather(&tree.positions);
    tree.normals = gather(&tree.normals);
    tree.uvs = order.iter().map(|&i| tree.uvs[i as usize]).collect();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsp::BspError;
    use foley_engine::io::primitives::uv_sphere;
    use glam::Vec2;

    /// A batch of separate triangles (flat normals, no objects: the tree only reads geometry).
    pub(crate) fn batch(tris: &[[Vec3; 3]]) -> WorldBatch {
        let mut b = WorldBatch::default();
        for t in tris {
            let n = unit_normal((t[1] - t[0]).cross(t[2] - t[0]));
            let base = b.positions.len() as u32;
            b.positions.extend_from_slice(t);
            b.normals.extend([n; 3]);
            b.uvs.extend([Vec2::ZERO, Vec2::X, Vec2::Y]);
            b.triangles.push([base, base + 1, base + 2]);
            b.triangle_object.push(0);
        }
        b
    }

    /// `n` random triangles of size about `size` in the cube [-1, 1]^3 (they intersect).
    pub(crate) fn soup(n: usize, size: f32, seed: u64) -> Vec<[Vec3; 3]> {
        let mut r = crate::bsp::scenes::stream(seed);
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
        assert!(t.stats.splits > 0);
        // Every vertex (the renumbering mixes split vertices with the input's).
        for v in 0..t.positions.len() {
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
    fn the_same_tree_for_any_thread_count() {
        // Above TASK_POLYGONS: the top is built in order, the subtrees as parallel tasks.
        let b = batch(&soup(3 * TASK_POLYGONS, 0.3, 11));
        let build = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| built(&b))
        };
        let (one, three) = (build(1), build(3));
        assert!(one.stats.splits > 0);
        assert_eq!(one.nodes, three.nodes);
        assert_eq!(one.polygons, three.polygons);
        assert_eq!(one.corners, three.corners);
        assert_eq!(one.positions, three.positions);
        assert_eq!(one.normals, three.normals);
        assert_eq!(one.uvs, three.uvs);
        let without_time = |s: BspStats| BspStats {
            build_microseconds: 0,
            ..s
        };
        assert_eq!(without_time(one.stats), without_time(three.stats));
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
        // A tree checked against a batch it was not built from (the geometry moved) fails.
        let mut stale = b.clone();
        for p in &mut stale.positions {
            *p *= 1.5;
        }
        assert!(build_tree(&b).validate(&stale).is_err());
    }
}
