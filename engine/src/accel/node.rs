//! The CWBVH node test (Ylitie, Karras and Laine 2017), four children at a time. obvhs's own
//! test clamps the entry distance at an absolute 1e-4 (culling every node nearer than 0.1 mm, so
//! a scene 10^-4 m across would vanish) and compares slabs without a rounding margin; this one
//! starts at the ray's `t_min` and widens the exit distance by `1 + 2 gamma(3)` (Ize 2013), so a
//! ray grazing a box still visits it. The child boxes are quantised outwards by obvhs, so they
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
    let dir_inv = node.compute_extent() * ray.inv_direction;
    let orig = (Vec3A::from(node.p) - ray.origin) * ray.inv_direction;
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
        let slab = |lo: &[u8; 8], hi: &[u8; 8], neg: bool, inv: f32, o: f32| {
            let (near, far) = if neg {
                (quantised(hi, i), quantised(lo, i))
            } else {
                (quantised(lo, i), quantised(hi, i))
            };
            let inv = Vec4::splat(inv);
            let o = Vec4::splat(o);
            (near * inv + o, far * inv + o)
        };
        let (x0, x1) = slab(
            &node.child_min_x,
            &node.child_max_x,
            neg_x,
            dir_inv.x,
            orig.x,
        );
        let (y0, y1) = slab(
            &node.child_min_y,
            &node.child_max_y,
            neg_y,
            dir_inv.y,
            orig.y,
        );
        let (z0, z1) = slab(
            &node.child_min_z,
            &node.child_max_z,
            neg_z,
            dir_inv.z,
            orig.z,
        );
        let near = x0.max(y0).max(z0).max(t_min);
        let far = (x1.min(y1).min(z1) * widen).min(t_max);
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
