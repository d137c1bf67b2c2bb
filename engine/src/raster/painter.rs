//! Transparency composited in list-priority order (FvDFH 16.5.1): triangles arrive back to
//! front (a BSP traversal), and each sample's colour C is composited forward with every
//! surface that covers it, in that order, from the black background:
//!
//! | surface | new C |
//! |---|---|
//! | opaque | `I` |
//! | interpolated, `k_t` | `(1 - k_t) I + k_t C` |
//! | filtered, `k_t`, `O_t` | `I + k_t O_t C` |
//!
//! Every covered sample is shaded (there is no "last writer" to defer to). Bands of rows run in
//! parallel; inside a band the order is the submission order, so the result does not depend on
//! the thread count.

use glam::Vec3;
use rayon::prelude::*;

use super::clip::ViewTriangle;
use super::sampling::sample_offsets;
use super::tiles::{Fragment, RasterCounts, RasterParams};
use super::triangle::{EdgeSetup, sample_fixed};
use super::viewport::ScreenVertex;
use crate::lighting::apply_depth_cue;

/// Rows per band of the compositing rasterizer.
const BAND: u32 = 16;

/// How a surface composites over what is behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Coverage {
    /// Replaces it.
    Opaque,
    /// `(1 - k_t) I + k_t C`, `k_t` in [0, 1].
    Interpolated {
        /// Transmission coefficient k_t.
        kt: f32,
    },
    /// `I + k_t O_t C`.
    Filtered {
        /// Transmission coefficient k_t.
        kt: f32,
        /// Transmission colour O_t.
        ot: Vec3,
    },
}

/// The colour of a sample after a surface of intensity `new` and `coverage` is painted over
/// `behind`.
#[must_use]
#[inline]
pub fn composite(behind: Vec3, new: Vec3, coverage: Coverage) -> Vec3 {
    match coverage {
        Coverage::Opaque => new,
        Coverage::Interpolated { kt } => (1.0 - kt) * new + kt * behind,
        Coverage::Filtered { kt, ot } => new + kt * ot * behind,
    }
}

/// Scan-converts `triangles` in order into `color`, compositing each covered sample with
/// `shade(fragment) = (I, coverage)` (see the module docs). Attributes are interpolated
/// perspective-correct (or affinely with `params.affine`); `ddx`/`ddy` are not computed.
pub fn rasterize_composited<const N: usize, F>(
    vertices: &[ScreenVertex],
    attrs: &[[f32; N]],
    triangles: &[ViewTriangle],
    params: &RasterParams,
    shade: F,
    color: &mut [Vec3],
) -> RasterCounts
where
    F: Fn(&Fragment<N>) -> (Vec3, Coverage) + Sync,
{
    let (w, h) = (params.width, params.height);
    debug_assert_eq!(color.len(), w as usize * h as usize);
    let setups: Vec<Option<EdgeSetup>> = triangles
        .par_iter()
        .map(|t| EdgeSetup::new(t.v.map(|i| &vertices[i as usize]), w, h))
        .collect();
    let bands = h.div_ceil(BAND);
    // Per band, the triangles touching it, in submission order.
    let mut binned: Vec<Vec<u32>> = vec![Vec::new(); bands as usize];
    let mut degenerate = 0;
    for (i, s) in setups.iter().enumerate() {
        let Some(s) = s else {
            degenerate += 1;
            continue;
        };
        for band in s.bbox[1] as u32 / BAND..=(s.bbox[3] as u32 - 1) / BAND {
            binned[band as usize].push(i as u32);
        }
    }
    let spp = params.spp.max(1) as usize;
    let results: Vec<(Vec<Vec3>, RasterCounts)> = (0..bands)
        .into_par_iter()
        .map(|band| {
            let y0 = band * BAND;
            let y1 = (y0 + BAND).min(h);
            let mut counts = RasterCounts::default();
            // Sample positions and colours, spp per pixel, row-major over the band.
            let mut samples = Vec::with_capacity(((y1 - y0) * w) as usize * spp);
            let mut offsets = Vec::with_capacity(spp);
            for y in y0..y1 {
                for x in 0..w {
                    sample_offsets(params.spp, params.seed, x, y, &mut offsets);
                    samples.extend(
                        offsets
                            .iter()
                            .map(|&(dx, dy)| (sample_fixed(x, dx), sample_fixed(y, dy))),
                    );
                }
            }
            let mut c = vec![Vec3::ZERO; samples.len()];
            for &t in &binned[band as usize] {
                let setup = setups[t as usize]
                    .as_ref()
                    .expect("binned triangles have a setup");
                let tri = &triangles[t as usize];
                let v = tri.v.map(|i| &vertices[i as usize]);
                let a = tri.a.map(|i| &attrs[i as usize]);
                let ty0 = (setup.bbox[1] as u32).max(y0);
                let ty1 = (setup.bbox[3] as u32).min(y1);
                for y in ty0..ty1 {
                    for x in setup.bbox[0] as u32..setup.bbox[2] as u32 {
                        let base = (((y - y0) * w + x) as usize) * spp;
                        for s in base..base + spp {
                            let (px, py) = samples[s];
                            let e = setup.edges(px, py);
                            if (e[0] | e[1] | e[2]) < 0
                                || super::tiles::screened(tri.door, x, y, s - base)
                            {
                                continue;
                            }
                            counts.samples_covered += 1;
                            counts.samples_shaded += 1;
                            // Perspective-correct weights: screen barycentrics over w.
                            let l = setup.barycentric(px, py);
                            let wts = if params.affine {
                                l
                            } else {
                                let q = [0, 1, 2].map(|k| l[k] * v[k].inv_w);
                                let sum = q[0] + q[1] + q[2];
                                if sum > 0.0 { q.map(|x| x / sum) } else { l }
                            };
                            let mut attrs_at = [0.0f32; N];
                            for (k, out) in attrs_at.iter_mut().enumerate() {
                                *out = wts[0] * a[0][k] + wts[1] * a[1][k] + wts[2] * a[2][k];
                            }
                            let view_depth = wts[0] * v[0].view_depth
                                + wts[1] * v[1].view_depth
                                + wts[2] * v[2].view_depth;
                            let fragment = Fragment {
                                attrs: attrs_at,
                                ddx: [0.0; N],
                                ddy: [0.0; N],
                                source: tri.source,
                                back: tri.back,
                                view_depth,
                                x,
                                y,
                                shadowed: 0,
                            };
                            let (mut i, coverage) = shade(&fragment);
                            if let Some(cue) = &params.depth_cue {
                                i = apply_depth_cue(cue, i, view_depth);
                            }
                            c[s] = composite(c[s], i, coverage);
                        }
                    }
                }
            }
            let inv = 1.0 / spp as f32;
            let pixels = c
                .chunks_exact(spp)
                .map(|s| s.iter().copied().sum::<Vec3>() * inv)
                .collect();
            (pixels, counts)
        })
        .collect();
    let mut counts = RasterCounts {
        triangles: triangles.len() as u64,
        degenerate,
        ..RasterCounts::default()
    };
    for (band, (pixels, band_counts)) in results.into_iter().enumerate() {
        counts += band_counts;
        let start = band * (BAND * w) as usize;
        color[start..start + pixels.len()].copy_from_slice(&pixels);
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compositing_formulas() {
        let behind = Vec3::new(0.2, 0.4, 0.8);
        let new = Vec3::new(1.0, 0.5, 0.0);
        assert_eq!(composite(behind, new, Coverage::Opaque), new);
        let i = composite(behind, new, Coverage::Interpolated { kt: 0.25 });
        assert!((i - (0.75 * new + 0.25 * behind)).abs().max_element() < 1e-6);
        let ot = Vec3::new(1.0, 0.5, 0.25);
        let f = composite(behind, new, Coverage::Filtered { kt: 0.5, ot });
        assert!((f - (new + 0.5 * ot * behind)).abs().max_element() < 1e-6);
    }
}
