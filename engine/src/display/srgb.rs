//! sRGB encoding: the transfer function between linear display values and 8-bit output.
//!
//! IEC 61966-2-1:1999 (sRGB), the piecewise curve with a linear segment near black:
//! `V = 12.92 L` for `L <= 0.0031308`, else `V = 1.055 L^(1/2.4) - 0.055`. Colour is linear
//! RGB everywhere inside the project; this encoding is applied only when writing 8-bit images
//! (DESIGN 6), after overflow control has brought the values into [0, 1].

use glam::Vec3;
use rayon::prelude::*;

use super::overflow;

/// Pixels per parallel work item (pixels are independent: any chunking gives the same bytes).
const CHUNK: usize = 4096;

/// The sRGB opto-electronic transfer function: linear `x` in [0, 1] to encoded [0, 1].
/// Exact curve: `12.92 x` up to `x = 0.0031308`, then `1.055 x^(1/2.4) - 0.055`.
/// Inputs outside [0, 1] are not clamped (callers clamp; see [`encode_srgb8`]).
#[must_use]
#[inline]
pub fn linear_to_srgb(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The inverse of [`linear_to_srgb`]: encoded `x` in [0, 1] to linear [0, 1].
/// `x / 12.92` up to `x = 0.04045`, then `((x + 0.055) / 1.055)^2.4`.
#[must_use]
#[inline]
pub fn srgb_to_linear(x: f32) -> f32 {
    if x <= 0.040_45 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

/// One linear display value to an 8-bit sRGB code, rounding to nearest; the value is first
/// clamped to [0, 1] (non-finite gives 0).
#[inline]
fn encode_channel(x: f32) -> u8 {
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    };
    // In [0, 255.5) after rounding: the cast cannot saturate.
    (linear_to_srgb(x) * 255.0).round() as u8
}

/// Encodes linear display values (in [0, 1], e.g. [`crate::scene::Framebuffer::display`]) as
/// packed 8-bit sRGB, 3 bytes per pixel in the order given, each rounded to the nearest code.
/// Out-of-range values are clamped first and non-finite ones give 0, as in
/// [`overflow::clamp`].
#[must_use]
pub fn encode_srgb8(display: &[Vec3]) -> Vec<u8> {
    let mut bytes = vec![0_u8; display.len() * 3];
    bytes
        .par_chunks_mut(CHUNK * 3)
        .zip(display.par_chunks(CHUNK))
        .for_each(|(dst, src)| {
            for (d, &c) in dst.chunks_exact_mut(3).zip(src) {
                let c = overflow::clamp(c);
                d.copy_from_slice(&[
                    encode_channel(c.x),
                    encode_channel(c.y),
                    encode_channel(c.z),
                ]);
            }
        });
    bytes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_points() {
        assert_eq!(linear_to_srgb(0.0), 0.0);
        assert!((linear_to_srgb(1.0) - 1.0).abs() < 1e-6);
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        // 0.5 linear is 0.7354 encoded: code 188 (187.5 rounds up).
        assert!((linear_to_srgb(0.5) - 0.735_356_7).abs() < 1e-5);
        assert_eq!(
            encode_srgb8(&[Vec3::new(0.0, 1.0, 0.5)]),
            vec![0_u8, 255, 188]
        );
        // 18% grey is code 118.
        assert_eq!(encode_srgb8(&[Vec3::splat(0.18)]), vec![118_u8; 3]);
    }

    #[test]
    fn linear_segment_meets_the_power_segment() {
        // Both branches agree (to the rounding of the standard's constants) at the knees.
        let knee = 0.003_130_8_f32;
        let power = 1.055 * knee.powf(1.0 / 2.4) - 0.055;
        assert!((12.92 * knee - power).abs() < 1e-6);
        assert!((linear_to_srgb(0.001) - 0.01292).abs() < 1e-9);
        assert!((srgb_to_linear(0.04045) - 0.04045 / 12.92).abs() < 1e-9);
        assert!((srgb_to_linear(0.0405) - 0.0405_f32 / 12.92).abs() < 1e-6);
    }

    #[test]
    fn round_trip_within_one_code() {
        // Encoded -> linear -> encoded.
        for code in 0..=255_u8 {
            let x = f32::from(code) / 255.0;
            let back = linear_to_srgb(srgb_to_linear(x));
            assert!((back - x).abs() < 1.0 / 255.0, "{code}: {back}");
            assert_eq!(encode_srgb8(&[Vec3::splat(srgb_to_linear(x))])[0], code);
        }
        // Linear -> encoded -> linear.
        for i in 0..=1000 {
            let x = i as f32 / 1000.0;
            let back = srgb_to_linear(linear_to_srgb(x));
            assert!((back - x).abs() < 1.0 / 255.0, "{x}: {back}");
        }
    }

    #[test]
    fn encoding_is_monotonic() {
        let values: Vec<Vec3> = (0..=4096).map(|i| Vec3::splat(i as f32 / 4096.0)).collect();
        let bytes = encode_srgb8(&values);
        assert!(
            bytes
                .windows(3)
                .step_by(3)
                .all(|w| w[0] == w[1] && w[1] == w[2])
        );
        let reds: Vec<u8> = bytes.iter().step_by(3).copied().collect();
        assert!(reds.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!((reds[0], reds[4096]), (0, 255));
    }

    #[test]
    fn out_of_range_is_clamped_and_nan_is_black() {
        let bytes = encode_srgb8(&[
            Vec3::new(-1.0, 2.0, f32::NAN),
            Vec3::new(f32::INFINITY, 0.0, 1.0),
        ]);
        assert_eq!(bytes, vec![0, 255, 0, 0, 0, 255]);
    }

    #[test]
    fn bytes_are_in_pixel_order_across_chunks() {
        let display: Vec<Vec3> = (0..CHUNK * 2 + 5)
            .map(|i| Vec3::new((i % 256) as f32 / 255.0, 0.0, 1.0))
            .collect();
        let bytes = encode_srgb8(&display);
        assert_eq!(bytes.len(), display.len() * 3);
        for (i, c) in display.iter().enumerate() {
            assert_eq!(bytes[3 * i], encode_channel(c.x));
            assert_eq!(bytes[3 * i + 2], 255);
        }
    }
}
