//! The image loop (the seed's pseudocode (1)): for each scan line, for each pixel, rays through
//! the pixel. Three ways to place them: stratified jitter (`--spp`, seeded per pixel), Whitted's
//! adaptive corner subdivision, and progressive refinement (large blocks first, each step
//! recorded with its time and error). Rows run in parallel; every pixel depends only on its own
//! rays, so the bytes do not depend on the thread count.

use std::time::Instant;

use foley_engine::raster::sampling::sample_offsets;
use glam::Vec3;
use rayon::prelude::*;

use super::adaptive::refine;
use super::whitted::RayCounts;

/// A function from a pixel position to the radiance of the ray through it, counting rays.
pub trait PixelSampler: Sync {
    /// Radiance at pixel position `(px, py)`.
    fn sample(&self, px: f32, py: f32, counts: &mut RayCounts) -> Vec3;

    /// [`Self::sample`] at each of `positions` (neighbouring pixels, in order) into `out`: an
    /// implementation may trace them together (a ray packet).
    fn sample_batch(&self, positions: &[(f32, f32)], out: &mut [Vec3], counts: &mut RayCounts) {
        for (&(px, py), o) in positions.iter().zip(out.iter_mut()) {
            *o = self.sample(px, py, counts);
        }
    }
}

/// Side of the pixel tiles the stratified loop walks (neighbouring rays visit the same BVH
/// nodes, so a tile keeps them in cache: about 5 % faster than rows on the 1M sphere).
pub const TILE: usize = 8;

/// Every pixel at `spp` stratified samples (the centre at 1), into `color`: bands of
/// [`TILE`] rows in parallel, each walked tile by tile.
pub fn render_stratified(
    sampler: &impl PixelSampler,
    width: u32,
    spp: u32,
    seed: u64,
    color: &mut [Vec3],
) -> RayCounts {
    let w = width as usize;
    color
        .par_chunks_mut(w * TILE)
        .enumerate()
        .map(|(band, rows)| {
            let mut counts = RayCounts::default();
            let height = rows.len() / w;
            // One tile row at a time, sample k of every pixel together (a packet of
            // neighbouring rays); each pixel still sums its samples in order.
            let mut offsets: Vec<Vec<(f32, f32)>> = vec![Vec::new(); TILE];
            let mut sums = [Vec3::ZERO; TILE];
            let mut positions = Vec::with_capacity(TILE);
            let mut values = [Vec3::ZERO; TILE];
            for x0 in (0..w).step_by(TILE) {
                let x1 = (x0 + TILE).min(w);
                for dy in 0..height {
                    let y = band * TILE + dy;
                    for x in x0..x1 {
                        sample_offsets(spp, seed, x as u32, y as u32, &mut offsets[x - x0]);
                    }
                    sums.fill(Vec3::ZERO);
                    // k indexes every pixel's samples at once, not one slice.
                    #[allow(clippy::needless_range_loop)]
                    for k in 0..offsets[0].len() {
                        positions.clear();
                        positions.extend((x0..x1).map(|x| {
                            (
                                x as f32 + offsets[x - x0][k].0,
                                y as f32 + offsets[x - x0][k].1,
                            )
                        }));
                        let n = positions.len();
                        sampler.sample_batch(&positions, &mut values[..n], &mut counts);
                        for (sum, v) in sums.iter_mut().zip(&values[..n]) {
                            *sum += *v;
                        }
                    }
                    let n = offsets[0].len() as f32;
                    for x in x0..x1 {
                        rows[dy * w + x] = sums[x - x0] / n;
                    }
                }
            }
            counts
        })
        .reduce(RayCounts::default, |mut a, b| {
            a.add(&b);
            a
        })
}

/// Whitted's adaptive supersampling: rays at every pixel corner (shared between neighbours),
/// then per pixel subdivision where the corners' contrast exceeds `threshold`, `depth` levels.
pub fn render_adaptive(
    sampler: &impl PixelSampler,
    (width, height): (u32, u32),
    threshold: f32,
    depth: u32,
    color: &mut [Vec3],
) -> RayCounts {
    let cw = width as usize + 1;
    let (corners, mut counts): (Vec<Vec<Vec3>>, Vec<RayCounts>) = (0..=height as usize)
        .into_par_iter()
        .map(|y| {
            let mut counts = RayCounts::default();
            let row = (0..cw)
                .map(|x| sampler.sample(x as f32, y as f32, &mut counts))
                .collect();
            (row, counts)
        })
        .unzip();
    let refined: Vec<RayCounts> = color
        .par_chunks_mut(width as usize)
        .enumerate()
        .map(|(y, row)| {
            let mut counts = RayCounts::default();
            let mut extra = 0;
            for (x, out) in row.iter_mut().enumerate() {
                let c = [
                    corners[y][x],
                    corners[y][x + 1],
                    corners[y + 1][x],
                    corners[y + 1][x + 1],
                ];
                let mut sample = |px: f32, py: f32| sampler.sample(px, py, &mut counts);
                *out = refine(
                    &mut sample,
                    (x as f32, y as f32, 1.0),
                    c,
                    threshold,
                    depth,
                    &mut extra,
                );
            }
            counts
        })
        .collect();
    counts.extend(refined);
    counts.into_iter().fold(RayCounts::default(), |mut a, b| {
        a.add(&b);
        a
    })
}

/// One step of progressive refinement: the block size and when it was done.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefinementStep {
    /// Side of the blocks, pixels (1: every pixel traced).
    pub block: u32,
    /// When the step finished.
    pub done: Instant,
}

/// Largest block of progressive refinement, pixels.
pub const COARSEST_BLOCK: u32 = 16;

/// Progressive refinement: one ray per block of 16x16 pixels, then 8, 4, 2 and 1, each level
/// tracing only the pixels the previous levels did not, every pixel showing the value of its
/// block's traced pixel; at 1 pixel, `spp` samples per pixel. `after_step` sees the image after
/// each step (for the convergence list); `keep_going` is asked before each step (the time
/// budget), so the image returned is the last finished step.
pub fn render_progressive(
    sampler: &impl PixelSampler,
    (width, height): (u32, u32),
    (spp, seed): (u32, u64),
    color: &mut [Vec3],
    mut keep_going: impl FnMut() -> bool,
    mut after_step: impl FnMut(RefinementStep, &[Vec3]),
) -> RayCounts {
    let w = width as usize;
    debug_assert_eq!(color.len(), w * height as usize);
    let mut traced: Vec<Option<Vec3>> = vec![None; color.len()];
    let mut total = RayCounts::default();
    let mut block = COARSEST_BLOCK;
    while block >= 1 {
        if !keep_going() {
            break;
        }
        let b = block as usize;
        let full = block == 1 && spp > 1;
        // Trace the block corners (every pixel, at full quality, on the last level).
        let counts = traced
            .par_chunks_mut(w)
            .enumerate()
            .filter(|(y, _)| full || y % b == 0)
            .map(|(y, row)| {
                let mut counts = RayCounts::default();
                let mut offsets = Vec::new();
                for (x, v) in row.iter_mut().enumerate() {
                    if !full && (x % b != 0 || v.is_some()) {
                        continue;
                    }
                    sample_offsets(
                        if full { spp } else { 1 },
                        seed,
                        x as u32,
                        y as u32,
                        &mut offsets,
                    );
                    let mut sum = Vec3::ZERO;
                    for &(ox, oy) in &offsets {
                        sum += sampler.sample(x as f32 + ox, y as f32 + oy, &mut counts);
                    }
                    *v = Some(sum / offsets.len() as f32);
                }
                counts
            })
            .reduce(RayCounts::default, |mut a, c| {
                a.add(&c);
                a
            });
        total.add(&counts);
        // Fill every pixel from its block's traced pixel.
        color.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            let by = y - y % b;
            for (x, out) in row.iter_mut().enumerate() {
                let bx = x - x % b;
                *out = traced[by * w + bx].unwrap_or(Vec3::ZERO);
            }
        });
        after_step(
            RefinementStep {
                block,
                done: Instant::now(),
            },
            color,
        );
        block /= 2;
    }
    total
}
