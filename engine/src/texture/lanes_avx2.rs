//! The rasterizer's bilinear, trilinear and anisotropic filter ([`super::lanes`]) written out
//! for AVX2: a span's 8 lanes in one register per quantity, the operations of
//! [`super::footprint::sample_footprint`] in its order (no FMA), so the same bits, tested in
//! `lanes`. The footprint's axes, tap count and level are compares and blends; the wraps and
//! addresses run in i32 lanes; each bilinear corner is two `vpgatherdd` of the eight lanes'
//! 16-bit linear texels (R|G and B|A), from [`Texture::linear`], where all levels lie in one
//! array so a lane's level is only an offset; the lerps and the tap sums run per channel
//! across the lanes. Anisotropic taps are rounds of the same bilinear core.

#![allow(unsafe_code)] // std::arch: loads, stores and gathers

use std::arch::x86_64::{
    __m256, __m256i, _CMP_GE_OQ, _CMP_GT_OQ, _CMP_LT_OQ, _mm256_add_epi32, _mm256_add_ps,
    _mm256_and_ps, _mm256_and_si256, _mm256_andnot_si256, _mm256_blendv_ps, _mm256_castps_si256,
    _mm256_castsi256_ps, _mm256_ceil_ps, _mm256_cmp_ps, _mm256_cmpgt_epi32, _mm256_cvtepi32_ps,
    _mm256_cvtss_f32, _mm256_cvttps_epi32, _mm256_div_ps, _mm256_floor_ps, _mm256_i32gather_epi32,
    _mm256_loadu_ps, _mm256_max_epi32, _mm256_max_ps, _mm256_min_epi32, _mm256_min_epu32,
    _mm256_min_ps, _mm256_movemask_ps, _mm256_mul_ps, _mm256_mullo_epi32, _mm256_or_si256,
    _mm256_permute_ps, _mm256_permute2f128_ps, _mm256_set1_epi32, _mm256_set1_ps,
    _mm256_setr_epi32, _mm256_setzero_ps, _mm256_setzero_si256, _mm256_sqrt_ps, _mm256_srli_epi32,
    _mm256_srlv_epi32, _mm256_storeu_ps, _mm256_sub_epi32, _mm256_sub_ps,
};

use super::footprint::{LOG2_CUBIC, MAX_ANISOTROPY, SINGLE_LEVEL_BAND, TextureFilter};
use super::image::Texture;
use super::lanes::{FootprintLanes, Lanes};
use super::sampler::{Sampler, Wrap};
use super::transform::UvTransform;
use crate::simd::Avx2;

/// [`super::lanes`]' filter of `f`'s first `len` lanes (no `magFilter` NEAREST) after
/// `transform` (`None`: the identity), linear RGB per lane, in the AVX2 build.
#[inline(always)]
pub(super) fn filter_lanes(
    _cpu: Avx2,
    texture: &Texture,
    sampler: &Sampler,
    transform: Option<&UvTransform>,
    filter: TextureFilter,
    f: &FootprintLanes,
    len: usize,
) -> [Lanes; 3] {
    // The gathers' bounds rest on these (`Texture::from_rgba8` makes them so, but the fields
    // are public): a hand-built texture that breaks them panics here instead of reading
    // outside `starts` or `linear`.
    assert!(
        !texture.levels.is_empty()
            && texture.starts.len() == texture.levels.len()
            && !texture.linear.is_empty(),
        "texture: {} levels, {} level starts and {} linear texels do not agree",
        texture.levels.len(),
        texture.starts.len(),
        texture.linear.len()
    );
    // SAFETY: an `Avx2` exists only where the CPU has AVX2 (`Isa::run_with`); the assertion
    // above is what `filter_avx2`'s gathers need of `texture`.
    unsafe { filter_avx2(texture, sampler, transform, filter, f, len) }
}

/// A footprint's lanes in registers: uv, d(uv)/dx, d(uv)/dy.
struct Footprints {
    uv: [__m256; 2],
    ddx: [__m256; 2],
    ddy: [__m256; 2],
}

impl Footprints {
    /// `f`'s lanes after `transform` (`UvTransform::point` of the uvs, `vector` of the
    /// derivatives, in `super::lanes`' order: `(m00 u + m01 v) + t`).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn new(f: &FootprintLanes, transform: Option<&UvTransform>) -> Self {
        let pair = |p: &[Lanes; 2]| [load(&p[0]), load(&p[1])];
        let (uv, ddx, ddy) = (pair(&f.uv), pair(&f.ddx), pair(&f.ddy));
        let Some(transform) = transform else {
            return Self { uv, ddx, ddy };
        };
        let m = transform.0.matrix2;
        let (a, b, c, d) = (
            _mm256_set1_ps(m.x_axis.x),
            _mm256_set1_ps(m.y_axis.x),
            _mm256_set1_ps(m.x_axis.y),
            _mm256_set1_ps(m.y_axis.y),
        );
        let vector = |p: [__m256; 2]| {
            [
                _mm256_add_ps(_mm256_mul_ps(a, p[0]), _mm256_mul_ps(b, p[1])),
                _mm256_add_ps(_mm256_mul_ps(c, p[0]), _mm256_mul_ps(d, p[1])),
            ]
        };
        let t = transform.0.translation;
        let uv = vector(uv);
        Self {
            uv: [
                _mm256_add_ps(uv[0], _mm256_set1_ps(t.x)),
                _mm256_add_ps(uv[1], _mm256_set1_ps(t.y)),
            ],
            ddx: vector(ddx),
            ddy: vector(ddy),
        }
    }
}

/// The largest of the first `len` lanes of `x` (no NaN), at least 1.
#[target_feature(enable = "avx2")]
#[inline]
fn max_live(x: __m256, len: usize) -> f32 {
    let index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let live = _mm256_cmpgt_epi32(_mm256_set1_epi32(len as i32), index);
    let one = _mm256_set1_ps(1.0);
    let x = _mm256_max_ps(_mm256_and_ps(x, _mm256_castsi256_ps(live)), one);
    let x = _mm256_max_ps(x, _mm256_permute2f128_ps::<1>(x, x));
    let x = _mm256_max_ps(x, _mm256_permute_ps::<0b01_00_11_10>(x));
    let x = _mm256_max_ps(x, _mm256_permute_ps::<0b10_11_00_01>(x));
    _mm256_cvtss_f32(x)
}

/// Eight floats as a register.
#[target_feature(enable = "avx2")]
#[inline]
fn load(a: &Lanes) -> __m256 {
    // SAFETY: `a` is eight floats.
    unsafe { _mm256_loadu_ps(a.as_ptr()) }
}

/// A register as eight floats.
#[target_feature(enable = "avx2")]
#[inline]
fn store(x: __m256) -> Lanes {
    let mut a = [0.0; 8];
    // SAFETY: `a` is eight floats.
    unsafe { _mm256_storeu_ps(a.as_mut_ptr(), x) };
    a
}

/// `mask ? b : a` per lane (the sign bit of each lane of `mask`).
#[target_feature(enable = "avx2")]
#[inline]
fn select(mask: __m256, b: __m256, a: __m256) -> __m256 {
    _mm256_blendv_ps(a, b, mask)
}

/// The lerp of glam's `Vec4::lerp`, `a (1 - s) + b s`, in its order.
#[target_feature(enable = "avx2")]
#[inline]
fn lerp(a: __m256, b: __m256, s: __m256) -> __m256 {
    let one = _mm256_set1_ps(1.0);
    _mm256_add_ps(_mm256_mul_ps(a, _mm256_sub_ps(one, s)), _mm256_mul_ps(b, s))
}

/// [`Wrap::reduce`] of each lane.
#[target_feature(enable = "avx2")]
#[inline]
fn reduce(wrap: Wrap, u: __m256) -> __m256 {
    let magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    let finite =
        _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(u, magnitude), _mm256_set1_ps(f32::INFINITY));
    let u = _mm256_and_ps(u, finite);
    match wrap {
        Wrap::Repeat => _mm256_sub_ps(u, _mm256_floor_ps(u)),
        Wrap::MirroredRepeat => {
            let half = _mm256_floor_ps(_mm256_mul_ps(_mm256_set1_ps(0.5), u));
            _mm256_sub_ps(u, _mm256_mul_ps(_mm256_set1_ps(2.0), half))
        }
        Wrap::ClampToEdge => {
            _mm256_min_ps(_mm256_max_ps(u, _mm256_set1_ps(-1.0)), _mm256_set1_ps(2.0))
        }
    }
}

/// [`Wrap::texel`] of each lane's index `k` into `0..n`, for the indices [`reduce`] leaves (a
/// texel of the image or of a neighbouring period).
#[target_feature(enable = "avx2")]
#[inline]
fn wrap_texel(wrap: Wrap, k: __m256i, n: __m256i) -> __m256i {
    let zero = _mm256_setzero_si256();
    match wrap {
        Wrap::Repeat => {
            let k = _mm256_add_epi32(k, _mm256_and_si256(_mm256_cmpgt_epi32(zero, k), n));
            _mm256_sub_epi32(k, _mm256_andnot_si256(_mm256_cmpgt_epi32(n, k), n))
        }
        Wrap::ClampToEdge => _mm256_min_epi32(
            _mm256_max_epi32(k, zero),
            _mm256_sub_epi32(n, _mm256_set1_epi32(1)),
        ),
        Wrap::MirroredRepeat => {
            let n2 = _mm256_add_epi32(n, n);
            let m = _mm256_add_epi32(k, _mm256_and_si256(_mm256_cmpgt_epi32(zero, k), n2));
            let m = _mm256_sub_epi32(m, _mm256_andnot_si256(_mm256_cmpgt_epi32(n2, m), n2));
            let mirrored = _mm256_sub_epi32(_mm256_sub_epi32(n2, _mm256_set1_epi32(1)), m);
            let inside = _mm256_cmpgt_epi32(n, m);
            _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(mirrored),
                _mm256_castsi256_ps(m),
                _mm256_castsi256_ps(inside),
            ))
        }
    }
}

/// Each lane's mip level: its size in texels (i32 and f32) and its first texel in
/// [`Texture::linear`].
#[derive(Clone, Copy)]
struct Levels {
    width: __m256i,
    height: __m256i,
    size: [__m256; 2],
    start: __m256i,
}

impl Levels {
    /// The levels `level` (each within the chain) of `texture`, whose base is `w x h`.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn new(texture: &Texture, (w, h): (u32, u32), level: __m256i) -> Self {
        // Each level halves the one above, at least one texel: the base's side >> level.
        let one = _mm256_set1_epi32(1);
        let side =
            |n: u32| _mm256_max_epi32(_mm256_srlv_epi32(_mm256_set1_epi32(n as i32), level), one);
        let (width, height) = (side(w), side(h));
        // SAFETY: `level` is clamped into 0..levels.len() by the caller, the length of `starts`
        // (asserted in `filter_lanes`).
        let start = unsafe { _mm256_i32gather_epi32::<4>(texture.starts.as_ptr(), level) };
        Self {
            width,
            height,
            size: [_mm256_cvtepi32_ps(width), _mm256_cvtepi32_ps(height)],
            start,
        }
    }
}

/// One channel triple per lane.
type Rgb = [__m256; 3];

/// The linear RGB of texel `index` (clamped into the chain) per lane: two gathers, of the
/// R|G and B|A halves of each 8-byte texel.
#[target_feature(enable = "avx2")]
#[inline]
fn fetch(texture: &Texture, last: __m256i, index: __m256i) -> Rgb {
    let index = _mm256_min_epu32(index, last);
    let base = texture.linear.as_ptr().cast::<i32>();
    // SAFETY: `index` is within `linear` (clamped, unsigned, to its last texel), each texel 8
    // bytes from `base`, its B|A half 4 bytes past its R|G half.
    let (rg, ba) = unsafe {
        (
            _mm256_i32gather_epi32::<8>(base, index),
            _mm256_i32gather_epi32::<8>(base.add(1), index),
        )
    };
    let low = _mm256_set1_epi32(0xffff);
    let unorm = _mm256_set1_ps(1.0 / 65535.0);
    let channel = |x: __m256i| _mm256_mul_ps(_mm256_cvtepi32_ps(x), unorm);
    [
        channel(_mm256_and_si256(rg, low)),
        channel(_mm256_srli_epi32::<16>(rg)),
        channel(_mm256_and_si256(ba, low)),
    ]
}

/// [`super::sampler::Sampler::bilinear`] of each lane at its level, `(u, v)` already reduced.
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::needless_range_loop)] // channels index several arrays alike
fn bilinear(
    texture: &Texture,
    sampler: &Sampler,
    levels: &Levels,
    (u, v): (__m256, __m256),
) -> Rgb {
    let half = _mm256_set1_ps(0.5);
    let one = _mm256_set1_epi32(1);
    let x = _mm256_sub_ps(_mm256_mul_ps(u, levels.size[0]), half);
    let y = _mm256_sub_ps(_mm256_mul_ps(v, levels.size[1]), half);
    let (xf, yf) = (_mm256_floor_ps(x), _mm256_floor_ps(y));
    let (fx, fy) = (_mm256_sub_ps(x, xf), _mm256_sub_ps(y, yf));
    let (x0, y0) = (_mm256_cvttps_epi32(xf), _mm256_cvttps_epi32(yf));
    let (x1, y1) = (_mm256_add_epi32(x0, one), _mm256_add_epi32(y0, one));
    let (x0, x1) = (
        wrap_texel(sampler.wrap_s, x0, levels.width),
        wrap_texel(sampler.wrap_s, x1, levels.width),
    );
    let row = |y: __m256i| {
        let y = wrap_texel(sampler.wrap_t, y, levels.height);
        _mm256_add_epi32(_mm256_mullo_epi32(y, levels.width), levels.start)
    };
    let (r0, r1) = (row(y0), row(y1));
    let last = _mm256_set1_epi32(texture.linear.len() as i32 - 1);
    let texel = |r: __m256i, x: __m256i| fetch(texture, last, _mm256_add_epi32(r, x));
    let (t00, t01, t10, t11) = (texel(r0, x0), texel(r0, x1), texel(r1, x0), texel(r1, x1));
    // Plain indexing, no `array::from_fn`: a closure passed to a function without the
    // target feature would not be inlined.
    let mut out = [fx; 3];
    for c in 0..3 {
        let top = lerp(t00[c], t01[c], fx);
        let bottom = lerp(t10[c], t11[c], fx);
        out[c] = lerp(top, bottom, fy);
    }
    out
}

/// The filter, compiled for AVX2.
#[target_feature(enable = "avx2")]
#[allow(clippy::needless_range_loop)] // channels and axes index several arrays alike
fn filter_avx2(
    texture: &Texture,
    sampler: &Sampler,
    transform: Option<&UvTransform>,
    filter: TextureFilter,
    f: &FootprintLanes,
    len: usize,
) -> [Lanes; 3] {
    let (w, h) = texture.size();
    let zero = _mm256_setzero_ps();
    let one = _mm256_set1_ps(1.0);
    let f = Footprints::new(f, transform);
    let uv = f.uv;
    let (mut start, mut step) = (uv, [zero; 2]);
    let (mut count, mut level, mut weight) = (one, _mm256_setzero_si256(), zero);
    let last = (texture.levels.len() - 1) as i32;
    if filter != TextureFilter::Bilinear {
        // sample_footprint's choices per lane as blends of its branches' values.
        let size = [_mm256_set1_ps(w as f32), _mm256_set1_ps(h as f32)];
        let (ddx, ddy) = (f.ddx, f.ddy);
        let length = |d: [__m256; 2]| {
            let (a, b) = (_mm256_mul_ps(d[0], size[0]), _mm256_mul_ps(d[1], size[1]));
            _mm256_sqrt_ps(_mm256_add_ps(_mm256_mul_ps(a, a), _mm256_mul_ps(b, b)))
        };
        let (lx, ly) = (length(ddx), length(ddy));
        let along_x = _mm256_cmp_ps::<_CMP_GE_OQ>(lx, ly);
        let major = select(along_x, lx, ly);
        let minor = select(along_x, ly, lx);
        let axis = [
            select(along_x, ddx[0], ddy[0]),
            select(along_x, ddx[1], ddy[1]),
        ];
        // Not finite: magnified (level 0 alone, one tap at the centre).
        let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(major, _mm256_set1_ps(f32::INFINITY));
        let spread = if filter == TextureFilter::Anisotropic {
            _mm256_and_ps(finite, _mm256_cmp_ps::<_CMP_GT_OQ>(major, one))
        } else {
            zero
        };
        let ratio = _mm256_div_ps(major, _mm256_max_ps(minor, _mm256_set1_ps(1e-6)));
        let taps = _mm256_min_ps(
            _mm256_max_ps(_mm256_ceil_ps(ratio), one),
            _mm256_set1_ps(MAX_ANISOTROPY as f32),
        );
        let n = select(spread, taps, one);
        let half = _mm256_set1_ps(0.5);
        for c in 0..2 {
            let s = _mm256_div_ps(axis[c], n);
            let first = _mm256_add_ps(
                _mm256_sub_ps(uv[c], _mm256_mul_ps(half, axis[c])),
                _mm256_mul_ps(half, s),
            );
            start[c] = select(spread, first, uv[c]);
            step[c] = _mm256_and_ps(s, spread);
        }
        count = n;
        let width = _mm256_and_ps(_mm256_div_ps(major, n), finite);
        let (l, t) = level_parts(_mm256_max_ps(width, one), last as f32);
        // level_of's None (no wider than a texel, or NaN): the base level alone.
        let minified = _mm256_cmp_ps::<_CMP_GT_OQ>(width, one);
        level = _mm256_and_si256(_mm256_cvttps_epi32(l), _mm256_castps_si256(minified));
        weight = _mm256_and_ps(t, minified);
    }
    let live = (1u32 << len) - 1;
    // One round of taps but where a lane's footprint is spread.
    let rounds = if filter == TextureFilter::Anisotropic {
        max_live(count, len) as u32
    } else {
        1
    };
    let blend = _mm256_cmp_ps::<_CMP_GT_OQ>(weight, zero);
    let any_coarser = _mm256_movemask_ps(blend) as u32 & live != 0;
    // The levels once per span, whatever the tap count (clamped: the gathers' bound).
    let top = _mm256_set1_epi32(last);
    let level = _mm256_min_epi32(_mm256_max_epi32(level, _mm256_setzero_si256()), top);
    let finer = Levels::new(texture, (w, h), level);
    let coarser = Levels::new(
        texture,
        (w, h),
        _mm256_min_epi32(_mm256_add_epi32(level, _mm256_set1_epi32(1)), top),
    );
    let mut sum = [zero; 3];
    for k in 0..rounds {
        let kf = _mm256_set1_ps(k as f32);
        let u = _mm256_add_ps(start[0], _mm256_mul_ps(kf, step[0]));
        let v = _mm256_add_ps(start[1], _mm256_mul_ps(kf, step[1]));
        let at = (reduce(sampler.wrap_s, u), reduce(sampler.wrap_t, v));
        let mut c = bilinear(texture, sampler, &finer, at);
        if any_coarser {
            let d = bilinear(texture, sampler, &coarser, at);
            for i in 0..3 {
                c[i] = select(blend, lerp(c[i], d[i], weight), c[i]);
            }
        }
        let taken = _mm256_cmp_ps::<_CMP_LT_OQ>(kf, count);
        for i in 0..3 {
            sum[i] = _mm256_add_ps(sum[i], _mm256_and_ps(c[i], taken));
        }
    }
    [
        store(_mm256_div_ps(sum[0], count)),
        store(_mm256_div_ps(sum[1], count)),
        store(_mm256_div_ps(sum[2], count)),
    ]
}

/// [`super::footprint::level_parts`] per lane: the level (an integer) and the coarser one's
/// weight for `width >= 1`, `last` the coarsest level.
#[target_feature(enable = "avx2")]
#[inline]
fn level_parts(width: __m256, last: f32) -> (__m256, __m256) {
    // log2_approx: the exponent plus the cubic in the mantissa, in its order.
    let bits = _mm256_castps_si256(width);
    let exponent = _mm256_cvtepi32_ps(_mm256_sub_epi32(
        _mm256_and_si256(_mm256_srli_epi32::<23>(bits), _mm256_set1_epi32(0xff)),
        _mm256_set1_epi32(127),
    ));
    let mantissa = _mm256_or_si256(
        _mm256_and_si256(bits, _mm256_set1_epi32(0x007f_ffff)),
        _mm256_set1_epi32(0x3f80_0000),
    );
    let one = _mm256_set1_ps(1.0);
    let m = _mm256_sub_ps(_mm256_castsi256_ps(mantissa), one);
    let [c1, c2, c3] = LOG2_CUBIC;
    let (c1, c2, c3) = (_mm256_set1_ps(c1), _mm256_set1_ps(c2), _mm256_set1_ps(c3));
    let cubic = _mm256_mul_ps(
        m,
        _mm256_add_ps(
            c1,
            _mm256_mul_ps(m, _mm256_add_ps(c2, _mm256_mul_ps(m, c3))),
        ),
    );
    let lod = _mm256_min_ps(_mm256_add_ps(exponent, cubic), _mm256_set1_ps(last));
    let l0 = _mm256_floor_ps(lod);
    let t = _mm256_div_ps(
        _mm256_sub_ps(_mm256_sub_ps(lod, l0), _mm256_set1_ps(SINGLE_LEVEL_BAND)),
        _mm256_set1_ps(1.0 - 2.0 * SINGLE_LEVEL_BAND),
    );
    let t = _mm256_min_ps(_mm256_max_ps(t, _mm256_setzero_ps()), one);
    // At t = 1 the coarser level alone.
    let coarser = _mm256_cmp_ps::<_CMP_GE_OQ>(t, one);
    (
        select(coarser, _mm256_add_ps(l0, one), l0),
        select(coarser, _mm256_setzero_ps(), t),
    )
}
