//! Single-ray traversal of the CWBVH, nearest child first. At each node the eight child boxes
//! are tested at once ([`WideNode::hits`]) and the children hit are pushed on a stack sorted by
//! entry distance, nearest on top; leaves go on the stack like nodes, so a closest-hit ray
//! meets the nearest triangles first, and an entry whose box starts beyond the nearest hit so
//! far is dropped without reading its node. obvhs's `traverse!` visits children in the ray
//! octant's fixed order and re-tests every child of a node it has entered: on the 1M sphere's
//! primary rays this walk tests fewer nodes and triangles (`ray_bench --anchor`). An any-hit
//! ray returns at its first hit and skips the sort.
//!
//! A leaf's triangles are tested at once, in lanes ([`super::leaf`]). The node test, the entry
//! cut (`near <= t_max (1 + 2 gamma(3))`, the node test's widening) and the watertight triangle
//! test are those of the other walks, so the nearest `t` is the
//! one they find; where two triangles are hit at exactly that `t`, the order decides which.

use arrayvec::ArrayVec;
use glam::Vec3;

use super::bvh::Tally;
use super::leaf::LeafBlock;
use super::offset::gamma;
use super::ray::Ray;
use super::watertight::{RayPrecomputed, TriangleHit};
use super::wide::{LEAF, WideNode};
use crate::simd::Avx2;

/// Stack entries: at most 7 siblings wait per level (the nearest child is entered at once),
/// so a tree of `depth` levels needs `7 depth + 1`; [`fits`] refuses deeper trees at build.
/// 3 KB on the walk's frame: under a page, so a call probes no stack; trees up to 53 levels
/// (packet.rs's own bound, which also asks for this walk) take it.
pub(crate) const STACK: usize = 384;

/// Most leaf slots an entry can name.
const MAX_SLOTS: usize = 1 << 29;

/// A node (index) or leaf (see [`LEAF`]) and the distance its box is entered at.
#[derive(Clone, Copy)]
struct Entry {
    item: u32,
    near: f32,
}

/// Whether a tree of `depth` levels over `slots` leaf slots fits the stack and the entries.
#[must_use]
pub(crate) fn fits(depth: usize, slots: usize) -> bool {
    7 * depth + 8 <= STACK && slots < MAX_SLOTS
}

/// The nearest hit (batch triangle and hit) of the ray, or with `ANY` the first one found,
/// skipping batch triangle `skip`; `simd` is the build this runs in (see
/// [`crate::simd::Isa::run_with`]). The caller checks [`fits`] (at build), so the stack never
/// fills.
///
/// The stack is an `ArrayVec` on this frame: its slots are left uninitialised, so a ray pays
/// neither zeroing nor the thread-local lookup and out-of-line call a per-thread stack took
/// (41 of 975 instructions a ray on the 1M sphere's primary rays, callgrind).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn traverse<const KX: usize, const KY: usize, const KZ: usize, const ANY: bool>(
    simd: Option<Avx2>,
    nodes: &[WideNode],
    leaves: &[LeafBlock],
    pre: &RayPrecomputed,
    ray: &Ray,
    skip: Option<u32>,
    tally: &mut impl Tally,
) -> Option<(u32, TriangleHit)> {
    let mut stack = ArrayVec::<Entry, STACK>::new();
    let widen = 1.0 + 2.0 * gamma(3);
    // True reciprocals: a zero component gives an infinite one, so a ray lying in a box
    // face's plane sees that slab as unbounded (obvhs's finite 1e20 would turn the box's
    // ulp of padding into an exit at ~1e-25). The octant from the reciprocal's sign, so -0
    // reads its planes the way -inf needs; a 0 x inf lane is NaN, which the min and max make
    // the ray's own interval (the conservative side).
    let o = ray.origin;
    let inv = Vec3::ONE / ray.direction;
    let (t_min, mut t_max) = (ray.t_min, ray.t_max);
    let neg = [inv.x < 0.0, inv.y < 0.0, inv.z < 0.0];
    let mut best = None;
    let mut current = Entry {
        item: 0,
        near: f32::NEG_INFINITY,
    };
    loop {
        if current.near <= t_max * widen {
            if current.item & LEAF != 0 {
                let block = &leaves[((current.item & !LEAF) >> 2) as usize];
                let count = current.item & 3;
                let mut mask = (1u32 << count) - 1;
                for _ in 0..count {
                    tally.triangle();
                }
                if let Some(skip) = skip {
                    for (lane, id) in block.id.iter().enumerate() {
                        mask &= !(u32::from(*id == skip) << lane);
                    }
                }
                if let Some((lane, h)) = block.intersect::<KX, KY, KZ, ANY>(pre, mask, t_max) {
                    best = Some((block.id[lane], h));
                    if ANY {
                        return best;
                    }
                    t_max = h.t;
                }
            } else {
                tally.node();
                let node = &nodes[current.item as usize];
                let (mut hits, near) = node.hits(simd, o, inv, neg, t_min, t_max);
                if hits != 0 {
                    // The entry the sorted push would leave on top goes on at once (the nearest,
                    // of equal ones the last; with `ANY` the last), the rest onto the stack as
                    // the sorted push leaves them: the same walk without that push and pop.
                    let c = (hits.trailing_zeros() & 7) as usize;
                    hits &= hits - 1;
                    let mut next = Entry {
                        item: node.child[c],
                        near: near[c],
                    };
                    let base = stack.len();
                    while hits != 0 {
                        let c = (hits.trailing_zeros() & 7) as usize;
                        hits &= hits - 1;
                        let mut e = Entry {
                            item: node.child[c],
                            near: near[c],
                        };
                        if ANY || e.near <= next.near {
                            std::mem::swap(&mut e, &mut next);
                        }
                        // Insertion from the top: the run above `base` stays farthest first
                        // (an any-hit ray takes them in any order: no sort).
                        let mut j = stack.len();
                        stack.push(e);
                        if !ANY {
                            let s = stack.as_mut_slice();
                            while j > base {
                                let below = s[j - 1];
                                if below.near < e.near {
                                    s[j] = below;
                                    j -= 1;
                                } else {
                                    break;
                                }
                            }
                            s[j] = e;
                        }
                    }
                    current = next;
                    continue;
                }
            }
        }
        match stack.pop() {
            Some(e) => current = e,
            None => return best,
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use crate::accel::{Ray, RayPrecomputed, SceneBvh, TraversalCounts, intersect_triangle};
    use crate::batch::WorldBatch;
    use crate::io::primitives::uv_sphere;

    fn unit(k: u64) -> f32 {
        let mut x = k.wrapping_add(0x9e37_79b9_7f4a_7c15);
        x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((x ^ (x >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn v(k: u64) -> Vec3 {
        Vec3::new(unit(k), unit(k + 1), unit(k + 2)) * 2.0 - 1.0
    }

    /// A closed UV sphere (shared vertices: rays through its vertices and edges must hit)
    /// inside a soup of random small triangles, at scale `s` around `c`.
    fn scene(s: f32, c: Vec3) -> WorldBatch {
        let m = uv_sphere(1.0, 12, 16);
        let mut positions: Vec<Vec3> = m.positions.iter().map(|p| c + *p * s).collect();
        let mut triangles: Vec<[u32; 3]> = m
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        for i in 0..600u64 {
            let centre = v(i * 11) * 2.5;
            let n = positions.len() as u32;
            for k in 0..3 {
                positions.push(c + (centre + v(i * 11 + 3 + 3 * k) * 0.3) * s);
            }
            triangles.push([n, n + 1, n + 2]);
        }
        WorldBatch {
            positions,
            triangles,
            ..WorldBatch::default()
        }
    }

    /// The nearest hit over every triangle, and whether any is hit.
    fn brute(batch: &WorldBatch, ray: &Ray, skip: Option<u32>) -> (Option<(f32, u32)>, bool) {
        let pre = RayPrecomputed::new(ray);
        let mut best: Option<(f32, u32)> = None;
        for (i, t) in batch.triangles.iter().enumerate() {
            if skip == Some(i as u32) {
                continue;
            }
            let p = t.map(|k| batch.positions[k as usize]);
            let t_max = best.map_or(ray.t_max, |b| b.0);
            if let Some(h) = intersect_triangle(&pre, p, t_max) {
                best = Some((h.t, i as u32));
            }
        }
        let any = batch.triangles.iter().enumerate().any(|(i, t)| {
            skip != Some(i as u32)
                && intersect_triangle(&pre, t.map(|k| batch.positions[k as usize]), ray.t_max)
                    .is_some()
        });
        (best, any)
    }

    /// The sorted walk's and the deep walk's closest and any hit against brute force over all
    /// triangles: the same `t` bit for bit, a triangle really hit at that `t`, the same
    /// occlusion; on random rays (some with a `t_min`, a `t_max` or a skip), on rays from inside
    /// through every vertex and edge midpoint of the closed sphere, and on rays along its edges.
    #[test]
    fn sorted_walk_matches_brute_force() {
        for (s, c) in [
            (1.0f32, Vec3::ZERO),
            (1e-4, Vec3::splat(1e-3)),
            (1.0, Vec3::splat(1e4)),
        ] {
            let batch = scene(s, c);
            let mut bvh = SceneBvh::build(&batch);
            assert!(super::fits(bvh_depth(&bvh), bvh.len()));
            let mut rays: Vec<(Ray, Option<u32>)> = Vec::new();
            for i in 0..3000u64 {
                let o = c + v(i * 5) * 3.0 * s;
                let t_min = if i % 7 == 0 { unit(i * 5 + 3) * s } else { 0.0 };
                let t_max = if i % 3 == 0 { 2.0 * s } else { f32::INFINITY };
                let skip = (i % 4 == 0).then_some((i % 200) as u32);
                if let Ok(r) = Ray::new(o, v(i * 5 + 4), t_min, t_max) {
                    rays.push((r, skip));
                }
            }
            let sphere = &batch.triangles[..batch.triangles.len() - 600];
            let inside = c + Vec3::new(0.013, -0.021, 0.007) * s;
            for t in sphere {
                for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                    let (pa, pb) = (batch.positions[a as usize], batch.positions[b as usize]);
                    for target in [pa, 0.5 * (pa + pb)] {
                        rays.push((
                            Ray::new(inside, target - inside, 0.0, f32::INFINITY).unwrap(),
                            None,
                        ));
                    }
                    // Along the edge, from outside beyond one end.
                    if let Ok(r) = Ray::new(pa + (pa - pb), pb - pa, 0.0, f32::INFINITY) {
                        rays.push((r, None));
                    }
                }
            }
            // The sorted walk, then the deep tree's walk (obvhs's, taken when a tree is too
            // deep for the stack) on the same tree.
            for sorted in [true, false] {
                bvh.set_sorted_walk(sorted);
                let mut through = 0;
                for (ray, skip) in &rays {
                    let (want, any) = brute(&batch, ray, *skip);
                    let mut counts = TraversalCounts::default();
                    let got = bvh.closest_hit_counted(ray, *skip, &mut counts);
                    match (want, got) {
                        (None, None) => {}
                        (Some((t, tri)), Some(h)) => {
                            assert_eq!(
                                t.to_bits(),
                                h.t.to_bits(),
                                "{ray:?}: brute {t} {tri}, walk {h:?}"
                            );
                            if h.triangle != tri {
                                let p = batch.triangles[h.triangle as usize]
                                    .map(|k| batch.positions[k as usize]);
                                let again =
                                    intersect_triangle(&RayPrecomputed::new(ray), p, ray.t_max);
                                assert_eq!(
                                    again.map(|g| g.t.to_bits()),
                                    Some(t.to_bits()),
                                    "{ray:?}"
                                );
                            }
                            assert!(counts.triangles > 0 && counts.nodes > 0);
                        }
                        (w, g) => panic!("{ray:?} skip {skip:?}: brute {w:?}, walk {g:?}"),
                    }
                    assert_eq!(bvh.occluded(ray, *skip), any, "{ray:?} skip {skip:?}");
                    through += usize::from(skip.is_none() && ray.t_max.is_infinite() && any);
                }
                // Every ray from inside the closed sphere hits it.
                let from_inside = rays.iter().filter(|(r, _)| r.origin == inside);
                for (r, _) in from_inside {
                    assert!(
                        bvh.closest_hit(r, None).is_some(),
                        "scale {s}, sorted {sorted}: {r:?} escaped"
                    );
                }
                assert!(
                    through > rays.len() / 4,
                    "scale {s}, sorted {sorted}: only {through} hits"
                );
            }
        }
    }

    fn bvh_depth(bvh: &SceneBvh) -> usize {
        bvh.depth()
    }
}
