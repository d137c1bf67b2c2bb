//! The single-ray walk's node: the eight children's exact boxes as f32 lanes (six arrays of
//! eight, the layout an eight-wide slab test loads without unpacking) and each child's entry
//! already decoded (a node index, or a leaf's first slot and count). The CWBVH's quantised
//! bytes cost about 75 instructions a node to dequantise, pick by ray octant and mask; this
//! test is some 30 with AVX2. The boxes are the exact bounds of the children's triangles
//! widened by an ulp (tighter than the quantised ones), made beside the quantised node in the same bottom-up
//! pass, so a refit renews both.

use glam::Vec3;
use obvhs::cwbvh::node::CwBvhNode;

use super::offset::gamma;
use crate::simd::{Avx2, mask_le8};

/// A leaf entry: `LEAF | first slot << 2 | count` (leaves hold at most three triangles).
pub(crate) const LEAF: u32 = 1 << 31;

/// One CWBVH node, decoded (see the module doc).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct WideNode {
    /// Child box minima (`bounds[0]`) and maxima (`bounds[1]`) by axis; `+inf` (and maxima
    /// `-inf`) in an unused slot, which no ray enters. A ray's near plane on an axis is the
    /// maximum's row where its direction is negative there, else the minimum's.
    bounds: [[[f32; 8]; 3]; 2],
    /// Child entries: a node index, or [`LEAF`] with the leaf's slots.
    pub(crate) child: [u32; 8],
}

impl WideNode {
    /// `node` with its children's exact `bounds` (unused slots ignored).
    #[must_use]
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn new(node: &CwBvhNode, bounds: &[(Vec3, Vec3); 8]) -> Self {
        let mut w = Self {
            bounds: [[[f32::INFINITY; 8]; 3], [[f32::NEG_INFINITY; 8]; 3]],
            child: [0; 8],
        };
        for c in 0..8 {
            let meta = node.child_meta[c];
            if meta == 0 {
                continue;
            }
            // One ulp outwards: a ray with a zero direction component lying in a face's plane
            // (along a mesh edge on the box) computes an exit of exactly 0 there and would
            // miss the box; with the face an ulp away it is inside.
            let (lo, hi) = bounds[c];
            for a in 0..3 {
                w.bounds[0][a][c] = lo[a].next_down();
                w.bounds[1][a][c] = hi[a].next_up();
            }
            w.child[c] = if node.imask & (1 << c) != 0 {
                node.child_base_idx + (u32::from(node.imask) & ((1u32 << c) - 1)).count_ones()
            } else {
                let start = node.primitive_base_idx + u32::from(meta & 0b1_1111);
                LEAF | (start << 2) | (meta >> 5).count_ones()
            };
        }
        w
    }

    /// The slab test of the ray (`o` origin, `inv` reciprocal direction, `neg` its signs,
    /// interval `[t_min, t_max]`) against the eight children: bit `c` set when child `c` is
    /// hit, `near[c]` its entry distance. Distances are `(plane - origin) * inv`, two roundings
    /// (`gamma(2)` of t), inside the exit's widening by `1 + 2 gamma(3)` that the CWBVH test
    /// uses, so a grazing ray still enters its box. The mask is one compare and movemask
    /// ([`mask_le8`]; `simd` says which build this is): the arithmetic is the same in both.
    #[inline(always)]
    #[must_use]
    pub(crate) fn hits(
        &self,
        simd: Option<Avx2>,
        o: Vec3,
        inv: Vec3,
        neg: [bool; 3],
        t_min: f32,
        t_max: f32,
    ) -> (u32, [f32; 8]) {
        let (near, far) = self.slabs(o, inv, neg, t_min, t_max);
        (mask_le8(simd, &near, &far), near)
    }

    /// [`Self::hits`] as lanes: `hit[c]` is 1 when child `c` is hit (for a caller that goes
    /// on in lanes, as the packets merge their rays' hits).
    #[inline(always)]
    #[must_use]
    pub(crate) fn lanes(
        &self,
        o: Vec3,
        inv: Vec3,
        neg: [bool; 3],
        t_min: f32,
        t_max: f32,
    ) -> ([u32; 8], [f32; 8]) {
        let (near, far) = self.slabs(o, inv, neg, t_min, t_max);
        let mut hit = [0u32; 8];
        for c in 0..8 {
            hit[c] = u32::from(near[c] <= far[c]);
        }
        (hit, near)
    }

    /// Each child's entry distance and widened exit distance (see [`Self::hits`]).
    #[inline(always)]
    fn slabs(
        &self,
        o: Vec3,
        inv: Vec3,
        neg: [bool; 3],
        t_min: f32,
        t_max: f32,
    ) -> ([f32; 8], [f32; 8]) {
        let widen = 1.0 + 2.0 * gamma(3);
        // Picked by branch-free selects of row references (the compiler keeps each axis's
        // two row offsets in registers); computing the rows from the sign bits per node cost
        // some 18 instructions more.
        let [lo, hi] = &self.bounds;
        let pick = |a: usize| {
            if neg[a] {
                (&hi[a], &lo[a])
            } else {
                (&lo[a], &hi[a])
            }
        };
        let ((nx, fx), (ny, fy), (nz, fz)) = (pick(0), pick(1), pick(2));
        let mut near = [0f32; 8];
        let mut far = [0f32; 8];
        for c in 0..8 {
            let x0 = (nx[c] - o.x) * inv.x;
            let x1 = (fx[c] - o.x) * inv.x;
            let y0 = (ny[c] - o.y) * inv.y;
            let y1 = (fy[c] - o.y) * inv.y;
            let z0 = (nz[c] - o.z) * inv.z;
            let z1 = (fz[c] - o.z) * inv.z;
            near[c] = max(max(max(x0, y0), z0), t_min);
            far[c] = min(min(min(x1, y1), z1), t_max) * widen;
        }
        (near, far)
    }
}

/// `_mm_max_ps` semantics (the second operand when either is NaN).
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `_mm_min_ps` semantics.
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}
