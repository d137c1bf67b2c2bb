//! Texel encodings: 8-bit sRGB colour (glTF's base colour and emissive maps) or 8-bit linear
//! data (occlusion, heights), decoded through a 256-entry table (IEC 61966-2-1 for sRGB).
//!
//! The codes stay 8-bit in memory; the filters read each level's 16-bit linear copy
//! ([`super::image::MipLevel::linear`]), made through these tables at load. Filtering always
//! averages linear values, never the codes.

use std::sync::LazyLock;

use crate::display::srgb::{linear_to_srgb, srgb_to_linear};

/// How a texel's 8-bit codes map to linear values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum TexelEncoding {
    /// sRGB-encoded colour channels (alpha is always linear).
    #[default]
    Srgb,
    /// Linear codes, `c / 255`.
    Linear,
}

static SRGB_TO_LINEAR: LazyLock<[f32; 256]> =
    LazyLock::new(|| std::array::from_fn(|c| srgb_to_linear(c as f32 / 255.0)));

static LINEAR: LazyLock<[f32; 256]> = LazyLock::new(|| std::array::from_fn(|c| c as f32 / 255.0));

impl TexelEncoding {
    /// The table from an 8-bit code to its linear value, for the colour channels.
    #[must_use]
    #[inline]
    pub fn table(self) -> &'static [f32; 256] {
        match self {
            Self::Srgb => &SRGB_TO_LINEAR,
            Self::Linear => &LINEAR,
        }
    }

    /// A linear value in [0, 1] to its nearest 8-bit code (clamped; NaN gives 0).
    #[must_use]
    #[inline]
    pub fn encode(self, linear: f32) -> u8 {
        let x = if linear.is_nan() {
            0.0
        } else {
            linear.clamp(0.0, 1.0)
        };
        let v = match self {
            Self::Srgb => linear_to_srgb(x),
            Self::Linear => x,
        };
        (v * 255.0).round() as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_round_trips_every_code() {
        for encoding in [TexelEncoding::Srgb, TexelEncoding::Linear] {
            for c in 0..=255u8 {
                assert_eq!(encoding.encode(encoding.table()[c as usize]), c);
            }
        }
    }

    #[test]
    fn srgb_midpoint_is_not_linear_midpoint() {
        // Code 188 is linear 0.50 (0.7354 encoded); code 128 is linear 0.216.
        assert_eq!(TexelEncoding::Srgb.encode(0.5), 188);
        assert!((TexelEncoding::Srgb.table()[128] - 0.2158).abs() < 1e-3);
    }
}
