//! [`SceneBvh`]: a CWBVH (obvhs's PLOC build with reinsertion, collapsed to eight-wide nodes by
//! [`super::collapse`]) over every triangle of the [`WorldBatch`], with the triangles copied in
//! the BVH's leaf order so a leaf reads contiguous memory. Rebuilt only when the batch changed (bevy's change detection: a camera move does not touch it).
//!
//! CWBVH over BVH2 by measurement: on the 1M-triangle sphere it traces primary rays about 1.6x
//! faster (see `examples/ray_bench/`).

use std::time::Instant;

use bevy_ecs::prelude::*;
use glam::{UVec2, Vec3};
use obvhs::aabb::Aabb;
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::ploc::{PlocBuilder, PlocSearchDistance, SortPrecision};
use obvhs::triangle::Triangle;
use rayon::prelude::*;

use super::collapse::{collapse, levels};
use super::detail::DetailHits;
use super::leaf::{LeafBlock, leaf_blocks};
use super::node::intersect_node;
use super::packet::{self, Any, Closest, PACKET, Packet, Visit};
use super::phases::{BuildPhases, Laps};
use super::ray::Ray;
use super::single;
use super::watertight::{
    RayPrecomputed, TriangleHit, intersect_triangle_axes, with_axes, with_perm,
};
use super::wide::WideNode;
use crate::batch::WorldBatch;
use crate::report::RenderCounts;
use crate::simd::Isa;

/// The nearest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f32,
    /// Triangle index in the [`WorldBatch`].
    pub triangle: u32,
    /// Barycentric weights of the triangle's three vertices.
    pub barycentric: [f32; 3],
}

/// The scene's BVH (DESIGN 3: a per-pipeline cache), with the triangles in leaf order.
#[derive(Resource, Default)]
pub struct SceneBvh {
    bvh: Option<CwBvh>,
    /// The nodes decoded for the single-ray and packet walks (same order as the CWBVH's).
    wide: Vec<WideNode>,
    /// Each leaf child's triangles in lanes, named by the decoded nodes' leaf entries.
    leaves: Vec<LeafBlock>,
    /// Each leaf slot's block and lane (`block << 2 | lane`): obvhs's walks name triangles by
    /// slot, and the blocks hold the vertices (a slot-ordered copy took 36 bytes a triangle).
    slots: Vec<u32>,
    /// Batch triangle of each leaf slot.
    triangle: Vec<u32>,
    /// Levels of the CWBVH (the packet traversal's stack bound).
    depth: usize,
    /// Whether the tree fits the sorted walk's stack ([`single::fits`]: its depth bounds the
    /// entries that can wait), decided at build; deeper trees take obvhs's walk.
    sorted_walk: bool,
    /// Whether it fits the packet stack too.
    packet_walk: bool,
    /// Seconds the last build (or refit) took.
    pub build_seconds: f64,
    /// Where the last build's (or refit's) time went.
    pub build_phases: BuildPhases,
    /// The batch's triangles (vertex indices) it was built over: a refit needs the same.
    topology: Vec<[u32; 3]>,
    /// [`sah_proxy`] right after the build, to tell when refits have worn the tree out.
    built_cost: f64,
    /// The instruction set traversals are compiled for ([`Isa::detect`]; tests set both).
    isa: Isa,
    /// Detail polygons, preferred over their base at the same `t`.
    details: DetailHits,
}

/// Nodes and triangles tested by the queries counted into it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounts {
    /// Internal nodes whose children were tested.
    pub nodes: u64,
    /// Triangles tested.
    pub triangles: u64,
}

/// Where a traversal counts its work: `()` counts nothing (and compiles to nothing).
pub(crate) trait Tally {
    fn node(&mut self);
    fn triangle(&mut self);
}

impl Tally for () {
    #[inline(always)]
    fn node(&mut self) {}
    #[inline(always)]
    fn triangle(&mut self) {}
}

impl Tally for TraversalCounts {
    #[inline(always)]
    fn node(&mut self) {
        self.nodes += 1;
    }
    #[inline(always)]
    fn triangle(&mut self) {
        self.triangles += 1;
    }
}

/// A refit is kept while the tree's surface-area proxy stays within this factor of the built
/// tree's; past it the boxes overlap too much and a rebuild pays.
pub const REFIT_COST_LIMIT: f64 = 1.5;

impl SceneBvh {
    /// Builds the BVH over `batch`'s triangles.
    #[must_use]
    pub fn build(batch: &WorldBatch) -> Self {
        let start = Instant::now();
        let mut laps = Laps::start();
        let mut phases = BuildPhases::default();
        // The builder reads only boxes: 32 bytes a triangle where the triangles were 48 (fresh
        // pages cost more than the copying on these machines), the same boxes Triangle gives.
        let boxes: Vec<Aabb> = batch
            .triangles
            .par_iter()
            .map(|t| {
                let [v0, v1, v2] = t.map(|i| batch.positions[i as usize].into());
                Triangle { v0, v1, v2 }.aabb()
            })
            .collect();
        phases.boxes = laps.lap();
        let mut wide = Vec::new();
        let mut leaves = Vec::new();
        let mut slots = Vec::new();
        let (bvh, triangle) = if boxes.is_empty() {
            (None, Vec::new())
        } else {
            // PLOC with the smallest search distance (its fast path) and 2% reinsertion, then
            // our parallel greedy collapse to eight-wide nodes with leaves of up to three
            // triangles: on the 1M-triangle sphere 31% fewer build instructions than obvhs's
            // defaults (search distance 6, SAH-optimal collapse on one core) for 1% more
            // instructions per primary ray (callgrind; see `collapse`).
            let mut bvh2 = PlocBuilder::with_capacity(boxes.len()).build(
                PlocSearchDistance::Minimum,
                &boxes,
                (0..boxes.len() as u32).collect(),
                SortPrecision::U64,
                0,
            );
            drop(boxes);
            phases.ploc = laps.lap();
            ReinsertionOptimizer::default().run(&mut bvh2, 0.02, None);
            phases.reinsertion = laps.lap();
            let mut bvh = collapse(&bvh2, 3);
            drop(bvh2);
            phases.collapse = laps.lap();
            let triangle: Vec<u32> = bvh.primitive_indices.clone();
            phases.slot_order = laps.lap();
            let mut nodes = std::mem::take(&mut bvh.nodes);
            {
                let vertices = slot_vertices(batch, &triangle);
                wide = requantise(&mut nodes, &vertices);
                phases.requantise = laps.lap();
                leaf_blocks(&mut wide, &vertices, &triangle, &mut leaves, &mut slots);
                phases.leaf_blocks = laps.lap();
            }
            bvh.nodes = nodes;
            (Some(bvh), triangle)
        };
        // Breadth first (see `collapse`), so the depth is the number of level ranges.
        let depth = bvh.as_ref().map_or(0, |b| levels(&b.nodes).len());
        let built_cost = bvh.as_ref().map_or(0.0, sah_proxy);
        let sorted_walk = single::fits(depth, triangle.len());
        // Copied on every core (fresh pages, as `wide` in `requantise`).
        let topology: Vec<[u32; 3]> = batch.triangles.par_iter().copied().collect();
        let details = DetailHits::new(batch);
        phases.rest = laps.lap();
        Self {
            bvh,
            wide,
            leaves,
            slots,
            triangle,
            depth,
            sorted_walk,
            packet_walk: sorted_walk && packet::fits(depth),
            build_seconds: start.elapsed().as_secs_f64(),
            build_phases: phases,
            topology,
            built_cost,
            isa: Isa::detect(),
            details,
        }
    }

    /// Refits the tree to `batch` when only vertex positions moved (same triangles over the
    /// same vertex indices: objects moved or deformed): new leaf positions and every child box
    /// recomputed bottom-up, about a twentieth of a build. Returns `false`, leaving the tree
    /// as it was, when the topology differs or the refitted tree's surface-area proxy exceeds
    /// [`REFIT_COST_LIMIT`] times the built one (then rebuild). A tree never built has no
    /// triangles: it refits only to an empty batch, which is what a build would give.
    pub fn refit(&mut self, batch: &WorldBatch) -> bool {
        if batch.triangles != self.topology {
            return false;
        }
        let Some(bvh) = self.bvh.as_mut() else {
            return true;
        };
        let start = Instant::now();
        let mut laps = Laps::start();
        // A refit has no boxes, PLOC, reinsertion, collapse or slot order of its own: those
        // phases read 0.
        let mut phases = BuildPhases::default();
        let vertices = slot_vertices(batch, &self.triangle);
        let mut nodes = bvh.nodes.clone();
        let mut wide = requantise(&mut nodes, &vertices);
        phases.requantise = laps.lap();
        let refitted = CwBvh {
            nodes,
            ..bvh.clone()
        };
        if sah_proxy(&refitted) > REFIT_COST_LIMIT * self.built_cost {
            return false;
        }
        *bvh = refitted;
        phases.rest = laps.lap();
        leaf_blocks(
            &mut wide,
            &vertices,
            &self.triangle,
            &mut self.leaves,
            &mut self.slots,
        );
        phases.leaf_blocks = laps.lap();
        self.wide = wide;
        self.details = DetailHits::new(batch);
        phases.rest += laps.lap();
        self.build_phases = phases;
        self.build_seconds = start.elapsed().as_secs_f64();
        true
    }

    /// The vertices of leaf slot `slot`, from its leaf block.
    #[inline(always)]
    fn slot_triangle(&self, slot: usize) -> [Vec3; 3] {
        let s = self.slots[slot];
        self.leaves[(s >> 2) as usize].triangle((s & 3) as usize)
    }

    /// Traversals compiled for `isa` from now on (tests compare the builds).
    #[cfg(test)]
    pub(crate) fn set_isa(&mut self, isa: Isa) {
        self.isa = isa;
    }

    /// Whether the sorted walk (and the packet walk, which asks for it) may be taken: `false`
    /// sends every query down the deep tree's path, as a tree too deep for the stack would
    /// (tests compare the two walks on trees that fit).
    #[cfg(test)]
    pub(crate) fn set_sorted_walk(&mut self, on: bool) {
        self.sorted_walk = on && single::fits(self.depth, self.triangle.len());
        self.packet_walk = self.sorted_walk && packet::fits(self.depth);
    }

    /// Number of triangles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.triangle.len()
    }

    /// Whether there are no triangles.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.triangle.is_empty()
    }

    /// Levels of the tree (root 1; 0 when empty).
    #[must_use]
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Number of BVH nodes.
    #[must_use]
    pub fn nodes(&self) -> usize {
        self.bvh.as_ref().map_or(0, |b| b.nodes.len())
    }

    /// The surface area heuristic's cost of the tree (MacDonald and Booth 1990): the expected
    /// node tests (cost 1 each) and triangle tests (cost 1 each) of a ray through the root's
    /// box, every child box weighted by its area over the root's. The boxes are the quantised
    /// ones the traversal reads.
    #[must_use]
    pub fn sah_cost(&self) -> f64 {
        self.bvh.as_ref().map_or(0.0, sah_cost)
    }

    /// The nearest hit in `(t_min, t_max)`, ignoring batch triangle `skip` (the triangle a
    /// secondary ray leaves: a plane cannot be re-entered).
    #[must_use]
    pub fn closest_hit(&self, ray: &Ray, skip: Option<u32>) -> Option<Hit> {
        self.closest_hit_tallied(ray, skip, &mut ())
    }

    /// [`Self::closest_hit`], adding the nodes and triangles it tests to `tally` (what the
    /// benchmark reports per ray).
    #[must_use]
    pub fn closest_hit_counted(
        &self,
        ray: &Ray,
        skip: Option<u32>,
        tally: &mut TraversalCounts,
    ) -> Option<Hit> {
        self.closest_hit_tallied(ray, skip, tally)
    }

    #[inline(always)]
    fn closest_hit_tallied(
        &self,
        ray: &Ray,
        skip: Option<u32>,
        tally: &mut impl Tally,
    ) -> Option<Hit> {
        let bvh = self.bvh.as_ref()?;
        let hit = if self.sorted_walk {
            let perm = RayPrecomputed::permutation(ray);
            with_perm!(perm, closest_single_dispatch, self, perm, ray, skip, tally)
        } else {
            closest_hit_deep(self, bvh, ray, skip, tally)
        }?;
        // (Most scenes have no detail polygons: no call then.)
        Some(if self.details.is_empty() {
            hit
        } else {
            self.details.prefer(ray, hit, skip)
        })
    }

    /// [`Self::closest_hit`] of each of `rays` into `hits` (`hits[i]` for `rays[i]`; the two
    /// slices must have the same length), `skip` applying to every ray. Rays are traced
    /// [`PACKET`] at a time sharing one traversal, which pays when they are coherent (primary
    /// rays of a small pixel block, in order); a packet whose rays do not share the watertight
    /// test's axis permutation is traced ray by ray. Each hit has the `t` that
    /// [`Self::closest_hit`] gives, and the same triangle unless two are hit at exactly that `t`.
    ///
    /// # Panics
    /// If `rays` and `hits` differ in length.
    pub fn closest_hit_packet(&self, rays: &[Ray], skip: Option<u32>, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        if self.bvh.is_none() {
            hits.fill(None);
            return;
        }
        let skips = [skip; PACKET];
        for (rays, hits) in rays.chunks(PACKET).zip(hits.chunks_mut(PACKET)) {
            let packet = self
                .packet_walk
                .then(|| Packet::<PACKET>::new(rays))
                .flatten();
            let Some(mut packet) = packet else {
                for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
                    *hit = self.closest_hit(ray, skip);
                }
                continue;
            };
            let mut closest = Closest([None; PACKET]);
            with_axes!(
                packet.pre[0],
                closest_packet_axes,
                self,
                &skips,
                &mut packet,
                &mut closest
            );
            for ((hit, best), ray) in hits.iter_mut().zip(closest.0).zip(rays) {
                *hit = best.map(|(id, h)| {
                    let hit = Hit {
                        t: h.t,
                        triangle: id,
                        barycentric: h.barycentric,
                    };
                    self.details.prefer(ray, hit, skip)
                });
            }
        }
    }

    /// [`Self::occluded`] of each of `rays` into `blocked`, ray `i` ignoring `skips[i]`
    /// (the three slices have the same length), [`PACKET`] rays at a time as in
    /// [`Self::closest_hit_packet`].
    ///
    /// # Panics
    /// If the slices differ in length.
    pub fn occluded_packet(&self, rays: &[Ray], skips: &[Option<u32>], blocked: &mut [bool]) {
        assert_eq!(rays.len(), blocked.len(), "one result per ray");
        assert_eq!(rays.len(), skips.len(), "one skip per ray");
        if self.bvh.is_none() {
            blocked.fill(false);
            return;
        }
        for ((rays, skip), blocked) in rays
            .chunks(PACKET)
            .zip(skips.chunks(PACKET))
            .zip(blocked.chunks_mut(PACKET))
        {
            let packet = self
                .packet_walk
                .then(|| Packet::<PACKET>::new(rays))
                .flatten();
            let Some(mut packet) = packet else {
                for ((ray, skip), b) in rays.iter().zip(skip).zip(blocked.iter_mut()) {
                    *b = self.occluded(ray, *skip);
                }
                continue;
            };
            let mut skips = [None; PACKET];
            skips[..skip.len()].copy_from_slice(skip);
            let mut any = Any(0);
            with_axes!(
                packet.pre[0],
                any_packet_axes,
                self,
                &skips,
                &mut packet,
                &mut any
            );
            for (i, b) in blocked.iter_mut().enumerate() {
                *b = any.0 & (1 << i) != 0;
            }
        }
    }

    /// Visits every hit in `(t_min, t_max)` (in BVH order, not by distance) until `visit`
    /// returns `false`; `skip` as in [`Self::closest_hit`]. Returns `false` if stopped early.
    pub fn for_each_hit(
        &self,
        ray: &Ray,
        skip: Option<u32>,
        mut visit: impl FnMut(Hit) -> bool,
    ) -> bool {
        let Some(bvh) = self.bvh.as_ref() else {
            return true;
        };
        let pre = RayPrecomputed::new(ray);
        with_axes!(
            pre,
            each_hit_dispatch,
            self,
            bvh,
            &pre,
            ray,
            skip,
            &mut visit
        )
    }

    /// Whether anything blocks `ray` in `(t_min, t_max)` (any hit ends the search).
    #[must_use]
    pub fn occluded(&self, ray: &Ray, skip: Option<u32>) -> bool {
        if self.bvh.is_none() {
            return false;
        }
        if !self.sorted_walk {
            return !self.for_each_hit(ray, skip, |_| false);
        }
        let perm = RayPrecomputed::permutation(ray);
        with_perm!(perm, any_hit_dispatch, self, perm, ray, skip)
    }

    /// Whether the segment from `a` to `b` is free of geometry (both ends excluded by a
    /// relative margin, so points on surfaces can see each other).
    #[must_use]
    pub fn visible(&self, a: Vec3, b: Vec3) -> bool {
        let d = b - a;
        let length = d.length();
        match Ray::new(a, d, 0.0, length * (1.0 - 1e-4)) {
            Ok(mut ray) => {
                ray.t_min = length * 1e-4;
                !self.occluded(&ray, None)
            }
            Err(_) => true,
        }
    }
}

/// The vertices of each leaf slot, read from `batch` through the slot's batch triangle
/// `triangle[slot]`.
fn slot_vertices<'a>(
    batch: &'a WorldBatch,
    triangle: &'a [u32],
) -> impl Fn(usize) -> [Vec3; 3] + Sync + 'a {
    move |slot| batch.triangles[triangle[slot] as usize].map(|v| batch.positions[v as usize])
}

/// Re-quantises the child boxes of every node from their exact bounds (the nodes in breadth-first
/// order, as [`collapse`] leaves them; each level in parallel). obvhs picks each node's scale as `2^ceil(log2(extent / 255))` in f32, and
/// where that rounds down (coordinates on a coarse grid, e.g. a scene 10^4 from the origin)
/// `255 e` falls short of the extent and the clamped child box misses a sliver of its
/// geometry: rays aimed at vertices there escaped a closed mesh. Here the scale is checked in
/// f64 and the quantised bounds round outwards exactly.
///
/// Returns the decoded nodes the single-ray walk reads, from the same exact child bounds.
fn requantise(
    nodes: &mut [CwBvhNode],
    vertices: &(impl Fn(usize) -> [Vec3; 3] + Sync),
) -> Vec<WideNode> {
    let mut bounds = vec![(Vec3::INFINITY, Vec3::NEG_INFINITY); nodes.len()];
    let empty = WideNode::new(&CwBvhNode::default(), &[(Vec3::ZERO, Vec3::ZERO); 8]);
    // Filled on every core: the first write to each fresh page faults it in, and `vec!` would
    // fault all 224 bytes a node on one.
    let mut wide = Vec::new();
    (0..nodes.len())
        .into_par_iter()
        .map(|_| empty)
        .collect_into_vec(&mut wide);
    // Bottom up, one level at a time: a level's children all lie in the levels below it.
    for level in levels(nodes).into_iter().rev() {
        let (above, below) = bounds.split_at_mut(level.end);
        let offset = level.end;
        nodes[level.clone()]
            .par_iter_mut()
            .zip(above[level.clone()].par_iter_mut())
            .zip(wide[level].par_iter_mut())
            .with_min_len(64)
            .for_each(|((node, out), wide)| {
                let mut child = [(Vec3::INFINITY, Vec3::NEG_INFINITY); 8];
                for (c, bounds) in child.iter_mut().enumerate() {
                    if node.child_meta[c] == 0 {
                        continue;
                    }
                    *bounds = if node.imask & (1 << c) != 0 {
                        below[node.child_node_index(c) as usize - offset]
                    } else {
                        let (start, count) = node.child_primitives(c);
                        (start as usize..(start + count) as usize)
                            .flat_map(vertices)
                            .fold(*bounds, |(lo, hi), p| (lo.min(p), hi.max(p)))
                    };
                }
                *wide = WideNode::new(node, &child);
                *out = quantise(node, &child);
            });
    }
    wide
}

/// Sets `node`'s origin, scales and quantised child boxes from the exact `child` bounds and
/// returns the node's bounds.
fn quantise(node: &mut CwBvhNode, child: &[(Vec3, Vec3); 8]) -> (Vec3, Vec3) {
    let (lo, hi) = child
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), (a, b)| {
            (lo.min(*a), hi.max(*b))
        });
    node.p = lo;
    let mut e_bits = [0u8; 3];
    for axis in 0..3 {
        let extent = f64::from(hi[axis]) - f64::from(lo[axis]);
        let k = scale_exponent(extent);
        e_bits[axis] = (k + 127) as u8;
        let e = pow2(k);
        let p = f64::from(lo[axis]);
        let quantise = |v: f32, up: bool| grid_step(v, p, e, up);
        let (mins, maxs) = match axis {
            0 => (&mut node.child_min_x, &mut node.child_max_x),
            1 => (&mut node.child_min_y, &mut node.child_max_y),
            _ => (&mut node.child_min_z, &mut node.child_max_z),
        };
        for c in 0..8 {
            if node.child_meta[c] != 0 {
                mins[c] = quantise(child[c].0[axis], false);
                maxs[c] = quantise(child[c].1[axis], true);
            }
        }
    }
    node.e = e_bits;
    (lo, hi)
}

/// `(v - p) / e` rounded down (or up) to a grid step in 0..=255. It is never negative (`p` is
/// the least bound), so the floor is the truncation and the ceiling one more where that fell
/// short; saturated casts keep NaN at 0 and the clamp at 255 (libm's floor and ceil, called
/// per bound, cost more than the rest of the requantising).
#[inline]
fn grid_step(v: f32, p: f64, e: f64, up: bool) -> u8 {
    let q = (f64::from(v) - p) / e;
    // (`f64::min` would turn NaN into its other operand.)
    let t = (q as u32).min(255);
    (t + u32::from(up && t < 255 && f64::from(t) < q)) as u8
}

/// `2^k` exactly, for `-1022 <= k <= 1023` (an infinite extent stops at k = 1017).
fn pow2(k: i32) -> f64 {
    f64::from_bits(((k + 1023) as u64) << 52)
}

/// The smallest `k >= -126` with `255 2^k >= extent` (a node scale that covers the extent and
/// is a normal f32), from the extent's binary exponent: a few integer steps where the libm
/// logarithm, ceilings and powers took a fifth of the build's instructions. NaN gives -126.
fn scale_exponent(extent: f64) -> i32 {
    // NaN goes here too (the libm form's NaN comparisons all fail).
    if extent.is_nan() || extent <= 255.0 * pow2(-126) {
        return -126;
    }
    // 255 2^(b - 8) < 2^b <= extent, and 255 2^(b - 6) >= 2^(b + 1) > extent.
    let b = ((extent.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    let mut k = b - 8;
    while 255.0 * pow2(k) < extent {
        k += 1;
    }
    k
}

/// The sum of the half surface areas of every child box (the SAH's node term, up to
/// constants): grows as refits stretch boxes over moved geometry.
fn sah_proxy(bvh: &CwBvh) -> f64 {
    bvh.nodes
        .par_iter()
        .map(|n| {
            let e = n.compute_extent();
            (0..8)
                .filter(|&c| n.child_meta[c] != 0)
                .map(|c| {
                    let d =
                        |lo: u8, hi: u8, e: f32| f64::from(hi.saturating_sub(lo)) * f64::from(e);
                    let x = d(n.child_min_x[c], n.child_max_x[c], e.x);
                    let y = d(n.child_min_y[c], n.child_max_y[c], e.y);
                    let z = d(n.child_min_z[c], n.child_max_z[c], e.z);
                    x * y + y * z + z * x
                })
                .sum::<f64>()
        })
        .sum()
}

/// [`SceneBvh::sah_cost`]: node and triangle tests, each child box weighted by its surface
/// area over the root's (the root's own test counts 1).
fn sah_cost(bvh: &CwBvh) -> f64 {
    let area = |n: &CwBvhNode, c: usize| {
        let e = n.compute_extent();
        let d = |lo: u8, hi: u8, e: f32| f64::from(hi.saturating_sub(lo)) * f64::from(e);
        let x = d(n.child_min_x[c], n.child_max_x[c], e.x);
        let y = d(n.child_min_y[c], n.child_max_y[c], e.y);
        let z = d(n.child_min_z[c], n.child_max_z[c], e.z);
        x * y + y * z + z * x
    };
    let root = &bvh.nodes[0];
    let root_area: f64 = {
        let (mut lo, mut hi) = ([u8::MAX; 3], [0u8; 3]);
        for c in (0..8).filter(|&c| root.child_meta[c] != 0) {
            for (a, (mins, maxs)) in [
                (&root.child_min_x, &root.child_max_x),
                (&root.child_min_y, &root.child_max_y),
                (&root.child_min_z, &root.child_max_z),
            ]
            .into_iter()
            .enumerate()
            {
                lo[a] = lo[a].min(mins[c]);
                hi[a] = hi[a].max(maxs[c]);
            }
        }
        let e = root.compute_extent();
        let d = [0, 1, 2].map(|a| f64::from(hi[a].saturating_sub(lo[a])) * f64::from(e[a]));
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    };
    if root_area <= 0.0 {
        return 1.0;
    }
    let below: f64 = bvh
        .nodes
        .par_iter()
        .map(|n| {
            (0..8)
                .filter(|&c| n.child_meta[c] != 0)
                .map(|c| {
                    // An internal child costs its node test; a leaf its triangle tests.
                    let tests = if n.imask & (1 << c) != 0 {
                        1.0
                    } else {
                        f64::from((n.child_meta[c] >> 5).count_ones())
                    };
                    area(n, c) * tests
                })
                .sum::<f64>()
        })
        .sum();
    1.0 + below / root_area
}

/// One packet for the axis permutation `(KX, KY, KZ)` its rays share, [`packet::traverse`]
/// compiled for the scene's instruction set (with AVX2 eight children per instruction).
#[inline(always)]
fn packet_axes<const N: usize, const KX: usize, const KY: usize, const KZ: usize, V: Visit>(
    scene: &SceneBvh,
    skip: &[Option<u32>; N],
    packet: &mut Packet<N>,
    visit: &mut V,
) {
    scene.isa.run(
        #[inline(always)]
        || {
            packet::traverse::<N, KX, KY, KZ, V>(&scene.wide, &scene.leaves, skip, packet, visit);
        },
    );
}

/// [`packet_axes`] for closest hits.
#[inline(always)]
fn closest_packet_axes<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    skip: &[Option<u32>; PACKET],
    packet: &mut Packet<PACKET>,
    visit: &mut Closest<PACKET>,
) {
    packet_axes::<PACKET, KX, KY, KZ, _>(scene, skip, packet, visit);
}

/// [`packet_axes`] for any hit.
#[inline(always)]
fn any_packet_axes<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    skip: &[Option<u32>; PACKET],
    packet: &mut Packet<PACKET>,
    visit: &mut Any,
) {
    packet_axes::<PACKET, KX, KY, KZ, _>(scene, skip, packet, visit);
}

/// [`single::traverse`] compiled for the scene's instruction set (with AVX2 the node test's
/// eight children take one instruction per step; the same operations, so the same hits); the
/// ray's set-up made inside, on constant axes.
#[inline(always)]
fn single_walk<const KX: usize, const KY: usize, const KZ: usize, const ANY: bool>(
    scene: &SceneBvh,
    perm: u8,
    ray: &Ray,
    skip: Option<u32>,
    tally: &mut impl Tally,
) -> Option<(u32, TriangleHit)> {
    scene.isa.run_with(
        #[inline(always)]
        |simd| {
            let pre = RayPrecomputed::for_axes::<KX, KY, KZ>(ray, perm);
            single::traverse::<KX, KY, KZ, ANY>(
                simd,
                &scene.wide,
                &scene.leaves,
                &pre,
                ray,
                skip,
                tally,
            )
        },
    )
}

/// [`single_walk`] for the closest hit.
#[inline(always)]
fn closest_single_dispatch<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    perm: u8,
    ray: &Ray,
    skip: Option<u32>,
    tally: &mut impl Tally,
) -> Option<Hit> {
    single_walk::<KX, KY, KZ, false>(scene, perm, ray, skip, tally).map(|(id, h)| Hit {
        t: h.t,
        triangle: id,
        barycentric: h.barycentric,
    })
}

/// [`SceneBvh::closest_hit`] on a tree too deep for the sorted walk's stack, out of line so
/// the common path keeps a small frame.
#[inline(never)]
#[cold]
fn closest_hit_deep(
    scene: &SceneBvh,
    bvh: &CwBvh,
    ray: &Ray,
    skip: Option<u32>,
    tally: &mut impl Tally,
) -> Option<Hit> {
    let pre = RayPrecomputed::new(ray);
    scene.isa.run(
        #[inline(always)]
        || with_axes!(pre, closest_hit_axes, scene, bvh, &pre, ray, skip, tally),
    )
}

/// [`single_walk`] for any hit.
#[inline(always)]
fn any_hit_dispatch<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    perm: u8,
    ray: &Ray,
    skip: Option<u32>,
) -> bool {
    single_walk::<KX, KY, KZ, true>(scene, perm, ray, skip, &mut ()).is_some()
}

/// [`each_hit_axes`] compiled for the scene's instruction set, as [`closest_hit_dispatch`].
#[inline(always)]
fn each_hit_dispatch<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    bvh: &CwBvh,
    pre: &RayPrecomputed,
    ray: &Ray,
    skip: Option<u32>,
    visit: &mut impl FnMut(Hit) -> bool,
) -> bool {
    scene.isa.run(
        #[inline(always)]
        || each_hit_axes::<KX, KY, KZ>(scene, bvh, pre, ray, skip, visit),
    )
}

/// [`SceneBvh::closest_hit`] by obvhs's walk for one axis permutation of the watertight test.
#[inline(always)]
fn closest_hit_axes<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    bvh: &CwBvh,
    pre: &RayPrecomputed,
    ray: &Ray,
    skip: Option<u32>,
    tally: &mut impl Tally,
) -> Option<Hit> {
    // A tree too deep for the sorted walk's stack: obvhs's walk, in the octant's order.
    let mut traverse_ray = ray.to_obvhs();
    let mut best: Option<(u32, TriangleHit)> = None;
    let mut state = bvh.new_traversal(traverse_ray.direction);
    let mut node;
    obvhs::traverse!(
        bvh,
        node,
        state,
        {
            tally.node();
            intersect_node(node, &traverse_ray, state.oct_inv4)
        },
        {
            let slot = state.primitive_id as usize;
            tally.triangle();
            if skip != Some(scene.triangle[slot])
                && let Some(h) = intersect_triangle_axes::<KX, KY, KZ>(
                    pre,
                    scene.slot_triangle(slot),
                    traverse_ray.tmax,
                )
            {
                traverse_ray.tmax = h.t;
                best = Some((slot as u32, h));
            }
        }
    );
    best.map(|(slot, h)| Hit {
        t: h.t,
        triangle: scene.triangle[slot as usize],
        barycentric: h.barycentric,
    })
}

/// [`SceneBvh::for_each_hit`] for one axis permutation of the watertight test.
#[inline(always)]
fn each_hit_axes<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    bvh: &CwBvh,
    pre: &RayPrecomputed,
    ray: &Ray,
    skip: Option<u32>,
    visit: &mut impl FnMut(Hit) -> bool,
) -> bool {
    let traverse_ray = ray.to_obvhs();
    let mut state = bvh.new_traversal(traverse_ray.direction);
    let mut node;
    let mut finished = true;
    'walk: {
        obvhs::traverse!(
            bvh,
            node,
            state,
            intersect_node(node, &traverse_ray, state.oct_inv4),
            {
                let slot = state.primitive_id as usize;
                if skip != Some(scene.triangle[slot])
                    && let Some(h) = intersect_triangle_axes::<KX, KY, KZ>(
                        pre,
                        scene.slot_triangle(slot),
                        traverse_ray.tmax,
                    )
                    && !visit(Hit {
                        t: h.t,
                        triangle: scene.triangle[slot],
                        barycentric: h.barycentric,
                    })
                {
                    finished = false;
                    break 'walk;
                }
            }
        );
    }
    finished
}

/// First pass of `raytrace` (modeling transform): when the world batch changed since this system
/// last ran (bevy's change detection; a schedule's first run counts as a change), refits the
/// [`SceneBvh`] if only positions moved and the refit keeps its quality, else rebuilds it;
/// reports `bvh_rebuilt` and `bvh_refit` (0 or 1), its size and the seconds the last one took.
pub fn build_scene_bvh(
    batch: Res<WorldBatch>,
    mut bvh: ResMut<SceneBvh>,
    mut counts: ResMut<RenderCounts>,
) {
    let stale = batch.is_changed();
    // A tree inserted since this system last ran was never built here: build, not refit.
    let refit = stale && !bvh.is_added() && bvh.refit(&batch);
    let rebuild = stale && !refit;
    counts.set("bvh_rebuilt", rebuild as u64);
    counts.set("bvh_refit", refit as u64);
    if rebuild {
        *bvh = SceneBvh::build(&batch);
    }
    counts.set("bvh_triangles", bvh.len() as u64);
    counts.set("bvh_nodes", bvh.nodes() as u64);
    counts.set("bvh_build_microseconds", (bvh.build_seconds * 1e6) as u64);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::sampling::{hash64, unit};

    /// The scale and the grid steps from bits and casts are the f64 logarithm, powers,
    /// floors and ceilings they replace: extents across the exponent range and at the
    /// boundaries `255 2^k`, bounds on and between grid lines.
    #[test]
    fn scale_and_steps_are_the_libm_ones() {
        let libm_scale = |extent: f64| {
            let mut k = (extent / 255.0).log2().ceil().max(-126.0) as i32;
            while 255.0 * 2f64.powi(k) < extent {
                k += 1;
            }
            while k > -126 && 255.0 * 2f64.powi(k - 1) >= extent {
                k -= 1;
            }
            k
        };
        let mut extents = vec![0.0, f64::MIN_POSITIVE, 1e-45, 255.0 * 2f64.powi(-126)];
        for k in -130..120 {
            let b = 255.0 * 2f64.powi(k);
            extents.extend([b, b.next_up(), b.next_down(), 2f64.powi(k)]);
        }
        for i in 0..20_000u64 {
            let m = 1.0 + f64::from(unit(hash64(i)));
            extents.push(m * 2f64.powi((unit(hash64((i << 20) + 1)) * 240.0) as i32 - 140));
        }
        for extent in extents {
            let k = scale_exponent(extent);
            assert_eq!(k, libm_scale(extent), "extent {extent:e}");
            let (p, e) = (-0.375f64, pow2(k));
            assert_eq!(e, 2f64.powi(k));
            for j in 0..8u64 {
                let q = match j {
                    0 => 0.0,
                    1 => 255.0,
                    2 => 17.0,
                    _ => f64::from(unit(hash64(extent.to_bits() ^ j))) * 255.0,
                };
                let v = (p + q * e) as f32;
                for up in [false, true] {
                    let x = (f64::from(v) - p) / e;
                    let want = (if up { x.ceil() } else { x.floor() }).clamp(0.0, 255.0) as u8;
                    assert_eq!(grid_step(v, p, e, up), want, "{v} on {e:e}, up {up}");
                }
            }
        }
        // NaN at 0, as libm's floor and ceil clamped; far past the box at 255.
        for up in [false, true] {
            assert_eq!(grid_step(f32::NAN, 0.0, 1.0, up), 0);
            assert_eq!(grid_step(1e30, 0.0, 1.0, up), 255);
            assert_eq!(grid_step(254.5, 0.0, 1.0, up), 254 + u8::from(up));
        }
    }
}
