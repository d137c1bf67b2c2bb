//! A texture map as world data: the decoded image and its mip chain (Williams 1983, "Pyramidal
//! parametrics"), built once at load and shared between materials through `Arc`.
//!
//! Each level halves the one above (rounding down, at least one texel) with a box filter over
//! the exact footprint of the output texel on the level above: for even sides that is the 2x2
//! average; for odd sides (211 -> 105) each output texel covers 211/105 source texels and takes
//! the partial ones at the edges of its box by area, so no row or column is dropped or weighted
//! twice. Averaging happens in linear space (the mean of sRGB black and white is linear 0.5,
//! code 188, not code 128), on one level at a time in f32. Each level keeps its 8-bit codes
//! and, for the filters, a 16-bit linear copy from the same f32 values (8 bytes a texel: one
//! load and four conversions per texel where the codes took a load and three table look-ups;
//! the README's speed section has the benchmark that shows it pays). The copies of all levels
//! are one array, so the rasterizer's AVX2 filter gathers any lane's texel at any level by
//! one 32-bit index from one base.

use glam::Vec4;

use super::encoding::TexelEncoding;

/// One level of the mip chain: RGBA texels, row-major from the image's top-left (glTF's uv
/// origin).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MipLevel {
    /// Width, texels (>= 1).
    pub width: u32,
    /// Height, texels (>= 1).
    pub height: u32,
    /// `width * height` RGBA codes in the texture's [`TexelEncoding`].
    pub texels: Vec<[u8; 4]>,
    /// Where the level's texels begin in [`Texture::linear`].
    pub start: usize,
}

impl MipLevel {
    /// The codes of texel (x, y), both in range.
    #[must_use]
    #[inline(always)]
    pub fn texel(&self, x: u32, y: u32) -> [u8; 4] {
        debug_assert!(x < self.width && y < self.height);
        self.texels[(y * self.width + x) as usize]
    }
}

/// A decoded texture with its mip chain, level 0 the full image.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Diagnostic name (the glTF image's name or uri).
    pub name: String,
    /// How the colour codes map to linear values.
    pub encoding: TexelEncoding,
    /// Level 0 (full size) down to 1x1.
    pub levels: Vec<MipLevel>,
    /// Every level's texels in linear light as 16-bit unorms, level after level (each from
    /// [`MipLevel::start`]), the copy the filters read: one load gives a texel's four channels
    /// with no table look-up per channel (8 bytes a texel).
    pub linear: Vec<[u16; 4]>,
    /// [`MipLevel::start`] of each level as `i32`, the table the AVX2 filter gathers from.
    pub starts: Vec<i32>,
}

impl Texture {
    /// A texture from level-0 RGBA codes (`width * height` of them, row-major from the top);
    /// builds the whole mip chain.
    ///
    /// # Panics
    /// If a side is 0, the texel count does not match or the chain holds 2^31 texels or more.
    #[must_use]
    pub fn from_rgba8(
        name: impl Into<String>,
        width: u32,
        height: u32,
        texels: Vec<[u8; 4]>,
        encoding: TexelEncoding,
    ) -> Self {
        assert!(width > 0 && height > 0, "a texture has at least one texel");
        assert_eq!(texels.len(), width as usize * height as usize);
        let table = encoding.table();
        // The level being reduced, linear RGBA in f32 (one level at a time, then dropped).
        let mut linear: Vec<Vec4> = texels.iter().map(|c| decode(table, *c)).collect();
        let mut chain: Vec<[u16; 4]> = linear.iter().map(|v| unorm16(*v)).collect();
        let mut levels = vec![MipLevel {
            width,
            height,
            texels,
            start: 0,
        }];
        let (mut w, mut h) = (width, height);
        while w > 1 || h > 1 {
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            linear = reduce(&linear, (w, h), (nw, nh));
            levels.push(MipLevel {
                width: nw,
                height: nh,
                texels: linear.iter().map(|v| encode(encoding, *v)).collect(),
                start: chain.len(),
            });
            // From the f32 reduction itself, not the rounded codes.
            chain.extend(linear.iter().map(|v| unorm16(*v)));
            (w, h) = (nw, nh);
        }
        // Under 2^27 texels (the loader's 64 Mi limit and its mips): every index fits an i32.
        let starts = levels
            .iter()
            .map(|l| i32::try_from(l.start).expect("a texture's texel count fits an i32"))
            .collect();
        i32::try_from(chain.len()).expect("a texture's texel count fits an i32");
        Self {
            name: name.into(),
            encoding,
            levels,
            linear: chain,
            starts,
        }
    }

    /// Texel `i` (row-major) of `level`'s linear copy as linear RGBA.
    #[must_use]
    #[inline(always)]
    pub fn filtered(&self, level: &MipLevel, i: usize) -> Vec4 {
        let [r, g, b, a] = self.linear[level.start + i];
        Vec4::new(f32::from(r), f32::from(g), f32::from(b), f32::from(a)) * (1.0 / 65535.0)
    }

    /// Level-0 width and height, texels.
    #[must_use]
    pub fn size(&self) -> (u32, u32) {
        (self.levels[0].width, self.levels[0].height)
    }

    /// Bytes the texels of every level take: the 8-bit codes and the 16-bit linear copy.
    #[must_use]
    pub fn bytes(&self) -> u64 {
        let codes: u64 = self.levels.iter().map(|l| 4 * l.texels.len() as u64).sum();
        codes + 8 * self.linear.len() as u64
    }

    /// Texel (x, y) of `level` decoded to linear RGBA.
    #[must_use]
    #[inline(always)]
    pub fn linear(&self, level: usize, x: u32, y: u32) -> Vec4 {
        decode(self.encoding.table(), self.levels[level].texel(x, y))
    }

    /// The mean over the whole image, linear RGBA (the 1x1 level).
    #[must_use]
    pub fn mean(&self) -> Vec4 {
        let last = self.levels.len() - 1;
        self.linear(last, 0, 0)
    }
}

/// Codes to linear RGBA (alpha always linear).
#[must_use]
#[inline(always)]
pub fn decode(table: &[f32; 256], c: [u8; 4]) -> Vec4 {
    Vec4::new(
        table[c[0] as usize],
        table[c[1] as usize],
        table[c[2] as usize],
        f32::from(c[3]) / 255.0,
    )
}

/// Linear RGBA in [0, 1] to 16-bit unorms (nearest; clamped, NaN 0). 8-bit linear codes
/// land exactly (c x 257), sRGB's within 7.7e-6 of their table value.
fn unorm16(v: Vec4) -> [u16; 4] {
    v.to_array().map(|x| {
        let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
        (x * 65535.0).round() as u16
    })
}

fn encode(encoding: TexelEncoding, v: Vec4) -> [u8; 4] {
    [
        encoding.encode(v.x),
        encoding.encode(v.y),
        encoding.encode(v.z),
        TexelEncoding::Linear.encode(v.w),
    ]
}

/// The box-filter weights of one axis from `n` to `m <= n` texels: for each output texel, the
/// source texels its box `[i n/m, (i+1) n/m)` overlaps and by how much (summing to 1).
fn axis_weights(n: u32, m: u32) -> Vec<Vec<(u32, f32)>> {
    let ratio = f64::from(n) / f64::from(m);
    (0..m)
        .map(|i| {
            let (lo, hi) = (f64::from(i) * ratio, f64::from(i + 1) * ratio);
            let first = lo.floor() as u32;
            let last = (hi.ceil() as u32).min(n);
            (first..last)
                .filter_map(|j| {
                    let overlap = (hi.min(f64::from(j + 1)) - lo.max(f64::from(j))) / ratio;
                    (overlap > 1e-9).then_some((j, overlap as f32))
                })
                .collect()
        })
        .collect()
}

/// One box-filtered reduction of linear texels from `(w, h)` to `(nw, nh)`, separably.
fn reduce(src: &[Vec4], (w, h): (u32, u32), (nw, nh): (u32, u32)) -> Vec<Vec4> {
    let (wx, wy) = (axis_weights(w, nw), axis_weights(h, nh));
    // Rows first: w x h -> nw x h.
    let mut rows = vec![Vec4::ZERO; (nw * h) as usize];
    for y in 0..h as usize {
        let src_row = &src[y * w as usize..(y + 1) * w as usize];
        for (x, taps) in wx.iter().enumerate() {
            rows[y * nw as usize + x] = taps.iter().map(|&(j, k)| k * src_row[j as usize]).sum();
        }
    }
    // Then columns: nw x h -> nw x nh.
    let mut out = vec![Vec4::ZERO; (nw * nh) as usize];
    for (y, taps) in wy.iter().enumerate() {
        for x in 0..nw as usize {
            out[y * nw as usize + x] = taps
                .iter()
                .map(|&(j, k)| k * rows[j as usize * nw as usize + x])
                .sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn black_and_white_average_in_linear_space() {
        // A 2x2 black/white checker: the next level is linear 0.5 (sRGB code 188), not code 128.
        let (b, w) = ([0, 0, 0, 255], [255, 255, 255, 255]);
        let t = Texture::from_rgba8("checker", 2, 2, vec![b, w, w, b], TexelEncoding::Srgb);
        assert_eq!(t.levels.len(), 2);
        assert_eq!(t.levels[1].texels[0], [188, 188, 188, 255]);
        let mean = t.mean();
        assert!((mean.x - 0.5).abs() < 0.005, "{mean}");
    }

    #[test]
    fn odd_sides_keep_the_mean() {
        // 211 x 211 of a ramp: every level keeps the mean (no row or column dropped).
        let n = 211u32;
        let texels: Vec<[u8; 4]> = (0..n * n)
            .map(|i| {
                let (x, y) = (i % n, i / n);
                [(x * 255 / (n - 1)) as u8, (y * 255 / (n - 1)) as u8, 0, 255]
            })
            .collect();
        let t = Texture::from_rgba8("ramp", n, n, texels, TexelEncoding::Linear);
        let sizes: Vec<u32> = t.levels.iter().map(|l| l.width).collect();
        assert_eq!(sizes, [211, 105, 52, 26, 13, 6, 3, 1]);
        for (k, level) in t.levels.iter().enumerate() {
            let mean: f32 = (0..level.width)
                .flat_map(|x| (0..level.height).map(move |y| (x, y)))
                .map(|(x, y)| t.linear(k, x, y).x)
                .sum::<f32>()
                / (level.width * level.height) as f32;
            assert!((mean - 0.5).abs() < 0.004, "level {k}: mean {mean}");
        }
    }

    #[test]
    fn weights_cover_each_source_texel_once() {
        for (n, m) in [(211, 105), (3, 1), (5, 2), (8, 4), (1, 1)] {
            let weights = axis_weights(n, m);
            let mut coverage = vec![0.0f32; n as usize];
            for taps in &weights {
                let sum: f32 = taps.iter().map(|t| t.1).sum();
                assert!((sum - 1.0).abs() < 1e-5);
                for &(j, k) in taps {
                    coverage[j as usize] += k * n as f32 / m as f32;
                }
            }
            assert!(coverage.iter().all(|c| (c - 1.0).abs() < 1e-4), "{n}->{m}");
        }
    }

    #[test]
    fn bytes_count_every_level() {
        let t = Texture::from_rgba8("t", 4, 2, vec![[0; 4]; 8], TexelEncoding::Srgb);
        // 4x2 + 2x1 + 1x1 texels, 4 bytes of codes and 8 of linear copy each.
        assert_eq!(t.bytes(), 12 * (8 + 2 + 1));
    }

    #[test]
    fn linear_copy_matches_the_table() {
        // Every code of both encodings: the 16-bit copy within half a unorm step of the
        // table's value (linear codes exactly), alpha linear.
        for encoding in [TexelEncoding::Srgb, TexelEncoding::Linear] {
            let texels: Vec<[u8; 4]> = (0..=255u8).map(|c| [c, 255 - c, c / 2, c]).collect();
            let t = Texture::from_rgba8("codes", 256, 1, texels.clone(), encoding);
            for (i, c) in texels.iter().enumerate() {
                let (got, want) = (t.filtered(&t.levels[0], i), decode(encoding.table(), *c));
                let err = (got - want).abs().max_element();
                assert!(
                    err <= 0.5 / 65535.0 + 1e-7,
                    "{encoding:?} code {c:?}: {err}"
                );
                if encoding == TexelEncoding::Linear {
                    assert_eq!(t.linear[i][0], u16::from(c[0]) * 257);
                }
            }
        }
    }
}
