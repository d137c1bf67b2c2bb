//! A leaf's triangles in SIMD lanes: the up to three triangles of one leaf child, vertices by
//! axis in four-lane arrays, tested against one ray at once with the watertight test's own
//! arithmetic ([`super::watertight`], lane by lane the same operations in the same order, so
//! the same bits). Embree tests its leaves four triangles at a time the same way; one at a time
//! the test's set-up (the ray's origin and shear per triangle) and its many early exits cost
//! more than the lanes. Lanes whose edge function is exactly zero take the scalar test (its f64
//! recomputation), as the packets' lanes do.
//!
//! The nearest lane hit is the triangle the slot-by-slot loop finds: each lane is tested
//! against the same `t_max`, and of equal `t` the first lane is kept, as a later triangle at
//! exactly the current `t_max` is refused by the loop.

use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::offset::gamma;
#[cfg(doc)]
use super::watertight::t_rounding_bound;
use super::watertight::{RayPrecomputed, TriangleHit, intersect_triangle_axes};
use super::wide::{LEAF, WideNode};

/// Triangles per block (leaves hold at most three; the fourth lane is padding).
pub(crate) const LANES: usize = 4;

/// One leaf's triangles (see the module doc). Padding lanes hold a degenerate triangle at the
/// origin and are masked off by the leaf's count.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct LeafBlock {
    /// `p[vertex][axis][lane]`.
    p: [[[f32; LANES]; 3]; 3],
    /// Batch triangle of each lane.
    pub(crate) id: [u32; LANES],
}

impl LeafBlock {
    /// The block of `tris` (at most [`LANES`]) with their batch triangles `ids`.
    fn new(tris: &[[Vec3; 3]], ids: &[u32]) -> Self {
        let mut b = Self {
            p: [[[0.0; LANES]; 3]; 3],
            id: [u32::MAX; LANES],
        };
        for (lane, (t, id)) in tris.iter().zip(ids).enumerate() {
            for (v, p) in t.iter().enumerate() {
                for a in 0..3 {
                    b.p[v][a][lane] = p[a];
                }
            }
            b.id[lane] = *id;
        }
        b
    }

    /// The vertices of lane `lane`, exactly as they were given.
    #[must_use]
    #[inline(always)]
    pub(crate) fn triangle(&self, lane: usize) -> [Vec3; 3] {
        let v = |k: usize| Vec3::new(self.p[k][0][lane], self.p[k][1][lane], self.p[k][2][lane]);
        [v(0), v(1), v(2)]
    }

    /// The ray against the lanes in `mask`, inside `(t_min, t_max)`: the nearest hit (lane and
    /// hit; the first lane of equal `t`), or with `ANY` the first lane hit. The four lanes are
    /// glam `Vec4`s (SSE; VEX-encoded in the AVX2 build): IEEE operations lane by lane, in
    /// the scalar test's order, so the same bits; a plain loop was vectorised only for the edge
    /// functions, its depth and rounding bound came out four times scalar.
    #[must_use]
    #[inline(always)]
    pub(crate) fn intersect<const KX: usize, const KY: usize, const KZ: usize, const ANY: bool>(
        &self,
        ray: &RayPrecomputed,
        mask: u32,
        t_max: f32,
    ) -> Option<(usize, TriangleHit)> {
        let s = ray.shear;
        let o = ray.origin.to_array();
        let (ox, oy, oz) = (Vec4::splat(o[KX]), Vec4::splat(o[KY]), Vec4::splat(o[KZ]));
        let zero = Vec4::ZERO;
        let [p0, p1, p2] = &self.p;
        let l = |v: &[f32; LANES]| Vec4::from_array(*v);
        // First the edge functions: most leaves a ray reaches it passes by, and then the
        // depth, the division and the rounding bound are not needed.
        // Vertex minus origin per axis, then the shear: `intersect_triangle_axes`' order.
        let (a0, a1, a2) = (l(&p0[KX]) - ox, l(&p0[KY]) - oy, l(&p0[KZ]) - oz);
        let (b0, b1, b2) = (l(&p1[KX]) - ox, l(&p1[KY]) - oy, l(&p1[KZ]) - oz);
        let (c0, c1, c2) = (l(&p2[KX]) - ox, l(&p2[KY]) - oy, l(&p2[KZ]) - oz);
        let (sx, sy, sz) = (Vec4::splat(s.x), Vec4::splat(s.y), Vec4::splat(s.z));
        let ax = a0 - sx * a2;
        let ay = a1 - sy * a2;
        let bx = b0 - sx * b2;
        let by = b1 - sy * b2;
        let cx = c0 - sx * c2;
        let cy = c1 - sy * c2;
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        let on_edge = u.cmpeq(zero) | v.cmpeq(zero) | w.cmpeq(zero);
        let negative = u.cmplt(zero) | v.cmplt(zero) | w.cmplt(zero);
        let positive = u.cmpgt(zero) | v.cmpgt(zero) | w.cmpgt(zero);
        let inside = !(negative & positive) & !on_edge;
        let inside = inside.bitmask() & mask;
        let zeros = on_edge.bitmask() & mask;
        if inside == 0 && zeros == 0 {
            return None;
        }
        let margin = 4.0 * f32::EPSILON;
        let t_min = ray.t_min;
        let det = u + v + w;
        let az = sz * a2;
        let bz = sz * b2;
        let cz = sz * c2;
        let t_scaled = u * az + v * bz + w * cz;
        let neg = det.cmplt(zero);
        let t_s = Vec4::select(neg, -t_scaled, t_scaled);
        let d_abs = Vec4::select(neg, -det, det);
        let (lo, hi) = (Vec4::splat(t_min), Vec4::splat(t_max));
        let early = t_s.cmple(lo * d_abs * Vec4::splat(1.0 - margin))
            | t_s.cmpge(hi * d_abs * Vec4::splat(1.0 + margin));
        let inv_det = Vec4::ONE / det;
        let ti = t_scaled * inv_det;
        let delta_t =
            rounding_bound_lanes([ax, bx, cx], [ay, by, cy], [az, bz, cz], [u, v, w], inv_det);
        let refused = det.cmpeq(zero) | early | ti.cmple(lo) | ti.cmpge(hi);
        let hit = (!refused & ti.cmpgt(delta_t)).bitmask() & inside;
        let (t, inv) = (ti.to_array(), inv_det.to_array());
        let e = [u.to_array(), v.to_array(), w.to_array()];
        if zeros == 0 {
            // The common case: no lane needs the f64 edge functions.
            let lane = if ANY {
                (hit != 0).then_some(hit.trailing_zeros() as usize)?
            } else {
                nearest(hit, &t)?
            };
            return Some((lane, lane_hit(&t, &inv, &e, lane)));
        }
        // Lanes with a zero edge function: the scalar test, then the nearest of all.
        let mut best: Option<(usize, TriangleHit)> = None;
        for lane in 0..LANES {
            let h = if hit & (1 << lane) != 0 {
                Some(lane_hit(&t, &inv, &e, lane))
            } else if zeros & (1 << lane) != 0 {
                intersect_triangle_axes::<KX, KY, KZ>(ray, self.triangle(lane), t_max)
            } else {
                None
            };
            if let Some(h) = h
                && best.is_none_or(|(_, b)| h.t < b.t)
            {
                best = Some((lane, h));
                if ANY {
                    break;
                }
            }
        }
        best
    }
}

/// [`t_rounding_bound`] in lanes, the same operations in the same order (its maxima are
/// `_mm_max_ps`'s, as glam's `Vec4::max`).
#[inline(always)]
fn rounding_bound_lanes(
    x: [Vec4; 3],
    y: [Vec4; 3],
    z: [Vec4; 3],
    e: [Vec4; 3],
    inv_det: Vec4,
) -> Vec4 {
    let largest = |v: [Vec4; 3]| v[0].abs().max(v[1].abs()).max(v[2].abs());
    let g = |n: u32| Vec4::splat(gamma(n));
    let (max_xt, max_yt, max_zt) = (largest(x), largest(y), largest(z));
    let delta_z = g(3) * max_zt;
    let delta_x = g(5) * (max_xt + max_zt);
    let delta_y = g(5) * (max_yt + max_zt);
    let delta_e = Vec4::splat(2.0) * (g(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = largest(e);
    Vec4::splat(3.0) * (g(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs()
}

/// The lane of `mask` with the smallest `t` (the first of equal ones).
#[inline(always)]
fn nearest(mut mask: u32, t: &[f32; LANES]) -> Option<usize> {
    let mut best: Option<usize> = None;
    while mask != 0 {
        let lane = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        if best.is_none_or(|b| t[lane] < t[b]) {
            best = Some(lane);
        }
    }
    best
}

/// The hit of lane `lane` from its `t`, `1 / det` and edge functions.
#[inline(always)]
fn lane_hit(
    t: &[f32; LANES],
    inv: &[f32; LANES],
    e: &[[f32; LANES]; 3],
    lane: usize,
) -> TriangleHit {
    let d = inv[lane];
    TriangleHit {
        t: t[lane],
        barycentric: [e[0][lane] * d, e[1][lane] * d, e[2][lane] * d],
    }
}

/// The leaf blocks of the decoded nodes `wide` (leaf entries naming leaf slots, as
/// [`WideNode::new`] makes them), from each slot's `vertices` and batch triangle `triangle`,
/// into `blocks` (its memory reused: a refit writes over the blocks it had); the entries are
/// renamed to name their block (`LEAF | block << 2 | count`), and `slots[s]` names slot `s`'s
/// block and lane (`block << 2 | lane`, for walks that name triangles by slot). A node's
/// leaves are consecutive blocks, the nodes' in node order: one scan over the nodes numbers
/// them, where numbering them in slot order took a pass over every slot and two slot-sized
/// tables.
pub(crate) fn leaf_blocks(
    wide: &mut [WideNode],
    vertices: &(impl Fn(usize) -> [Vec3; 3] + Sync),
    triangle: &[u32],
    blocks: &mut Vec<LeafBlock>,
    slots: &mut Vec<u32>,
) {
    let mut first = Vec::with_capacity(wide.len());
    let mut entries: Vec<u32> = Vec::with_capacity(triangle.len() / 2);
    for n in wide.iter() {
        first.push(entries.len() as u32);
        entries.extend(n.child.iter().filter(|&&c| c & LEAF != 0));
    }
    entries
        .par_iter()
        .with_min_len(1024)
        .map(|&c| {
            let start = ((c & !LEAF) >> 2) as usize;
            let count = (c & 3) as usize;
            let mut tris = [[Vec3::ZERO; 3]; LANES];
            for (k, t) in tris[..count].iter_mut().enumerate() {
                *t = vertices(start + k);
            }
            LeafBlock::new(&tris[..count], &triangle[start..start + count])
        })
        .collect_into_vec(blocks);
    slots.clear();
    slots.resize(triangle.len(), 0);
    for (block, &c) in entries.iter().enumerate() {
        let start = ((c & !LEAF) >> 2) as usize;
        for lane in 0..c & 3 {
            slots[start + lane as usize] = ((block as u32) << 2) | lane;
        }
    }
    wide.par_iter_mut()
        .zip(first)
        .with_min_len(256)
        .for_each(|(n, first)| {
            let mut block = first;
            for c in &mut n.child {
                if *c & LEAF != 0 {
                    *c = LEAF | (block << 2) | (*c & 3);
                    block += 1;
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::Ray;
    use crate::accel::watertight::{intersect_triangle, with_axes};

    /// A uniform float in [0, 1) for key `k` (splitmix64's step, then its finaliser).
    fn unit(k: u64) -> f32 {
        use crate::raster::sampling::{hash64, unit};
        unit(hash64(k.wrapping_add(0x9e37_79b9_7f4a_7c15)))
    }

    fn v(k: u64) -> Vec3 {
        Vec3::new(unit(k), unit(k + 1), unit(k + 2)) * 2.0 - 1.0
    }

    fn block_hit<const KX: usize, const KY: usize, const KZ: usize>(
        b: &LeafBlock,
        pre: &RayPrecomputed,
        mask: u32,
        t_max: f32,
    ) -> Option<(usize, TriangleHit)> {
        b.intersect::<KX, KY, KZ, false>(pre, mask, t_max)
    }

    /// The lanes give the slot-by-slot loop's nearest hit bit for bit (t, barycentrics, and
    /// the first of equal t): random triangles and rays, triangles sharing edges and vertices
    /// hit exactly there (where edge functions are zero), masked lanes never hit.
    #[test]
    fn lanes_give_the_loop_bits() {
        let mut checked = 0;
        for i in 0..20_000u64 {
            let count = 1 + (i % 3) as usize;
            let base = v(i * 31) * 0.5;
            let mut tris: Vec<[Vec3; 3]> = (0..count as u64)
                .map(|k| [0, 1, 2].map(|j| base + v(i * 31 + 3 + k * 9 + j * 3) * 0.6))
                .collect();
            if i % 4 == 0 && count > 1 {
                // A fan sharing vertex 0 and an edge, the ray through the shared vertex.
                tris[1][0] = tris[0][0];
                tris[1][1] = tris[0][2];
            }
            let ids: Vec<u32> = (0..count as u32).collect();
            let block = LeafBlock::new(&tris, &ids);
            let o = v(i * 31 + 40) * 3.0;
            let target = if i % 4 == 0 {
                tris[0][0]
            } else if i % 4 == 1 {
                0.5 * (tris[0][0] + tris[0][1])
            } else {
                base + v(i * 31 + 50) * 0.3
            };
            let t_max = if i % 5 == 0 { 2.0 } else { f32::INFINITY };
            let Ok(ray) = Ray::new(o, target - o, if i % 7 == 0 { 0.5 } else { 0.0 }, t_max) else {
                continue;
            };
            let pre = RayPrecomputed::new(&ray);
            let full = (1u32 << count) - 1;
            for mask in [full, full & !1] {
                let mut want: Option<(usize, TriangleHit)> = None;
                let mut limit = ray.t_max;
                for (lane, t) in tris.iter().enumerate() {
                    if mask & (1 << lane) == 0 {
                        continue;
                    }
                    if let Some(h) = intersect_triangle(&pre, *t, limit) {
                        want = Some((lane, h));
                        limit = h.t;
                    }
                }
                let got = with_axes!(pre, block_hit, &block, &pre, mask, ray.t_max);
                let bits = |h: Option<(usize, TriangleHit)>| {
                    h.map(|(l, h)| (l, h.t.to_bits(), h.barycentric.map(f32::to_bits)))
                };
                assert_eq!(bits(got), bits(want), "ray {i} {ray:?} mask {mask:b}");
                checked += usize::from(want.is_some());
            }
        }
        assert!(checked > 5000, "only {checked} hits");
    }
}
