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

use glam::{Vec3A, Vec4};
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::ray::Ray;

use super::offset::gamma;

#[inline(always)]
fn extract_byte64(x: u64, b: usize) -> u32 {
    ((x >> (b * 8)) as u32) & 0xff
}

#[inline(always)]
fn quantised(v: &[u8; 8], i: usize) -> Vec4 {
    Vec4::new(
        f32::from(v[i * 4]),
        f32::from(v[i * 4 + 1]),
        f32::from(v[i * 4 + 2]),
        f32::from(v[i * 4 + 3]),
    )
}

/// The hit mask of `node`'s children for `ray` (the layout obvhs's `traverse!` expects).
#[must_use]
#[inline(always)]
pub fn intersect_node(node: &CwBvhNode, ray: &Ray, oct_inv4: u32) -> u32 {
    let extent = node.compute_extent();
    let d = Vec3A::from(node.p) - ray.origin;
    let inv = ray.inv_direction;
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let (neg_x, neg_y, neg_z) = (
        ray.direction.x < 0.0,
        ray.direction.y < 0.0,
        ray.direction.z < 0.0,
    );
    let t_min = Vec4::splat(ray.tmin);
    let t_max = Vec4::splat(ray.tmax);
    let widen = 1.0 + 2.0 * gamma(3);
    let mut hit_mask = 0u32;
    for i in 0..2 {
        // Plane distances as (plane - origin) / direction: q e is exact (q < 256, e a power of
        // two), so each t carries at most gamma(3) of its own magnitude in error (Ize 2013).
        let slab = |lo: &[u8; 8], hi: &[u8; 8], neg: bool, e: f32, d: f32, inv: f32| {
            let (near, far) = if neg {
                (quantised(hi, i), quantised(lo, i))
            } else {
                (quantised(lo, i), quantised(hi, i))
            };
            let (e, d, inv) = (Vec4::splat(e), Vec4::splat(d), Vec4::splat(inv));
            ((near * e + d) * inv, (far * e + d) * inv)
        };
        let (x0, x1) = slab(
            &node.child_min_x,
            &node.child_max_x,
            neg_x,
            extent.x,
            d.x,
            inv.x,
        );
        let (y0, y1) = slab(
            &node.child_min_y,
            &node.child_max_y,
            neg_y,
            extent.y,
            d.y,
            inv.y,
        );
        let (z0, z1) = slab(
            &node.child_min_z,
            &node.child_max_z,
            neg_z,
            extent.z,
            d.z,
            inv.z,
        );
        let near = x0.max(y0).max(z0).max(t_min);
        let far = x1.min(y1).min(z1).min(t_max) * widen;
        let mask = near.cmple(far).bitmask();
        for j in 0..4 {
            if mask & (1 << j) != 0 {
                let child = i * 4 + j;
                hit_mask |= extract_byte64(child_bits8, child) << extract_byte64(bit_index8, child);
            }
        }
    }
    hit_mask
}
