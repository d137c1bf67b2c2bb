//! Culling for the hemicube: a bounding-volume hierarchy over the scene's triangles (built once
//! per solve, shared read-only by the workers) walked once per hemicube against the tangent
//! half-space and the five faces' view volumes, so a hemicube transforms and draws only the
//! triangles that can reach one of its faces (FvDFH 15.2.3's extents, Clark 1976's hierarchy
//! of bounding volumes).
//!
//! The walk is conservative: a node is dropped from a face only when its box lies wholly
//! outside one of the face's clipping planes by a margin larger than the rounding of the
//! per-vertex transform, so every triangle the face's own clipper would keep is kept, and the
//! hemicube shows the same cells as one that tests every triangle.

use glam::Vec3;

/// Triangles per leaf at most.
const LEAF: usize = 4;

/// One node: its box and either its two children (`count == 0`, at `first` and `first + 1`)
/// or its triangles (`order[first..first + count]`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    first: u32,
    count: u32,
}

/// A binary bounding-volume hierarchy over triangles, split at the median of the longest axis
/// of the triangles' centres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Triangle indices, leaf by leaf.
    order: Vec<u32>,
}

impl TriangleBvh {
    /// The hierarchy over `triangles` (indices into `positions`).
    #[must_use]
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Self {
        let bounds: Vec<(Vec3, Vec3)> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize]);
                (a.min(b).min(c), a.max(b).max(c))
            })
            .collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        if order.is_empty() {
            return Self::default();
        }
        let empty = Node {
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            first: 0,
            count: 0,
        };
        let mut nodes = vec![empty];
        let mut stack = vec![(0usize, 0usize, order.len())];
        while let Some((at, start, end)) = stack.pop() {
            let span = &mut order[start..end];
            let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
            let (mut c_lo, mut c_hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
            for &k in span.iter() {
                let (a, b) = bounds[k as usize];
                lo = lo.min(a);
                hi = hi.max(b);
                // Twice the box's centre: only the order along an axis matters.
                c_lo = c_lo.min(a + b);
                c_hi = c_hi.max(a + b);
            }
            if span.len() <= LEAF {
                nodes[at] = Node {
                    lo,
                    hi,
                    first: start as u32,
                    count: span.len() as u32,
                };
                continue;
            }
            let size = c_hi - c_lo;
            let axis = if size.x >= size.y && size.x >= size.z {
                0
            } else if size.y >= size.z {
                1
            } else {
                2
            };
            let centre = |k: &u32| {
                let (a, b) = bounds[*k as usize];
                (a + b)[axis]
            };
            let half = span.len() / 2;
            span.select_nth_unstable_by(half, |x, y| centre(x).total_cmp(&centre(y)));
            let left = nodes.len();
            nodes.push(empty);
            nodes.push(empty);
            nodes[at] = Node {
                lo,
                hi,
                first: left as u32,
                count: 0,
            };
            stack.push((left + 1, start + half, end));
            stack.push((left, start, start + half));
        }
        Self { nodes, order }
    }

    /// Nodes held.
    #[must_use]
    pub fn nodes(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes held.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>() + self.order.len() * 4
    }

    /// The triangles leaf by leaf: [`Self::walk`]'s ranges index it.
    #[must_use]
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// Walks the hierarchy from the root with `state`: `enter(lo, hi, state)` gives a node's
    /// state from its parent's, or `None` to skip the node and everything under it; `leaf`
    /// receives each entered leaf's triangles (a range of [`Self::order`]) with its state.
    pub fn walk<S: Copy>(
        &self,
        state: S,
        mut enter: impl FnMut(Vec3, Vec3, S) -> Option<S>,
        mut leaf: impl FnMut(std::ops::Range<usize>, S),
    ) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = Vec::with_capacity(64);
        stack.push((0u32, state));
        while let Some((at, parent)) = stack.pop() {
            let n = self.nodes[at as usize];
            let Some(s) = enter(n.lo, n.hi, parent) else {
                continue;
            };
            if n.count > 0 {
                leaf(n.first as usize..(n.first + n.count) as usize, s);
            } else {
                stack.push((n.first + 1, s));
                stack.push((n.first, s));
            }
        }
    }
}

/// What a node may still reach: `faces` (bit f for face f of the hemicube's five, in
/// `hemicube::FACES` order) its box is not wholly outside of, and `open` the faces (bits 0-4)
/// and the tangent half-space (bit 5) whose planes it still straddles; a child of a node wholly
/// inside a face or the half-space needs no test against it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reach {
    /// Faces the node may show on.
    pub faces: u8,
    /// Faces (and bit 5, the half-space) still to test.
    pub open: u8,
}

impl Reach {
    /// The root's: every face, every test.
    pub const ALL: Self = Self {
        faces: 0b1_1111,
        open: 0b11_1111,
    };
}

/// The half-space: bit 5 of [`Reach::open`].
const HALF_SPACE: u8 = 1 << 5;

/// A plane `m . (p - centre) >= offset`, as a direction and offset.
type Plane = (Vec3, f32);

/// The five faces' view volumes over one receiving point, in world space: the planes the
/// hemicube's clipper tests per vertex (`w +- x >= 0`, `w +- y >= 0`, `w - z >= 0`, with the
/// face's clip coordinates in the hemicube's local frame).
#[derive(Clone, Copy, Debug)]
pub struct FaceVolumes {
    centre: Vec3,
    frame: [Vec3; 3],
    near: f32,
    /// Cells across the top face.
    resolution: f32,
    faces: [[Plane; 5]; 5],
}

impl FaceVolumes {
    /// The volumes over `centre` in the frame (t, b, n) (n the normal) with the near plane at
    /// `near`, for a hemicube of `resolution` cells across its top face.
    #[must_use]
    pub fn new(centre: Vec3, [t, b, n]: [Vec3; 3], near: f32, resolution: u32) -> Self {
        // Side face with depth axis `a` (signed) and x axis `x` (signed): w = a . d,
        // x' = x . d, y' = 2 n . d - w, z' = near.
        let side = |a: Vec3, x: Vec3| -> [Plane; 5] {
            [
                (a + x, 0.0),
                (a - x, 0.0),
                (n, 0.0),
                (a - n, 0.0),
                (a, near),
            ]
        };
        Self {
            centre,
            frame: [t, b, n],
            near,
            resolution: resolution as f32,
            faces: [
                [
                    (n + t, 0.0),
                    (n - t, 0.0),
                    (n + b, 0.0),
                    (n - b, 0.0),
                    (n, near),
                ],
                side(t, b),
                side(-t, -b),
                side(b, -t),
                side(-b, t),
            ],
        }
    }

    /// The reach of the box `lo..hi` from its parent's, `None` when it can show on no face:
    /// wholly at or below the near plane over the tangent plane (every triangle's three
    /// vertices there, which the hemicube skips), or wholly outside each face it could reach.
    #[must_use]
    pub fn enter(&self, lo: Vec3, hi: Vec3, parent: Reach) -> Option<Reach> {
        if parent.open == 0 {
            return Some(parent);
        }
        // The box relative to the centre: f32 subtraction is monotonic, so it bounds every
        // vertex's own rounded offset.
        let (lo, hi) = (lo - self.centre, hi - self.centre);
        let mid = 0.5 * (lo + hi);
        let half = 0.5 * (hi - lo);
        // Rounding, in units of the largest |d|_1 in the box: the hemicube's transform and
        // plane distances carry at most 3 ulps of it in l.z and 14 in a side face's
        // distances, this evaluation about 10 (twice that for the faces' unnormalised
        // planes); the margins are above their sums, and the half-space's stays below the
        // near plane (1e-5 of the scene) for any box inside the scene.
        let reach_of = (mid.abs() + half).element_sum();
        let half_space_margin = 8.0 * f32::EPSILON * reach_of;
        let margin = 32.0 * f32::EPSILON * reach_of;
        let range = |(m, offset): Plane| {
            let c = m.dot(mid) - offset;
            let r = m.abs().dot(half);
            (c - r, c + r)
        };
        let mut reach = parent;
        if parent.open & HALF_SPACE != 0 {
            let (low, high) = range((self.frame[2], self.near));
            if high < -half_space_margin {
                return None;
            }
            if low > half_space_margin {
                reach.open &= !HALF_SPACE;
            }
        }
        for (f, planes) in self.faces.iter().enumerate() {
            let bit = 1u8 << f;
            if parent.open & bit == 0 {
                continue;
            }
            let mut inside = true;
            for plane in planes {
                let (low, high) = range(*plane);
                if high < -margin {
                    reach.faces &= !bit;
                    inside = false;
                    break;
                }
                inside &= low > margin;
            }
            if inside || reach.faces & bit == 0 {
                reach.open &= !bit;
            }
        }
        // Whatever reaches a face must also cover one of its cells' centres (a cell shows
        // what covers its centre): the box in the hemicube's frame, widened by the margin,
        // projected onto each face it may reach.
        let t = self.frame.map(|a| a.dot(mid));
        let r = self.frame.map(|a| a.abs().dot(half) + margin);
        let mut faces = reach.faces;
        while faces != 0 {
            let f = faces.trailing_zeros() as usize;
            faces &= faces - 1;
            if !self.covers_a_centre(f, t, r) {
                reach.faces &= !(1 << f);
            }
        }
        (reach.faces != 0).then_some(reach)
    }

    /// Whether the box at `t +- r` in the hemicube's frame may cover a cell centre of face
    /// `f` (false only when its projection lies between the centres).
    #[inline]
    fn covers_a_centre(&self, f: usize, t: [f32; 3], r: [f32; 3]) -> bool {
        // The face's clip coordinates x', y', w as intervals (centre, radius).
        let ((x, xr), (y, yr), (w, wr)) = match f {
            0 => ((t[0], r[0]), (t[1], r[1]), (t[2], r[2])),
            _ => {
                // Side faces: (depth axis, sign, x axis, sign) as `hemicube::FACES`.
                let (a, a_sign, xa, x_sign) = [
                    (0, 1.0, 1, 1.0),
                    (0, -1.0, 1, -1.0),
                    (1, 1.0, 0, -1.0),
                    (1, -1.0, 0, 1.0),
                ][f - 1];
                let w = a_sign * t[a];
                (
                    (x_sign * t[xa], r[xa]),
                    (2.0 * t[2] - w, 2.0 * r[2] + r[a]),
                    (w, r[a]),
                )
            }
        };
        // What is drawn lies at w >= near (the clipper's near plane).
        let w0 = (w - wr).max(self.near);
        let w1 = w + wr;
        if w1 < w0 {
            return false;
        }
        // x / w over the box: its extremes at the interval's corners (w > 0).
        let ratio = |lo: f32, hi: f32| (lo / w0).min(lo / w1)..(hi / w0).max(hi / w1);
        let across = self.resolution;
        let down = if f == 0 { across } else { across / 2.0 };
        let sx = ratio(x - xr, x + xr);
        let sy = ratio(y - yr, y + yr);
        // Cell i's centre is at i + 1/2; screen x = (x/w + 1) w_cells / 2, y flipped.
        const SLACK: f32 = 1.0 / 64.0;
        spans_a_centre(
            (sx.start + 1.0) * 0.5 * across,
            (sx.end + 1.0) * 0.5 * across,
            across as u32,
            SLACK,
        ) && spans_a_centre(
            (1.0 - sy.end) * 0.5 * down,
            (1.0 - sy.start) * 0.5 * down,
            down as u32,
            SLACK,
        )
    }
}

/// Whether some cell centre `i + 1/2` (`0 <= i < cells`) lies in `[lo - slack, hi + slack]`
/// (true for NaN: the clipper and setup refuse what it would not draw).
#[inline]
pub(super) fn spans_a_centre(lo: f32, hi: f32, cells: u32, slack: f32) -> bool {
    let (a, b) = (lo - slack - 0.5, hi + slack - 0.5);
    if a.is_nan() || b.is_nan() {
        return true;
    }
    let (a, b) = (a.clamp(-1.0, cells as f32), b.clamp(-1.0, cells as f32));
    // Floors by truncating positive values (no libm call), corrected by one comparison.
    let floor = |x: f32| {
        let f = (x + 2.0) as i32 - 2;
        f - i32::from(f as f32 > x)
    };
    let first = floor(a) + i32::from((floor(a) as f32) < a);
    first.max(0) <= floor(b).min(cells as i32 - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle sits in exactly one leaf, and every node's box holds its triangles.
    #[test]
    fn every_triangle_in_one_leaf_inside_its_boxes() {
        // A deterministic cloud of small triangles.
        let mut seed = 7u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for k in 0..1000u32 {
            let c = Vec3::new(next(), next(), next()) * 10.0;
            for _ in 0..3 {
                positions.push(c + Vec3::new(next(), next(), next()) * 0.3);
            }
            triangles.push([3 * k, 3 * k + 1, 3 * k + 2]);
        }
        let bvh = TriangleBvh::new(&positions, &triangles);
        let mut seen = vec![0u32; triangles.len()];
        let mut leaves = 0;
        bvh.walk(
            (Vec3::NEG_INFINITY, Vec3::INFINITY),
            |lo, hi, (plo, phi): (Vec3, Vec3)| {
                // A child's box lies inside its parent's.
                assert!(lo.cmpge(plo).all() && hi.cmple(phi).all());
                Some((lo, hi))
            },
            |range, (lo, hi)| {
                leaves += 1;
                assert!(range.len() <= LEAF);
                for &k in &bvh.order()[range] {
                    seen[k as usize] += 1;
                    for i in triangles[k as usize] {
                        let p = positions[i as usize];
                        assert!(p.cmpge(lo).all() && p.cmple(hi).all());
                    }
                }
            },
        );
        assert!(seen.iter().all(|&s| s == 1));
        // Median splits: about n / LEAF leaves, at least n / LEAF.
        assert!((250..=512).contains(&leaves), "{leaves} leaves");
        assert_eq!(bvh.nodes(), 2 * leaves - 1);
    }

    /// The centres test against its closed form: centres at i + 1/2.
    #[test]
    fn spans_a_centre_finds_the_half_integers() {
        assert!(spans_a_centre(0.4, 0.6, 4, 0.0));
        assert!(!spans_a_centre(0.6, 1.4, 4, 0.0));
        assert!(spans_a_centre(0.6, 1.4, 4, 0.2));
        assert!(spans_a_centre(1.5, 1.5, 4, 0.0));
        // Outside the face: no cell there.
        assert!(!spans_a_centre(4.0, 9.0, 4, 0.0));
        assert!(!spans_a_centre(-9.0, -0.1, 4, 0.0));
        assert!(spans_a_centre(-9.0, 9.0, 4, 0.0));
        assert!(spans_a_centre(f32::NAN, 1.0, 4, 0.0));
        // Against the direct search, on a grid of quarter-cells.
        for i in -8..40 {
            for j in i..40 {
                let (lo, hi) = (i as f32 * 0.25, j as f32 * 0.25);
                let direct = (0..8).any(|c| (lo..=hi).contains(&(c as f32 + 0.5)));
                assert_eq!(spans_a_centre(lo, hi, 8, 0.0), direct, "{lo}..{hi}");
            }
        }
    }

    /// A box wholly below the tangent plane, or behind the top face's side planes only, is
    /// culled from exactly the faces it cannot reach.
    #[test]
    fn boxes_reach_the_faces_they_overlap() {
        let v = FaceVolumes::new(Vec3::ZERO, [Vec3::X, Vec3::Y, Vec3::Z], 1e-3, 64);
        let small = Vec3::splat(0.05);
        let at = |p: Vec3| v.enter(p - small, p + small, Reach::ALL);
        // Below the tangent plane: nothing.
        assert_eq!(at(Vec3::new(0.0, 0.0, -1.0)), None);
        // Straight up: the top face only, and wholly inside it.
        let up = at(Vec3::new(0.0, 0.0, 1.0)).unwrap();
        assert_eq!(up.faces, 0b1);
        assert_eq!(up.open, 0);
        // Low along +x: the +t side face only (bit 1); along -y the -b side (bit 4).
        assert_eq!(at(Vec3::new(1.0, 0.0, 0.3)).unwrap().faces, 0b10);
        assert_eq!(at(Vec3::new(0.0, -1.0, 0.3)).unwrap().faces, 0b1_0000);
        // On the diagonal between top and +x side: both.
        assert_eq!(at(Vec3::new(1.0, 0.0, 1.0)).unwrap().faces, 0b11);
        // A box between cell centres shows on no cell; one around a centre does. Cell
        // (32, 31) of the top face has its centre at x = y = 1/64 w.
        let tiny = Vec3::splat(0.002);
        let centre = Vec3::new(1.0 / 64.0, 1.0 / 64.0, 1.0);
        let between = Vec3::new(0.0, 0.0, 1.0);
        assert_eq!(v.enter(between - tiny, between + tiny, Reach::ALL), None);
        assert_eq!(
            v.enter(centre - tiny, centre + tiny, Reach::ALL)
                .unwrap()
                .faces,
            0b1
        );
    }
}
