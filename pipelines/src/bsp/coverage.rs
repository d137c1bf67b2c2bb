//! The screen's coverage by the opaque polygons met so far in a front-to-back traversal of the
//! BSP tree (Gordon and Chen 1991, "Front-to-back display of BSP trees"): a bit per pixel, set
//! only where every sample of the pixel is certainly inside one such polygon. A polygon or a
//! subtree whose screen rectangle is wholly covered is hidden: everything painted after it in
//! back-to-front order paints over it, so the painter may leave it out. Painting still runs
//! back to front over the polygons left; no depth is stored or compared.

use glam::{Vec2, Vec4};

/// Distance inside a polygon's edges a sample must be to count as covered, pixels. It absorbs
/// the rasterizer's snapping (1/8192 px), clipping at the image sides and f32 rounding.
pub const MARGIN: f32 = 1.0 / 64.0;

/// A bit per pixel: all its samples covered by an opaque polygon already listed.
#[derive(Clone, Debug)]
pub struct CoverageMask {
    width: u32,
    height: u32,
    words: usize,
    bits: Vec<u64>,
    /// Where a pixel's samples may lie, as offsets from its corner: (0.5, 0.5) for the centre
    /// alone (1 spp), (0, 1) for anywhere in it (jittered samples).
    samples: (f32, f32),
}

impl CoverageMask {
    /// An empty mask of `width` x `height` pixels whose pixels hold `spp` samples.
    #[must_use]
    pub fn new(width: u32, height: u32, spp: u32) -> Self {
        let words = width.div_ceil(64) as usize;
        Self {
            width,
            height,
            words,
            bits: vec![0; words * height as usize],
            samples: if spp <= 1 { (0.5, 0.5) } else { (0.0, 1.0) },
        }
    }

    /// Whether every pixel of the rectangle `[x0, x1] x [y0, y1]` (inclusive) is covered.
    #[must_use]
    pub fn covers(&self, [x0, y0, x1, y1]: [u32; 4]) -> bool {
        let (w0, w1) = ((x0 / 64) as usize, (x1 / 64) as usize);
        let first = !0u64 << (x0 % 64);
        let last = !0u64 >> (63 - x1 % 64);
        (y0..=y1).all(|y| {
            let row = &self.bits[y as usize * self.words..][..self.words];
            (w0..=w1).all(|k| {
                let mut need = !0u64;
                if k == w0 {
                    need &= first;
                }
                if k == w1 {
                    need &= last;
                }
                row[k] & need == need
            })
        })
    }

    /// The pixels that the screen rectangle `lo..hi` (pixel coordinates) may put a sample in,
    /// clamped to the image; `None` if it is off the image.
    #[must_use]
    pub fn pixels_of(&self, lo: Vec2, hi: Vec2) -> Option<[u32; 4]> {
        // One pixel of slack either way: samples sit anywhere in [x, x + 1).
        let (w, h) = ((self.width - 1) as f32, (self.height - 1) as f32);
        let (lo, hi) = (lo - 1.0, hi + 1.0);
        if !(hi.x >= 0.0 && hi.y >= 0.0 && lo.x <= w && lo.y <= h) {
            return None;
        }
        // Truncation is the floor for these non-negative values.
        Some([
            lo.x.clamp(0.0, w) as u32,
            lo.y.clamp(0.0, h) as u32,
            hi.x.clamp(0.0, w) as u32,
            hi.y.clamp(0.0, h) as u32,
        ])
    }

    /// Marks the pixels all of whose samples lie at least [`MARGIN`] inside the convex polygon
    /// `corners` (screen positions, either winding, at most 16).
    pub fn mark(&mut self, corners: &[Vec2]) {
        let n = corners.len();
        if n > 16 {
            return;
        }
        let (s_lo, s_hi) = self.samples;
        // No sample of the image within the bounds: nothing to mark (most small polygons).
        let (lo, hi) = corners
            .iter()
            .fold((Vec2::INFINITY, Vec2::NEG_INFINITY), |(lo, hi), &c| {
                (lo.min(c), hi.max(c))
            });
        let row0 = ceil_clamped(lo.y - s_lo, 0, self.height as i32);
        let row1 = floor_clamped(hi.y - s_hi, -1, self.height as i32 - 1);
        let column0 = ceil_clamped(lo.x - s_lo, 0, self.width as i32);
        let column1 = floor_clamped(hi.x - s_hi, -1, self.width as i32 - 1);
        if row0 > row1 || column0 > column1 {
            return;
        }
        let mut twice_area = 0.0;
        for i in 0..n {
            twice_area += corners[i].perp_dot(corners[(i + 1) % n]);
        }
        if twice_area.abs() < 1e-6 || !twice_area.is_finite() {
            return;
        }
        let orient = twice_area.signum();
        // Each edge bounds x on a row as x = k0 + k1 y (the distance inside it, linear, at
        // least MARGIN at the worse end of the samples' rows: then in between too); an edge
        // along x bounds the samples' y instead. Rows hold their samples within the y range.
        let (mut lefts, mut rights) = ([(0.0f32, 0.0f32); 16], [(0.0f32, 0.0f32); 16]);
        let (mut n_left, mut n_right) = (0, 0);
        let (mut y_lo, mut y_hi) = (lo.y, hi.y);
        for i in 0..n {
            let (a, b) = (corners[i], corners[(i + 1) % n]);
            let d = b - a;
            let length = d.length();
            if length == 0.0 {
                continue;
            }
            // Distance inside: ax x + by y + c.
            let (ax, by) = (-orient * d.y / length, orient * d.x / length);
            let c = -(ax * a.x + by * a.y);
            if ax == 0.0 {
                // by = +-1: bounds the samples' y, by sy + c >= MARGIN.
                let bound = (MARGIN - c) / by;
                if by > 0.0 {
                    y_lo = y_lo.max(bound);
                } else {
                    y_hi = y_hi.min(bound);
                }
                continue;
            }
            // The worse sample row: where k1 y is largest for a left bound, least for a right.
            let k1 = -by / ax;
            let worst = if (k1 > 0.0) == (ax > 0.0) { s_hi } else { s_lo };
            let k0 = (MARGIN - c - by * worst) / ax;
            if ax > 0.0 {
                lefts[n_left] = (k0, k1);
                n_left += 1;
            } else {
                rights[n_right] = (k0, k1);
                n_right += 1;
            }
        }
        let row0 = ceil_clamped(y_lo - s_lo, 0, self.height as i32);
        let row1 = floor_clamped(y_hi - s_hi, -1, self.height as i32 - 1);
        for y in row0..=row1 {
            let yf = y as f32;
            let xl = lefts[..n_left]
                .iter()
                .fold(f32::NEG_INFINITY, |x, &(k0, k1)| x.max(k0 + k1 * yf));
            let xr = rights[..n_right]
                .iter()
                .fold(f32::INFINITY, |x, &(k0, k1)| x.min(k0 + k1 * yf));
            let x0 = ceil_clamped(xl - s_lo, 0, self.width as i32);
            let x1 = floor_clamped(xr - s_hi, -1, self.width as i32 - 1);
            if x0 <= x1 {
                self.mark_row(y as u32, x0 as u32, x1 as u32);
            }
        }
    }

    fn mark_row(&mut self, y: u32, x0: u32, x1: u32) {
        let row = &mut self.bits[y as usize * self.words..][..self.words];
        let (w0, w1) = ((x0 / 64) as usize, (x1 / 64) as usize);
        for (k, word) in row.iter_mut().enumerate().take(w1 + 1).skip(w0) {
            let mut set = !0u64;
            if k == w0 {
                set &= !0u64 << (x0 % 64);
            }
            if k == w1 {
                set &= !0u64 >> (63 - x1 % 64);
            }
            *word |= set;
        }
    }
}

/// `ceil(v)` clamped to `[lo, hi]` (NaN to `hi`), without the libm call.
#[inline]
fn ceil_clamped(v: f32, lo: i32, hi: i32) -> i32 {
    if v.is_nan() || v > hi as f32 {
        return hi;
    }
    if v <= lo as f32 {
        return lo;
    }
    let t = v as i32;
    t + i32::from((t as f32) < v)
}

/// `floor(v)` clamped to `[lo, hi]` (NaN to `lo`).
#[inline]
fn floor_clamped(v: f32, lo: i32, hi: i32) -> i32 {
    if v.is_nan() || v < lo as f32 {
        return lo;
    }
    if v >= hi as f32 {
        return hi;
    }
    let t = v as i32;
    t - i32::from((t as f32) > v)
}

/// Screen position of a clip-space point, as the viewport mapping computes it (y down).
#[must_use]
#[inline]
pub fn to_screen(c: Vec4, width: u32, height: u32) -> Vec2 {
    let inv_w = 1.0 / c.w;
    let (hw, hh) = (0.5 * width as f32, 0.5 * height as f32);
    Vec2::new((c.x * inv_w + 1.0) * hw, (1.0 - c.y * inv_w) * hh)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether pixel centre (x + 0.5, y + 0.5) is inside the convex CCW-or-CW polygon by `m`.
    fn inside(p: &[Vec2], x: u32, y: u32, m: f32) -> bool {
        let q = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        let n = p.len();
        let s: Vec<f32> = (0..n)
            .map(|i| {
                let d = p[(i + 1) % n] - p[i];
                d.perp_dot(q - p[i]) / d.length()
            })
            .collect();
        s.iter().all(|&v| v >= m) || s.iter().all(|&v| v <= -m)
    }

    #[test]
    fn marked_pixels_are_inside_and_inner_pixels_are_marked() {
        let polys = [
            vec![
                Vec2::new(3.2, 1.7),
                Vec2::new(60.1, 9.9),
                Vec2::new(20.5, 47.3),
            ],
            vec![
                Vec2::new(70.0, 60.0),
                Vec2::new(5.0, 50.0),
                Vec2::new(-10.0, 20.0),
                Vec2::new(64.0, 0.5),
            ],
            vec![
                Vec2::new(10.0, 10.0),
                Vec2::new(10.3, 60.0),
                Vec2::new(10.6, 10.0),
            ],
        ];
        for p in &polys {
            let mut m = CoverageMask::new(80, 64, 1);
            m.mark(p);
            let mut marked = 0;
            for y in 0..64 {
                for x in 0..80 {
                    let bit = m.covers([x, y, x, y]);
                    marked += u32::from(bit);
                    if bit {
                        assert!(inside(p, x, y, 0.0), "{x},{y} marked outside {p:?}");
                    } else {
                        assert!(!inside(p, x, y, 2.0 * MARGIN), "{x},{y} inside, unmarked");
                    }
                }
            }
            assert!(marked > 0 || p[0].x == 10.0);
        }
    }

    #[test]
    fn jittered_samples_need_the_whole_pixel() {
        let square = [
            Vec2::new(1.9, 1.9),
            Vec2::new(6.5, 1.9),
            Vec2::new(6.5, 6.5),
            Vec2::new(1.9, 6.5),
        ];
        let mut m = CoverageMask::new(70, 8, 4);
        m.mark(&square);
        // Pixels 2..=5 lie wholly inside, by more than the margin.
        assert!(m.covers([2, 2, 5, 5]));
        assert!(!m.covers([2, 2, 6, 5]) && !m.covers([1, 2, 5, 5]));
        // Words: a rectangle across the 64-pixel boundary.
        let wide = [
            Vec2::new(-1.0, -1.0),
            Vec2::new(71.0, -1.0),
            Vec2::new(71.0, 9.0),
            Vec2::new(-1.0, 9.0),
        ];
        m.mark(&wide);
        assert!(m.covers([0, 0, 69, 7]));
        assert_eq!(
            m.pixels_of(Vec2::new(-5.0, -5.0), Vec2::new(-2.5, 3.0)),
            None
        );
        assert_eq!(
            m.pixels_of(Vec2::new(10.2, 1.5), Vec2::new(100.0, 3.0)),
            Some([9, 0, 69, 4])
        );
    }
}
