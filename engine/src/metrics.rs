//! Error metrics of a rendered image against a reference: RMSE, relative L2, PSNR, MAE, max;
//! over the whole image and outside the emitters ([`compare_outside_emitters`]).
//!
//! DESIGN 7-8: with `--reference` the report carries `error: {rmse, rel_l2, psnr, ...}`, the
//! y axis of the error-against-run-time curves. Both images are linear radiance
//! ([`crate::scene::Framebuffer::color`], references read by [`crate::io::image_io::read_exr`]),
//! compared channel by channel over R, G and B; sums are accumulated in f64, in pixel order, so
//! the result does not depend on the thread count.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// How far an image is from its reference, over all compared pixels and their 3 channels
/// (`N = 3 * pixels` values, `d = image - reference` per value).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorMetrics {
    /// Root-mean-square error `sqrt(sum d^2 / N)`, radiance units.
    pub rmse: f64,
    /// Relative L2 error `||d||_2 / ||reference||_2`; when the reference is black
    /// (`||reference||_2 = 0`) the absolute `||image||_2` instead. Dimensionless.
    pub rel_l2: f64,
    /// Peak signal-to-noise ratio `20 log10(peak / rmse)`, dB, with `peak` the reference's
    /// largest channel (1 if that is not positive). `None` (JSON `null`) when `rmse = 0`: the
    /// images are identical and the PSNR infinite, which JSON cannot hold.
    pub psnr: Option<f64>,
    /// Mean absolute error `sum |d| / N`, radiance units.
    pub mae: f64,
    /// Largest absolute error `max |d|`, radiance units.
    pub max_abs: f64,
    /// Number of pixels compared (all of them, or those a mask kept).
    pub pixels: usize,
}

/// Sums over the compared values, in f64.
#[derive(Default)]
struct Sums {
    squared_error: f64,
    absolute_error: f64,
    max_abs: f64,
    squared_reference: f64,
    peak: f64,
    pixels: usize,
}

impl Sums {
    fn add(&mut self, image: Vec3, reference: Vec3) {
        for (i, r) in image.to_array().into_iter().zip(reference.to_array()) {
            let (i, r) = (f64::from(i), f64::from(r));
            let d = i - r;
            self.squared_error += d * d;
            self.absolute_error += d.abs();
            // NaN propagates into max_abs too (f64::max would drop it).
            self.max_abs = if d.abs() > self.max_abs || d.is_nan() {
                d.abs()
            } else {
                self.max_abs
            };
            self.squared_reference += r * r;
            self.peak = self.peak.max(r);
        }
        self.pixels += 1;
    }

    fn finish(self) -> ErrorMetrics {
        if self.pixels == 0 {
            return ErrorMetrics {
                rmse: 0.0,
                rel_l2: 0.0,
                psnr: None,
                mae: 0.0,
                max_abs: 0.0,
                pixels: 0,
            };
        }
        let values = (3 * self.pixels) as f64;
        let rmse = (self.squared_error / values).sqrt();
        let norm_error = self.squared_error.sqrt();
        let norm_reference = self.squared_reference.sqrt();
        let rel_l2 = if norm_reference > 0.0 {
            norm_error / norm_reference
        } else {
            // Black reference: ||image - 0|| is the absolute error.
            norm_error
        };
        let peak = if self.peak > 0.0 { self.peak } else { 1.0 };
        let psnr = (rmse != 0.0).then(|| 20.0 * (peak / rmse).log10());
        ErrorMetrics {
            rmse,
            rel_l2,
            psnr,
            mae: self.absolute_error / values,
            max_abs: self.max_abs,
            pixels: self.pixels,
        }
    }
}

/// Compares `image` with `reference`, pixel by pixel (both linear RGB, same size and order).
/// An empty image gives all zeros and `psnr: None`. Non-finite values are not hidden: a NaN in
/// `image` makes the metrics NaN (serde_json writes them as `null`).
///
/// # Panics
/// If the lengths differ (check sizes at the boundary, e.g. with
/// [`crate::io::image_io::read_reference`]).
#[must_use]
pub fn compare(image: &[Vec3], reference: &[Vec3]) -> ErrorMetrics {
    assert_eq!(
        image.len(),
        reference.len(),
        "compare: image and reference differ in size"
    );
    let mut sums = Sums::default();
    for (&i, &r) in image.iter().zip(reference) {
        sums.add(i, r);
    }
    sums.finish()
}

/// As [`compare`], over only the pixels where `mask` is true (e.g. excluding silhouette edges
/// where a reference's antialiasing differs). Every metric, the PSNR peak and the reference
/// norm included, is computed as if the other pixels did not exist; a mask that keeps nothing
/// gives all zeros and `psnr: None`.
///
/// # Panics
/// If `image`, `reference` and `mask` differ in length.
#[must_use]
pub fn compare_masked(image: &[Vec3], reference: &[Vec3], mask: &[bool]) -> ErrorMetrics {
    assert_eq!(
        image.len(),
        reference.len(),
        "compare_masked: image and reference differ in size"
    );
    assert_eq!(
        image.len(),
        mask.len(),
        "compare_masked: mask and image differ in size"
    );
    let mut sums = Sums::default();
    for ((&i, &r), _) in image
        .iter()
        .zip(reference)
        .zip(mask)
        .filter(|(_, keep)| **keep)
    {
        sums.add(i, r);
    }
    sums.finish()
}

/// Pixels an emitter's 1-pixel ring reaches: the emitter pixels' neighbours whose samples
/// straddle its silhouette.
pub const EMITTER_RING: u32 = 1;

/// The pixels kept when the error is measured outside the emitters: not an emitter pixel and
/// not within `ring` pixels of one (Chebyshev distance). `emitter` is row-major, `width` wide.
/// An emitter's own radiance is orders above what it lights, so its pixels (and the
/// antialiased ring around them) dominate a whole-image L2 norm and hide the error of
/// everything else.
///
/// # Panics
/// If `emitter.len()` is not a multiple of `width` (a zero width needs an empty mask).
#[must_use]
pub fn outside_emitters(emitter: &[bool], width: u32, ring: u32) -> Vec<bool> {
    let w = width as usize;
    if emitter.is_empty() {
        return Vec::new();
    }
    assert!(
        w > 0 && emitter.len().is_multiple_of(w),
        "outside_emitters: the mask is not a whole number of rows"
    );
    let h = emitter.len() / w;
    let r = ring as usize;
    // Dilate rows, then columns: separable, O(pixels * ring).
    let mut across = vec![false; emitter.len()];
    for y in 0..h {
        let row = &emitter[y * w..(y + 1) * w];
        for x in 0..w {
            across[y * w + x] = row[x.saturating_sub(r)..(x + r + 1).min(w)]
                .iter()
                .any(|e| *e);
        }
    }
    let mut keep = vec![true; emitter.len()];
    for y in 0..h {
        for x in 0..w {
            let near = (y.saturating_sub(r)..(y + r + 1).min(h)).any(|yy| across[yy * w + x]);
            keep[y * w + x] = !near;
        }
    }
    keep
}

/// As [`compare`], outside the emitters: `emitter` marks the pixels whose primary ray sees an
/// emitting surface; those and an [`EMITTER_RING`]-pixel ring around them are left out
/// ([`outside_emitters`]). The figure radiosity and the reference renderer are compared by.
///
/// # Panics
/// If `image`, `reference` and `emitter` differ in length, or the length is not whole rows.
#[must_use]
pub fn compare_outside_emitters(
    image: &[Vec3],
    reference: &[Vec3],
    emitter: &[bool],
    width: u32,
) -> ErrorMetrics {
    compare_masked(
        image,
        reference,
        &outside_emitters(emitter, width, EMITTER_RING),
    )
}

/// The error against a reference that is itself a noisy estimate, its noise taken out in
/// quadrature: with the reference `M` the mean of two independent renders A and B and `D =
/// (A - B) / 2` (same distribution as `M`'s own error), `E ||X - M||^2 = ||X - T||^2 + E
/// ||D||^2` for the converged `T`, so `||X - T||^2` is estimated as `||X - M||^2 - ||D||^2` and
/// `||T||^2` as `||M||^2 - ||D||^2`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseAware {
    /// `||X - M|| / ||M||`, what [`compare_masked`] reports.
    pub rel_l2: f64,
    /// The reference's own noise, `||D|| / ||M||`: the floor under `rel_l2`.
    pub noise_floor: f64,
    /// `sqrt(max(0, ||X - M||^2 - ||D||^2) / (||M||^2 - ||D||^2))`: the error against the
    /// converged reference, estimated (0 when the measured error is within the noise).
    pub rel_l2_less_noise: f64,
    /// Pixels compared.
    pub pixels: usize,
}

/// [`NoiseAware`] over the pixels where `mask` is true.
///
/// # Panics
/// If `image`, `reference`, `noise` and `mask` differ in length.
#[must_use]
pub fn compare_less_noise(
    image: &[Vec3],
    reference: &[Vec3],
    noise: &[Vec3],
    mask: &[bool],
) -> NoiseAware {
    assert!(
        image.len() == reference.len() && image.len() == noise.len() && image.len() == mask.len(),
        "compare_less_noise: image, reference, noise and mask differ in size"
    );
    let (mut error, mut norm, mut floor, mut pixels) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for (((x, m), d), _) in image
        .iter()
        .zip(reference)
        .zip(noise)
        .zip(mask)
        .filter(|(_, keep)| **keep)
    {
        error += (x.as_dvec3() - m.as_dvec3()).length_squared();
        norm += m.as_dvec3().length_squared();
        floor += d.as_dvec3().length_squared();
        pixels += 1;
    }
    if norm <= 0.0 {
        return NoiseAware {
            rel_l2: 0.0,
            noise_floor: 0.0,
            rel_l2_less_noise: 0.0,
            pixels,
        };
    }
    let truth = (norm - floor).max(f64::MIN_POSITIVE);
    NoiseAware {
        rel_l2: (error / norm).sqrt(),
        noise_floor: (floor / norm).sqrt(),
        rel_l2_less_noise: ((error - floor).max(0.0) / truth).sqrt(),
        pixels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs().max(1.0)
    }

    #[test]
    fn constant_offset_has_closed_forms() {
        // Exactly representable: reference 0.5, image 0.625, offset 0.125.
        let (value, offset) = (0.5_f32, 0.125_f32);
        let reference = vec![Vec3::splat(value); 64];
        let image = vec![Vec3::splat(value + offset); 64];
        let m = compare(&image, &reference);
        let offset = f64::from(offset);
        assert!(close(m.rmse, offset), "{m:?}");
        assert!(close(m.mae, offset), "{m:?}");
        assert!(close(m.max_abs, offset), "{m:?}");
        assert!(close(m.rel_l2, offset / 0.5), "{m:?}");
        assert!(
            close(m.psnr.unwrap(), 20.0 * (0.5 / offset).log10()),
            "{m:?}"
        );
        assert_eq!(m.pixels, 64);
        // The sign of the offset does not matter.
        let below = vec![Vec3::splat(value - 0.125); 64];
        let m_below = compare(&below, &reference);
        assert!(close(m_below.rmse, m.rmse) && close(m_below.rel_l2, m.rel_l2));
    }

    #[test]
    fn one_wrong_value_spreads_over_all_channels() {
        let n = 100;
        let reference = vec![Vec3::new(1.0, 2.0, 4.0); n];
        let mut image = reference.clone();
        image[17].y += 3.0;
        let m = compare(&image, &reference);
        let values = (3 * n) as f64;
        assert!(close(m.rmse, (9.0 / values).sqrt()), "{m:?}");
        assert!(close(m.mae, 3.0 / values), "{m:?}");
        assert!(close(m.max_abs, 3.0), "{m:?}");
        assert!(close(m.rel_l2, 3.0 / (21.0 * n as f64).sqrt()), "{m:?}");
        // Peak is the reference's largest channel, 4.
        assert!(
            close(m.psnr.unwrap(), 20.0 * (4.0 / m.rmse).log10()),
            "{m:?}"
        );
    }

    #[test]
    fn identical_images_have_no_finite_psnr() {
        let reference = vec![Vec3::new(0.3, 37.0, 0.0); 10];
        let m = compare(&reference, &reference);
        assert_eq!((m.rmse, m.rel_l2, m.mae, m.max_abs), (0.0, 0.0, 0.0, 0.0));
        assert_eq!(m.psnr, None);
        let json = serde_json::to_value(m).unwrap();
        assert!(json["psnr"].is_null(), "{json}");
        assert_eq!(json["rmse"], 0.0);
    }

    #[test]
    fn black_reference_gives_absolute_error_and_unit_peak() {
        let reference = vec![Vec3::ZERO; 4];
        let image = vec![Vec3::new(0.0, 0.0, 0.5); 4];
        let m = compare(&image, &reference);
        // ||image||_2 = sqrt(4 * 0.25) = 1.
        assert!(close(m.rel_l2, 1.0), "{m:?}");
        let rmse = (4.0 * 0.25 / 12.0_f64).sqrt();
        assert!(close(m.rmse, rmse), "{m:?}");
        assert!(close(m.psnr.unwrap(), 20.0 * (1.0 / rmse).log10()), "{m:?}");
    }

    #[test]
    fn mask_excludes_pixels_entirely() {
        let reference = vec![
            Vec3::splat(0.5),
            Vec3::splat(100.0), // excluded: would set the peak and the norm
            Vec3::splat(0.5),
        ];
        let image = vec![Vec3::splat(0.625), Vec3::splat(-7.0), Vec3::splat(0.625)];
        let mask = [true, false, true];
        let masked = compare_masked(&image, &reference, &mask);
        let kept = compare(&[image[0], image[2]], &[reference[0], reference[2]]);
        assert_eq!(masked, kept);
        assert_eq!(masked.pixels, 2);
        assert!(close(masked.rmse, 0.125));
        assert_eq!(
            compare_masked(&image, &reference, &[true; 3]),
            compare(&image, &reference)
        );
    }

    #[test]
    fn nothing_to_compare_is_zero() {
        let none = compare(&[], &[]);
        assert_eq!((none.rmse, none.psnr, none.pixels), (0.0, None, 0));
        let masked_out = compare_masked(&[Vec3::ONE], &[Vec3::ZERO], &[false]);
        assert_eq!(masked_out, none);
    }

    #[test]
    fn nan_in_the_image_is_not_hidden() {
        let m = compare(&[Vec3::new(f32::NAN, 0.0, 0.0)], &[Vec3::ZERO]);
        assert!(
            m.rmse.is_nan() && m.max_abs.is_nan() && m.mae.is_nan(),
            "{m:?}"
        );
    }

    #[test]
    fn accumulates_in_f64() {
        // Three million equal errors: an f32 running sum would stall long before; f64 is exact.
        let n = 1 << 20;
        let reference = vec![Vec3::splat(1.0); n];
        let image = vec![Vec3::splat(1.0 + 1.0 / 1024.0); n];
        let m = compare(&image, &reference);
        assert!(close(m.mae, 1.0 / 1024.0), "{m:?}");
        assert!(close(m.rmse, 1.0 / 1024.0), "{m:?}");
    }

    #[test]
    #[should_panic(expected = "differ in size")]
    fn sizes_must_match() {
        let _ = compare(&[Vec3::ZERO; 2], &[Vec3::ZERO; 3]);
    }

    #[test]
    fn emitter_and_its_ring_are_left_out() {
        // 7x5, one emitter pixel at (3, 2) and one at the corner (0, 0).
        let (w, h) = (7_usize, 5_usize);
        let mut emitter = vec![false; w * h];
        emitter[2 * w + 3] = true;
        emitter[0] = true;
        let keep = outside_emitters(&emitter, w as u32, 1);
        for y in 0..h {
            for x in 0..w {
                let near_centre = x.abs_diff(3) <= 1 && y.abs_diff(2) <= 1;
                let near_corner = x <= 1 && y <= 1;
                assert_eq!(keep[y * w + x], !(near_centre || near_corner), "({x}, {y})");
            }
        }
        // 9 + 4 pixels masked, and a ring of 0 masks only the emitters.
        assert_eq!(keep.iter().filter(|k| !**k).count(), 13);
        let bare = outside_emitters(&emitter, w as u32, 0);
        assert_eq!(bare.iter().filter(|k| !**k).count(), 2);
    }

    #[test]
    fn outside_emitters_ignores_the_emitter_error() {
        // A bright emitter pixel wrong by 50 % and a dim wall wrong by 25 %: the whole-image
        // norm is the emitter's, the outside norm the wall's.
        let (w, h) = (8_usize, 4_usize);
        let mut reference = vec![Vec3::splat(0.5); w * h];
        let mut image = vec![Vec3::splat(0.625); w * h];
        let mut emitter = vec![false; w * h];
        reference[w + 1] = Vec3::splat(100.0);
        image[w + 1] = Vec3::splat(150.0);
        emitter[w + 1] = true;
        let whole = compare(&image, &reference);
        let outside = compare_outside_emitters(&image, &reference, &emitter, w as u32);
        assert!(whole.rel_l2 > 0.4, "{whole:?}");
        assert!(close(outside.rel_l2, 0.25), "{outside:?}");
        // The 3x3 block around (1, 1) is gone.
        assert_eq!(outside.pixels, w * h - 9);
    }

    #[test]
    fn the_reference_noise_comes_out_in_quadrature() {
        // T a gradient; X = 1.03 T (3% rel L2 exactly); A, B = T plus independent noise of
        // 4% of T per value: M = (A + B) / 2 measures X at about sqrt(3^2 + 2.83^2) = 4.1%,
        // the noise taken out gives back 3%.
        let n = 256 * 256;
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut gauss = || {
            // Sum of 12 uniforms less 6: mean 0, variance 1.
            (0..12)
                .map(|_| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    (state >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        };
        let truth: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new(0.2, 0.5, 0.8) * (0.5 + (i % 256) as f32 / 256.0))
            .collect();
        let image: Vec<Vec3> = truth.iter().map(|t| *t * 1.03).collect();
        let mut noisy = |t: &Vec3| {
            *t + Vec3::new(
                (0.04 * gauss()) as f32 * t.x,
                (0.04 * gauss()) as f32 * t.y,
                (0.04 * gauss()) as f32 * t.z,
            )
        };
        let (a, b): (Vec<Vec3>, Vec<Vec3>) = truth.iter().map(|t| (noisy(t), noisy(t))).unzip();
        let mean: Vec<Vec3> = a.iter().zip(&b).map(|(a, b)| (*a + *b) * 0.5).collect();
        let half: Vec<Vec3> = a.iter().zip(&b).map(|(a, b)| (*a - *b) * 0.5).collect();
        let keep = vec![true; n];
        let m = compare_less_noise(&image, &mean, &half, &keep);
        let floor = 0.04 / 2f64.sqrt();
        assert!((m.noise_floor - floor).abs() < 0.02 * floor, "{m:?}");
        let measured = (0.03f64 * 0.03 + floor * floor).sqrt();
        assert!((m.rel_l2 - measured).abs() < 0.02 * measured, "{m:?}");
        assert!((m.rel_l2_less_noise - 0.03).abs() < 0.001, "{m:?}");
        let plain = compare_masked(&image, &mean, &keep).rel_l2;
        assert!(
            (m.rel_l2 - plain).abs() <= 1e-12 * plain,
            "{m:?} against {plain}"
        );
        // An image equal to the reference is within its noise: 0, not negative or NaN.
        let same = compare_less_noise(&mean, &mean, &half, &keep);
        assert_eq!(same.rel_l2_less_noise, 0.0);
        // The mask's pixels only: the other half of the image is off by 50%, unseen.
        let mut off = image.clone();
        let mask: Vec<bool> = (0..n).map(|i| i % 2 == 0).collect();
        for (o, k) in off.iter_mut().zip(&mask) {
            if !k {
                *o *= 1.5;
            }
        }
        let masked = compare_less_noise(&off, &mean, &half, &mask);
        assert_eq!(masked.pixels, n / 2);
        assert!(
            (masked.rel_l2_less_noise - 0.03).abs() < 0.0015,
            "{masked:?}"
        );
    }
}
