//! Triangle setup: fixed-point edge functions with the top-left fill rule (Pineda 1988), so
//! triangles sharing an edge cover every sample on it exactly once, and barycentric weights.

use super::viewport::ScreenVertex;

/// Sub-pixel precision of vertex positions: 1/4096 pixel. With images up to 16384 px the edge
/// functions stay below 2^55, well inside i64.
pub const SUBPIXEL_BITS: u32 = 12;
/// Vertices farther than this outside the image (pixels) are refused; clipping keeps real
/// vertices inside, so only corrupt input gets here.
const MAX_COORDINATE: f32 = 65536.0;
const ONE: f32 = (1u32 << SUBPIXEL_BITS) as f32;

/// Edge functions of a triangle, oriented so the interior is positive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeSetup {
    /// Per edge i (opposite vertex i): `E_i(p) = a_i px + b_i py + c_i`, fixed point.
    pub a: [i64; 3],
    /// See `a`.
    pub b: [i64; 3],
    /// See `a`.
    pub c: [i64; 3],
    /// Bias: 0 for top-left edges (E = 0 is inside), -1 otherwise.
    pub bias: [i64; 3],
    /// Twice the signed area in fixed point (> 0).
    pub area2: i64,
    /// 1 / area2.
    pub inv_area2: f64,
    /// The vertices were reordered (screen winding was clockwise in the image): the triangle
    /// faces away from the eye in screen space.
    pub flipped: bool,
    /// Pixel bounding box, inclusive min, exclusive max.
    pub bbox: [i32; 4],
    /// The pixels of `bbox` whose centres lie inside the triangle's bounding box, likewise:
    /// at one sample per pixel (at the centre) the only ones it can cover. Often empty
    /// (min >= max) for a triangle smaller than a pixel.
    pub centres: [i32; 4],
    /// Vertex order used (a permutation of 0, 1, 2).
    pub order: [usize; 3],
}

/// Snaps to the sub-pixel grid.
#[inline]
fn snap(v: f32) -> i64 {
    // Round to nearest by the f64 magic-number trick: exact for |x| < 2^51 (callers bound |v|),
    // branch-free, no libm call. Any fixed function of the float keeps shared vertices shared,
    // which is all watertightness needs.
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
    let x = v as f64 * ONE as f64 + MAGIC;
    x.to_bits() as i64 - MAGIC.to_bits() as i64
}

/// The corners on the sub-pixel grid and twice the signed area (> 0 clockwise in the image,
/// y down); `None` for a corner out of range or NaN, or no area.
#[inline]
fn snap_corners(v: [&ScreenVertex; 3]) -> Option<([(i64, i64); 3], i64)> {
    // NaN fails the comparison too.
    if !v
        .iter()
        .all(|s| s.x.abs() <= MAX_COORDINATE && s.y.abs() <= MAX_COORDINATE)
    {
        return None;
    }
    // Spelled out, not `array::map`: its `try_map` was left out of line in callers' builds
    // (the hemicube's fill paid a call and copies per triangle).
    let p = [
        (snap(v[0].x), snap(v[0].y)),
        (snap(v[1].x), snap(v[1].y)),
        (snap(v[2].x), snap(v[2].y)),
    ];
    let area2 = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[1].1 - p[0].1) * (p[2].0 - p[0].0);
    (area2 != 0).then_some((p, area2))
}

/// [`EdgeSetup::bbox`] and [`EdgeSetup::centres`] of the snapped corners `p`, clipped to the
/// image; `None` if the box misses the image.
#[inline]
fn pixel_boxes(p: &[(i64, i64); 3], width: u32, height: u32) -> Option<([i32; 4], [i32; 4])> {
    let min_x = p[0].0.min(p[1].0).min(p[2].0);
    let max_x = p[0].0.max(p[1].0).max(p[2].0);
    let min_y = p[0].1.min(p[1].1).min(p[2].1);
    let max_y = p[0].1.max(p[1].1).max(p[2].1);
    let (w, h) = (width as i32, height as i32);
    let to_px = |f: i64| (f >> SUBPIXEL_BITS) as i32;
    let bbox = [
        to_px(min_x).clamp(0, w),
        to_px(min_y).clamp(0, h),
        (to_px(max_x) + 1).clamp(0, w),
        (to_px(max_y) + 1).clamp(0, h),
    ];
    if bbox[0] >= bbox[2] || bbox[1] >= bbox[3] {
        return None;
    }
    // Pixel x has its centre at x + 1/2: the first at or after the least corner, the last at
    // or before the greatest (shifts floor, also below zero).
    let half = 1i64 << (SUBPIXEL_BITS - 1);
    let first = |f: i64| to_px(f - half + (1 << SUBPIXEL_BITS) - 1);
    let centres = [
        first(min_x).max(bbox[0]),
        first(min_y).max(bbox[1]),
        (to_px(max_x - half) + 1).min(bbox[2]),
        (to_px(max_y - half) + 1).min(bbox[3]),
    ];
    Some((bbox, centres))
}

impl EdgeSetup {
    /// Sets up the triangle; `None` if it covers no area (degenerate or sliver below the grid).
    #[must_use]
    // Always: LLVM's cost model has declined it in the hemicube's fill when the pipelines
    // crate grew (27% more instructions per form-factor row, callgrind).
    #[inline(always)]
    pub fn new(v: [&ScreenVertex; 3], width: u32, height: u32) -> Option<Self> {
        let (mut p, mut area2) = snap_corners(v)?;
        let (bbox, centres) = pixel_boxes(&p, width, height)?;
        let mut order = [0, 1, 2];
        let flipped = area2 < 0;
        if flipped {
            p.swap(1, 2);
            order.swap(1, 2);
            area2 = -area2;
        }
        let mut a = [0; 3];
        let mut b = [0; 3];
        let mut c = [0; 3];
        let mut bias = [0; 3];
        for i in 0..3 {
            let (s, e) = (p[(i + 1) % 3], p[(i + 2) % 3]);
            // E(p) = (e.x - s.x)(p.y - s.y) - (e.y - s.y)(p.x - s.x), positive on the interior.
            a[i] = s.1 - e.1;
            b[i] = e.0 - s.0;
            c[i] = -(a[i] * s.0 + b[i] * s.1);
            let top_left = a[i] > 0 || (a[i] == 0 && b[i] > 0);
            bias[i] = if top_left { 0 } else { -1 };
        }
        Some(Self {
            a,
            b,
            c,
            bias,
            area2,
            inv_area2: 1.0 / area2 as f64,
            flipped,
            bbox,
            centres,
            order,
        })
    }

    /// [`Self::bbox`] and [`Self::centres`] of the triangle `new` would set up, `None` where it
    /// would give none: the screen extent alone, several times cheaper, for binning.
    #[must_use]
    #[inline]
    pub fn boxes(v: [&ScreenVertex; 3], width: u32, height: u32) -> Option<([i32; 4], [i32; 4])> {
        let (p, _) = snap_corners(v)?;
        pixel_boxes(&p, width, height)
    }

    /// [`Self::boxes`] and the sign of the snapped corners' area (true: clockwise in the
    /// image, y down), the orientation [`Self::new`] sets up from.
    #[must_use]
    #[inline]
    pub fn oriented_boxes(
        v: [&ScreenVertex; 3],
        width: u32,
        height: u32,
    ) -> Option<(bool, [i32; 4], [i32; 4])> {
        let (p, area2) = snap_corners(v)?;
        let (bbox, centres) = pixel_boxes(&p, width, height)?;
        Some((area2 > 0, bbox, centres))
    }

    /// The three edge values at fixed-point sample position `(px, py)`; the sample is covered
    /// when all are >= 0 (bias included).
    #[must_use]
    #[inline]
    pub fn edges(&self, px: i64, py: i64) -> [i64; 3] {
        let e = |i: usize| self.a[i] * px + self.b[i] * py + self.c[i] + self.bias[i];
        [e(0), e(1), e(2)]
    }

    /// Edge `i`'s value at fixed-point `(px, py)` (bias included), as in [`Self::edges`].
    #[must_use]
    #[inline]
    pub fn edges_one(&self, i: usize, px: i64, py: i64) -> i64 {
        self.a[i] * px + self.b[i] * py + self.c[i] + self.bias[i]
    }

    /// The screen-space plane through per-vertex values `z` (original order), relative to the
    /// fixed-point point `origin`: `z(p) = z_o + zx (p.x - origin.x) + zy (p.y - origin.y)`,
    /// p in fixed point. Depth, 1/w and attribute/w are all such planes.
    #[must_use]
    #[inline]
    pub fn plane(&self, z: [f32; 3], origin: (i64, i64)) -> (f32, f32, f32) {
        self.basis(origin).plane(z)
    }

    /// The barycentric weights' planes relative to `origin`, for [`PlaneBasis::plane`]: set
    /// up once, then each plane through per-vertex values costs nine products.
    #[must_use]
    #[inline]
    pub fn basis(&self, origin: (i64, i64)) -> PlaneBasis {
        let inv = self.inv_area2;
        // Edge i's function over twice the area is the weight of the vertex opposite it.
        let weight = |i: usize| {
            let at_origin = self.a[i] * origin.0 + self.b[i] * origin.1 + self.c[i];
            [
                at_origin as f64 * inv,
                self.a[i] as f64 * inv,
                self.b[i] as f64 * inv,
            ]
        };
        PlaneBasis {
            weights: [weight(0), weight(1), weight(2)],
            order: self.order,
        }
    }

    /// Barycentric weights (in original vertex order) at a fixed-point sample.
    #[must_use]
    #[inline]
    pub fn barycentric(&self, px: i64, py: i64) -> [f32; 3] {
        let inv = self.inv_area2;
        let e = |i: usize| (self.a[i] * px + self.b[i] * py + self.c[i]) as f64 * inv;
        let (l0, l1) = (e(0), e(1));
        let mut l = [0.0f32; 3];
        l[self.order[0]] = l0 as f32;
        l[self.order[1]] = l1 as f32;
        // The third from the other two, so the weights sum to 1 exactly.
        l[self.order[2]] = (1.0 - l0 - l1) as f32;
        l
    }
}

/// A triangle's barycentric weights as screen-space planes (value at an origin, then per
/// fixed-point unit in x and y), in f64: from [`EdgeSetup::basis`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneBasis {
    /// Per edge i, the plane of the weight of vertex `order[i]`.
    weights: [[f64; 3]; 3],
    order: [usize; 3],
}

impl PlaneBasis {
    /// The plane through per-vertex values `z` (original order), as [`EdgeSetup::plane`].
    #[must_use]
    #[inline]
    pub fn plane(&self, z: [f32; 3]) -> (f32, f32, f32) {
        let (mut zo, mut zx, mut zy) = (0.0f64, 0.0f64, 0.0f64);
        for (w, &v) in self.weights.iter().zip(&self.order) {
            let zi = z[v] as f64;
            zo += zi * w[0];
            zx += zi * w[1];
            zy += zi * w[2];
        }
        (zo as f32, zx as f32, zy as f32)
    }
}

/// Fixed-point coordinate of a sample at pixel `x` plus offset `dx` in [0, 1).
#[must_use]
#[inline]
pub fn sample_fixed(x: u32, dx: f32) -> i64 {
    ((x as i64) << SUBPIXEL_BITS) + (dx * ONE) as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sv(x: f32, y: f32) -> ScreenVertex {
        ScreenVertex {
            x,
            y,
            z: 0.5,
            inv_w: 1.0,
            view_depth: 1.0,
        }
    }

    #[test]
    fn shared_edge_samples_are_covered_once() {
        // A square split along its diagonal, with samples exactly on the diagonal and edges.
        let (a, b, c, d) = (sv(0.5, 0.5), sv(4.5, 0.5), sv(4.5, 4.5), sv(0.5, 4.5));
        let t1 = EdgeSetup::new([&a, &b, &c], 8, 8).unwrap();
        let t2 = EdgeSetup::new([&a, &c, &d], 8, 8).unwrap();
        for y in 0..8u32 {
            for x in 0..8u32 {
                let (px, py) = (sample_fixed(x, 0.5), sample_fixed(y, 0.5));
                let hit1 = t1.edges(px, py).iter().all(|e| *e >= 0);
                let hit2 = t2.edges(px, py).iter().all(|e| *e >= 0);
                assert!(!(hit1 && hit2), "pixel {x},{y} drawn twice");
            }
        }
    }

    #[test]
    fn barycentrics_sum_to_one_in_either_winding() {
        let (a, b, c) = (sv(0.0, 0.0), sv(4.0, 0.0), sv(0.0, 4.0));
        for tri in [[&a, &b, &c], [&a, &c, &b]] {
            let s = EdgeSetup::new(tri, 8, 8).unwrap();
            let l = s.barycentric(sample_fixed(1, 0.0), sample_fixed(1, 0.0));
            assert!((l.iter().sum::<f32>() - 1.0).abs() < 1e-6);
            // Original order is kept: the weight of vertex `a` is 1 - 1/4 - 1/4.
            assert!((l[0] - 0.5).abs() < 1e-6, "{l:?}");
        }
    }

    /// Every pixel centre a triangle covers lies in its `centres` box, which `boxes`
    /// gives too; small triangles between centres get an empty one.
    #[test]
    fn centres_box_holds_every_covered_centre() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let (w, h) = (12u32, 10u32);
        let mut empty = 0;
        for n in 0..4000 {
            // Sizes from a tenth of a pixel to several pixels, some off the image's edges.
            let size = if n % 2 == 0 {
                0.1 + next()
            } else {
                6.0 * next()
            };
            let (cx, cy) = (next() * 14.0 - 1.0, next() * 12.0 - 1.0);
            let v = [0, 1, 2].map(|_| sv(cx + size * next(), cy + size * next()));
            let Some(s) = EdgeSetup::new([&v[0], &v[1], &v[2]], w, h) else {
                assert_eq!(EdgeSetup::boxes([&v[0], &v[1], &v[2]], w, h), None);
                continue;
            };
            let boxed =
                |b: [i32; 4], x: i32, y: i32| b[0] <= x && x < b[2] && b[1] <= y && y < b[3];
            for y in 0..h as i32 {
                for x in 0..w as i32 {
                    let (px, py) = (sample_fixed(x as u32, 0.5), sample_fixed(y as u32, 0.5));
                    if s.edges(px, py).iter().all(|e| *e >= 0) {
                        assert!(boxed(s.centres, x, y), "{v:?}: centre {x},{y} outside");
                    }
                }
            }
            assert!(
                boxed(s.bbox, s.centres[0], s.centres[1])
                    || s.centres[0] >= s.centres[2]
                    || s.centres[1] >= s.centres[3]
            );
            let boxes = EdgeSetup::boxes([&v[0], &v[1], &v[2]], w, h);
            assert_eq!(boxes, Some((s.bbox, s.centres)));
            empty += usize::from(s.centres[0] >= s.centres[2] || s.centres[1] >= s.centres[3]);
        }
        assert!(
            empty > 200,
            "some small triangles miss every centre ({empty})"
        );
    }

    /// Corners exactly on pixel centres, and just off them: the least and greatest centres
    /// are kept (the snapped box is closed), at the image's edge too.
    #[test]
    fn centres_box_keeps_centres_on_its_edges() {
        for (shift, expect) in [
            (0.0, [0, 0, 3, 3]),
            (-1.0, [0, 0, 2, 2]),
            (-0.25, [0, 0, 2, 2]),
            (0.25, [1, 1, 3, 3]),
            (1.0, [1, 1, 4, 4]),
        ] {
            let c = |x: f32, y: f32| sv(x + shift, y + shift);
            let v = [c(0.5, 0.5), c(2.5, 0.5), c(0.5, 2.5)];
            let s = EdgeSetup::new([&v[0], &v[1], &v[2]], 8, 8).expect("a triangle");
            assert_eq!(s.centres, expect, "shifted by {shift}");
            if shift == 0.0 {
                // The corner on pixel (0, 0)'s centre covers it (top-left rule).
                let (px, py) = (sample_fixed(0, 0.5), sample_fixed(0, 0.5));
                assert!(s.edges(px, py).iter().all(|e| *e >= 0));
            }
        }
    }

    #[test]
    fn degenerate_triangles_are_dropped() {
        let (a, b) = (sv(0.0, 0.0), sv(4.0, 4.0));
        assert!(EdgeSetup::new([&a, &b, &sv(2.0, 2.0)], 8, 8).is_none());
        assert!(EdgeSetup::new([&a, &a, &a], 8, 8).is_none());
    }
}
