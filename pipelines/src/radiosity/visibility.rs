//! Visibility between two points for the ray-cast form factors and the punctual lights' shadows:
//! the visibility term H_ij of FvDFH 16.13.2 (eq. 16.63).
//!
//! The form-factor code asks only "is the segment from a to b unoccluded?", through a closure,
//! so any acceleration structure can answer. This file holds the pipeline's own answer, a
//! median-split bounding volume hierarchy over the meshed triangles with a Moller-Trumbore
//! segment test: the scene BVH of `foley_engine::accel` (the ray tracer's) does not exist yet.

use glam::Vec3;

/// Triangles per leaf.
const LEAF: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: first triangle; inner: the left child (the right one follows it).
    start: u32,
    /// Triangles in a leaf, 0 for an inner node.
    count: u32,
}

/// A bounding volume hierarchy answering segment occlusion queries.
#[derive(Clone, Debug, Default)]
pub struct SegmentBvh {
    nodes: Vec<Node>,
    /// Triangle corners, in leaf order.
    triangles: Vec<[Vec3; 3]>,
}

impl SegmentBvh {
    /// Builds the hierarchy over `triangles` (corner indices into `positions`).
    #[must_use]
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Self {
        let tris: Vec<[Vec3; 3]> = triangles
            .iter()
            .map(|t| t.map(|i| positions[i as usize]))
            .collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let centroids: Vec<Vec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut bvh = Self::default();
        if !tris.is_empty() {
            bvh.nodes.push(Node {
                lo: Vec3::ZERO,
                hi: Vec3::ZERO,
                start: 0,
                count: 0,
            });
            bvh.build(0, &mut order, 0, &tris, &centroids);
        }
        bvh.triangles = order.iter().map(|&i| tris[i as usize]).collect();
        bvh
    }

    fn build(
        &mut self,
        node: usize,
        order: &mut [u32],
        offset: u32,
        tris: &[[Vec3; 3]],
        centroids: &[Vec3],
    ) {
        let (lo, hi) = order
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
                let t = &tris[i as usize];
                (
                    lo.min(t[0]).min(t[1]).min(t[2]),
                    hi.max(t[0]).max(t[1]).max(t[2]),
                )
            });
        self.nodes[node].lo = lo;
        self.nodes[node].hi = hi;
        if order.len() <= LEAF {
            self.nodes[node].start = offset;
            self.nodes[node].count = order.len() as u32;
            return;
        }
        // Split at the median centroid along the widest axis of the centroids.
        let (clo, chi) = order
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &i| {
                (lo.min(centroids[i as usize]), hi.max(centroids[i as usize]))
            });
        let extent = chi - clo;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| {
            centroids[a as usize][axis]
                .total_cmp(&centroids[b as usize][axis])
                .then(a.cmp(&b))
        });
        let left = self.nodes.len();
        let blank = Node {
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            start: 0,
            count: 0,
        };
        self.nodes.push(blank);
        self.nodes.push(blank);
        self.nodes[node].start = left as u32;
        self.nodes[node].count = 0;
        let (a, b) = order.split_at_mut(mid);
        self.build(left, a, offset, tris, centroids);
        self.build(left + 1, b, offset + mid as u32, tris, centroids);
    }

    /// Whether the open segment from `a` to `b` (its last and first millionth excluded, so
    /// surfaces at its ends do not count) crosses no triangle.
    #[must_use]
    pub fn unoccluded(&self, a: Vec3, b: Vec3) -> bool {
        if self.nodes.is_empty() {
            return true;
        }
        let d = b - a;
        let inv = d.recip();
        let (t_min, t_max) = (1e-6f32, 1.0 - 1e-6);
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            // Slab test; min/max drop the NaN of 0 * inf.
            let t0 = (node.lo - a) * inv;
            let t1 = (node.hi - a) * inv;
            let near = t0.min(t1).max_element().max(t_min);
            let far = t0.max(t1).min_element().min(t_max);
            if near > far {
                continue;
            }
            if node.count == 0 {
                if top + 2 > stack.len() {
                    // Deeper than any median split of 2^64 triangles: cannot happen.
                    return true;
                }
                stack[top] = node.start;
                stack[top + 1] = node.start + 1;
                top += 2;
                continue;
            }
            for tri in &self.triangles[node.start as usize..(node.start + node.count) as usize] {
                if segment_hits(a, d, tri, t_min, t_max) {
                    return false;
                }
            }
        }
        true
    }
}

/// Moller-Trumbore: does `a + t d`, t in (t_min, t_max), cross the triangle (either side)?
#[inline]
fn segment_hits(a: Vec3, d: Vec3, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> bool {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-20 {
        return false;
    }
    let inv = 1.0 / det;
    let s = a - tri[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let t = e2.dot(q) * inv;
    t > t_min && t < t_max
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_by_a_wall_and_clear_around_it() {
        // A grid of small squares in the plane z = 0 over [0, 4]^2.
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for j in 0..8 {
            for i in 0..8 {
                let base = positions.len() as u32;
                let (x, y) = (i as f32 * 0.5, j as f32 * 0.5);
                positions.extend([
                    Vec3::new(x, y, 0.0),
                    Vec3::new(x + 0.5, y, 0.0),
                    Vec3::new(x + 0.5, y + 0.5, 0.0),
                    Vec3::new(x, y + 0.5, 0.0),
                ]);
                triangles.push([base, base + 1, base + 2]);
                triangles.push([base, base + 2, base + 3]);
            }
        }
        let bvh = SegmentBvh::new(&positions, &triangles);
        for k in 0..50 {
            let x = 0.1 + 3.8 * (k as f32 / 49.0);
            let y = 3.9 - 3.8 * (k as f32 / 49.0);
            assert!(!bvh.unoccluded(Vec3::new(x, y, 1.0), Vec3::new(y, x, -1.0)));
            assert!(bvh.unoccluded(Vec3::new(x, y, 1.0), Vec3::new(y, x, 0.5)));
            assert!(bvh.unoccluded(Vec3::new(5.0, y, 1.0), Vec3::new(5.0, x, -1.0)));
        }
        assert!(SegmentBvh::new(&[], &[]).unoccluded(Vec3::ZERO, Vec3::ONE));
    }
}
