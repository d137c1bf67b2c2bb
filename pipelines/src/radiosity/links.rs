//! The links of hierarchical radiosity (Hanrahan, Salzman and Aupperle 1991): which pieces of
//! the [`ElementHierarchy`] exchange light directly, each with its form factor.
//!
//! Every pair of polygons facing each other is refined: while the unoccluded form factor's
//! upper estimate `A cos_p cos_q / (pi d^2 + A)` (A the larger area, the cosines bounded over
//! the pieces' spheres) exceeds `epsilon`, the larger piece is split (HSA91's `Refine`), down
//! to the elements. A link's form factor is the mean over a few receiving points of the
//! analytic point-to-polygon factor to the source's outline (a disk approximation for a
//! triangle's interior group), times the visibility of a ray to a point on the source, the
//! points jittered deterministically from the pair. A link the rays find partly hidden is
//! refined further while its estimate exceeds `epsilon / 8`, so shadows get finer links.
//! Memory is linear in the links (12 bytes each): no matrix.

use std::f32::consts::PI;

use glam::Vec3;
use rayon::prelude::*;

use super::form_factor::point_to_polygon;
use super::hierarchy::{ElementHierarchy, Node};
use super::meshing::PatchMesh;
use super::ray_cast::{point_on, unit_sample};

/// A partly hidden link is refined while its estimate exceeds `epsilon` times this.
const PARTLY_HIDDEN: f32 = 0.125;

/// Receiver `receiver` gathers `form_factor` times the radiosity of `source` (node indices).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// The gathering node.
    pub receiver: u32,
    /// The shooting node.
    pub source: u32,
    /// `F_receiver,source` with visibility, in [0, 1].
    pub form_factor: f32,
}

/// How links are made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkSettings {
    /// The refinement oracle's form-factor threshold, (0, 1).
    pub epsilon: f32,
    /// Receiving points and visibility rays per link, 1..=64.
    pub rays: u32,
    /// Ray ends are lifted off their surfaces by this many metres.
    pub offset: f32,
}

/// All links, grouped by receiver.
#[derive(Clone, Debug, Default)]
pub struct Links {
    /// Sorted by receiver (stable: the refinement's order within one).
    pub links: Vec<Link>,
    /// `(receiver, start, end)`: the receiver's links are `links[start..end]`.
    pub groups: Vec<(u32, u32, u32)>,
    /// Visibility rays cast while refining.
    pub rays: u64,
}

impl Links {
    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.links.len() * std::mem::size_of::<Link>() + self.groups.len() * 12
    }
}

/// Whether some of `node` lies strictly in front of the plane through `point` with `normal`
/// (its outline's corners when it has one, else its sphere).
fn in_front(node: &Node, point: Vec3, normal: Vec3, slack: f32) -> bool {
    if node.corner_count > 0 {
        node.corners[..usize::from(node.corner_count)]
            .iter()
            .any(|c| (*c - point).dot(normal) > slack)
    } else {
        (node.centre - point).dot(normal) + node.radius > slack
    }
}

/// The oracle: an upper estimate of the unoccluded form factor between `p` and `q` with the
/// larger area, infinite when their spheres overlap (they must be split).
fn estimate(p: &Node, q: &Node) -> f32 {
    let d = q.centre - p.centre;
    let dist = d.length();
    if dist <= p.radius + q.radius {
        return f32::INFINITY;
    }
    let cp = ((d.dot(p.normal) + q.radius) / dist).clamp(0.0, 1.0);
    let cq = ((-d.dot(q.normal) + p.radius) / dist).clamp(0.0, 1.0);
    let a = p.area.max(q.area);
    a * cp * cq / (PI * dist * dist + a)
}

/// SplitMix64: the deterministic jitter of a pair's points.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Three numbers in [0, 1) from a hash.
#[inline]
fn unit3(h: u64) -> [f32; 3] {
    let f = |s: u32| ((h >> s) & 0x1F_FFFF) as f32 / (1u64 << 21) as f32;
    [f(0), f(21), f(42)]
}

struct Refiner<'a, V> {
    h: &'a ElementHierarchy,
    mesh: &'a PatchMesh,
    s: LinkSettings,
    /// Per node, the brightness that scales the oracle (B·F refinement), or none (F alone).
    weight: Option<&'a [f32]>,
    visible: &'a V,
}

impl<V: Fn(Vec3, Vec3) -> bool + Sync> Refiner<'_, V> {
    /// Point `k` of `n` on the element of leaf `node`, as the ray-cast matrix places it.
    fn element_point(&self, node: &Node, k: u32, n: u32) -> Vec3 {
        if n == 1 {
            return node.centre;
        }
        let tri = node.corner_count == 3;
        point_on(&node.corners, tri, unit_sample(k, n))
    }

    /// The link's form factor, with the rays that found the source hidden and the rays cast.
    fn form_factor(&self, pi: u32, qi: u32, rays: &mut u64) -> (f32, u32, u32) {
        let (p, q) = (&self.h.nodes[pi as usize], &self.h.nodes[qi as usize]);
        let n = self.s.rays;
        // The receiving points depend on the receiver only: its links then sum, point by
        // point, to the share of the hemisphere their sources cover (1 in a closed room).
        let seed = mix((u64::from(pi) << 32) | u64::from(qi));
        let own = mix(u64::from(pi));
        let shift = (seed % u64::from(n)) as u32;
        let (mut sum, mut hidden, mut tried) = (0.0f32, 0, 0);
        for k in 0..n {
            let [a, b, c] = unit3(mix(own ^ u64::from(k)));
            let [d, e, f] = unit3(mix(seed.rotate_left(17) ^ u64::from(k)));
            // An element receives and sends at the ray-cast matrix's points (a shifted
            // Hammersley set, its centre for one ray; `ray_cast`), so leaf-to-leaf links hold
            // the values the dense matrix would; a larger node's are stratified by area.
            let x = match p.is_leaf() {
                true => self.element_point(p, k, n),
                false => self.h.point(self.mesh, p, (k as f32 + a) / n as f32, b, c),
            };
            let y = match (q.is_leaf(), p.is_leaf()) {
                (true, true) => {
                    let receiver = self.h.order[p.first as usize];
                    self.element_point(q, (k + receiver) % n, n)
                }
                (true, false) => self.element_point(q, (k + shift) % n, n),
                _ => self.h.point(
                    self.mesh,
                    q,
                    (((k + shift) % n) as f32 + d) / n as f32,
                    e,
                    f,
                ),
            };
            // One-sided sources: the receiving point must be in front of the source.
            if (x - q.centre).dot(q.normal) <= 0.0 {
                continue;
            }
            let factor = if q.corner_count > 0 {
                point_to_polygon(x, p.normal, &q.corners[..usize::from(q.corner_count)])
            } else {
                let dir = y - x;
                let r2 = dir.length_squared();
                let r = r2.sqrt();
                let (cx, cy) = (dir.dot(p.normal) / r, -dir.dot(q.normal) / r);
                if cx > 0.0 && cy > 0.0 {
                    q.area * cx * cy / (PI * r2 + q.area / n as f32)
                } else {
                    0.0
                }
            };
            // (NaN from a degenerate point counts as nothing.)
            if factor.is_nan() || factor <= 0.0 {
                continue;
            }
            tried += 1;
            *rays += 1;
            let offset = self.s.offset;
            if (self.visible)(x + p.normal * offset, y + q.normal * offset) {
                sum += factor;
            } else {
                hidden += 1;
            }
        }
        ((sum / n as f32).clamp(0.0, 1.0), hidden, tried)
    }

    /// HSA91's `Refine(p, q)`: link `p` (gathering) to `q`, or split the larger and recurse.
    fn refine(&self, pi: u32, qi: u32, out: &mut Vec<Link>, rays: &mut u64) {
        let (p, q) = (&self.h.nodes[pi as usize], &self.h.nodes[qi as usize]);
        let slack = 1e-5 * p.radius.max(q.radius);
        if !in_front(q, p.centre, p.normal, slack) || !in_front(p, q.centre, q.normal, slack) {
            return;
        }
        let f_est = estimate(p, q) * self.weight.map_or(1.0, |w| w[qi as usize]);
        let leaves = p.is_leaf() && q.is_leaf();
        if leaves || f_est <= self.s.epsilon {
            let (f, hidden, tried) = self.form_factor(pi, qi, rays);
            let partly = hidden > 0 && hidden < tried;
            if leaves || !partly || f_est <= self.s.epsilon * PARTLY_HIDDEN {
                if f > 0.0 {
                    out.push(Link {
                        receiver: pi,
                        source: qi,
                        form_factor: f,
                    });
                }
                return;
            }
        }
        if q.is_leaf() || (!p.is_leaf() && p.area >= q.area) {
            for c in p.child_range() {
                self.refine(c as u32, qi, out, rays);
            }
        } else {
            for c in q.child_range() {
                self.refine(pi, c as u32, out, rays);
            }
        }
    }
}

/// The links of `hierarchy` over `mesh`, every pair of polygons refined (receivers in
/// parallel, the same links for any thread count). With `weight` (per node, its radiosity over
/// the scene's mean), the oracle is HSA91's B·F: the estimate times the source's weight, so
/// links from bright sources (the emitters) are refined further and from dark ones less.
/// `visible(a, b)` says whether the segment is clear.
#[must_use]
pub fn refine_links<V>(
    hierarchy: &ElementHierarchy,
    mesh: &PatchMesh,
    settings: LinkSettings,
    weight: Option<&[f32]>,
    visible: &V,
) -> Links
where
    V: Fn(Vec3, Vec3) -> bool + Sync,
{
    let refiner = Refiner {
        h: hierarchy,
        mesh,
        s: LinkSettings {
            rays: settings.rays.clamp(1, 64),
            ..settings
        },
        weight,
        visible,
    };
    // Pairs of roots, not roots alone, are the parallel tasks (a parallel loop over sources
    // inside one over receivers): one big wall's links are a large share of the work, and a
    // task per root left a core idle for much of the refinement. No table of all pairs is
    // kept (a mesh of 10^4 polygons has 10^8).
    let roots = &hierarchy.roots;
    let polygon = |n: u32| hierarchy.nodes[n as usize].polygon;
    let per_root: Vec<(Vec<Link>, u64)> = roots
        .par_iter()
        .map(|&p| {
            let per_source: Vec<(Vec<Link>, u64)> = roots
                .par_iter()
                .filter(|&&q| polygon(q) != polygon(p))
                .map(|&q| {
                    let (mut out, mut rays) = (Vec::new(), 0u64);
                    refiner.refine(p, q, &mut out, &mut rays);
                    (out, rays)
                })
                .filter(|(out, rays)| !out.is_empty() || *rays > 0)
                .collect();
            let rays = per_source.iter().map(|(_, r)| r).sum();
            (per_source.into_iter().flat_map(|(l, _)| l).collect(), rays)
        })
        .collect();
    let rays = per_root.iter().map(|(_, r)| r).sum();
    // In root order, so each receiver's links keep the order a serial refinement gives.
    let mut links: Vec<Link> = per_root.into_iter().flat_map(|(l, _)| l).collect();
    links.par_sort_by_key(|l| l.receiver);
    let mut groups = Vec::new();
    let mut start = 0usize;
    for k in 1..=links.len() {
        if k == links.len() || links[k].receiver != links[start].receiver {
            groups.push((links[start].receiver, start as u32, k as u32));
            start = k;
        }
    }
    Links {
        links,
        groups,
        rays,
    }
}
