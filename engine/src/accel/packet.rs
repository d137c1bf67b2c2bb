//! Ray packets: up to [`PACKET`] coherent rays (e.g. the primary rays of a 4x2 pixel block)
//! walk the decoded nodes of the single-ray walk together ([`WideNode`]: the exact child boxes
//! as f32 lanes, nothing to dequantise). Each node is fetched once for the whole packet; then
//! every active ray runs the single-ray path's slab test ([`WideNode::hits`]: entry at the
//! ray's own `t_min`, exit widened by `1 + 2 gamma(3)`), so a ray culls exactly the boxes it
//! would cull alone. Children are visited nearest first (by the smallest entry distance over
//! the rays that hit them), each carrying the mask of rays that hit its box; a ray whose
//! current `t_max` is below a child's entry distance drops out of it. A leaf's triangles (its
//! [`LeafBlock`]) are tested one at a time across the packet's rays in lanes, with the
//! watertight test of [`super::watertight`] lane by lane unchanged.
//!
//! The nearest hit of a ray is therefore the one the single-ray path finds: the same `t`, and
//! the same triangle unless two triangles are hit at exactly the same `t` (a ray through a
//! shared edge or vertex), where traversal order decides.

use arrayvec::ArrayVec;
use glam::Vec3;

use super::leaf::LeafBlock;
use super::node::min;
use super::offset::gamma;
use super::ray::Ray;
use super::watertight::{RayPrecomputed, TriangleHit, intersect_triangle_axes, t_rounding_bound};
use super::wide::{LEAF, WideNode};

/// Most rays in one packet.
pub const PACKET: usize = 8;

/// Stack entries a traversal may need: at most 7 siblings wait per level, plus one.
pub(crate) const STACK: usize = 8 * 48;

/// A traversal stack entry: an internal node (`LEAF` bit clear: node index) or a leaf
/// (`LEAF` set: leaf block << 2 | count), the rays that hit its box and their smallest entry
/// distance.
#[derive(Clone, Copy)]
struct Entry {
    item: u32,
    rays: u32,
    near: f32,
}

/// The traversal stack. `ArrayVec` leaves its slots uninitialised: zeroing 4.6 KB for every
/// packet cost more instructions than the traversal of a primary packet itself.
struct Stack(ArrayVec<Entry, STACK>);

impl Stack {
    #[inline(always)]
    fn new() -> Self {
        Self(ArrayVec::new())
    }

    #[inline(always)]
    fn len(&self) -> usize {
        self.0.len()
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<Entry> {
        self.0.pop()
    }

    /// Pushes `e` into the run of entries from `base` up, kept farthest first (so the nearest
    /// is popped next).
    #[inline(always)]
    fn insert_sorted(&mut self, base: usize, e: Entry) {
        // Insertion by moving entries up one by one, merged with the comparison: `insert`'s
        // memmove measured 20 % slower on packet shadow rays.
        let mut j = self.0.len();
        self.0.push(e);
        let s = self.0.as_mut_slice();
        while j > base {
            let below = s[j - 1];
            if below.near >= e.near {
                break;
            }
            s[j] = below;
            j -= 1;
        }
        s[j] = e;
    }
}

/// The node test's widening of exit distances (and of `t_max`), `1 + 2 gamma(3)`.
const WIDEN: f32 = 1.0 + 2.0 * gamma(3);

/// The rays of a packet, structure of arrays, in the form the node test reads.
pub(crate) struct Packet<const N: usize> {
    pub pre: [RayPrecomputed; N],
    /// Origins by axis, for the triangle test across rays.
    o: [[f32; N]; 3],
    /// Shears `S_x`, `S_y`, `S_z` (see [`RayPrecomputed`]).
    shear: [[f32; N]; 3],
    origin: [Vec3; N],
    inv: [Vec3; N],
    neg: [[bool; 3]; N],
    pub t_min: [f32; N],
    pub t_max: [f32; N],
    /// Rays in use (bit i: ray i).
    pub active: u32,
}

impl<const N: usize> Packet<N> {
    /// The packet of `rays` (at most `N`); `None` unless every ray has the same axis
    /// permutation (the watertight test is monomorphised per permutation).
    #[inline(always)]
    pub fn new(rays: &[Ray]) -> Option<Self> {
        debug_assert!(rays.len() <= N && !rays.is_empty());
        let first = RayPrecomputed::new(&rays[0]);
        let mut p = Self {
            pre: [first; N],
            o: [[0.0; N]; 3],
            shear: [[0.0; N]; 3],
            origin: [Vec3::ZERO; N],
            inv: [Vec3::ONE; N],
            neg: [[false; 3]; N],
            t_min: [0.0; N],
            t_max: [-1.0; N],
            active: 0,
        };
        for (i, r) in rays.iter().enumerate() {
            let pre = RayPrecomputed::new(r);
            if pre.perm != first.perm {
                return None;
            }
            let o = r.to_obvhs();
            p.pre[i] = pre;
            for a in 0..3 {
                p.o[a][i] = pre.origin[a];
                p.shear[a][i] = pre.shear[a];
            }
            p.origin[i] = o.origin.into();
            // True reciprocals, as the single-ray walk (`super::single`): a ray lying in a box
            // face's plane sees that slab as unbounded, not as an exit at ~0; a 0 x inf lane is
            // NaN, which the min and max turn into the ray's own interval.
            let inv = Vec3::ONE / r.direction;
            p.inv[i] = inv;
            p.neg[i] = [inv.x < 0.0, inv.y < 0.0, inv.z < 0.0];
            p.t_min[i] = r.t_min;
            p.t_max[i] = r.t_max;
            p.active |= 1 << i;
        }
        Some(p)
    }
}

/// What a leaf does with a ray's hit: closest hit keeps the nearest, any hit retires the ray.
pub(crate) trait Visit {
    /// Whether the search ends at the first hit.
    const ANY: bool;
    /// Records `hit` on batch triangle `id` for ray `ray`.
    fn hit(&mut self, ray: usize, id: u32, hit: TriangleHit);
}

/// Nearest hit per ray (batch triangle and hit).
pub(crate) struct Closest<const N: usize>(pub [Option<(u32, TriangleHit)>; N]);

impl<const N: usize> Visit for Closest<N> {
    const ANY: bool = false;
    #[inline(always)]
    fn hit(&mut self, ray: usize, id: u32, hit: TriangleHit) {
        self.0[ray] = Some((id, hit));
    }
}

/// Whether each ray hit anything.
pub(crate) struct Any(pub u32);

impl Visit for Any {
    const ANY: bool = true;
    #[inline(always)]
    fn hit(&mut self, ray: usize, _id: u32, _hit: TriangleHit) {
        self.0 |= 1 << ray;
    }
}

/// Walks the decoded nodes `nodes` (leaves in `leaves`) with the packet for the axis permutation `(KX, KY, KZ)` shared by its rays;
/// `skip[i]` is the batch triangle ray `i` ignores. The caller checks that the BVH is shallow
/// enough for the stack ([`fits`]).
#[inline(always)]
pub(crate) fn traverse<
    const N: usize,
    const KX: usize,
    const KY: usize,
    const KZ: usize,
    V: Visit,
>(
    nodes: &[WideNode],
    leaves: &[LeafBlock],
    skip: &[Option<u32>; N],
    packet: &mut Packet<N>,
    visit: &mut V,
) {
    let mut stack = Stack::new();
    let mut current = Entry {
        item: 0,
        rays: packet.active,
        near: f32::NEG_INFINITY,
    };
    loop {
        // Rays still interested in this entry: their current t_max (widened as in the node
        // test) reaches its box.
        let mut reach = 0u32;
        for (r, t_max) in packet.t_max.iter().enumerate() {
            reach |= u32::from(t_max * WIDEN >= current.near) << r;
        }
        let rays = current.rays & packet.active & reach;
        if rays != 0 {
            if current.item & LEAF != 0 {
                let block = &leaves[((current.item & !LEAF) >> 2) as usize];
                let count = (current.item & 3) as usize;
                if rays & (rays - 1) == 0 {
                    // One ray left: the leaf's triangles at once, in lanes.
                    let r = rays.trailing_zeros() as usize;
                    let mut lanes = (1u32 << count) - 1;
                    if let Some(skip) = skip[r] {
                        for (lane, id) in block.id.iter().enumerate() {
                            lanes &= !(u32::from(*id == skip) << lane);
                        }
                    }
                    let pre = &packet.pre[r];
                    if let Some((lane, h)) =
                        block.intersect::<KX, KY, KZ, false>(pre, lanes, packet.t_max[r])
                    {
                        record::<N, V>(packet, visit, r, block.id[lane], h);
                    }
                } else {
                    for lane in 0..count {
                        let tri = block.triangle(lane);
                        let id = block.id[lane];
                        let mut m = rays & packet.active;
                        for (r, skip) in skip.iter().enumerate() {
                            if *skip == Some(id) {
                                m &= !(1 << r);
                            }
                        }
                        if m & (m.wrapping_sub(1)) == 0 {
                            // One ray (or none): the scalar test.
                            if m != 0 {
                                let r = m.trailing_zeros() as usize;
                                if let Some(h) = intersect_triangle_axes::<KX, KY, KZ>(
                                    &packet.pre[r],
                                    tri,
                                    packet.t_max[r],
                                ) {
                                    record::<N, V>(packet, visit, r, id, h);
                                }
                            }
                            continue;
                        }
                        let (mut hit, t, b) = triangle_lanes::<N, KX, KY, KZ>(packet, tri, m);
                        while hit != 0 {
                            let r = hit.trailing_zeros() as usize;
                            hit &= hit - 1;
                            let h = TriangleHit {
                                t: t[r],
                                barycentric: b[r],
                            };
                            record::<N, V>(packet, visit, r, id, h);
                        }
                    }
                }
                if V::ANY && packet.active == 0 {
                    return;
                }
            } else {
                push_children(&nodes[current.item as usize], packet, rays, &mut stack);
            }
        }
        match stack.pop() {
            Some(e) => current = e,
            None => return,
        }
    }
}

/// Records ray `r`'s hit on batch triangle `id`: a closest-hit ray narrows its interval, an
/// any-hit ray retires.
#[inline(always)]
fn record<const N: usize, V: Visit>(
    packet: &mut Packet<N>,
    visit: &mut V,
    r: usize,
    id: u32,
    h: TriangleHit,
) {
    visit.hit(r, id, h);
    if V::ANY {
        packet.active &= !(1 << r);
    } else {
        packet.t_max[r] = h.t;
    }
}

/// [`intersect_triangle_axes`] for the rays `mask` of the packet at once, lane by lane the
/// same operations in the same order (so the same bits); lanes where an edge function is
/// exactly zero take the scalar test (its f64 recomputation). Returns the lanes hit, their
/// `t` and barycentrics.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn triangle_lanes<const N: usize, const KX: usize, const KY: usize, const KZ: usize>(
    packet: &Packet<N>,
    p: [Vec3; 3],
    mask: u32,
) -> (u32, [f32; N], [[f32; 3]; N]) {
    let [sx, sy, sz] = &packet.shear;
    let (o_x, o_y, o_z) = (&packet.o[KX], &packet.o[KY], &packet.o[KZ]);
    let mut ok = [false; N];
    let mut zero = [false; N];
    let mut t = [0.0f32; N];
    let mut bu = [0.0f32; N];
    let mut bv = [0.0f32; N];
    let mut bw = [0.0f32; N];
    let margin = 4.0 * f32::EPSILON;
    for i in 0..N {
        let a = [p[0][KX] - o_x[i], p[0][KY] - o_y[i], p[0][KZ] - o_z[i]];
        let b = [p[1][KX] - o_x[i], p[1][KY] - o_y[i], p[1][KZ] - o_z[i]];
        let c = [p[2][KX] - o_x[i], p[2][KY] - o_y[i], p[2][KZ] - o_z[i]];
        let ax = a[0] - sx[i] * a[2];
        let ay = a[1] - sy[i] * a[2];
        let bx = b[0] - sx[i] * b[2];
        let by = b[1] - sy[i] * b[2];
        let cx = c[0] - sx[i] * c[2];
        let cy = c[1] - sy[i] * c[2];
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        zero[i] = u == 0.0 || v == 0.0 || w == 0.0;
        let outside = (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0);
        let det = u + v + w;
        let az = sz[i] * a[2];
        let bz = sz[i] * b[2];
        let cz = sz[i] * c[2];
        let t_scaled = u * az + v * bz + w * cz;
        let neg = det < 0.0;
        let t_s = if neg { -t_scaled } else { t_scaled };
        let d_abs = if neg { -det } else { det };
        let (t_min, t_max) = (packet.t_min[i], packet.t_max[i]);
        let early = t_s <= t_min * d_abs * (1.0 - margin) || t_s >= t_max * d_abs * (1.0 + margin);
        let inv_det = 1.0 / det;
        let ti = t_scaled * inv_det;
        let delta_t =
            t_rounding_bound([ax, bx, cx], [ay, by, cy], [az, bz, cz], [u, v, w], inv_det);
        ok[i] = !(outside || det == 0.0 || early || ti <= t_min || ti >= t_max) && ti > delta_t;
        t[i] = ti;
        bu[i] = u * inv_det;
        bv[i] = v * inv_det;
        bw[i] = w * inv_det;
    }
    let mut hit = 0u32;
    let mut zeros = 0u32;
    for i in 0..N {
        hit |= u32::from(ok[i]) << i;
        zeros |= u32::from(zero[i]) << i;
    }
    let mut b = [[0.0f32; 3]; N];
    for i in 0..N {
        b[i] = [bu[i], bv[i], bw[i]];
    }
    hit &= mask & !zeros;
    let mut z = zeros & mask;
    while z != 0 {
        let r = z.trailing_zeros() as usize;
        z &= z - 1;
        if let Some(h) = intersect_triangle_axes::<KX, KY, KZ>(&packet.pre[r], p, packet.t_max[r]) {
            hit |= 1 << r;
            t[r] = h.t;
            b[r] = h.barycentric;
        }
    }
    (hit, t, b)
}

/// Whether a BVH of `depth` levels fits the packet stack.
#[must_use]
pub(crate) fn fits(depth: usize) -> bool {
    7 * depth + 8 <= STACK
}

/// Tests `rays` of the packet against `node`'s children, each ray with the single-ray walk's
/// node test ([`WideNode::lanes`]), and pushes those hit, farthest first (so the nearest is
/// popped next), each with the rays that hit it.
#[inline(always)]
fn push_children<const N: usize>(
    node: &WideNode,
    packet: &Packet<N>,
    rays: u32,
    stack: &mut Stack,
) {
    let mut child_rays = [0u32; 8];
    let mut child_near = [f32::INFINITY; 8];
    let mut m = rays;
    while m != 0 {
        let r = m.trailing_zeros() as usize;
        m &= m - 1;
        let (hit, near) = node.lanes(
            packet.origin[r],
            packet.inv[r],
            packet.neg[r],
            packet.t_min[r],
            packet.t_max[r],
        );
        for c in 0..8 {
            child_rays[c] |= hit[c] << r;
            child_near[c] = if hit[c] != 0 {
                min(child_near[c], near[c])
            } else {
                child_near[c]
            };
        }
    }
    let mut any = 0u32;
    for (c, rays) in child_rays.iter().enumerate() {
        any |= u32::from(*rays != 0) << c;
    }
    let base = stack.len();
    while any != 0 {
        let c = any.trailing_zeros() as usize;
        any &= any - 1;
        let e = Entry {
            item: node.child[c],
            rays: child_rays[c],
            near: child_near[c],
        };
        stack.insert_sorted(base, e);
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use crate::accel::{Hit, Ray, SceneBvh};
    use crate::batch::WorldBatch;
    use crate::io::primitives::uv_sphere;
    use crate::simd::Isa;

    /// A uniform float in [0, 1) for key `k` (splitmix64's step, then its finaliser).
    fn unit(k: u64) -> f32 {
        use crate::raster::sampling::{hash64, unit};
        unit(hash64(k.wrapping_add(0x9e37_79b9_7f4a_7c15)))
    }

    /// A UV sphere (radius `r`, centre `c`, vertices pushed in and out by `bump`) and a
    /// square under it.
    fn scene(r: f32, c: Vec3, bump: f32) -> WorldBatch {
        let m = uv_sphere(1.0, 24, 32);
        let mut positions: Vec<Vec3> = m
            .positions
            .iter()
            .map(|p| {
                // Keyed by position, so the seam's and poles' copies of a vertex move together.
                let p = *p;
                let key = p.to_array().map(|v| (v * 1e4).round() as i64 as u64);
                let k = key[0] ^ key[1].rotate_left(21) ^ key[2].rotate_left(42);
                c + p * r * (1.0 + bump * (unit(k) - 0.5))
            })
            .collect();
        let mut triangles: Vec<[u32; 3]> = m
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        let n = positions.len() as u32;
        for (x, z) in [(-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)] {
            positions.push(c + Vec3::new(x, -1.5, z) * r);
        }
        triangles.push([n, n + 1, n + 2]);
        triangles.push([n, n + 2, n + 3]);
        WorldBatch {
            positions,
            triangles,
            ..WorldBatch::default()
        }
    }

    /// The packet path gives every ray the single-ray path's hit: the same `t` (bit for bit)
    /// and, unless another triangle is hit at exactly that `t`, the same triangle and
    /// barycentrics.
    fn check(bvh: &SceneBvh, rays: &[Ray], skip: Option<u32>) -> usize {
        let mut hits = vec![None; rays.len()];
        bvh.closest_hit_packet(rays, skip, &mut hits);
        let mut found = 0;
        for (ray, packet) in rays.iter().zip(&hits) {
            let single = bvh.closest_hit(ray, skip);
            match (single, packet) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    found += 1;
                    assert_eq!(a.t.to_bits(), b.t.to_bits(), "{ray:?}: {a:?} vs {b:?}");
                    if a.triangle == b.triangle {
                        assert_eq!(a, *b);
                    } else {
                        assert_ne!(Some(b.triangle), skip);
                        // Equal t on a different triangle: it must really be hit there.
                        let mut also = false;
                        bvh.for_each_hit(ray, skip, |h: Hit| {
                            also |= h.triangle == b.triangle && h.t == b.t;
                            true
                        });
                        assert!(also, "{ray:?}: {b:?} is not a hit");
                    }
                }
                (a, b) => panic!("{ray:?}: single {a:?}, packet {b:?}"),
            }
        }
        // Shadow rays: any hit, with per-ray skips.
        let skips: Vec<Option<u32>> = hits.iter().map(|h| h.map(|h| h.triangle)).collect();
        let mut blocked = vec![false; rays.len()];
        bvh.occluded_packet(rays, &skips, &mut blocked);
        for ((ray, skip), b) in rays.iter().zip(&skips).zip(&blocked) {
            assert_eq!(bvh.occluded(ray, *skip), *b, "{ray:?} skip {skip:?}");
        }
        found
    }

    /// Primary rays of a camera at `eye` looking at `c`, in 4x2 blocks.
    fn camera_rays(eye: Vec3, c: Vec3, n: u32) -> Vec<Ray> {
        let forward = (c - eye).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        let up = right.cross(forward);
        let mut rays = Vec::new();
        for by in 0..n / 2 {
            for bx in 0..n / 4 {
                for k in 0..8 {
                    let (x, y) = (bx * 4 + k % 4, by * 2 + k / 4);
                    let s = (x as f32 + 0.5) / n as f32 * 2.0 - 1.0;
                    let t = (y as f32 + 0.5) / n as f32 * 2.0 - 1.0;
                    let d = forward + (right * s + up * t) * 0.6;
                    rays.push(Ray::new(eye, d, 0.0, f32::INFINITY).unwrap());
                }
            }
        }
        rays
    }

    #[test]
    fn coherent_packets_match_single_rays() {
        for (r, c) in [
            (1.0f32, Vec3::ZERO),
            (1e-4, Vec3::ZERO),
            (1e-4, Vec3::splat(1e-3)),
            (1.0, Vec3::splat(1e5)),
        ] {
            let bvh = SceneBvh::build(&scene(r, c, 0.1));
            for eye in [Vec3::new(0.1, 0.3, 3.0), Vec3::new(-2.0, 2.5, -1.0)] {
                let rays = camera_rays(c + eye * r, c, 48);
                let found = check(&bvh, &rays, None);
                assert!(found > rays.len() / 4, "radius {r}: only {found} hits");
            }
        }
    }

    #[test]
    fn random_and_ragged_packets_match_single_rays() {
        let bvh = SceneBvh::build(&scene(1.0, Vec3::ZERO, 0.2));
        let v = |k: u64| Vec3::new(unit(k), unit(k + 1), unit(k + 2)) * 2.0 - 1.0;
        let mut rays: Vec<Ray> = (0..3001u64)
            .filter_map(|i| {
                let o = v(i * 7) * 3.0;
                let t_min = if i % 5 == 0 {
                    unit(i * 7 + 3) * 2.0
                } else {
                    0.0
                };
                Ray::new(o, v(i * 7 + 4) - o * 0.2, t_min, f32::INFINITY).ok()
            })
            .collect();
        // Axis-parallel directions (zero reciprocal components) and a short t_max.
        for d in [Vec3::X, Vec3::NEG_Y, Vec3::Z, Vec3::new(0.0, 1.0, 1.0)] {
            for i in 0..8 {
                let o = Vec3::new(0.1 * i as f32 - 2.5, 0.05 * i as f32, -2.5) * -d;
                rays.push(Ray::new(o - d * 3.0, d, 0.0, 3.0 + 0.1 * i as f32).unwrap());
            }
        }
        check(&bvh, &rays, None);
        check(&bvh, &rays, Some(5));
        // Grouped by dominant axis, so the packets really share one traversal.
        rays.sort_by_key(|r| {
            let a = r.direction.abs();
            (a.x < a.y) as u8 * 2
                + (a.max_element() == a.z) as u8
                + 4 * (r.direction.max_element() < 0.0) as u8
        });
        check(&bvh, &rays, None);
        check(&bvh, &rays[..13], None);
    }

    /// Rays from inside a closed, perturbed sphere exactly at its vertices and edge midpoints
    /// (where neighbouring triangles are hit at the same t): none escapes in packets either.
    #[test]
    fn rays_through_vertices_and_edges_match_single_rays() {
        for (r, c) in [
            (1.0f32, Vec3::ZERO),
            (1e-4, Vec3::ZERO),
            (1.0, Vec3::splat(1e4)),
        ] {
            let batch = scene(r, c, 0.1);
            let bvh = SceneBvh::build(&batch);
            let origin = c + Vec3::new(0.013, -0.021, 0.007) * r;
            let sphere = &batch.triangles[..batch.triangles.len() - 2];
            let mut targets = Vec::new();
            for t in sphere {
                for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                    targets.push(batch.positions[a as usize]);
                    targets.push(0.5 * (batch.positions[a as usize] + batch.positions[b as usize]));
                }
            }
            let mut rays: Vec<Ray> = targets
                .iter()
                .map(|t| Ray::new(origin, *t - origin, 0.0, f32::INFINITY).unwrap())
                .collect();
            rays.sort_by(|a, b| {
                let key = |r: &Ray| {
                    let d = r.direction;
                    (d.y.atan2(d.x), d.z)
                };
                key(a).partial_cmp(&key(b)).unwrap()
            });
            let found = check(&bvh, &rays, None);
            assert_eq!(found, rays.len(), "radius {r}: a ray escaped");
        }
    }

    /// Every query of `bvh` for `rays`, as bits: closest hits ray by ray (without and with
    /// a skip) and in packets, any hits ray by ray and in packets (skipping the triangle each
    /// ray hits first, as shadow rays leave a surface), and every hit in BVH order.
    fn every_query(bvh: &SceneBvh, rays: &[Ray]) -> Vec<[u32; 5]> {
        let bits = |h: Option<Hit>| match h {
            Some(h) => [
                h.t.to_bits(),
                h.triangle,
                h.barycentric[0].to_bits(),
                h.barycentric[1].to_bits(),
                h.barycentric[2].to_bits(),
            ],
            None => [u32::MAX; 5],
        };
        let flag = |b: bool| [u32::from(b); 5];
        let mut out = Vec::new();
        let mut hits = vec![None; rays.len()];
        bvh.closest_hit_packet(rays, None, &mut hits);
        out.extend(hits.iter().map(|&h| bits(h)));
        let skips: Vec<Option<u32>> = hits.iter().map(|h| h.map(|h| h.triangle)).collect();
        let mut blocked = vec![false; rays.len()];
        bvh.occluded_packet(rays, &skips, &mut blocked);
        out.extend(blocked.iter().map(|&b| flag(b)));
        for (ray, skip) in rays.iter().zip(&skips) {
            out.push(bits(bvh.closest_hit(ray, None)));
            out.push(bits(bvh.closest_hit(ray, *skip)));
            out.push(flag(bvh.occluded(ray, *skip)));
            let mut n = 0;
            let finished = bvh.for_each_hit(ray, None, |h| {
                out.push(bits(Some(h)));
                n += 1;
                n < 4
            });
            out.push(flag(finished));
        }
        out
    }

    /// The AVX2 build of every traversal (packets, single rays, any hit, every hit) gives the
    /// baseline build's hits bit for bit: coherent and random rays, hitting and missing.
    #[test]
    fn avx2_traversal_gives_the_baseline_hits() {
        let Some(avx2) = Isa::avx2() else {
            println!(
                "avx2_traversal_gives_the_baseline_hits: no AVX2 on this CPU, only the baseline"
            );
            assert_eq!(Isa::detect(), Isa::BASELINE);
            return;
        };
        let v = |k: u64| Vec3::new(unit(k), unit(k + 1), unit(k + 2)) * 2.0 - 1.0;
        for (r, c) in [(1.0f32, Vec3::ZERO), (1e-4, Vec3::splat(1e-3))] {
            let mut bvh = SceneBvh::build(&scene(r, c, 0.2));
            let mut rays = camera_rays(c + Vec3::new(0.1, 0.3, 3.0) * r, c, 32);
            rays.extend(camera_rays(c + Vec3::new(-2.0, 2.5, -1.0) * r, c, 16));
            rays.extend((0..2000u64).filter_map(|i| {
                let o = c + v(i * 7) * 3.0 * r;
                let t_min = if i % 5 == 0 { unit(i * 7 + 3) * r } else { 0.0 };
                let t_max = if i % 3 == 0 { 3.0 * r } else { f32::INFINITY };
                Ray::new(o, v(i * 7 + 4) - (o - c) / r * 0.2, t_min, t_max).ok()
            }));
            bvh.set_isa(Isa::BASELINE);
            let baseline = every_query(&bvh, &rays);
            let hits = baseline[..rays.len()].iter().filter(|h| h[0] != u32::MAX);
            let hits = hits.count();
            assert!(
                hits > rays.len() / 4 && hits < rays.len() * 3 / 4,
                "{hits} hits"
            );
            bvh.set_isa(avx2);
            let with_avx2 = every_query(&bvh, &rays);
            assert_eq!(baseline.len(), with_avx2.len(), "radius {r}");
            for (i, (a, b)) in baseline.iter().zip(&with_avx2).enumerate() {
                assert_eq!(a, b, "radius {r}: answer {i}");
            }
        }
    }

    #[test]
    fn empty_scene_and_empty_input() {
        let bvh = SceneBvh::default();
        let rays = [Ray::new(Vec3::ZERO, Vec3::X, 0.0, 1.0).unwrap(); 3];
        let mut hits = [Some(Hit {
            t: 1.0,
            triangle: 0,
            barycentric: [1.0, 0.0, 0.0],
        }); 3];
        bvh.closest_hit_packet(&rays, None, &mut hits);
        assert_eq!(hits, [None; 3]);
        let mut blocked = [true; 3];
        bvh.occluded_packet(&rays, &[None; 3], &mut blocked);
        assert_eq!(blocked, [false; 3]);
        let bvh = SceneBvh::build(&scene(1.0, Vec3::ZERO, 0.0));
        bvh.closest_hit_packet(&[], None, &mut []);
    }
}
