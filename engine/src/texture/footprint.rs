//! Filtering the pixel's footprint: the seed's "weighted average of the texels under the
//! pixel's quadrilateral" (FvDFH 16.3.2), approximated as the parallelogram spanned by the
//! texture-space derivatives `d(uv)/dx` and `d(uv)/dy`.
//!
//! - Trilinear mip-mapping (Williams 1983): the level whose texels are as large as the
//!   footprint's longer side, blended with the next one.
//! - Anisotropic: up to [`MAX_ANISOTROPY`] trilinear taps spread along the footprint's major
//!   axis, at the level of its minor side (the footprint assembly of Schilling et al. 1996, a
//!   cheap stand-in for Heckbert's 1989 elliptical weighted average). A long thin footprint at
//!   a grazing angle is neither blurred to its length (trilinear) nor aliased (one tap).
//!
//! Magnification (footprint smaller than a texel) uses the base level, bilinear or, when the
//! sampler says `magFilter` NEAREST, the nearest texel (squares keep their edges).

use glam::{Vec2, Vec4};

use super::image::Texture;
use super::sampler::{Sampler, floor};

/// Most taps along the major axis of an anisotropic footprint.
pub const MAX_ANISOTROPY: u32 = 16;

/// How a texture lookup filters (`--set texture_filter=...`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum TextureFilter {
    /// The base level's nearest texel (point sampling: aliases under minification).
    Nearest,
    /// The base level's four nearest texels, no mip-mapping.
    Bilinear,
    /// Bilinear at the two mip levels around the footprint's size, blended.
    Trilinear,
    /// Trilinear taps along the footprint's major axis (the default).
    #[default]
    Anisotropic,
}

impl TextureFilter {
    /// Parses a `--set texture_filter` value.
    #[must_use]
    pub fn parse(value: &str) -> Option<Self> {
        match value {
            "nearest" => Some(Self::Nearest),
            "bilinear" => Some(Self::Bilinear),
            "trilinear" => Some(Self::Trilinear),
            "anisotropic" => Some(Self::Anisotropic),
            _ => None,
        }
    }

    /// The setting's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Nearest => "nearest",
            Self::Bilinear => "bilinear",
            Self::Trilinear => "trilinear",
            Self::Anisotropic => "anisotropic",
        }
    }
}

/// A pixel's footprint in texture space: the centre and the derivatives along the pixel's
/// x and y, in uv units per pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Footprint {
    /// Texture coordinates at the pixel (sample) position.
    pub uv: Vec2,
    /// d(uv)/dx, per pixel.
    pub ddx: Vec2,
    /// d(uv)/dy, per pixel.
    pub ddy: Vec2,
}

/// The filtered texture value over `footprint`, linear RGBA.
#[must_use]
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn sample_footprint(
    texture: &Texture,
    sampler: &Sampler,
    filter: TextureFilter,
    footprint: &Footprint,
) -> Vec4 {
    let uv = footprint.uv;
    // The footprint's sides in base-level texels.
    let (w, h) = texture.size();
    let size = Vec2::new(w as f32, h as f32);
    let (ax, ay) = (footprint.ddx * size, footprint.ddy * size);
    match filter {
        TextureFilter::Nearest => return sampler.nearest(texture, 0, uv),
        TextureFilter::Bilinear => return magnified(texture, sampler, uv, half_box(ax, ay)),
        TextureFilter::Trilinear | TextureFilter::Anisotropic => {}
    }
    let (lx, ly) = (ax.length(), ay.length());
    let (major, minor, axis, across) = if lx >= ly {
        (lx, ly, footprint.ddx, ay)
    } else {
        (ly, lx, footprint.ddy, ax)
    };
    if !major.is_finite() {
        return magnified(texture, sampler, uv, Vec2::ZERO);
    }
    if filter == TextureFilter::Trilinear || major <= 1.0 {
        let level = level_of(texture, major);
        return trilinear(texture, sampler, uv, level, half_box(ax, ay));
    }
    // Taps along the major axis, each filtering a square of the minor side (or of
    // major / MAX_ANISOTROPY when the footprint is thinner than that).
    let taps = (major / minor.max(1e-6))
        .ceil()
        .clamp(1.0, MAX_ANISOTROPY as f32) as u32;
    let width = major / taps as f32;
    let step = axis / taps as f32;
    let half = half_box(step * size, across);
    let start = uv - 0.5 * axis + 0.5 * step;
    let level = level_of(texture, width);
    let mut sum = Vec4::ZERO;
    for k in 0..taps {
        sum += trilinear(texture, sampler, start + k as f32 * step, level, half);
    }
    sum / taps as f32
}

/// Half the sides of the box bounding the parallelogram spanned by `a` and `b` (texels).
#[inline(always)]
fn half_box(a: Vec2, b: Vec2) -> Vec2 {
    0.5 * (a.abs() + b.abs())
}

/// How far from each end of a level's lod range one level alone is read: the coarser level's
/// weight is the lod fraction remapped continuously from `[BAND, 1 - BAND]` onto `[0, 1]`
/// (GPUs' "brilinear"), so a quarter of all footprints skip the second bilinear lookup.
pub const SINGLE_LEVEL_BAND: f32 = 0.125;

/// The mip levels a footprint `width` base-level texels across reads: `None` when it is no
/// wider than a texel (magnification: the base level), else the finer level and the weight of
/// the next coarser one (0 where one level alone is read, [`SINGLE_LEVEL_BAND`]). Chosen once
/// per pixel, whatever its number of taps.
#[inline(always)]
pub(crate) fn level_of(texture: &Texture, width: f32) -> Option<(usize, f32)> {
    // log2(width) <= 0 (or NaN) exactly when this holds, so no logarithm is taken then.
    if width.is_nan() || width <= 1.0 {
        return None;
    }
    let (level, t) = level_parts(width, (texture.levels.len() - 1) as f32);
    Some((level as usize, t))
}

/// [`level_of`]'s arithmetic for `width > 1` with `last` the coarsest level: the level (an
/// integer) and the next one's weight, by selects only (so the lane path's loop over it
/// compiles to vector code).
#[inline(always)]
pub(crate) fn level_parts(width: f32, last: f32) -> (f32, f32) {
    let lod = log2_approx(width).min(last);
    let l0 = floor(lod);
    let t = ((lod - l0 - SINGLE_LEVEL_BAND) / (1.0 - 2.0 * SINGLE_LEVEL_BAND)).clamp(0.0, 1.0);
    // At t = 1 the coarser level alone (lod < last then, so it exists).
    if t >= 1.0 { (l0 + 1.0, 0.0) } else { (l0, t) }
}

/// `log2(x)` for a finite `x >= 1` within 1.1e-3 (the exponent plus a cubic in the mantissa,
/// exact at powers of two, increasing): the level choice needs no more, and the C library's
/// `log2f` was a call per lane out of the tile pass.
#[inline(always)]
fn log2_approx(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000) - 1.0;
    let [c1, c2, c3] = LOG2_CUBIC;
    exponent as f32 + m * (c1 + m * (c2 + m * c3))
}

/// [`log2_approx`]'s cubic in the mantissa `m - 1`, lowest power first (shared with the AVX2
/// filter, which evaluates it in the same order).
pub(crate) const LOG2_CUBIC: [f32; 3] = [1.420_864_5, -0.577_250_65, 0.156_386_1];

/// Trilinear lookup at the levels [`level_of`] chose (bounded by a box of half-sides `half`
/// texels, used when magnified).
#[inline(always)]
fn trilinear(
    texture: &Texture,
    sampler: &Sampler,
    uv: Vec2,
    level: Option<(usize, f32)>,
    half: Vec2,
) -> Vec4 {
    let Some((l0, t)) = level else {
        return magnified(texture, sampler, uv, half);
    };
    let a = sampler.bilinear(texture, l0, uv);
    if t <= 0.0 || l0 + 1 >= texture.levels.len() {
        return a;
    }
    a.lerp(sampler.bilinear(texture, l0 + 1, uv), t)
}

/// The base level, as the sampler's magnification filter says: bilinear, or (`magFilter`
/// NEAREST) the texels as constant squares integrated over the footprint's box of half-sides
/// `half` texels, which keeps the squares' edges one pixel sharp without aliasing them.
#[inline(always)]
fn magnified(texture: &Texture, sampler: &Sampler, uv: Vec2, half: Vec2) -> Vec4 {
    if sampler.mag_nearest {
        texel_squares(texture, sampler, uv, half)
    } else {
        sampler.bilinear(texture, 0, uv)
    }
}

/// `magFilter` NEAREST's magnification: the base level's texels as constant squares
/// integrated over the box of half-sides `half` texels around `uv`.
#[inline(never)] // rare (glTF asks for it per sampler): kept out of the lane loops
fn texel_squares(texture: &Texture, sampler: &Sampler, uv: Vec2, half: Vec2) -> Vec4 {
    let level = &texture.levels[0];
    let half = half.min(Vec2::splat(1.5));
    if !(half.x > 1e-6 && half.y > 1e-6) {
        return sampler.nearest(texture, 0, uv);
    }
    // Per axis, the texels the box [c - h, c + h] overlaps and by how much.
    let axis = |c: f32, h: f32| {
        let (a, b) = (c - h, c + h);
        let first = super::sampler::floor(a);
        let mut weights = [(0i32, 0.0f32); 4];
        for (k, w) in weights.iter_mut().enumerate() {
            let j = first + k as f32;
            let overlap = (b.min(j + 1.0) - a.max(j)).max(0.0) / (b - a);
            *w = (j as i32, overlap);
        }
        weights
    };
    let cx = sampler.wrap_s.reduce(uv.x) * level.width as f32;
    let cy = sampler.wrap_t.reduce(uv.y) * level.height as f32;
    let table = texture.encoding.table();
    let mut sum = Vec4::ZERO;
    for (y, wy) in axis(cy, half.y) {
        if wy <= 0.0 {
            continue;
        }
        let y = sampler.wrap_t.texel(y, level.height);
        for (x, wx) in axis(cx, half.x) {
            if wx > 0.0 {
                let x = sampler.wrap_s.texel(x, level.width);
                sum += (wx * wy) * super::image::decode(table, level.texel(x, y));
            }
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::texture::TexelEncoding;

    /// An n x n black/white checker of single texels.
    fn checker(n: u32) -> Texture {
        let texels = (0..n * n)
            .map(|i| {
                let c = if (i % n + i / n).is_multiple_of(2) {
                    0
                } else {
                    255
                };
                [c, c, c, 255]
            })
            .collect();
        Texture::from_rgba8("checker", n, n, texels, TexelEncoding::Srgb)
    }

    #[test]
    fn minified_checker_averages_to_linear_grey() {
        let t = checker(64);
        let s = Sampler::default();
        // A footprint of 8 texels square: the mean, linear 0.5, whatever the filter.
        let f = Footprint {
            uv: Vec2::new(0.3, 0.6),
            ddx: Vec2::new(8.0 / 64.0, 0.0),
            ddy: Vec2::new(0.0, 8.0 / 64.0),
        };
        for filter in [TextureFilter::Trilinear, TextureFilter::Anisotropic] {
            let v = sample_footprint(&t, &s, filter, &f);
            assert!((v.x - 0.5).abs() < 0.02, "{filter:?}: {v}");
        }
        // Point sampling gives a texel: 0 or 1.
        let v = sample_footprint(&t, &s, TextureFilter::Nearest, &f);
        assert!(v.x == 0.0 || v.x == 1.0);
    }

    #[test]
    fn anisotropic_keeps_detail_across_a_thin_footprint() {
        // Left half black, right half white: a footprint long in v and thin in u near the edge
        // stays black; trilinear blurs the white half into it.
        let n = 64;
        let texels = (0..n * n)
            .map(|i| {
                let c = if (i % n) < n / 2 { 0 } else { 255 };
                [c, c, c, 255]
            })
            .collect();
        let t = Texture::from_rgba8("halves", n, n, texels, TexelEncoding::Linear);
        let s = Sampler::default();
        let f = Footprint {
            uv: Vec2::new(0.45, 0.5),
            ddx: Vec2::new(1.0 / 64.0, 0.0),
            ddy: Vec2::new(0.0, 16.0 / 64.0),
        };
        let aniso = sample_footprint(&t, &s, TextureFilter::Anisotropic, &f).x;
        let tri = sample_footprint(&t, &s, TextureFilter::Trilinear, &f).x;
        assert!(aniso < 0.05, "anisotropic {aniso}");
        assert!(tri > 0.2, "trilinear {tri}");
    }

    #[test]
    fn magnification_honours_mag_nearest() {
        let t = checker(2);
        let f = Footprint {
            uv: Vec2::new(0.45, 0.25),
            ddx: Vec2::new(0.01, 0.0),
            ddy: Vec2::new(0.0, 0.01),
        };
        let nearest = Sampler {
            mag_nearest: true,
            ..Sampler::default()
        };
        assert_eq!(
            sample_footprint(&t, &nearest, TextureFilter::Anisotropic, &f).x,
            0.0
        );
        // Astride a texel edge the constant squares are integrated: half and half.
        let edge = Footprint {
            uv: Vec2::new(0.5, 0.25),
            ..f
        };
        let v = sample_footprint(&t, &nearest, TextureFilter::Anisotropic, &edge).x;
        assert!((v - 0.5).abs() < 1e-5, "{v}");
        let smooth = sample_footprint(&t, &Sampler::default(), TextureFilter::Anisotropic, &f).x;
        assert!(smooth > 0.0 && smooth < 1.0);
    }

    #[test]
    fn log2_approx_is_close_and_increasing() {
        let mut previous = f32::NEG_INFINITY;
        for k in 0..200_000 {
            let x = 1.0 + k as f32 * 0.01;
            let (got, want) = (log2_approx(x), x.log2());
            assert!((got - want).abs() < 1.1e-3, "{x}: {got} vs {want}");
            assert!(got >= previous, "{x}");
            previous = got;
        }
        for e in 0..120 {
            let x = 2f32.powi(e);
            assert_eq!(log2_approx(x), e as f32);
        }
    }

    #[test]
    fn the_coarser_weight_is_continuous_with_single_level_bands() {
        // Footprint widths sweeping a level: weight 0 (finer alone) near its start, the coarser
        // alone near its end, and no jump anywhere (the blended value moves by small steps).
        let t = checker(256);
        let value = |width: f32| {
            let (l0, w) = level_of(&t, width).unwrap();
            l0 as f32 + w
        };
        let mut previous = value(1.0001);
        for k in 1..4000 {
            let width = 1.0001 + k as f32 * 0.01;
            let v = value(width);
            assert!(
                v >= previous && v - previous < 0.02,
                "{width}: {previous} -> {v}"
            );
            previous = v;
        }
        assert_eq!(level_of(&t, 4.0 * 2f32.powf(0.1)), Some((2, 0.0)));
        assert_eq!(level_of(&t, 4.0 * 2f32.powf(0.9)), Some((3, 0.0)));
    }

    #[test]
    fn parse_names() {
        for f in [
            TextureFilter::Nearest,
            TextureFilter::Bilinear,
            TextureFilter::Trilinear,
            TextureFilter::Anisotropic,
        ] {
            assert_eq!(TextureFilter::parse(f.name()), Some(f));
        }
        assert_eq!(TextureFilter::parse("ewa"), None);
    }
}
