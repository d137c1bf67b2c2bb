//! Progressive passes of the reference over tiles (rayon), until the time budget or the target
//! noise, with the image's own noise estimate: per-pixel sample variance -> the standard error
//! of each pixel mean -> the standard error of the image mean and a relative noise figure.

use std::time::Instant;

use crate::ray_trace::primary::PrimaryRays;
use foley_engine::glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::path::PathScene;
use super::rng::Pcg;

/// Pixels on a tile's side.
const TILE: u32 = 16;

/// How long and how well to converge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceSettings {
    /// Wall-seconds budget: no pass starts that the last one predicts would end past it.
    pub seconds: f64,
    /// Stop once [`ReferenceStats::relative_noise`] is at most this.
    pub target_noise: f64,
    /// Samples per pixel of the first pass (the later ones double the total).
    pub first_pass_spp: u32,
    /// Most samples per pixel in all.
    pub max_spp: u32,
    /// Seed of every pixel's streams.
    pub seed: u64,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        Self {
            seconds: 30.0,
            target_noise: 0.005,
            first_pass_spp: 4,
            max_spp: 1 << 16,
            seed: 0,
        }
    }
}

/// What the reference reached.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceStats {
    /// Samples per pixel, every pixel.
    pub spp: u32,
    /// Progressive passes run.
    pub passes: u32,
    /// Wall seconds of the passes.
    pub seconds: f64,
    /// Standard error of the image's mean radiance (mean over pixels and channels), W/(sr m^2):
    /// `sqrt(sum_p s_p^2 / n) / (3 P)` over the pixels' and channels' sample variances `s_p^2`.
    pub standard_error: f64,
    /// Expected relative L2 distance of the image from its converged limit:
    /// `sqrt(sum_p s_p^2 / n) / ||image||_2`; the floor under any error measured against it.
    pub relative_noise: f64,
    /// Why it stopped: `"budget"`, `"noise"` or `"max_spp"`.
    pub stopped_by: String,
}

/// A finished reference: linear radiance per pixel, each pixel's standard error (mean over the
/// channels), and which pixels see an emitter.
#[derive(Clone, Debug)]
pub struct ReferenceImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Mean radiance per pixel.
    pub color: Vec<Vec3>,
    /// Standard error of each pixel's mean (mean over R, G, B); NaN for an image read back from
    /// the cache, which keeps only the image and its [`ReferenceStats`].
    pub standard_error: Vec<f32>,
    /// The statistics.
    pub stats: ReferenceStats,
}

// The variance below treats the samples as independent; with the even R2 positions that
// overestimates the pixels' error, so the noise figures are upper bounds.

/// Per-pixel running sums, f64 so millions of samples do not lose the small ones.
#[derive(Clone, Copy, Default)]
struct Accumulator {
    sum: DVec3,
    squares: DVec3,
}

/// The pixels of one tile, row-major within the tile.
fn tile_pixels(width: u32, height: u32, tile: u32) -> impl Iterator<Item = u32> {
    let across = width.div_ceil(TILE);
    let (tx, ty) = (tile % across, tile / across);
    let (x0, y0) = (tx * TILE, ty * TILE);
    let (x1, y1) = ((x0 + TILE).min(width), (y0 + TILE).min(height));
    (y0..y1).flat_map(move |y| (x0..x1).map(move |x| y * width + x))
}

/// Roberts' R2 sequence's step: sample `s` of a pixel sits at `frac(offset + s * R2)`, so any
/// run of samples covers the pixel evenly (a linear gradient across it averages out), and the
/// passes continue one sequence.
const R2: (f64, f64) = (0.754_877_666_246_692_7, 0.569_840_290_998_053_2);

/// The pixel's own Cranley-Patterson shift of the sequence (independent of the pass).
fn pixel_offset(seed: u64, pixel: u32) -> (f32, f32) {
    let mut rng = Pcg::for_pixel(seed, u32::MAX, pixel);
    (rng.uniform(), rng.uniform())
}

/// Position in the pixel of sample `s`.
fn jitter((ox, oy): (f32, f32), s: u32) -> (f32, f32) {
    let s = f64::from(s);
    (
        (f64::from(ox) + s * R2.0).fract() as f32,
        (f64::from(oy) + s * R2.1).fract() as f32,
    )
}

/// Runs passes until the budget, the noise target or `max_spp`. Pixel `p`'s samples in pass
/// `k` come from [`Pcg::for_pixel`]`(seed, k, p)`, so for a given number of passes the image
/// is the same on any number of threads.
pub fn render_reference(
    scene: &PathScene<'_>,
    primary: &PrimaryRays,
    (width, height): (u32, u32),
    settings: &ReferenceSettings,
) -> ReferenceImage {
    let start = Instant::now();
    let pixels = (width * height) as usize;
    let mut acc = vec![Accumulator::default(); pixels];
    let tiles = width.div_ceil(TILE) * height.div_ceil(TILE);
    let (mut spp, mut passes) = (0u32, 0u32);
    let mut last_pass = 0.0f64;
    let first = settings.first_pass_spp.max(1);
    let stopped_by;
    loop {
        let pass_spp = if spp == 0 { first } else { spp }.min(settings.max_spp - spp);
        let pass_start = Instant::now();
        let sums: Vec<(u32, Accumulator)> = (0..tiles)
            .into_par_iter()
            .flat_map_iter(|tile| {
                tile_pixels(width, height, tile).map(move |p| {
                    let (px, py) = (p % width, p / width);
                    let mut rng = Pcg::for_pixel(settings.seed, passes, p);
                    let mut a = Accumulator::default();
                    let offset = pixel_offset(settings.seed, p);
                    for s in spp..spp + pass_spp {
                        let (jx, jy) = jitter(offset, s);
                        if let Some(ray) = primary.ray(px as f32 + jx, py as f32 + jy) {
                            let l = scene.radiance(ray, &mut rng).radiance.as_dvec3();
                            a.sum += l;
                            a.squares += l * l;
                        }
                    }
                    (p, a)
                })
            })
            .collect();
        for (p, a) in sums {
            let slot = &mut acc[p as usize];
            slot.sum += a.sum;
            slot.squares += a.squares;
        }
        spp += pass_spp;
        passes += 1;
        last_pass = last_pass.max(pass_start.elapsed().as_secs_f64());
        let noise = noise_of(&acc, spp);
        if noise.1 <= settings.target_noise {
            stopped_by = "noise";
            break;
        }
        if spp >= settings.max_spp {
            stopped_by = "max_spp";
            break;
        }
        // The next pass doubles the samples, so it takes about as long as all before it.
        let elapsed = start.elapsed().as_secs_f64();
        if elapsed + elapsed.max(last_pass) > settings.seconds {
            stopped_by = "budget";
            break;
        }
    }
    let n = f64::from(spp);
    let mut color = Vec::with_capacity(pixels);
    let mut standard_error = Vec::with_capacity(pixels);
    for a in &acc {
        let mean = a.sum / n;
        let variance = ((a.squares / n - mean * mean) * (n / (n - 1.0).max(1.0))).max(DVec3::ZERO);
        color.push(mean.as_vec3());
        standard_error.push(((variance / n).element_sum() / 3.0).sqrt() as f32);
    }
    let (standard_error_mean, relative_noise) = noise_of(&acc, spp);
    ReferenceImage {
        width,
        height,
        color,
        standard_error,
        stats: ReferenceStats {
            spp,
            passes,
            seconds: start.elapsed().as_secs_f64(),
            standard_error: standard_error_mean,
            relative_noise,
            stopped_by: stopped_by.to_owned(),
        },
    }
}

/// (standard error of the image mean, relative noise) after `spp` samples per pixel.
fn noise_of(acc: &[Accumulator], spp: u32) -> (f64, f64) {
    let n = f64::from(spp);
    let (mut variance_of_means, mut squares) = (0.0f64, 0.0f64);
    for a in acc {
        let mean = a.sum / n;
        let variance = ((a.squares / n - mean * mean) * (n / (n - 1.0).max(1.0))).max(DVec3::ZERO);
        variance_of_means += variance.element_sum() / n;
        squares += mean.length_squared();
    }
    let values = 3.0 * acc.len() as f64;
    let standard_error = variance_of_means.sqrt() / values;
    let relative = if squares > 0.0 {
        (variance_of_means / squares).sqrt()
    } else if variance_of_means > 0.0 {
        f64::INFINITY
    } else {
        0.0
    };
    (standard_error, relative)
}
