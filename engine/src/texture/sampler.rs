//! Texture sampler state (glTF 2.0, 3.8.4): how coordinates outside [0, 1] wrap, and the
//! lookups at one mip level (nearest texel, bilinear).
//!
//! Texel centres sit at `(i + 0.5) / size`; uv (0, 0) is the image's top-left corner.

use glam::{Vec2, Vec4};

use super::image::{MipLevel, Texture, decode};

/// What happens to texel coordinates outside the image, per axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Wrap {
    /// The image tiles the plane (glTF's default, `REPEAT` 10497).
    #[default]
    Repeat,
    /// The edge texel continues (`CLAMP_TO_EDGE` 33071).
    ClampToEdge,
    /// Every other tile is mirrored (`MIRRORED_REPEAT` 33648).
    MirroredRepeat,
}

impl Wrap {
    /// glTF's enum value to a wrap mode (`None` for an unknown value).
    #[must_use]
    pub fn from_gl(value: u32) -> Option<Self> {
        match value {
            10497 => Some(Self::Repeat),
            33071 => Some(Self::ClampToEdge),
            33648 => Some(Self::MirroredRepeat),
            _ => None,
        }
    }

    /// Integer texel index `i` wrapped into `0..n`.
    #[must_use]
    #[inline(always)]
    pub fn texel(self, i: i32, n: u32) -> u32 {
        // Inside the image (most lookups): one unsigned compare, no division.
        if (i as u32) < n {
            return i as u32;
        }
        let n = n as i32;
        match self {
            Self::Repeat => i.rem_euclid(n) as u32,
            Self::ClampToEdge => i.clamp(0, n - 1) as u32,
            Self::MirroredRepeat => {
                let m = i.rem_euclid(2 * n);
                (if m < n { m } else { 2 * n - 1 - m }) as u32
            }
        }
    }

    /// A coordinate brought near [0, 1] without changing what it samples (so f32 keeps its
    /// precision and the integer conversion cannot saturate for large uv).
    #[must_use]
    #[inline(always)]
    pub fn reduce(self, u: f32) -> f32 {
        let u = if u.is_finite() { u } else { 0.0 };
        match self {
            Self::Repeat => u - floor(u),
            Self::MirroredRepeat => u - 2.0 * floor(0.5 * u),
            Self::ClampToEdge => u.clamp(-1.0, 2.0),
        }
    }
}

/// `x.floor()` without the C library's `floorf` (a call per lookup in the baseline x86_64
/// build, which has no rounding instruction); equal to it for every finite `x`, zeros' signs
/// included, NaN stays NaN. Selects only (no saturating integer conversion), so a loop over
/// lanes of it compiles to vector code.
#[must_use]
#[inline(always)]
pub fn floor(x: f32) -> f32 {
    // From 2^23 on every f32 is an integer; below it, adding and taking away 2^23 rounds |x|
    // to the nearest integer (the sum's unit in the last place is 1).
    const BIG: f32 = 8_388_608.0;
    let a = x.abs();
    let nearest = if a < BIG {
        ((a + BIG) - BIG).copysign(x)
    } else {
        x
    };
    nearest - if nearest > x { 1.0 } else { 0.0 }
}

/// An integral `x` with `|x| <= 2^22` as `i32`, equal to `x as i32` there: adding 1.5 x 2^23
/// puts the integer in the low bits of the mantissa. Bit operations only, where `as i32`
/// saturates (NaN and range checks), which kept the lane loops scalar.
#[must_use]
#[inline(always)]
pub fn integral_to_i32(x: f32) -> i32 {
    const MAGIC: f32 = 12_582_912.0;
    (x + MAGIC).to_bits().wrapping_sub(MAGIC.to_bits()) as i32
}

/// A glTF sampler: wrap modes per axis and whether magnification keeps texels square
/// (`magFilter` NEAREST).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Sampler {
    /// Along u (glTF `wrapS`).
    pub wrap_s: Wrap,
    /// Along v (glTF `wrapT`).
    pub wrap_t: Wrap,
    /// `magFilter` NEAREST: texels larger than a pixel show as constant squares.
    pub mag_nearest: bool,
}

impl Sampler {
    /// The texel nearest to `uv` at `level`, linear RGBA.
    #[must_use]
    #[inline(always)]
    pub fn nearest(&self, texture: &Texture, level: usize, uv: Vec2) -> Vec4 {
        let l = &texture.levels[level];
        let x = floor(self.wrap_s.reduce(uv.x) * l.width as f32) as i32;
        let y = floor(self.wrap_t.reduce(uv.y) * l.height as f32) as i32;
        let (x, y) = (
            self.wrap_s.texel(x, l.width),
            self.wrap_t.texel(y, l.height),
        );
        decode(texture.encoding.table(), l.texel(x, y))
    }

    /// The four texels around `uv` at `level`, weighted by distance (bilinear), linear RGBA,
    /// from the level's 16-bit linear copy.
    #[must_use]
    #[inline(always)]
    pub fn bilinear(&self, texture: &Texture, level: usize, uv: Vec2) -> Vec4 {
        let l: &MipLevel = &texture.levels[level];
        let x = self.wrap_s.reduce(uv.x) * l.width as f32 - 0.5;
        let y = self.wrap_t.reduce(uv.y) * l.height as f32 - 0.5;
        let (x0, y0) = (floor(x), floor(y));
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i32, y0 as i32);
        let (xa, xb) = (
            self.wrap_s.texel(x0, l.width) as usize,
            self.wrap_s.texel(x0 + 1, l.width) as usize,
        );
        let (ya, yb) = (
            self.wrap_t.texel(y0, l.height) as usize * l.width as usize,
            self.wrap_t.texel(y0 + 1, l.height) as usize * l.width as usize,
        );
        // The linear copy: one load per texel (the lane path reads it alike, same bits).
        let top = texture
            .filtered(l, ya + xa)
            .lerp(texture.filtered(l, ya + xb), fx);
        let bottom = texture
            .filtered(l, yb + xa)
            .lerp(texture.filtered(l, yb + xb), fx);
        top.lerp(bottom, fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::TexelEncoding;

    #[test]
    fn floor_matches_the_library_floor() {
        let specials = [
            -1.0,
            -0.5,
            -1e-30,
            0.0,
            1e-30,
            0.5,
            0.999_999_9,
            1.0,
            8_388_607.5,
        ];
        // Steps of 0.37 over +-37,000, then a geometric sweep up to 1e12 (past i32 and 2^23).
        let steps = (-100_000..100_000).map(|k| k as f32 * 0.37);
        let sweep = (0..400).map(|k| 1.1f32.powi(k) * 1e-4);
        for x in specials.into_iter().chain(steps).chain(sweep) {
            for x in [x, -x] {
                assert_eq!(floor(x), x.floor(), "{x}");
            }
        }
        for x in [0.0f32, -0.0] {
            assert_eq!(floor(x).to_bits(), x.floor().to_bits());
        }
        assert!(floor(f32::NAN).is_nan());
        assert_eq!(floor(f32::INFINITY), f32::INFINITY);
    }

    #[test]
    fn integral_to_i32_matches_the_cast() {
        let edge = 1i32 << 22;
        let all = (-edge..=edge)
            .step_by(7)
            .chain([-edge, -1, 0, 1, edge - 1, edge]);
        for i in all {
            let x = i as f32;
            assert_eq!(integral_to_i32(x), x as i32, "{i}");
        }
        assert_eq!(integral_to_i32(-0.0), 0);
    }

    #[test]
    fn wrap_modes_at_and_past_the_edges() {
        let n = 4;
        let at = |w: Wrap| (-5..9).map(|i| w.texel(i, n)).collect::<Vec<_>>();
        assert_eq!(at(Wrap::Repeat), [3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0]);
        assert_eq!(
            at(Wrap::ClampToEdge),
            [0, 0, 0, 0, 0, 0, 1, 2, 3, 3, 3, 3, 3, 3]
        );
        assert_eq!(
            at(Wrap::MirroredRepeat),
            [3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]
        );
    }

    /// A 4x1 linear texture with codes 0, 85, 170, 255.
    fn ramp() -> Texture {
        let texels = [0u8, 85, 170, 255].map(|c| [c, c, c, 255]).to_vec();
        Texture::from_rgba8("ramp", 4, 1, texels, TexelEncoding::Linear)
    }

    #[test]
    fn nearest_and_bilinear_follow_wrap() {
        let t = ramp();
        let sample = |wrap_s: Wrap, u: f32, bilinear: bool| {
            let s = Sampler {
                wrap_s,
                ..Sampler::default()
            };
            let uv = Vec2::new(u, 0.5);
            if bilinear {
                s.bilinear(&t, 0, uv).x
            } else {
                s.nearest(&t, 0, uv).x
            }
        };
        // Texel centres are exact.
        assert!((sample(Wrap::Repeat, 0.375, true) - 1.0 / 3.0).abs() < 1e-6);
        // Between the last and first texel, repeat blends 1 and 0; clamp stays at 1.
        assert!((sample(Wrap::Repeat, 1.0, true) - 0.5).abs() < 1e-6);
        assert!((sample(Wrap::ClampToEdge, 1.0, true) - 1.0).abs() < 1e-6);
        // Mirrored: u = 1.1 reads like u = 0.9.
        assert_eq!(
            sample(Wrap::MirroredRepeat, 1.1, false),
            sample(Wrap::Repeat, 0.9, false)
        );
        assert_eq!(sample(Wrap::Repeat, -0.1, false), 1.0);
        assert_eq!(sample(Wrap::ClampToEdge, -0.1, false), 0.0);
        // Huge and non-finite coordinates stay in range.
        assert!(sample(Wrap::Repeat, 1e20, true).is_finite());
        assert!(sample(Wrap::MirroredRepeat, f32::NAN, true).is_finite());
    }
}
