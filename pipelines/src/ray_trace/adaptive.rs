//! Adaptive supersampling (Whitted 1980): rays at the corners of each pixel; where the corner
//! values differ by more than a contrast threshold, the square is split into four and rays are
//! cast at the new corners, down to a depth limit. The pixel is the area-weighted mean of the
//! corner averages of its leaf squares (a box filter over the pixel).

use glam::Vec3;

/// Contrast of a set of values: per channel `(max - min) / (max + min)`, the largest channel
/// (Mitchell 1987: the eye's sensitivity is to relative, not absolute, differences).
#[must_use]
#[inline]
pub fn contrast(values: &[Vec3; 4]) -> f32 {
    let lo = values[0].min(values[1]).min(values[2]).min(values[3]);
    let hi = values[0].max(values[1]).max(values[2]).max(values[3]);
    let sum = hi + lo;
    let diff = hi - lo;
    let c = |d: f32, s: f32| if s > 0.0 { d / s } else { 0.0 };
    c(diff.x, sum.x).max(c(diff.y, sum.y)).max(c(diff.z, sum.z))
}

/// The mean radiance over the square at `(x, y)` of side `size` (pixels) whose corner values
/// are `corners` (top-left, top-right, bottom-left, bottom-right), refining while the contrast
/// exceeds `threshold` and `depth > 0`; `sample` traces a ray at a pixel position and `rays`
/// counts the samples cast.
pub fn refine(
    sample: &mut impl FnMut(f32, f32) -> Vec3,
    (x, y, size): (f32, f32, f32),
    corners: [Vec3; 4],
    threshold: f32,
    depth: u32,
    rays: &mut u64,
) -> Vec3 {
    if depth == 0 || contrast(&corners) <= threshold {
        return (corners[0] + corners[1] + corners[2] + corners[3]) * 0.25;
    }
    let h = 0.5 * size;
    let [tl, tr, bl, br] = corners;
    let top = sample(x + h, y);
    let left = sample(x, y + h);
    let centre = sample(x + h, y + h);
    let right = sample(x + size, y + h);
    let bottom = sample(x + h, y + size);
    *rays += 5;
    let quads = [
        ((x, y), [tl, top, left, centre]),
        ((x + h, y), [top, tr, centre, right]),
        ((x, y + h), [left, centre, bl, bottom]),
        ((x + h, y + h), [centre, right, bottom, br]),
    ];
    let mut sum = Vec3::ZERO;
    for ((qx, qy), c) in quads {
        sum += refine(sample, (qx, qy, h), c, threshold, depth - 1, rays);
    }
    sum * 0.25
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_regions_are_not_refined() {
        let mut calls = 0;
        let mut f = |_: f32, _: f32| {
            calls += 1;
            Vec3::ONE
        };
        let mut rays = 0;
        let v = refine(&mut f, (0.0, 0.0, 1.0), [Vec3::ONE; 4], 0.1, 3, &mut rays);
        assert_eq!(v, Vec3::ONE);
        assert_eq!(rays, 0);
        assert_eq!(calls, 0);
    }

    #[test]
    fn an_edge_converges_to_its_coverage() {
        // A vertical edge at x = 0.3 inside the pixel: white left of it.
        let mut f = |x: f32, _: f32| if x < 0.3 { Vec3::ONE } else { Vec3::ZERO };
        let corners = [Vec3::ONE, Vec3::ZERO, Vec3::ONE, Vec3::ZERO];
        let mut rays = 0;
        let coarse = refine(&mut f, (0.0, 0.0, 1.0), corners, 0.1, 0, &mut rays);
        let fine = refine(&mut f, (0.0, 0.0, 1.0), corners, 0.1, 6, &mut rays);
        assert!((coarse.x - 0.5).abs() < 1e-6);
        assert!((fine.x - 0.3).abs() < 0.02, "{fine}");
        assert!(rays > 0);
    }
}
