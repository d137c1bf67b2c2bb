//! The CWBVH node test (Ylitie, Karras and Laine 2017), four children at a time. obvhs's own
//! test clamps the entry distance at an absolute 1e-4 (culling every node nearer than 0.1 mm, so
//! a scene 10^-4 m across would vanish) and compares slabs without a rounding margin; this one
//! starts at the ray's `t_min` and widens the exit distance by `1 + 2 gamma(3)` (Ize 2013), so a
//! ray grazing a box still visits it. Plane distances are computed as `(plane - origin) /
//! direction` (obvhs folds the node origin into the ray, `q (e / d) + (p - o) / d`, whose
//! rounding scales with the two terms rather than with t: nearly axis-parallel rays then
//! missed boxes they touch at a corner). The widening covers the ray's current `t_max` too: a box
//! whose entry rounds just past the nearest hit so far is still visited, so a hit at a shared
//! vertex 1 ulp nearer is found whatever order the triangles are met in. The child boxes are quantised outwards by obvhs, so they
//! are conservative.

use glam::Vec3A;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::ray::Ray;

use super::offset::gamma;

/// `_mm_max_ps` semantics (the second operand when either is NaN), as glam's `Vec4::max`.
#[inline(always)]
pub(crate) fn max(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `_mm_min_ps` semantics, as glam's `Vec4::min`.
#[inline(always)]
pub(crate) fn min(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// The slab test of `ray` against `node`'s eight children: bit `c` of the mask is set when child
/// slot `c` is in use and its box is hit, and `near[c]` is its entry distance. The eight
/// children are tested in one loop of plain lanes, which compiles to eight-wide instructions
/// where AVX2 is enabled (see `Isa::run` in `crate::simd`).
#[must_use]
#[inline(always)]
pub fn child_hits(node: &CwBvhNode, ray: &Ray) -> (u32, [f32; 8]) {
    let e = node.compute_extent();
    let d = Vec3A::from(node.p) - ray.origin;
    let inv = ray.inv_direction;
    let pick = |lo: &'_ [u8; 8], hi: &'_ [u8; 8], neg: bool| -> ([f32; 8], [f32; 8]) {
        let (near, far) = if neg { (hi, lo) } else { (lo, hi) };
        (near.map(f32::from), far.map(f32::from))
    };
    // By the reciprocal's sign, so a -0 component reads its planes the way -inf needs.
    let (nx, fx) = pick(&node.child_min_x, &node.child_max_x, inv.x < 0.0);
    let (ny, fy) = pick(&node.child_min_y, &node.child_max_y, inv.y < 0.0);
    let (nz, fz) = pick(&node.child_min_z, &node.child_max_z, inv.z < 0.0);
    let widen = 1.0 + 2.0 * gamma(3);
    let mut near = [0f32; 8];
    let mut hit = [0u32; 8];
    for c in 0..8 {
        // Plane distances as (plane - origin) / direction: q e is exact (q < 256, e a power of
        // two), so each t carries at most gamma(3) of its own magnitude in error (Ize 2013).
        let x0 = (nx[c] * e.x + d.x) * inv.x;
        let x1 = (fx[c] * e.x + d.x) * inv.x;
        let y0 = (ny[c] * e.y + d.y) * inv.y;
        let y1 = (fy[c] * e.y + d.y) * inv.y;
        let z0 = (nz[c] * e.z + d.z) * inv.z;
        let z1 = (fz[c] * e.z + d.z) * inv.z;
        near[c] = max(max(max(x0, y0), z0), ray.tmin);
        let far = min(min(min(x1, y1), z1), ray.tmax) * widen;
        hit[c] = u32::from(near[c] <= far);
    }
    // Apart from the lanes above, which stay eight wide only while they have no branch.
    let valid = node.child_meta.map(|m| u32::from(m != 0));
    let mut lanes = [0u32; 8];
    for c in 0..8 {
        lanes[c] = (hit[c] & valid[c]) << c;
    }
    let mask = lanes.iter().fold(0, |mask, lane| mask | lane);
    (mask, near)
}

/// The hit mask of `node`'s children for `ray` in the layout obvhs's `traverse!` expects
/// ([`child_hits`]' test).
#[must_use]
#[inline(always)]
pub fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    let (hit, _) = child_hits(node, ray);
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let (bits, index) = (child_bits8.to_le_bytes(), bit_index8.to_le_bytes());
    let mut lanes = [0u32; 8];
    for c in 0..8 {
        lanes[c] = (u32::from(bits[c]) * ((hit >> c) & 1)) << index[c];
    }
    lanes.iter().fold(0, |mask, lane| mask | lane)
}
