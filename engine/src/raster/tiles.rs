//! Rasterization, z-buffer and resolve, fused per tile and run over tiles in parallel.
//!
//! Per tile: every triangle binned to it (in submission order, so output is identical for any
//! thread count) is scan-converted against the tile's samples with exact edge functions, and
//! the nearest survives in a per-sample visibility buffer (depth, triangle, barycentrics). Then
//! each covered sample is shaded exactly once, depth cued, and the samples of a pixel averaged
//! (box filter): the z-buffer algorithm with deferred shading, so overdraw costs no lighting.

use glam::Vec3;
use rayon::prelude::*;

use super::clip::ViewTriangle;
use super::sampling::sample_offsets;
use super::triangle::{EdgeSetup, SUBPIXEL_BITS, sample_fixed};
use super::viewport::ScreenVertex;
use crate::lighting::apply_depth_cue;
use crate::scene::DepthCue;

/// Tile edge, pixels.
pub const TILE: u32 = 32;
const NONE: u32 = u32::MAX;

/// How to rasterize.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RasterParams {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Jitter seed.
    pub seed: u64,
    /// Interpolate affinely in screen space (the chapter's perspective-distortion artefact).
    pub affine: bool,
    /// Depth cue applied per sample, when the scene has one.
    pub depth_cue: Option<DepthCue>,
    /// Also give each fragment its attributes' screen-space derivatives.
    pub derivatives: bool,
    /// Visibility: the z-buffer, or list priority (the painter's algorithm: triangles arrive back
    /// to front and each covered sample takes the latest one, no depth compared).
    pub visibility: Visibility,
}

/// How the rasterizer decides which triangle a sample shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Visibility {
    /// Nearest depth wins (reversed depth: greater z/w is nearer); ties keep the first drawn.
    #[default]
    ZBuffer,
    /// The last triangle drawn wins (callers submit back to front).
    ListPriority,
}

/// One covered sample, as the shading function sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fragment<const N: usize> {
    /// Interpolated attributes.
    pub attrs: [f32; N],
    /// d(attrs)/dx per pixel (zero unless `RasterParams::derivatives`).
    pub ddx: [f32; N],
    /// d(attrs)/dy per pixel (zero unless `RasterParams::derivatives`).
    pub ddy: [f32; N],
    /// The source triangle ([`ViewTriangle::source`]).
    pub source: u32,
    /// The eye sees the back side.
    pub back: bool,
    /// Distance from the eye along the view axis.
    pub view_depth: f32,
    /// Pixel column.
    pub x: u32,
    /// Pixel row.
    pub y: u32,
}

/// What rasterization did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RasterCounts {
    /// Triangles given.
    pub triangles: u64,
    /// Triangles with no area on the sub-pixel grid or outside the image.
    pub degenerate: u64,
    /// (triangle, sample) coverage events before the depth test.
    pub samples_covered: u64,
    /// Samples shaded (one per covered sample after the depth test).
    pub samples_shaded: u64,
}

impl std::ops::AddAssign for RasterCounts {
    fn add_assign(&mut self, o: Self) {
        self.triangles += o.triangles;
        self.degenerate += o.degenerate;
        self.samples_covered += o.samples_covered;
        self.samples_shaded += o.samples_shaded;
    }
}

/// Scan-converts `triangles` (corners index `vertices` and `attrs`) into `color`
/// (`width * height`, row-major from the top), calling `shade` once per visible sample.
pub fn rasterize<const N: usize, F>(
    vertices: &[ScreenVertex],
    attrs: &[[f32; N]],
    triangles: &[ViewTriangle],
    params: &RasterParams,
    shade: F,
    color: &mut [Vec3],
) -> RasterCounts
where
    F: Fn(&Fragment<N>) -> Vec3 + Sync,
{
    let (w, h) = (params.width, params.height);
    debug_assert_eq!(color.len(), w as usize * h as usize);
    let tiles_x = w.div_ceil(TILE);
    let tiles_y = h.div_ceil(TILE);
    let (bins, bin_start, degenerate) = bin_triangles(vertices, triangles, w, h, tiles_x, tiles_y);
    let mut counts = RasterCounts {
        triangles: triangles.len() as u64,
        degenerate,
        ..RasterCounts::default()
    };
    let results: Vec<(Vec<Vec3>, RasterCounts)> = (0..tiles_x * tiles_y)
        .into_par_iter()
        .map(|tile| {
            let bin =
                &bins[bin_start[tile as usize] as usize..bin_start[tile as usize + 1] as usize];
            let tx = (tile % tiles_x) * TILE;
            let ty = (tile / tiles_x) * TILE;
            raster_tile(vertices, attrs, triangles, bin, params, &shade, [tx, ty])
        })
        .collect();
    for (tile, (pixels, tile_counts)) in results.into_iter().enumerate() {
        counts += tile_counts;
        let tx = (tile as u32 % tiles_x) * TILE;
        let ty = (tile as u32 / tiles_x) * TILE;
        let tw = TILE.min(w - tx) as usize;
        for (row, chunk) in pixels.chunks(tw).enumerate() {
            let start = (ty as usize + row) * w as usize + tx as usize;
            color[start..start + tw].copy_from_slice(chunk);
        }
    }
    counts
}

/// Bins triangle indices by the tiles their pixel bounding boxes touch, in triangle order;
/// also returns how many triangles cover no sample area (degenerate or off-image).
fn bin_triangles(
    vertices: &[ScreenVertex],
    triangles: &[ViewTriangle],
    w: u32,
    h: u32,
    tiles_x: u32,
    tiles_y: u32,
) -> (Vec<u32>, Vec<u32>, u64) {
    const CHUNK: usize = 8192;
    let pairs: Vec<Vec<(u32, u32)>> = triangles
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut out = Vec::with_capacity(chunk.len());
            for (k, t) in chunk.iter().enumerate() {
                let Some(setup) = EdgeSetup::new(t.v.map(|i| &vertices[i as usize]), w, h) else {
                    continue;
                };
                let [bx0, by0, bx1, by1] = setup.bbox.map(|b| b as u32);
                let (x0, x1) = (bx0 / TILE, ((bx1 - 1) / TILE).min(tiles_x - 1));
                let (y0, y1) = (by0 / TILE, ((by1 - 1) / TILE).min(tiles_y - 1));
                let index = (c * CHUNK + k) as u32;
                for ty in y0..=y1 {
                    for tx in x0..=x1 {
                        out.push((ty * tiles_x + tx, index));
                    }
                }
            }
            out
        })
        .collect();
    let ntiles = (tiles_x * tiles_y) as usize;
    let binned: u64 = pairs
        .iter()
        .map(|c| {
            let mut last = u32::MAX;
            c.iter()
                .filter(|&&(_, t)| std::mem::replace(&mut last, t) != t)
                .count() as u64
        })
        .sum();
    let mut start = vec![0u32; ntiles + 1];
    for chunk in &pairs {
        for &(tile, _) in chunk {
            start[tile as usize + 1] += 1;
        }
    }
    for i in 0..ntiles {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut bins = vec![0u32; start[ntiles] as usize];
    for chunk in &pairs {
        for &(tile, tri) in chunk {
            bins[fill[tile as usize] as usize] = tri;
            fill[tile as usize] += 1;
        }
    }
    (bins, start, triangles.len() as u64 - binned)
}

fn raster_tile<const N: usize, F>(
    vertices: &[ScreenVertex],
    attrs: &[[f32; N]],
    triangles: &[ViewTriangle],
    bin: &[u32],
    params: &RasterParams,
    shade: &F,
    [tx, ty]: [u32; 2],
) -> (Vec<Vec3>, RasterCounts)
where
    F: Fn(&Fragment<N>) -> Vec3 + Sync,
{
    let (w, h) = (params.width, params.height);
    let tw = TILE.min(w - tx);
    let th = TILE.min(h - ty);
    let spp = params.spp.max(1) as usize;
    let n = (tw * th) as usize * spp;
    let mut counts = RasterCounts::default();
    let one = 1i64 << SUBPIXEL_BITS;
    // Sample positions of the tile, fixed point (at 1 spp, every pixel's centre: implicit).
    let mut samples: Vec<(i64, i64)> = Vec::new();
    if spp > 1 {
        samples.reserve(n);
        let mut offsets = Vec::with_capacity(spp);
        for y in ty..ty + th {
            for x in tx..tx + tw {
                sample_offsets(params.spp, params.seed, x, y, &mut offsets);
                samples.extend(
                    offsets
                        .iter()
                        .map(|&(dx, dy)| (sample_fixed(x, dx), sample_fixed(y, dy))),
                );
            }
        }
    }
    let origin = ((tx as i64) << SUBPIXEL_BITS, (ty as i64) << SUBPIXEL_BITS);
    let mut depth = vec![f32::NEG_INFINITY; n];
    // Per sample, the winning triangle as an index into `setups` (the tile's bin).
    let mut visible = vec![NONE; n];
    let mut setups: Vec<Option<EdgeSetup>> = Vec::with_capacity(bin.len());
    let painter = params.visibility == Visibility::ListPriority;

    // Scan conversion and depth test.
    for (k, &t) in bin.iter().enumerate() {
        let tri = &triangles[t as usize];
        let v = tri.v.map(|i| &vertices[i as usize]);
        let setup = EdgeSetup::new(v, w, h);
        setups.push(setup);
        let Some(setup) = setup else {
            continue;
        };
        let k = k as u32;
        let door = tri.door;
        let x0 = setup.bbox[0].max(tx as i32) as u32;
        let x1 = setup.bbox[2].min((tx + tw) as i32) as u32;
        let y0 = setup.bbox[1].max(ty as i32) as u32;
        let y1 = setup.bbox[3].min((ty + th) as i32) as u32;
        // Depth is affine in screen space: z = z_o + zx (px - ox) + zy (py - oy), fixed-point px.
        let (z_o, zx, zy) = setup.plane([v[0].z, v[1].z, v[2].z], origin);
        if spp == 1 {
            // Pixel centres: step the edge functions and depth along the row.
            let step_x = one as f32 * zx;
            for y in y0..y1 {
                let py = ((y as i64) << SUBPIXEL_BITS) + one / 2;
                let px = ((x0 as i64) << SUBPIXEL_BITS) + one / 2;
                let mut e = setup.edges(px, py);
                let da = [setup.a[0] * one, setup.a[1] * one, setup.a[2] * one];
                let mut z = z_o + zx * (px - origin.0) as f32 + zy * (py - origin.1) as f32;
                let row = ((y - ty) * tw) as usize;
                if x1 - x0 > 8 {
                    // Wide rows: solve each edge for the covered span exactly (integer
                    // division keeps the fill rule), then fill it without edge tests.
                    let Some((k0, k1)) = covered_span(e, da, x1 - x0) else {
                        continue;
                    };
                    z += step_x * k0 as f32;
                    let span = row + (x0 + k0 - tx) as usize..row + (x0 + k1 - tx) as usize;
                    if door == 0 {
                        // The common case: a plain depth-tested (or painted) span.
                        counts.samples_covered += u64::from(k1 - k0);
                        for (d, vis) in depth[span.clone()].iter_mut().zip(&mut visible[span]) {
                            if painter || z > *d {
                                *d = z;
                                *vis = k;
                            }
                            z += step_x;
                        }
                        continue;
                    }
                    for x in x0 + k0..x0 + k1 {
                        let s = row + (x - tx) as usize;
                        if !screened(door, x, y, 0) {
                            counts.samples_covered += 1;
                            if painter || z > depth[s] {
                                depth[s] = z;
                                visible[s] = k;
                            }
                        }
                        z += step_x;
                    }
                    continue;
                }
                for x in x0..x1 {
                    if (e[0] | e[1] | e[2]) >= 0 && !screened(door, x, y, 0) {
                        counts.samples_covered += 1;
                        let s = row + (x - tx) as usize;
                        if painter || z > depth[s] {
                            depth[s] = z;
                            visible[s] = k;
                        }
                    }
                    e = [e[0] + da[0], e[1] + da[1], e[2] + da[2]];
                    z += step_x;
                }
            }
        } else {
            for y in y0..y1 {
                for x in x0..x1 {
                    let base = (((y - ty) * tw + (x - tx)) as usize) * spp;
                    for s in base..base + spp {
                        let (px, py) = samples[s];
                        let e = setup.edges(px, py);
                        if (e[0] | e[1] | e[2]) < 0 || screened(door, x, y, s - base) {
                            continue;
                        }
                        counts.samples_covered += 1;
                        let z = z_o + zx * (px - origin.0) as f32 + zy * (py - origin.1) as f32;
                        if painter || z > depth[s] {
                            depth[s] = z;
                            visible[s] = k;
                        }
                    }
                }
            }
        }
    }

    // Resolve: shade each visible sample once, then box-filter the pixel. Attributes come from
    // screen-space planes of a/w and 1/w (affine in screen space), set up once per triangle.
    let mut planes: Vec<Option<Planes<N>>> = vec![None; bin.len()];
    let mut pixels = vec![Vec3::ZERO; (tw * th) as usize];
    let inv_spp = 1.0 / spp as f32;
    // Pixel coordinates by stepping, not by division per pixel.
    let coords = (ty..ty + th).flat_map(|y| (tx..tx + tw).map(move |x| (x, y)));
    for ((p, pixel), (x, y)) in pixels.iter_mut().enumerate().zip(coords) {
        let mut sum = Vec3::ZERO;
        for s in p * spp..(p + 1) * spp {
            let k = visible[s];
            if k == NONE {
                continue;
            }
            counts.samples_shaded += 1;
            let tri = &triangles[bin[k as usize] as usize];
            let plane = planes[k as usize].get_or_insert_with(|| {
                let setup = setups[k as usize]
                    .as_ref()
                    .expect("a visible triangle has a setup");
                let v = tri.v.map(|i| &vertices[i as usize]);
                let a = tri.a.map(|i| &attrs[i as usize]);
                Planes::new(setup, &v, &a, origin, params.affine)
            });
            let (px, py) = if spp == 1 {
                (
                    ((x as i64) << SUBPIXEL_BITS) + one / 2,
                    ((y as i64) << SUBPIXEL_BITS) + one / 2,
                )
            } else {
                samples[s]
            };
            let (dx, dy) = ((px - origin.0) as f32, (py - origin.1) as f32);
            let (attrs_at, view_depth) = plane.at(dx, dy);
            let mut fragment = Fragment {
                attrs: attrs_at,
                ddx: [0.0; N],
                ddy: [0.0; N],
                source: tri.source,
                back: tri.back,
                view_depth,
                x,
                y,
            };
            if params.derivatives {
                (fragment.ddx, fragment.ddy) = plane.derivatives(dx, dy, one as f32);
            }
            let mut c = shade(&fragment);
            if let Some(cue) = &params.depth_cue {
                c = apply_depth_cue(cue, c, view_depth);
            }
            sum += c;
        }
        *pixel = sum * inv_spp;
    }
    (pixels, counts)
}

/// A 4x4 ordered-dither (Bayer) matrix: thresholds 0..15 spread evenly over every 2x2 and 4x4.
const BAYER: [[u8; 4]; 4] = [[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]];

/// Whether screen-door transparency at `door` sixteenths lets this sample of pixel (x, y) show
/// what is behind (the surface does not cover it). Exactly `door` of every 16 pixels of a 4x4
/// block are open; further samples of a pixel take shifted thresholds.
#[must_use]
#[inline]
pub fn screened(door: u8, x: u32, y: u32, sample: usize) -> bool {
    door > 0
        && (BAYER[(y & 3) as usize][(x & 3) as usize] as usize + 7 * sample) % 16 < door as usize
}

/// The pixels `k0..k1` (of `0..n`) along a row where all three edge values `e + k da` are
/// >= 0, exactly as stepping would find them; `None` if none.
#[inline]
fn covered_span(e: [i64; 3], da: [i64; 3], n: u32) -> Option<(u32, u32)> {
    let (mut lo, mut hi) = (0i64, n as i64);
    for i in 0..3 {
        match da[i].cmp(&0) {
            // Increasing: covered from the first k with e + k da >= 0.
            std::cmp::Ordering::Greater => {
                lo = lo.max((-e[i]).div_euclid(da[i]) + i64::from((-e[i]).rem_euclid(da[i]) != 0))
            }
            // Decreasing: covered up to the last k with e + k da >= 0.
            std::cmp::Ordering::Less => hi = hi.min(e[i].div_euclid(-da[i]) + 1),
            std::cmp::Ordering::Equal => {
                if e[i] < 0 {
                    return None;
                }
            }
        }
    }
    (lo < hi).then_some((lo as u32, hi as u32))
}

/// A triangle's interpolation in screen space: planes of `a/w`, `view_depth/w` and `1/w`
/// (perspective-correct: divide by the interpolated 1/w), or of `a` and `view_depth` directly
/// (affine), plus each attribute's range over the corners.
#[derive(Clone, Copy, Debug)]
struct Planes<const N: usize> {
    attrs: [(f32, f32, f32); N],
    depth: (f32, f32, f32),
    inv_w: (f32, f32, f32),
    lo: [f32; N],
    hi: [f32; N],
}

impl<const N: usize> Planes<N> {
    fn new(
        setup: &EdgeSetup,
        v: &[&ScreenVertex; 3],
        a: &[&[f32; N]; 3],
        origin: (i64, i64),
        affine: bool,
    ) -> Self {
        let inv_w = if affine {
            [1.0; 3]
        } else {
            [v[0].inv_w, v[1].inv_w, v[2].inv_w]
        };
        let mut attrs = [(0.0, 0.0, 0.0); N];
        let (mut lo, mut hi) = ([0.0; N], [0.0; N]);
        for k in 0..N {
            let values = [a[0][k], a[1][k], a[2][k]];
            attrs[k] = setup.plane([0, 1, 2].map(|i| values[i] * inv_w[i]), origin);
            lo[k] = values[0].min(values[1]).min(values[2]);
            hi[k] = values[0].max(values[1]).max(values[2]);
        }
        let depth = setup.plane([0, 1, 2].map(|i| v[i].view_depth * inv_w[i]), origin);
        Self {
            attrs,
            depth,
            inv_w: setup.plane(inv_w, origin),
            lo,
            hi,
        }
    }

    /// Attributes and view depth at offset (dx, dy) from the tile origin, fixed-point units.
    /// Attributes are clamped to the corners' range: rounding can neither leave it (no negative
    /// radiance) nor disturb a constant attribute.
    #[inline]
    fn at(&self, dx: f32, dy: f32) -> ([f32; N], f32) {
        let eval = |p: (f32, f32, f32)| p.0 + p.1 * dx + p.2 * dy;
        let w = eval(self.inv_w);
        let r = if w > 0.0 && w.is_finite() {
            1.0 / w
        } else {
            0.0
        };
        let mut out = [0.0f32; N];
        for (k, o) in out.iter_mut().enumerate() {
            *o = (eval(self.attrs[k]) * r).clamp(self.lo[k], self.hi[k]);
        }
        (out, eval(self.depth) * r)
    }

    /// Screen-space derivatives per pixel of the (unclamped) attributes at (dx, dy): the
    /// quotient rule on the planes, `d(A/W) = (dA - (A/W) dW) / W`, so they stay right at
    /// edge pixels where a finite difference would step outside the triangle.
    #[inline]
    fn derivatives(&self, dx: f32, dy: f32, pixel: f32) -> ([f32; N], [f32; N]) {
        let eval = |p: (f32, f32, f32)| p.0 + p.1 * dx + p.2 * dy;
        let w = eval(self.inv_w);
        let r = if w > 0.0 && w.is_finite() {
            1.0 / w
        } else {
            0.0
        };
        let (mut ddx, mut ddy) = ([0.0f32; N], [0.0f32; N]);
        for k in 0..N {
            let a = eval(self.attrs[k]) * r;
            ddx[k] = (self.attrs[k].1 - a * self.inv_w.1) * r * pixel;
            ddy[k] = (self.attrs[k].2 - a * self.inv_w.2) * r * pixel;
        }
        (ddx, ddy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(w: u32, h: u32, spp: u32) -> RasterParams {
        RasterParams {
            width: w,
            height: h,
            spp,
            seed: 1,
            affine: false,
            depth_cue: None,
            derivatives: false,
            visibility: Visibility::ZBuffer,
        }
    }

    fn vertex(x: f32, y: f32, z: f32) -> ScreenVertex {
        ScreenVertex {
            x,
            y,
            z,
            inv_w: 1.0,
            view_depth: 1.0,
        }
    }

    /// A jittered grid of triangles covering [0, 100]^2 exactly, both diagonals, both windings.
    fn jittered_mesh() -> (Vec<ScreenVertex>, Vec<ViewTriangle>) {
        let n = 13u32;
        let mut verts = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let jitter = |k: u32| {
                    if k == 0 || k == n {
                        0.0
                    } else {
                        ((k * 7919 + i * 31 + j * 17) % 97) as f32 / 97.0 - 0.5
                    }
                };
                let x = i as f32 * 100.0 / n as f32 + jitter(i) * 3.0;
                let y = j as f32 * 100.0 / n as f32 + jitter(j) * 3.0;
                verts.push(vertex(x, y, 0.5));
            }
        }
        let mut tris = Vec::new();
        let id = |i: u32, j: u32| j * (n + 1) + i;
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                let quads = if (i + j) % 2 == 0 {
                    [[a, b, c], [a, c, d]]
                } else {
                    [[a, b, d], [b, c, d]]
                };
                for (k, q) in quads.into_iter().enumerate() {
                    let v = if k == 0 { q } else { [q[0], q[2], q[1]] };
                    tris.push(ViewTriangle {
                        door: 0,
                        v,
                        a: [0, 0, 0],
                        source: tris.len() as u32,
                        back: false,
                    });
                }
            }
        }
        (verts, tris)
    }

    #[test]
    fn closed_mesh_has_no_cracks_and_no_double_coverage() {
        let (verts, tris) = jittered_mesh();
        for spp in [1, 4] {
            let p = params(100, 100, spp);
            let mut color = vec![Vec3::ZERO; 100 * 100];
            let counts = rasterize(&verts, &[[0.0f32; 0]], &tris, &p, |_| Vec3::ONE, &mut color);
            assert_eq!(
                counts.samples_covered,
                100 * 100 * spp as u64,
                "each sample exactly once"
            );
            assert!(color.iter().all(|c| *c == Vec3::ONE), "no cracks");
        }
    }

    #[test]
    fn nearer_triangle_wins_regardless_of_order() {
        let near = [
            vertex(0.0, 0.0, 0.9),
            vertex(20.0, 0.0, 0.9),
            vertex(0.0, 20.0, 0.9),
        ];
        let far = [
            vertex(0.0, 0.0, 0.1),
            vertex(20.0, 0.0, 0.1),
            vertex(0.0, 20.0, 0.1),
        ];
        let verts: Vec<ScreenVertex> = far.iter().chain(near.iter()).copied().collect();
        let tri = |o: u32, s: u32| ViewTriangle {
            door: 0,
            v: [o, o + 1, o + 2],
            a: [s; 3],
            source: s,
            back: false,
        };
        let attrs = [[0.0f32], [1.0f32]];
        for order in [[tri(0, 0), tri(3, 1)], [tri(3, 1), tri(0, 0)]] {
            let mut color = vec![Vec3::ZERO; 400];
            rasterize(
                &verts,
                &attrs,
                &order,
                &params(20, 20, 1),
                |f| Vec3::splat(f.attrs[0]),
                &mut color,
            );
            assert_eq!(color[0], Vec3::ONE);
        }
    }

    #[test]
    fn derivatives_are_the_screen_space_gradient() {
        // u = x / 40 and v = y / 20 across a screen-aligned triangle with w = 1.
        let verts = [
            vertex(0.0, 0.0, 0.5),
            vertex(40.0, 0.0, 0.5),
            vertex(0.0, 40.0, 0.5),
        ];
        let attrs = [[0.0f32, 0.0], [1.0, 0.0], [0.0, 2.0]];
        let tri = [ViewTriangle {
            door: 0,
            v: [0, 1, 2],
            a: [0, 1, 2],
            source: 0,
            back: false,
        }];
        let p = RasterParams {
            derivatives: true,
            ..params(40, 40, 1)
        };
        let mut color = vec![Vec3::ZERO; 1600];
        rasterize(
            &verts,
            &attrs,
            &tri,
            &p,
            |f| Vec3::new(f.ddx[0], f.ddy[1], f.ddx[1] + f.ddy[0]),
            &mut color,
        );
        let c = color[(5 * 40 + 5) as usize];
        assert!(
            (c.x - 1.0 / 40.0).abs() < 1e-5 && (c.y - 2.0 / 40.0).abs() < 1e-5 && c.z.abs() < 1e-6,
            "{c}"
        );
    }

    #[test]
    fn derivatives_hold_at_edge_pixels_under_perspective() {
        // u = x / 40 on a triangle whose far corner has w = 4: u/w and 1/w are planes, so
        // du/dx = (A_x - u W_x) / W everywhere, edge pixels included.
        let mut far = vertex(40.0, 0.0, 0.5);
        far.inv_w = 0.25;
        let verts = [vertex(0.0, 0.0, 0.5), far, vertex(0.0, 40.0, 0.5)];
        let attrs = [[0.0f32], [1.0], [0.0]];
        let tri = [ViewTriangle {
            door: 0,
            v: [0, 1, 2],
            a: [0, 1, 2],
            source: 0,
            back: false,
        }];
        let p = RasterParams {
            derivatives: true,
            ..params(40, 40, 1)
        };
        let mut color = vec![Vec3::ZERO; 1600];
        rasterize(
            &verts,
            &attrs,
            &tri,
            &p,
            |f| Vec3::new(f.attrs[0], f.ddx[0], 1.0),
            &mut color,
        );
        // Exact u at pixel centre x (y fixed): perspective-correct along the row.
        let u_at = |x: f32, y: f32| {
            let (l1, l2) = (x / 40.0, y / 40.0);
            let l0 = 1.0 - l1 - l2;
            let q = l1 * 0.25;
            q / (l0 + q + l2)
        };
        for (x, y) in [(5u32, 5u32), (30, 8), (38, 0)] {
            let c = color[(y * 40 + x) as usize];
            assert_eq!(c.z, 1.0, "pixel {x},{y} covered");
            let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
            let exact = (u_at(cx + 1e-2, cy) - u_at(cx - 1e-2, cy)) / 2e-2;
            assert!(
                (c.y - exact).abs() < 1e-3 * exact.abs().max(1e-3),
                "pixel {x},{y}: {} vs {exact}",
                c.y
            );
        }
    }

    #[test]
    fn covered_span_matches_stepping() {
        let mut rng = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng % 20_001) as i64 - 10_000
        };
        for _ in 0..20_000 {
            let e = [next() * 50, next() * 50, next() * 50];
            let da = [next(), next(), next() / 7];
            let n = 32;
            let stepped: Vec<u32> = (0..n)
                .filter(|&k| (0..3).all(|i| e[i] + k as i64 * da[i] >= 0))
                .collect();
            let span = covered_span(e, da, n).map_or(Vec::new(), |(a, b)| (a..b).collect());
            assert_eq!(stepped, span, "e {e:?} da {da:?}");
        }
    }

    #[test]
    fn same_output_for_any_thread_count() {
        let (verts, tris) = jittered_mesh();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut color = vec![Vec3::ZERO; 100 * 100];
                rasterize(
                    &verts,
                    &[[0.0f32; 0]],
                    &tris,
                    &params(100, 100, 4),
                    |f| Vec3::splat(f.source as f32 + f.x as f32 * 1e-3),
                    &mut color,
                );
                color
            })
        };
        assert_eq!(run(1), run(3));
    }
}
