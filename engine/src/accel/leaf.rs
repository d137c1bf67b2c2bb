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

use glam::Vec3;
use rayon::prelude::*;

use super::watertight::{RayPrecomputed, TriangleHit, intersect_triangle_axes, t_rounding_bound};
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
    /// hit; the first lane of equal `t`).
    #[must_use]
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn intersect<const KX: usize, const KY: usize, const KZ: usize>(
        &self,
        ray: &RayPrecomputed,
        mask: u32,
        t_max: f32,
    ) -> Option<(usize, TriangleHit)> {
        let s = ray.shear;
        let o = ray.origin.to_array();
        let (ox, oy, oz) = (o[KX], o[KY], o[KZ]);
        let margin = 4.0 * f32::EPSILON;
        let t_min = ray.t_min;
        let [p0, p1, p2] = &self.p;
        // First the edge functions: most leaves a ray reaches it passes by, and then the
        // depth, the division and the rounding bound are not needed.
        let mut sheared = [[0.0f32; LANES]; 9];
        let mut e = [[0.0f32; LANES]; 3];
        let mut is_in = [false; LANES];
        let mut zero = [false; LANES];
        for i in 0..LANES {
            // Vertex minus origin per axis, then the shear: `intersect_triangle_axes`' order.
            let (a0, a1, a2) = (p0[KX][i] - ox, p0[KY][i] - oy, p0[KZ][i] - oz);
            let (b0, b1, b2) = (p1[KX][i] - ox, p1[KY][i] - oy, p1[KZ][i] - oz);
            let (c0, c1, c2) = (p2[KX][i] - ox, p2[KY][i] - oy, p2[KZ][i] - oz);
            let ax = a0 - s.x * a2;
            let ay = a1 - s.y * a2;
            let bx = b0 - s.x * b2;
            let by = b1 - s.y * b2;
            let cx = c0 - s.x * c2;
            let cy = c1 - s.y * c2;
            let u = cx * by - cy * bx;
            let v = ax * cy - ay * cx;
            let w = bx * ay - by * ax;
            zero[i] = u == 0.0 || v == 0.0 || w == 0.0;
            let outside = (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0);
            is_in[i] = !outside && !zero[i];
            sheared[0][i] = ax;
            sheared[1][i] = ay;
            sheared[2][i] = bx;
            sheared[3][i] = by;
            sheared[4][i] = cx;
            sheared[5][i] = cy;
            sheared[6][i] = a2;
            sheared[7][i] = b2;
            sheared[8][i] = c2;
            e[0][i] = u;
            e[1][i] = v;
            e[2][i] = w;
        }
        let (mut inside, mut zeros) = (0u32, 0u32);
        for i in 0..LANES {
            inside |= u32::from(is_in[i]) << i;
            zeros |= u32::from(zero[i]) << i;
        }
        let zeros = zeros & mask;
        if inside & mask == 0 && zeros == 0 {
            return None;
        }
        let mut ok = [false; LANES];
        let mut t = [0.0f32; LANES];
        let mut inv = [0.0f32; LANES];
        for i in 0..LANES {
            let [ax, ay, bx, by, cx, cy, a2, b2, c2] = sheared.map(|x| x[i]);
            let (u, v, w) = (e[0][i], e[1][i], e[2][i]);
            let det = u + v + w;
            let az = s.z * a2;
            let bz = s.z * b2;
            let cz = s.z * c2;
            let t_scaled = u * az + v * bz + w * cz;
            let neg = det < 0.0;
            let t_s = if neg { -t_scaled } else { t_scaled };
            let d_abs = if neg { -det } else { det };
            let early =
                t_s <= t_min * d_abs * (1.0 - margin) || t_s >= t_max * d_abs * (1.0 + margin);
            let inv_det = 1.0 / det;
            let ti = t_scaled * inv_det;
            let delta_t =
                t_rounding_bound([ax, bx, cx], [ay, by, cy], [az, bz, cz], [u, v, w], inv_det);
            ok[i] = !(det == 0.0 || early || ti <= t_min || ti >= t_max) && ti > delta_t;
            t[i] = ti;
            inv[i] = inv_det;
        }
        let mut hit = 0u32;
        for i in 0..LANES {
            hit |= u32::from(ok[i]) << i;
        }
        let hit = hit & inside & mask;
        if zeros == 0 {
            // The common case: no lane needs the f64 edge functions.
            let lane = nearest(hit, &t)?;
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
            }
        }
        best
    }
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
/// [`WideNode::new`] makes them), from each slot's vertices `positions` and batch triangle
/// `triangle`, into `blocks` (its memory reused: a refit writes over the blocks it had); the
/// entries are renamed to name their block (`LEAF | block << 2 | count`). A node's leaves are
/// consecutive blocks, the nodes' in node order: one scan over the nodes numbers them, where
/// numbering them in slot order took a pass over every slot and two slot-sized tables.
pub(crate) fn leaf_blocks(
    wide: &mut [WideNode],
    positions: &[[Vec3; 3]],
    triangle: &[u32],
    blocks: &mut Vec<LeafBlock>,
) {
    let mut first = Vec::with_capacity(wide.len());
    let mut entries: Vec<u32> = Vec::with_capacity(positions.len() / 2);
    for n in wide.iter() {
        first.push(entries.len() as u32);
        entries.extend(n.child.iter().filter(|&&c| c & LEAF != 0));
    }
    entries
        .par_iter()
        .with_min_len(1024)
        .map(|&c| {
            let start = ((c & !LEAF) >> 2) as usize;
            let r = start..start + (c & 3) as usize;
            LeafBlock::new(&positions[r.clone()], &triangle[r])
        })
        .collect_into_vec(blocks);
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
        b.intersect::<KX, KY, KZ>(pre, mask, t_max)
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
