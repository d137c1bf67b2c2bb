//! Footprint filtering for a rasterizer span's [`LANES`] samples at once: the arithmetic of
//! [`super::footprint::sample_footprint`] lane by lane (so the same bits), laid out as arrays
//! per quantity so the address arithmetic, the lerps and the sums compile to vector code and
//! only the texel reads stay one by one. The level and tap count are chosen once per lane; a
//! span runs as many tap rounds as its longest footprint needs, lanes past their own count
//! adding nothing.
//!
//! Point sampling (`texture_filter=nearest`) and the `KHR_texture_transform` run as lane
//! arrays too; `magFilter` NEAREST (the texel squares' box integral, rare) takes the scalar
//! path per lane.

use glam::{Vec2, Vec4};

use super::footprint::{MAX_ANISOTROPY, TextureFilter, level_parts, sample_footprint};
use super::image::{MipLevel, Texture};
use super::sampler::{Sampler, Wrap, floor, integral_to_i32};
use super::{Footprint, TextureMap, UvTransform};
use crate::raster::LANES;
use crate::simd::Avx2;

/// Lanes of one `[f32; LANES]` per quantity.
pub type Lanes = [f32; LANES];

/// A span's footprints in one texture coordinate set: uv and its derivatives per pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootprintLanes {
    /// u and v per lane.
    pub uv: [Lanes; 2],
    /// d(u, v)/dx per lane.
    pub ddx: [Lanes; 2],
    /// d(u, v)/dy per lane.
    pub ddy: [Lanes; 2],
}

impl FootprintLanes {
    /// Lane `l` as one footprint.
    #[must_use]
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Footprint {
        Footprint {
            uv: Vec2::new(self.uv[0][l], self.uv[1][l]),
            ddx: Vec2::new(self.ddx[0][l], self.ddx[1][l]),
            ddy: Vec2::new(self.ddy[0][l], self.ddy[1][l]),
        }
    }
}

impl TextureMap {
    /// [`TextureMap::sample`] at the first `len` lanes of `sets`, linear RGB per lane (lanes
    /// past `len` are unspecified). In the tile pass's AVX2 build (`simd`) the bilinear,
    /// trilinear and anisotropic filters run as explicit AVX2 ([`super::lanes_avx2`]).
    #[must_use]
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    #[allow(clippy::needless_range_loop)] // lanes index several arrays alike
    pub(crate) fn sample_lanes(
        &self,
        simd: Option<Avx2>,
        filter: TextureFilter,
        sets: &[FootprintLanes; 2],
        len: usize,
    ) -> [Lanes; 3] {
        let set = &sets[usize::from(self.tex_coord.min(1))];
        let identity = self.transform.is_identity();
        if filter == TextureFilter::Nearest {
            // A point sample: the derivatives are not read, so not transformed.
            let uv = if identity {
                set.uv
            } else {
                transform_points(&self.transform, &set.uv)
            };
            return nearest_lanes(&self.texture, &self.sampler, &uv);
        }
        // The AVX2 filter transforms the uvs in its registers (a copy of the lanes chosen by
        // reference here was compiled to a select per float).
        #[cfg(target_arch = "x86_64")]
        if let Some(cpu) = simd.filter(|_| !self.sampler.mag_nearest) {
            let transform = (!identity).then_some(&self.transform);
            let (texture, sampler) = (&self.texture, &self.sampler);
            return super::lanes_avx2::filter_lanes(
                cpu, texture, sampler, transform, filter, set, len,
            );
        }
        let _ = simd;
        let transformed;
        let f = if identity {
            set
        } else {
            transformed = transform_lanes(&self.transform, set);
            &transformed
        };
        if self.sampler.mag_nearest {
            let mut out = [[0.0; LANES]; 3];
            for l in 0..len {
                let c = sample_footprint(&self.texture, &self.sampler, filter, &f.lane(l));
                (out[0][l], out[1][l], out[2][l]) = (c.x, c.y, c.z);
            }
            return out;
        }
        filter_lanes(&self.texture, &self.sampler, filter, f, len)
    }
}

/// [`UvTransform::point`] of every lane's uv and [`UvTransform::vector`] of its derivatives,
/// as lane arrays (glam's `Affine2` operations in its order, `(m00 u + m01 v) + t`, so the
/// same bits as the scalar path).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn transform_lanes(transform: &UvTransform, f: &FootprintLanes) -> FootprintLanes {
    FootprintLanes {
        uv: transform_points(transform, &f.uv),
        ddx: transform_vectors(transform, &f.ddx),
        ddy: transform_vectors(transform, &f.ddy),
    }
}

/// [`UvTransform::vector`] of every lane: `m00 u + m01 v`, `m10 u + m11 v`.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn transform_vectors(transform: &UvTransform, p: &[Lanes; 2]) -> [Lanes; 2] {
    let m = transform.0.matrix2;
    let (a, b, c, d) = (m.x_axis.x, m.y_axis.x, m.x_axis.y, m.y_axis.y);
    let mut out = [[0.0f32; LANES]; 2];
    for l in 0..LANES {
        out[0][l] = a * p[0][l] + b * p[1][l];
        out[1][l] = c * p[0][l] + d * p[1][l];
    }
    out
}

/// [`UvTransform::point`] of every lane: the linear part, then the translation.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn transform_points(transform: &UvTransform, p: &[Lanes; 2]) -> [Lanes; 2] {
    let t = transform.0.translation;
    let mut out = transform_vectors(transform, p);
    for l in 0..LANES {
        out[0][l] += t.x;
        out[1][l] += t.y;
    }
    out
}

/// [`Sampler::nearest`] at the base level for every lane: the wraps, floors and indices as
/// lane arrays, then one texel read and decode per lane (the same bits).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn nearest_lanes(texture: &Texture, sampler: &Sampler, uv: &[Lanes; 2]) -> [Lanes; 3] {
    let level = &texture.levels[0];
    let (w, h) = (level.width, level.height);
    let (mut x, mut y) = (uv[0], uv[1]);
    reduce_lanes(sampler.wrap_s, &mut x);
    reduce_lanes(sampler.wrap_t, &mut y);
    for l in 0..LANES {
        x[l] = floor(x[l] * w as f32);
        y[l] = floor(y[l] * h as f32);
    }
    let small = fits_by_bits(w, h);
    let (mut xi, mut yi) = (to_i32_lanes(&x, small), to_i32_lanes(&y, small));
    wrap_lanes(sampler.wrap_s, &mut xi, &[w; LANES]);
    wrap_lanes(sampler.wrap_t, &mut yi, &[h; LANES]);
    let mut index = [0usize; LANES];
    for l in 0..LANES {
        index[l] = yi[l] as usize * w as usize + xi[l] as usize;
    }
    let table = texture.encoding.table();
    let mut out = [[0.0f32; LANES]; 3];
    for l in 0..LANES {
        let c = level.texels[index[l]];
        out[0][l] = table[c[0] as usize];
        out[1][l] = table[c[1] as usize];
        out[2][l] = table[c[2] as usize];
    }
    out
}

/// Per lane: where the first tap sits, the step between taps, their count, and the levels.
struct Taps {
    start: [Lanes; 2],
    step: [Lanes; 2],
    /// An integer, as f32 (compared and divided by as such).
    count: Lanes,
    /// The finer level and the coarser one's weight (0: the finer alone).
    level: [u32; LANES],
    weight: Lanes,
}

/// Bilinear, trilinear or anisotropic filtering (no `magFilter` NEAREST) of `f`'s lanes.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn filter_lanes(
    texture: &Texture,
    sampler: &Sampler,
    filter: TextureFilter,
    f: &FootprintLanes,
    len: usize,
) -> [Lanes; 3] {
    let (w, h) = texture.size();
    let size = Vec2::new(w as f32, h as f32);
    let mut taps = Taps {
        start: f.uv,
        step: [[0.0; LANES]; 2],
        count: [1.0; LANES],
        level: [0; LANES],
        weight: [0.0; LANES],
    };
    if filter != TextureFilter::Bilinear {
        // sample_footprint's choices lane by lane as selects (its branches' values, the same
        // bits), so the loop compiles to vector code.
        let anisotropic = filter == TextureFilter::Anisotropic;
        let last = (texture.levels.len() - 1) as f32;
        for l in 0..LANES {
            let (ax, ay) = (f.ddx[0][l] * size.x, f.ddx[1][l] * size.y);
            let (bx, by) = (f.ddy[0][l] * size.x, f.ddy[1][l] * size.y);
            let (lx, ly) = ((ax * ax + ay * ay).sqrt(), (bx * bx + by * by).sqrt());
            let along_x = lx >= ly;
            let (major, minor) = if along_x { (lx, ly) } else { (ly, lx) };
            let axis = if along_x {
                [f.ddx[0][l], f.ddx[1][l]]
            } else {
                [f.ddy[0][l], f.ddy[1][l]]
            };
            // Not finite: magnified (level 0 alone, one tap at the centre).
            let finite = major.is_finite();
            let spread = finite && anisotropic && major > 1.0;
            let n = if spread {
                (major / minor.max(1e-6))
                    .ceil()
                    .clamp(1.0, MAX_ANISOTROPY as f32)
            } else {
                1.0
            };
            for c in 0..2 {
                let step = axis[c] / n;
                let start = f.uv[c][l] - 0.5 * axis[c] + 0.5 * step;
                taps.start[c][l] = if spread { start } else { f.uv[c][l] };
                taps.step[c][l] = if spread { step } else { 0.0 };
            }
            taps.count[l] = n;
            let width = if finite { major / n } else { 0.0 };
            let (level, t) = level_parts(width.max(1.0), last);
            // level_of's None (no wider than a texel, or NaN): the base level alone.
            let minified = width > 1.0;
            // level <= 31: exact by bits, where `as` would saturate and keep the loop scalar.
            taps.level[l] = if minified {
                integral_to_i32(level) as u32
            } else {
                0
            };
            taps.weight[l] = if minified { t } else { 0.0 };
        }
    }
    let rounds = taps.count[..len].iter().fold(1.0f32, |m, &c| m.max(c)) as u32;
    let last = texture.levels.len() - 1;
    let (mut finer, mut coarser) = ([&texture.levels[0]; LANES], [&texture.levels[0]; LANES]);
    for l in 0..LANES {
        let level = taps.level[l] as usize;
        finer[l] = &texture.levels[level];
        coarser[l] = &texture.levels[(level + 1).min(last)];
    }
    let small = fits_by_bits(w, h);
    let any_coarser = taps.weight[..len].iter().any(|&t| t > 0.0);
    let (mut u, mut v) = ([0.0f32; LANES], [0.0f32; LANES]);
    // Each lane's RGBA as one vector through the taps (the lerps and sums in SSE lanes).
    let mut sum = [Vec4::ZERO; LANES];
    for k in 0..rounds {
        let kf = k as f32;
        for l in 0..LANES {
            u[l] = taps.start[0][l] + kf * taps.step[0][l];
            v[l] = taps.start[1][l] + kf * taps.step[1][l];
        }
        let mut c = bilinear_lanes(texture, sampler, &finer, (&u, &v), small);
        if any_coarser {
            let d = bilinear_lanes(texture, sampler, &coarser, (&u, &v), small);
            for l in 0..LANES {
                let t = taps.weight[l];
                c[l] = if t > 0.0 { c[l].lerp(d[l], t) } else { c[l] };
            }
        }
        for l in 0..LANES {
            sum[l] += if kf < taps.count[l] { c[l] } else { Vec4::ZERO };
        }
    }
    let mut out = [[0.0f32; LANES]; 3];
    for l in 0..LANES {
        let c = sum[l] / taps.count[l];
        (out[0][l], out[1][l], out[2][l]) = (c.x, c.y, c.z);
    }
    out
}

/// [`Sampler::bilinear`] at every lane, each at its own level, linear RGBA per lane. Plain
/// loops over fixed-size arrays (no `array::from_fn`, whose closures were left out of line
/// here).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn bilinear_lanes(
    texture: &Texture,
    sampler: &Sampler,
    levels: &[&MipLevel; LANES],
    (u, v): (&Lanes, &Lanes),
    small: bool,
) -> [Vec4; LANES] {
    let (mut fx, mut fy) = ([0.0f32; LANES], [0.0f32; LANES]);
    let (mut x1, mut y1) = ([0i32; LANES], [0i32; LANES]);
    let (mut w, mut h) = ([0u32; LANES], [0u32; LANES]);
    for l in 0..LANES {
        (w[l], h[l]) = (levels[l].width, levels[l].height);
    }
    // Each step one loop over the lanes, the wrap's match outside it, so each compiles to
    // vector code (the texel reads aside).
    let (mut x, mut y) = (*u, *v);
    reduce_lanes(sampler.wrap_s, &mut x);
    reduce_lanes(sampler.wrap_t, &mut y);
    for l in 0..LANES {
        x[l] = x[l] * w[l] as f32 - 0.5;
        y[l] = y[l] * h[l] as f32 - 0.5;
    }
    let (mut xf, mut yf) = ([0.0f32; LANES], [0.0f32; LANES]);
    for l in 0..LANES {
        (xf[l], yf[l]) = (floor(x[l]), floor(y[l]));
        (fx[l], fy[l]) = (x[l] - xf[l], y[l] - yf[l]);
    }
    let (mut x0, mut y0) = (to_i32_lanes(&xf, small), to_i32_lanes(&yf, small));
    for l in 0..LANES {
        (x1[l], y1[l]) = (x0[l] + 1, y0[l] + 1);
    }
    wrap_lanes(sampler.wrap_s, &mut x0, &w);
    wrap_lanes(sampler.wrap_s, &mut x1, &w);
    wrap_lanes(sampler.wrap_t, &mut y0, &h);
    wrap_lanes(sampler.wrap_t, &mut y1, &h);
    let (mut r0, mut r1) = ([0usize; LANES], [0usize; LANES]);
    for l in 0..LANES {
        r0[l] = y0[l] as usize * w[l] as usize;
        r1[l] = y1[l] as usize * w[l] as usize;
    }
    // The texel reads: one 8-byte load per texel from the 16-bit linear copy (four channels,
    // no table), then the lerps on the lane's RGBA vector, in the scalar path's order.
    // (AVX2's gathers of the 8-bit codes and of the table measured 15% slower than loads.)
    let mut out = [Vec4::ZERO; LANES];
    for l in 0..LANES {
        let level = levels[l];
        let (a, b) = (x0[l] as usize, x1[l] as usize);
        let top = texture
            .filtered(level, r0[l] + a)
            .lerp(texture.filtered(level, r0[l] + b), fx[l]);
        let bottom = texture
            .filtered(level, r1[l] + a)
            .lerp(texture.filtered(level, r1[l] + b), fx[l]);
        out[l] = top.lerp(bottom, fy[l]);
    }
    out
}

/// Whether every texel index of a `w x h` texture's lookups (within what [`Wrap::reduce`]
/// leaves, at most two periods either side) converts by [`integral_to_i32`].
#[inline(always)]
fn fits_by_bits(w: u32, h: u32) -> bool {
    w.max(h) <= 1 << 20
}

/// Integral lane values to `i32`: by bits when `small` (all within +-2^22), else by `as`
/// (which saturates, so its loop stays scalar: only for textures over 2^20 texels a side).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn to_i32_lanes(x: &Lanes, small: bool) -> [i32; LANES] {
    let mut out = [0i32; LANES];
    if small {
        for l in 0..LANES {
            out[l] = integral_to_i32(x[l]);
        }
    } else {
        for l in 0..LANES {
            out[l] = x[l] as i32;
        }
    }
    out
}

/// [`Wrap::reduce`] of each lane's coordinate in place, the mode chosen once for all lanes.
#[inline(always)]
fn reduce_lanes(wrap: Wrap, u: &mut Lanes) {
    match wrap {
        Wrap::Repeat => u.iter_mut().for_each(|u| *u = Wrap::Repeat.reduce(*u)),
        Wrap::ClampToEdge => u.iter_mut().for_each(|u| *u = Wrap::ClampToEdge.reduce(*u)),
        Wrap::MirroredRepeat => u
            .iter_mut()
            .for_each(|u| *u = Wrap::MirroredRepeat.reduce(*u)),
    }
}

/// [`Wrap::texel`] of each lane's index in place, for indices within what [`Wrap::reduce`]
/// leaves (a texel of the image or of its neighbour period), as selects so the lanes run
/// together.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn wrap_lanes(wrap: Wrap, i: &mut [i32; LANES], n: &[u32; LANES]) {
    match wrap {
        Wrap::Repeat => {
            for l in 0..LANES {
                let (k, n) = (i[l], n[l] as i32);
                let k = if k < 0 { k + n } else { k };
                i[l] = if k >= n { k - n } else { k };
            }
        }
        Wrap::ClampToEdge => {
            for l in 0..LANES {
                let (k, n) = (i[l], n[l] as i32);
                let k = if k < 0 { 0 } else { k };
                i[l] = if k > n - 1 { n - 1 } else { k };
            }
        }
        Wrap::MirroredRepeat => {
            for l in 0..LANES {
                let (k, n) = (i[l], n[l] as i32);
                let m = if k < 0 { k + 2 * n } else { k };
                let m = if m >= 2 * n { m - 2 * n } else { m };
                i[l] = if m < n { m } else { 2 * n - 1 - m };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::simd::Isa;
    use crate::texture::TexelEncoding;

    /// A `w x h` texture of pseudo-random codes.
    fn noise(w: u32, h: u32, encoding: TexelEncoding) -> Texture {
        let mut s = 0x9e37_79b9u32;
        let texels = (0..w * h)
            .map(|_| {
                std::array::from_fn(|_| {
                    s ^= s << 13;
                    s ^= s >> 17;
                    s ^= s << 5;
                    (s >> 24) as u8
                })
            })
            .collect();
        Texture::from_rgba8("noise", w, h, texels, encoding)
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // lanes index several arrays alike
    fn lanes_give_the_scalar_bits() {
        // Footprints from magnified to 40 texels long, at every orientation, centres far
        // outside [0, 1], now and then a NaN or infinite uv or derivative: each lane equals
        // TextureMap::sample exactly, for every filter, wrap and a transform, on odd sizes and
        // at both encodings, in the baseline build and (where the CPU has it) the AVX2 one.
        let builds: Vec<Isa> = [Some(Isa::BASELINE), Isa::avx2()]
            .into_iter()
            .flatten()
            .collect();
        let builds = &builds[..];
        let mut s = 12345u32;
        let mut next = move || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1 << 24) as f32
        };
        for (w, h, encoding) in [
            (64, 64, TexelEncoding::Srgb),
            (37, 5, TexelEncoding::Linear),
        ] {
            let texture = Arc::new(noise(w, h, encoding));
            for wrap in [Wrap::Repeat, Wrap::ClampToEdge, Wrap::MirroredRepeat] {
                for transform in [
                    UvTransform::default(),
                    UvTransform::new(Vec2::new(0.3, -0.2), 0.4, Vec2::new(8.0, 3.0)),
                ] {
                    let mut map = TextureMap::new(texture.clone());
                    map.sampler.wrap_s = wrap;
                    map.sampler.wrap_t = Wrap::Repeat;
                    map.transform = transform;
                    for filter in [
                        TextureFilter::Nearest,
                        TextureFilter::Bilinear,
                        TextureFilter::Trilinear,
                        TextureFilter::Anisotropic,
                    ] {
                        for _ in 0..40 {
                            let mut set = FootprintLanes::default();
                            for l in 0..LANES {
                                let size = 40.0f32.powf(next() * 1.6 - 0.6) / w as f32;
                                let angle = 6.3 * next();
                                let thin = next();
                                set.uv[0][l] = 6.0 * next() - 3.0;
                                set.uv[1][l] = 6.0 * next() - 3.0;
                                set.ddx[0][l] = size * angle.cos();
                                set.ddx[1][l] = size * angle.sin();
                                set.ddy[0][l] = -thin * size * angle.sin();
                                set.ddy[1][l] = thin * size * angle.cos();
                                let odd = [f32::NAN, f32::INFINITY, -f32::INFINITY];
                                match (next() * 64.0) as u32 {
                                    0 => set.uv[0][l] = odd[l % 3],
                                    1 => set.ddx[1][l] = odd[l % 3],
                                    2 => set.ddy[0][l] = odd[l % 3],
                                    _ => {}
                                }
                            }
                            let sets = [set, FootprintLanes::default()];
                            let len = 1 + (next() * LANES as f32) as usize % LANES;
                            for isa in builds {
                                let lanes = isa.run_with(|simd| {
                                    assert_eq!(simd.is_some(), isa.is_avx2());
                                    map.sample_lanes(simd, filter, &sets, len)
                                });
                                for l in 0..len {
                                    let one =
                                        map.sample(filter, &[set.lane(l), Footprint::default()]);
                                    let got = [lanes[0][l], lanes[1][l], lanes[2][l]];
                                    assert_eq!(
                                        got.map(f32::to_bits),
                                        one.truncate().to_array().map(f32::to_bits),
                                        "{isa:?} {filter:?} {wrap:?} {w}x{h} lane {l}: {:?}",
                                        set.lane(l)
                                    );
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}
