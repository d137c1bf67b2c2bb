//! Rasterization, z-buffer and resolve, fused per tile and run over tiles in parallel.
//!
//! Per tile: every triangle binned to it (in submission order, so output is identical for any
//! thread count) is scan-converted against the tile's samples with exact edge functions, and
//! the nearest survives in a per-sample visibility buffer (depth, triangle). Then each covered
//! sample is shaded exactly once, depth cued, and the samples of a pixel averaged (box
//! filter): the z-buffer algorithm with deferred shading, so overdraw costs no lighting.
//! Shading runs on [`Span`]s, up to [`LANES`] neighbouring samples of one triangle in
//! structure-of-arrays form, so interpolation and lighting vectorise across pixels.
//!
//! Between the depth test and the resolve, a tile can also count shadow-volume faces
//! ([`CounterFaces`], Crow 1977) against its z-buffer: one counter per light per sample, so
//! shading knows which lights each visible sample is hidden from.

use glam::Vec3;
use rayon::prelude::*;

use super::clip::ViewTriangle;
use super::interpolated::Interpolated;
use super::sampling::sample_offsets;
use super::stream::{copy_clamped, fence, past_caches, stream_copy};
use super::triangle::{EdgeSetup, SUBPIXEL_BITS, sample_fixed};
use super::viewport::ScreenVertex;
use crate::display::overflow::apply_pointwise;
use crate::lighting::apply_depth_cue;
use crate::scene::{DepthCue, DetailRank, Overflow, OverflowMode};
use crate::simd::{Avx2, Isa};

/// Tile edge, pixels.
pub const TILE: u32 = 32;
const NONE: u32 = u32::MAX;
/// Samples per [`Span`]: 8 f32 fill two SSE registers or one AVX register.
pub const LANES: usize = 8;
/// Lane index as f32, for stepping sample positions along a span.
const LANE_INDEX: [f32; LANES] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
/// Lane index as u32, for pixel columns.
const LANE_U32: [u32; LANES] = [0, 1, 2, 3, 4, 5, 6, 7];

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
    /// Which attributes also get their screen-space derivatives (the texture coordinates:
    /// computing them for the whole payload cost a textured span more than its filtering).
    pub derivatives: Derivatives,
    /// Which attributes the spans interpolate ([`Interpolated::ALL`]: the whole payload); the
    /// shader reads no other.
    pub interpolated: Interpolated,
    /// Visibility: the z-buffer, or list priority (the painter's algorithm: triangles arrive back
    /// to front and each covered sample takes the latest one, no depth compared).
    pub visibility: Visibility,
}

/// The attributes `first..end` of a payload whose screen-space derivatives a span carries
/// ([`Derivatives::NONE`]: none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Derivatives {
    /// First attribute.
    pub first: usize,
    /// One past the last.
    pub end: usize,
}

impl Derivatives {
    /// No derivatives.
    pub const NONE: Self = Self { first: 0, end: 0 };

    /// The attributes of `range`.
    #[must_use]
    pub const fn of(range: std::ops::Range<usize>) -> Self {
        Self {
            first: range.start,
            end: range.end,
        }
    }

    /// Whether any attribute gets derivatives.
    #[must_use]
    pub const fn any(self) -> bool {
        self.first < self.end
    }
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
    /// d(attrs)/dx per pixel (zero outside `RasterParams::derivatives`).
    pub ddx: [f32; N],
    /// d(attrs)/dy per pixel (zero outside `RasterParams::derivatives`).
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
    /// Bit k set when the sample lies inside light k's shadow volumes (0 without
    /// [`CounterFaces`]).
    pub shadowed: u64,
}

/// Up to [`LANES`] visible samples of one triangle, consecutive along a tile row, as a span
/// shader sees them: each field of [`Fragment`] with one entry per lane (lanes `len..` hold
/// unspecified values and their colours are ignored).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span<const N: usize> {
    /// Valid lanes, 1..=[`LANES`].
    pub len: usize,
    /// Interpolated attributes, `attrs[k][lane]`.
    pub attrs: [[f32; LANES]; N],
    /// d(attrs)/dx per pixel (zero outside `RasterParams::derivatives`).
    pub ddx: [[f32; LANES]; N],
    /// d(attrs)/dy per pixel (zero outside `RasterParams::derivatives`).
    pub ddy: [[f32; LANES]; N],
    /// Distance from the eye along the view axis (filled only when the scene has a depth cue,
    /// [`RasterParams::depth_cue`]).
    pub view_depth: [f32; LANES],
    /// Pixel column of each lane.
    pub x: [u32; LANES],
    /// Pixel row.
    pub y: u32,
    /// Index of lane 0's sample within its pixel (lane l's is `(sample + l) % spp`): for
    /// shading that stratifies its own samples over a pixel's.
    pub sample: u32,
    /// The source triangle ([`ViewTriangle::source`]).
    pub source: u32,
    /// The eye sees the back side.
    pub back: bool,
    /// Per lane, bit k set when the sample lies inside light k's shadow volumes (0 without
    /// [`CounterFaces`]).
    pub shadowed: [u64; LANES],
    /// In the tile pass's AVX2 build, its token: span shaders may use AVX2 intrinsics (the
    /// texture filter does).
    pub(crate) simd: Option<Avx2>,
}

impl<const N: usize> Default for Span<N> {
    fn default() -> Self {
        Self {
            len: 0,
            attrs: [[0.0; LANES]; N],
            ddx: [[0.0; LANES]; N],
            ddy: [[0.0; LANES]; N],
            view_depth: [0.0; LANES],
            x: [0; LANES],
            y: 0,
            sample: 0,
            source: 0,
            back: false,
            shadowed: [0; LANES],
            simd: None,
        }
    }
}

/// Writes lanes `0..out.len()` of the colours `rgb` (channel-major) into `out`: a whole span as
/// one fixed-size store, a shorter one lane by lane (a variable-length copy is a `memmove` call).
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn store_lanes(rgb: &[[f32; LANES]; 3], out: &mut [Vec3]) {
    match <&mut [Vec3; LANES]>::try_from(&mut *out) {
        Ok(whole) => {
            // Interleaved in one flat array first: the compiler makes that a few shuffles of
            // whole registers (built as Vec3s, the lanes went through 24 scalar moves).
            let mut flat = [0.0f32; 3 * LANES];
            for l in 0..LANES {
                flat[3 * l] = rgb[0][l];
                flat[3 * l + 1] = rgb[1][l];
                flat[3 * l + 2] = rgb[2][l];
            }
            for (l, o) in whole.iter_mut().enumerate() {
                *o = Vec3::new(flat[3 * l], flat[3 * l + 1], flat[3 * l + 2]);
            }
        }
        Err(_) => {
            for (l, o) in out.iter_mut().enumerate() {
                *o = Vec3::new(rgb[0][l], rgb[1][l], rgb[2][l]);
            }
        }
    }
}

impl<const N: usize> Span<N> {
    /// Lane `l` as a single fragment.
    #[must_use]
    #[inline]
    pub fn fragment(&self, l: usize) -> Fragment<N> {
        Fragment {
            attrs: self.attrs.map(|a| a[l]),
            ddx: self.ddx.map(|a| a[l]),
            ddy: self.ddy.map(|a| a[l]),
            source: self.source,
            back: self.back,
            view_depth: self.view_depth[l],
            x: self.x[l],
            y: self.y,
            shadowed: self.shadowed[l],
        }
    }
}

/// What rasterization did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RasterCounts {
    /// Triangles given.
    pub triangles: u64,
    /// Triangles with no area on the sub-pixel grid or outside the image.
    pub degenerate: u64,
    /// At one sample per pixel, triangles with area but no pixel centre in their bounding box
    /// (dropped at binning: no sample can see them).
    pub between_centres: u64,
    /// (triangle, sample) coverage events before the depth test.
    pub samples_covered: u64,
    /// Samples shaded (one per covered sample after the depth test).
    pub samples_shaded: u64,
}

impl std::ops::AddAssign for RasterCounts {
    fn add_assign(&mut self, o: Self) {
        self.triangles += o.triangles;
        self.degenerate += o.degenerate;
        self.between_centres += o.between_centres;
        self.samples_covered += o.samples_covered;
        self.samples_shaded += o.samples_shaded;
    }
}

/// Shadow-volume faces to count against the z-buffer, per sample and per light (Crow 1977;
/// FvDFH 16.4.3): the seed's per-pixel counters.
///
/// The count is z-fail (Carmack's reverse, also Bilodeau and Songy 1999), always: a face
/// *behind* the visible surface adds 1 seen from inside (back-facing) and takes 1 seen from
/// outside (front-facing), so a sample's counter is the number of volumes that hold it,
/// wherever the eye is. Z-pass (counting the faces in front) would need a per-light test of
/// whether the eye lies inside a volume and breaks where the near plane cuts a volume; z-fail
/// needs caps instead, and an infinite far plane, which here costs nothing: the faces are not
/// clipped at the far plane (past it the depth z/w keeps decreasing monotonically, and the
/// tile pass does not clamp it). A face counts as behind unless it is nearer than the surface
/// by more than the tolerance `tolerance[0] + tolerance[1] z` (a small fraction of the view
/// distance), so a surface is not shadowed by its own cap.
#[derive(Clone, Copy, Debug)]
pub struct CounterFaces<'a> {
    /// Screen vertices of the faces.
    pub vertices: &'a [ScreenVertex],
    /// The faces, wound counter-clockwise seen from outside their volume; `source` is the
    /// light's index (below 64).
    pub faces: &'a [ViewTriangle],
    /// One more than the greatest light index.
    pub lights: usize,
    /// Per light, what every counter starts from: the faces every view ray crosses behind
    /// any surface (an orthographic view's rays all end at one point at infinity, which a far
    /// cap at infinity may hold, while it covers no pixel).
    pub base: &'a [i16],
    /// The depth tolerance `k0 + k1 z`, in z/w units.
    pub tolerance: [f32; 2],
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
    rasterize_spans(
        vertices,
        attrs,
        triangles,
        params,
        // Inlined into the tile pass, in its AVX2 build too.
        #[inline(always)]
        |span: &Span<N>, out: &mut [Vec3]| {
            for (l, o) in out.iter_mut().enumerate() {
                *o = shade(&span.fragment(l));
            }
        },
        color,
    )
}

/// [`rasterize`] with a span shader: `shade(span, out)` writes the colour of each lane of `span`
/// into `out` (`span.len` long): the colours a per-fragment shader would give, in batches.
pub fn rasterize_spans<const N: usize, F>(
    vertices: &[ScreenVertex],
    attrs: &[[f32; N]],
    triangles: &[ViewTriangle],
    params: &RasterParams,
    shade: F,
    color: &mut [Vec3],
) -> RasterCounts
where
    F: Fn(&Span<N>, &mut [Vec3]) + Sync,
{
    let out = Output {
        color,
        display: None,
        volumes: None,
    };
    rasterize_spans_with(
        vertices,
        attrs,
        triangles,
        params,
        shade,
        out,
        Isa::detect(),
    )
}

/// [`rasterize_spans`] that also does the display stage's overflow control per tile, while the
/// tile is in cache (the image is then not read a second time): writes `display` (the same
/// length as `color`) as [`crate::display::overflow::apply_overflow`] would, and returns
/// `false` without writing it in scale mode, which needs the whole image's maximum first.
/// With `volumes`, each tile counts their faces between its depth test and its resolve, and
/// the spans carry the result ([`Span::shadowed`]).
pub fn rasterize_spans_and_display<const N: usize, F>(
    vertices: &[ScreenVertex],
    attrs: &[[f32; N]],
    triangles: &[ViewTriangle],
    params: &RasterParams,
    shade: F,
    (color, display, overflow): (&mut [Vec3], &mut [Vec3], &Overflow),
    volumes: Option<CounterFaces<'_>>,
) -> (RasterCounts, bool)
where
    F: Fn(&Span<N>, &mut [Vec3]) + Sync,
{
    debug_assert_eq!(display.len(), color.len());
    let fused = overflow.mode != OverflowMode::Scale;
    let out = Output {
        color,
        display: fused.then_some((display, *overflow)),
        volumes,
    };
    let counts = rasterize_spans_with(
        vertices,
        attrs,
        triangles,
        params,
        shade,
        out,
        Isa::detect(),
    );
    (counts, fused)
}

/// Where the tile pass writes: the image, and optionally its displayable version.
struct Output<'a> {
    color: &'a mut [Vec3],
    display: Option<(&'a mut [Vec3], Overflow)>,
    volumes: Option<CounterFaces<'a>>,
}

/// [`rasterize_spans`], the tile pass compiled for `isa`: with AVX2 the lane loops of
/// interpolation and shading run eight lanes per instruction instead of four.
fn rasterize_spans_with<const N: usize, F>(
    vertices: &[ScreenVertex],
    attrs: &[[f32; N]],
    triangles: &[ViewTriangle],
    params: &RasterParams,
    shade: F,
    out: Output<'_>,
    isa: Isa,
) -> RasterCounts
where
    F: Fn(&Span<N>, &mut [Vec3]) + Sync,
{
    let Output {
        color,
        display,
        volumes,
    } = out;
    // Once per draw, so release builds refuse it too: a derivative of an attribute left out of
    // the payload would be taken from zero planes.
    assert!(
        params
            .interpolated
            .contains_all(params.derivatives.first..params.derivatives.end),
        "RasterParams: derivatives of attributes not interpolated"
    );
    let (w, h) = (params.width, params.height);
    debug_assert_eq!(color.len(), w as usize * h as usize);
    if w == 0 || h == 0 {
        return RasterCounts {
            triangles: triangles.len() as u64,
            degenerate: triangles.len() as u64,
            ..RasterCounts::default()
        };
    }
    let tiles_x = w.div_ceil(TILE);
    let tiles_y = h.div_ceil(TILE);
    let centres = params.spp <= 1;
    // The image and its display past the caches only when they would not fit.
    let images = 1 + usize::from(display.is_some());
    let stream = past_caches(images * std::mem::size_of_val::<[Vec3]>(color));
    let (bins, bin_start, [degenerate, between_centres]) =
        bin_triangles(vertices, triangles, [w, h], [tiles_x, tiles_y], centres);
    let volume_bins = volumes.map(|v| {
        let (bins, start, _) =
            bin_triangles(v.vertices, v.faces, [w, h], [tiles_x, tiles_y], centres);
        (bins, start)
    });
    let input = TileInput {
        vertices,
        attrs,
        triangles,
        params,
        overflow: display.as_ref().map(|d| d.1),
        volumes: volumes
            .zip(volume_bins.as_ref())
            .map(|(faces, (bins, start))| VolumeInput {
                faces,
                bins: Bins {
                    triangles: bins,
                    start,
                    tiles_x,
                },
            }),
    };
    let bins = Bins {
        triangles: &bins,
        start: &bin_start,
        tiles_x,
    };
    // One band of tiles per work item, written in place; scratch buffers live per worker.
    let band_len = (TILE * w) as usize;
    let band = |scratch: &mut TileScratch<N>, band: usize, pixels, display| {
        isa.run_with(
            #[inline(always)]
            |avx2| {
                let out = BandOutput {
                    pixels,
                    display,
                    avx2,
                    stream,
                };
                raster_band(&input, &bins, band as u32, &shade, scratch, out)
            },
        )
    };
    let sum = |mut a: RasterCounts, b| {
        a += b;
        a
    };
    let mut counts = match display {
        Some((display, _)) => color
            .par_chunks_mut(band_len)
            .zip(display.par_chunks_mut(band_len))
            .enumerate()
            .map_init(
                TileScratch::<N>::default,
                |scratch, (i, (pixels, display))| band(scratch, i, pixels, Some(display)),
            )
            .reduce(RasterCounts::default, sum),
        None => color
            .par_chunks_mut(band_len)
            .enumerate()
            .map_init(TileScratch::<N>::default, |scratch, (i, pixels)| {
                band(scratch, i, pixels, None)
            })
            .reduce(RasterCounts::default, sum),
    };
    counts.triangles = triangles.len() as u64;
    counts.degenerate = degenerate;
    counts.between_centres = between_centres;
    counts
}

/// The tile bins: triangle indices of tile t at `triangles[start[t]..start[t + 1]]`.
struct Bins<'a> {
    triangles: &'a [u32],
    start: &'a [u32],
    tiles_x: u32,
}

/// Rasterizes the tiles of one band (a row of tiles) into its rows.
#[inline(always)]
fn raster_band<const N: usize, F>(
    input: &TileInput<'_, N>,
    bins: &Bins<'_>,
    band: u32,
    shade: &F,
    scratch: &mut TileScratch<N>,
    out: BandOutput<'_>,
) -> RasterCounts
where
    F: Fn(&Span<N>, &mut [Vec3]),
{
    let BandOutput {
        pixels,
        mut display,
        avx2,
        stream,
    } = out;
    let mut counts = RasterCounts::default();
    let ty = band * TILE;
    for tile_x in 0..bins.tiles_x {
        let tile = (band * bins.tiles_x + tile_x) as usize;
        let bin = &bins.triangles[bins.start[tile] as usize..bins.start[tile + 1] as usize];
        let tx = tile_x * TILE;
        let volume_bin = input.volumes.as_ref().map(|v| {
            let b = &v.bins;
            &b.triangles[b.start[tile] as usize..b.start[tile + 1] as usize]
        });
        let out = BandOutput {
            pixels: &mut *pixels,
            display: display.as_deref_mut(),
            avx2,
            stream,
        };
        counts += raster_tile(input, (bin, volume_bin), shade, [tx, ty], scratch, out);
    }
    // The rows went out with streaming stores: ordered before the band is handed back.
    fence();
    counts
}
/// Bins triangle indices by the tiles their pixel bounding boxes touch, in triangle order;
/// also returns how many triangles cover no sample area (degenerate or off-image) and how
/// many fall between pixel centres. With `centres` (one sample per pixel, at its centre) the
/// boxes are those of the pixel centres (`EdgeSetup::centres`): a triangle between centres,
/// common in a dense mesh, is dropped here.
fn bin_triangles(
    vertices: &[ScreenVertex],
    triangles: &[ViewTriangle],
    [w, h]: [u32; 2],
    [tiles_x, tiles_y]: [u32; 2],
    centres: bool,
) -> (Vec<u32>, Vec<u32>, [u64; 2]) {
    const CHUNK: usize = 8192;
    let bin_chunk = |(c, chunk): (usize, &[ViewTriangle])| {
        let (mut out, mut between) = (Vec::with_capacity(chunk.len()), 0u64);
        for (k, t) in chunk.iter().enumerate() {
            let v = t.v.map(|i| &vertices[i as usize]);
            let Some((bbox, inner)) = EdgeSetup::boxes(v, w, h) else {
                continue;
            };
            let bounds = if centres { inner } else { bbox };
            if bounds[0] >= bounds[2] || bounds[1] >= bounds[3] {
                between += 1;
                continue;
            }
            let [bx0, by0, bx1, by1] = bounds.map(|b| b as u32);
            let (x0, x1) = (bx0 / TILE, ((bx1 - 1) / TILE).min(tiles_x - 1));
            let (y0, y1) = (by0 / TILE, ((by1 - 1) / TILE).min(tiles_y - 1));
            let index = (c * CHUNK + k) as u32;
            for ty in y0..=y1 {
                for tx in x0..=x1 {
                    out.push((ty * tiles_x + tx, index));
                }
            }
        }
        (out, between)
    };
    // One chunk is binned on this thread (waking the pool would cost more than it saves).
    let chunks: Vec<(Vec<(u32, u32)>, u64)> = if triangles.len() <= CHUNK {
        vec![bin_chunk((0, triangles))]
    } else {
        triangles
            .par_chunks(CHUNK)
            .enumerate()
            .map(bin_chunk)
            .collect()
    };
    let between: u64 = chunks.iter().map(|c| c.1).sum();
    let pairs: Vec<Vec<(u32, u32)>> = chunks.into_iter().map(|c| c.0).collect();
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
    let degenerate = triangles.len() as u64 - binned - between;
    (bins, start, [degenerate, between])
}

/// What every tile reads.
struct TileInput<'a, const N: usize> {
    vertices: &'a [ScreenVertex],
    attrs: &'a [[f32; N]],
    triangles: &'a [ViewTriangle],
    params: &'a RasterParams,
    /// Overflow control per tile into the display rows, when fused.
    overflow: Option<Overflow>,
    /// Shadow-volume faces to count, binned like the triangles.
    volumes: Option<VolumeInput<'a>>,
}

/// Shadow-volume faces and their tile bins.
struct VolumeInput<'a> {
    faces: CounterFaces<'a>,
    bins: Bins<'a>,
}

/// A band's rows (full image width) of the image and, when fused, of its displayable version.
struct BandOutput<'a> {
    pixels: &'a mut [Vec3],
    display: Option<&'a mut [Vec3]>,
    /// In the AVX2 build of the tile pass, its token: the rows' stores use AVX2 instructions.
    avx2: Option<Avx2>,
    /// Write the rows past the caches ([`past_caches`]).
    stream: bool,
}

/// A worker's per-tile buffers, reused from tile to tile (no allocation per tile).
struct TileScratch<const N: usize> {
    /// Per sample, the nearest depth so far.
    depth: Vec<f32>,
    /// Per sample, the winning triangle as an index into the tile's bin.
    visible: Vec<u32>,
    /// Per binned triangle, its setup.
    setups: Vec<Option<EdgeSetup>>,
    /// Per binned triangle, its interpolation planes once a sample shows it.
    planes: Vec<Option<Planes<N>>>,
    /// Sample positions of the tile, fixed point (at 1 spp, every pixel's centre: implicit).
    samples: Vec<(i64, i64)>,
    offsets: Vec<(f32, f32)>,
    /// Colours of one row's samples, before the box filter (more than 1 spp) and the store.
    row_colors: Vec<Vec3>,
    /// One row's pixels (more than 1 spp: box-filtered), then its display values.
    row_pixels: Vec<Vec3>,
    row_display: Vec<Vec3>,
    /// Per light and sample, the shadow-volume counter (light-major).
    counters: Vec<i16>,
    /// Per sample, the lights whose counter is not zero.
    shadowed: Vec<u64>,
    span: Span<N>,
}

impl<const N: usize> Default for TileScratch<N> {
    fn default() -> Self {
        Self {
            depth: Vec::new(),
            visible: Vec::new(),
            setups: Vec::new(),
            planes: Vec::new(),
            samples: Vec::new(),
            offsets: Vec::new(),
            row_colors: Vec::new(),
            row_pixels: Vec::new(),
            row_display: Vec::new(),
            counters: Vec::new(),
            shadowed: Vec::new(),
            span: Span::default(),
        }
    }
}

/// Rasterizes one tile at pixel `[tx, ty]` into its band of rows (full image width) and, when
/// fused, their display values: each row finished in the scratch (in cache), then written
/// once with streaming stores.
#[inline(always)]
fn raster_tile<const N: usize, F>(
    input: &TileInput<'_, N>,
    (bin, volume_bin): (&[u32], Option<&[u32]>),
    shade: &F,
    [tx, ty]: [u32; 2],
    scratch: &mut TileScratch<N>,
    out: BandOutput<'_>,
) -> RasterCounts
where
    F: Fn(&Span<N>, &mut [Vec3]),
{
    let TileInput {
        vertices,
        attrs,
        triangles,
        params,
        ..
    } = *input;
    let (w, h) = (params.width, params.height);
    let tw = TILE.min(w - tx);
    let th = TILE.min(h - ty);
    let spp = params.spp.max(1) as usize;
    let n = (tw * th) as usize * spp;
    let mut counts = RasterCounts::default();
    let BandOutput {
        pixels,
        display,
        avx2,
        stream,
    } = out;
    let overflow = input.overflow.as_ref();
    let mut out = RowOutput {
        pixels,
        display: display.zip(overflow),
        start: tx as usize,
        width: w as usize,
        avx2,
        stream,
    };
    if bin.is_empty() {
        let TileScratch {
            row_pixels,
            row_display,
            ..
        } = scratch;
        row_pixels.clear();
        row_pixels.resize(tw as usize, Vec3::ZERO);
        row_display.resize(tw as usize, Vec3::ZERO);
        for row in 0..th as usize {
            out.store(row, row_pixels, &mut row_display[..tw as usize]);
        }
        return counts;
    }
    let one = 1i64 << SUBPIXEL_BITS;
    let step = one as f32;
    let TileScratch {
        depth,
        visible,
        setups,
        planes,
        samples,
        offsets,
        row_colors,
        row_pixels,
        row_display,
        counters,
        shadowed,
        span,
    } = scratch;
    span.simd = avx2;
    samples.clear();
    if spp > 1 {
        for y in ty..ty + th {
            for x in tx..tx + tw {
                sample_offsets(params.spp, params.seed, x, y, offsets);
                samples.extend(
                    offsets
                        .iter()
                        .map(|&(dx, dy)| (sample_fixed(x, dx), sample_fixed(y, dy))),
                );
            }
        }
    }
    let origin = ((tx as i64) << SUBPIXEL_BITS, (ty as i64) << SUBPIXEL_BITS);
    depth.clear();
    depth.resize(n, f32::NEG_INFINITY);
    visible.clear();
    // LANES entries past the end, so a run test may always read a whole lane group.
    visible.resize(n + LANES, NONE);
    setups.clear();
    let painter = params.visibility == Visibility::ListPriority;

    // Scan conversion and depth test. Sample offsets from the tile origin are integers below
    // 2^24 in fixed point, exact in f32, so depth `z_row + zx dx` has one value per sample
    // however the offset is stepped.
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
        // At one sample per pixel only the pixels with their centre in the bounding box
        // (binning kept those touching this tile).
        let bounds = if spp == 1 { setup.centres } else { setup.bbox };
        let x0 = bounds[0].max(tx as i32) as u32;
        let x1 = bounds[2].min((tx + tw) as i32) as u32;
        let y0 = bounds[1].max(ty as i32) as u32;
        let y1 = bounds[3].min((ty + th) as i32) as u32;
        // Depth is affine in screen space: z = z_o + zx (px - ox) + zy (py - oy), fixed-point px.
        let (z_o, zx, zy) = setup.plane([v[0].z, v[1].z, v[2].z], origin);
        if tri.detail.is_ranked() && !painter {
            // A base or detail polygon: its group's priority decides between coplanar
            // fragments, so every sample is tested against what it holds.
            let tol = detail_tolerance(zx, zy, v.map(|v| v.z));
            for y in y0..y1 {
                for x in x0..x1 {
                    let base = (((y - ty) * tw + (x - tx)) as usize) * spp;
                    for s in base..base + spp {
                        let (px, py) = if spp == 1 {
                            (
                                ((x as i64) << SUBPIXEL_BITS) + one / 2,
                                ((y as i64) << SUBPIXEL_BITS) + one / 2,
                            )
                        } else {
                            samples[s]
                        };
                        let e = setup.edges(px, py);
                        if (e[0] | e[1] | e[2]) < 0 || screened(door, x, y, s - base) {
                            continue;
                        }
                        counts.samples_covered += 1;
                        let z = z_o + zy * (py - origin.1) as f32 + zx * (px - origin.0) as f32;
                        let held = match visible[s] {
                            NONE => DetailRank::NONE,
                            j => triangles[bin[j as usize] as usize].detail,
                        };
                        if detail_wins(z, tri.detail, tol, depth[s], held) {
                            depth[s] = z;
                            visible[s] = k;
                        }
                    }
                }
            }
            continue;
        }
        if spp == 1 {
            let da = [setup.a[0] * one, setup.a[1] * one, setup.a[2] * one];
            // Each edge's least and greatest value over the pixel centres of x0..x1, y0..y1
            // (at corners, as E is linear): the whole rectangle is inside (no edge tests) or
            // outside (nothing to do), else rows are solved one by one against the edges that
            // cross it (mostly one, where a large triangle's edge crosses the tile).
            let centre = |p: u32| ((p as i64) << SUBPIXEL_BITS) + one / 2;
            let (cx, cy) = ([centre(x0), centre(x1 - 1)], [centre(y0), centre(y1 - 1)]);
            // Only where rows are solved rather than stepped (not for small triangles).
            let wide = x1 - x0 > 8;
            let (mut crossing, mut outside) = ([true; 3], false);
            if wide {
                for (i, crosses) in crossing.iter_mut().enumerate() {
                    let (a, b) = (setup.a[i], setup.b[i]);
                    let lo = setup.edges_one(i, cx[usize::from(a < 0)], cy[usize::from(b < 0)]);
                    let hi = setup.edges_one(i, cx[usize::from(a >= 0)], cy[usize::from(b >= 0)]);
                    *crosses = lo < 0;
                    outside |= hi < 0;
                }
            }
            if outside {
                continue;
            }
            let inside = wide && crossing == [false; 3];
            // An edge the rectangle is inside of, as the constant 0 (covered everywhere).
            let crossing_only = |v: [i64; 3]| [0, 1, 2].map(|i| if crossing[i] { v[i] } else { 0 });
            let da_crossing = crossing_only(da);
            for y in y0..y1 {
                let py = ((y as i64) << SUBPIXEL_BITS) + one / 2;
                let px = ((x0 as i64) << SUBPIXEL_BITS) + one / 2;
                let e = setup.edges(px, py);
                let z_row = z_o + zy * (py - origin.1) as f32;
                let dx0 = (px - origin.0) as f32;
                let row = ((y - ty) * tw) as usize;
                if x1 - x0 > 8 {
                    // Wide rows: solve each edge for the covered span exactly (the fill rule
                    // kept), then fill it without edge tests.
                    let covered = if inside {
                        Some((0, x1 - x0))
                    } else {
                        covered_span(crossing_only(e), da_crossing, x1 - x0)
                    };
                    let Some((k0, k1)) = covered else {
                        continue;
                    };
                    let dx0 = dx0 + k0 as f32 * step;
                    let span = row + (x0 + k0 - tx) as usize..row + (x0 + k1 - tx) as usize;
                    if door == 0 {
                        // The common case: a plain depth-tested (or painted) span.
                        counts.samples_covered += u64::from(k1 - k0);
                        let (d, vis) = (&mut depth[span.clone()], &mut visible[span]);
                        depth_test_row(d, vis, z_row, zx, dx0, step, k, painter);
                        continue;
                    }
                    for (i, x) in (x0 + k0..x0 + k1).enumerate() {
                        let s = row + (x - tx) as usize;
                        if !screened(door, x, y, 0) {
                            counts.samples_covered += 1;
                            let z = z_row + zx * (dx0 + i as f32 * step);
                            if painter || z > depth[s] {
                                depth[s] = z;
                                visible[s] = k;
                            }
                        }
                    }
                    continue;
                }
                let mut e = e;
                for (i, x) in (x0..x1).enumerate() {
                    if (e[0] | e[1] | e[2]) >= 0 && !screened(door, x, y, 0) {
                        counts.samples_covered += 1;
                        let s = row + (x - tx) as usize;
                        let z = z_row + zx * (dx0 + i as f32 * step);
                        if painter || z > depth[s] {
                            depth[s] = z;
                            visible[s] = k;
                        }
                    }
                    e = [e[0] + da[0], e[1] + da[1], e[2] + da[2]];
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
                        let z = z_o + zy * (py - origin.1) as f32 + zx * (px - origin.0) as f32;
                        if painter || z > depth[s] {
                            depth[s] = z;
                            visible[s] = k;
                        }
                    }
                }
            }
        }
    }

    // Shadow volumes: count their faces behind each sample's visible surface.
    let counted = match (&input.volumes, volume_bin) {
        (Some(v), Some(vbin)) => {
            let tile = CounterTile {
                origin: [tx, ty],
                size: [tw, th],
                spp,
                samples,
                depth,
            };
            count_volume_faces(&v.faces, vbin, params, &tile, counters, shadowed);
            true
        }
        _ => false,
    };
    // Resolve: shade each visible sample once, in spans of one triangle along a row, then
    // box-filter the pixel. Attributes come from screen-space planes of a/w and 1/w (affine in
    // screen space), set up once per triangle shown.
    planes.clear();
    planes.resize(bin.len(), None);
    row_colors.resize(tw as usize * spp, Vec3::ZERO);
    let inv_spp = 1.0 / spp as f32;
    let row_len = tw as usize * spp;
    row_pixels.resize(tw as usize, Vec3::ZERO);
    row_display.resize(tw as usize, Vec3::ZERO);
    for row in 0..th as usize {
        let y = ty + row as u32;
        let colors = &mut row_colors[..row_len];
        let vis = &visible[row * row_len..];
        let mut s = 0;
        while s < row_len {
            let k = vis[s];
            if k == NONE {
                colors[s] = Vec3::ZERO;
                s += 1;
                continue;
            }
            // The run of samples showing k from s: whole lane groups by one vector compare,
            // else a lane mask, so no loop-carried branch.
            let group: &[u32; LANES] = vis[s..s + LANES].try_into().expect("LANES entries");
            let limit = (row_len - s).min(LANES);
            let len = if limit == LANES && *group == [k; LANES] {
                LANES
            } else {
                let mut same = 0u32;
                for (l, &v) in group.iter().enumerate() {
                    same |= u32::from(v == k) << l;
                }
                (!(same & ((1 << limit) - 1))).trailing_zeros() as usize
            };
            let e = s + len;
            let tri = &triangles[bin[k as usize] as usize];
            let plane = planes[k as usize].get_or_insert_with(|| {
                let setup = setups[k as usize]
                    .as_ref()
                    .expect("a visible triangle has a setup");
                let v = tri.v.map(|i| &vertices[i as usize]);
                let a = tri.a.map(|i| &attrs[i as usize]);
                Planes::new(setup, &v, &a, origin, params)
            });
            let (mut dx, mut dy) = ([0.0f32; LANES], [0.0f32; LANES]);
            if spp == 1 {
                let px = (((tx as usize + s) as i64) << SUBPIXEL_BITS) + one / 2;
                let py = ((y as i64) << SUBPIXEL_BITS) + one / 2;
                let (dx0, x0) = ((px - origin.0) as f32, tx + s as u32);
                // Plain lane loops compile to vector arithmetic (`array::from_fn` and `map`
                // left eight scalar lanes to gather into a register).
                #[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
                for l in 0..LANES {
                    dx[l] = dx0 + LANE_INDEX[l] * step;
                    span.x[l] = x0 + LANE_U32[l];
                }
                dy = [(py - origin.1) as f32; LANES];
            } else {
                for l in 0..len {
                    let (px, py) = samples[row * row_len + s + l];
                    dx[l] = (px - origin.0) as f32;
                    dy[l] = (py - origin.1) as f32;
                    span.x[l] = tx + ((s + l) / spp) as u32;
                }
            }
            span.len = len;
            span.y = y;
            // No division at one sample per pixel.
            span.sample = if spp == 1 { 0 } else { (s % spp) as u32 };
            span.source = tri.source;
            span.back = tri.back;
            if counted {
                let at = row * row_len + s;
                span.shadowed[..len].copy_from_slice(&shadowed[at..at + len]);
            }
            // The whole payload (every pipeline but the textured ones) without a test per
            // attribute.
            if params.interpolated == Interpolated::ALL {
                plane.eval::<true>(&dx, &dy, span, params, step);
            } else {
                plane.eval::<false>(&dx, &dy, span, params, step);
            }
            let out = &mut colors[s..e];
            shade(span, out);
            if let Some(cue) = &params.depth_cue {
                for (o, &d) in out.iter_mut().zip(&span.view_depth) {
                    *o = apply_depth_cue(cue, *o, d);
                }
            }
            counts.samples_shaded += len as u64;
            s = e;
        }
        let finished = if spp > 1 {
            for (p, pixel) in row_pixels.iter_mut().enumerate() {
                let sum: Vec3 = row_colors[p * spp..(p + 1) * spp].iter().copied().sum();
                *pixel = sum * inv_spp;
            }
            &row_pixels[..]
        } else {
            &row_colors[..row_len]
        };
        out.store(row, finished, &mut row_display[..tw as usize]);
    }
    counts
}

/// Where a tile's finished rows go: its columns `start..` of the band's rows (`width` long)
/// and of their display values with the overflow control that makes them.
struct RowOutput<'a, 'b> {
    pixels: &'a mut [Vec3],
    display: Option<(&'b mut [Vec3], &'b Overflow)>,
    start: usize,
    width: usize,
    avx2: Option<Avx2>,
    stream: bool,
}

impl RowOutput<'_, '_> {
    /// Writes row `row` from `finished` and, when fused, its display values, each once
    /// (streaming stores when `stream`): the clamp in the same pass as the copy, other modes
    /// made in `row_display` (the same length) first.
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    fn store(&mut self, row: usize, finished: &[Vec3], row_display: &mut [Vec3]) {
        let start = row * self.width + self.start;
        let range = start..start + finished.len();
        let pixels = &mut self.pixels[range.clone()];
        let copy = |dst: &mut [Vec3], src: &[Vec3]| {
            if self.stream {
                stream_copy(dst, src);
            } else {
                dst.copy_from_slice(src);
            }
        };
        match &mut self.display {
            None => copy(pixels, finished),
            Some((display, overflow)) if overflow.mode == OverflowMode::Clamp => {
                let display = &mut display[range];
                copy_clamped(self.avx2, self.stream, pixels, display, finished);
            }
            Some((display, overflow)) => {
                copy(pixels, finished);
                let written = apply_pointwise(finished, overflow, row_display);
                debug_assert!(written, "only pointwise modes are fused");
                copy(&mut display[range], row_display);
            }
        }
    }
}

/// What [`count_volume_faces`] reads of one tile.
struct CounterTile<'a> {
    origin: [u32; 2],
    size: [u32; 2],
    spp: usize,
    /// Sample positions, fixed point (more than one sample per pixel).
    samples: &'a [(i64, i64)],
    /// The tile's z-buffer.
    depth: &'a [f32],
}

/// Counts the shadow-volume faces of `bin` behind each sample's visible surface (z-fail, see
/// [`CounterFaces`]) and writes, per sample, the lights whose counter ended non-zero.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // samples index the counters, depths and positions alike
fn count_volume_faces(
    faces: &CounterFaces<'_>,
    bin: &[u32],
    params: &RasterParams,
    tile: &CounterTile<'_>,
    counters: &mut Vec<i16>,
    shadowed: &mut Vec<u64>,
) {
    let ([tx, ty], [tw, th], spp) = (tile.origin, tile.size, tile.spp);
    let n = (tw * th) as usize * spp;
    counters.clear();
    for light in 0..faces.lights {
        let base = faces.base.get(light).copied().unwrap_or(0);
        counters.extend(std::iter::repeat_n(base, n));
    }
    shadowed.clear();
    shadowed.resize(n + LANES, 0);
    let (w, h) = (params.width, params.height);
    let one = 1i64 << SUBPIXEL_BITS;
    let step = one as f32;
    let origin = ((tx as i64) << SUBPIXEL_BITS, (ty as i64) << SUBPIXEL_BITS);
    let [k0, k1] = faces.tolerance;
    let depth = tile.depth;
    // Whether a face at depth zf counts at sample s: behind the surface there, or in front of
    // it by less than the tolerance; never where no surface is (depth -inf).
    let behind = |zf: f32, s: usize| {
        let zs = depth[s];
        zf <= zs + (k0 + k1 * zs)
    };
    for &f in bin {
        let face = &faces.faces[f as usize];
        let v = face.v.map(|i| &faces.vertices[i as usize]);
        let Some(setup) = EdgeSetup::new(v, w, h) else {
            continue;
        };
        // Wound counter-clockwise seen from outside, a face the eye sees from outside appears
        // counter-clockwise on screen with y up: negative area with y down, i.e. `flipped`.
        let sign: i16 = if setup.flipped { -1 } else { 1 };
        let light = face.source as usize;
        debug_assert!(light < faces.lights && light < 64);
        let c = &mut counters[light * n..(light + 1) * n];
        let (z_o, zx, zy) = setup.plane([v[0].z, v[1].z, v[2].z], origin);
        let bounds = if spp == 1 { setup.centres } else { setup.bbox };
        let x0 = bounds[0].max(tx as i32);
        let x1 = bounds[2].min((tx + tw) as i32);
        let y0 = bounds[1].max(ty as i32);
        let y1 = bounds[3].min((ty + th) as i32);
        if x0 >= x1 || y0 >= y1 {
            continue;
        }
        let (x0, x1, y0, y1) = (x0 as u32, x1 as u32, y0 as u32, y1 as u32);
        if spp == 1 {
            let da = [setup.a[0] * one, setup.a[1] * one, setup.a[2] * one];
            for y in y0..y1 {
                let py = ((y as i64) << SUBPIXEL_BITS) + one / 2;
                let px = ((x0 as i64) << SUBPIXEL_BITS) + one / 2;
                let e = setup.edges(px, py);
                let z_row = z_o + zy * (py - origin.1) as f32;
                let dx0 = (px - origin.0) as f32;
                let row = ((y - ty) * tw) as usize;
                let Some((k_lo, k_hi)) = covered_span(e, da, x1 - x0) else {
                    continue;
                };
                for k in k_lo..k_hi {
                    let s = row + (x0 + k - tx) as usize;
                    let zf = z_row + zx * (dx0 + k as f32 * step);
                    if behind(zf, s) {
                        c[s] += sign;
                    }
                }
            }
        } else {
            for y in y0..y1 {
                for x in x0..x1 {
                    let base = (((y - ty) * tw + (x - tx)) as usize) * spp;
                    for s in base..base + spp {
                        let (px, py) = tile.samples[s];
                        let e = setup.edges(px, py);
                        if (e[0] | e[1] | e[2]) < 0 {
                            continue;
                        }
                        let zf = z_o + zy * (py - origin.1) as f32 + zx * (px - origin.0) as f32;
                        if behind(zf, s) {
                            c[s] += sign;
                        }
                    }
                }
            }
        }
    }
    for light in 0..faces.lights {
        let c = &counters[light * n..(light + 1) * n];
        for (m, &count) in shadowed.iter_mut().zip(c) {
            *m |= u64::from(count != 0) << light;
        }
    }
}

/// The depth difference below which two fragments of one detail group count as coplanar:
/// both planes come from vertices snapped to the subpixel grid (up to half a unit each way,
/// so `|zx| + |zy|` per plane, with a margin for the plane setup's rounding), and from f32
/// depths (a relative error of a few ulps, here 2^-16).
#[must_use]
#[inline]
pub fn detail_tolerance(zx: f32, zy: f32, z: [f32; 3]) -> f32 {
    16.0 * (zx.abs() + zy.abs()) + z.map(f32::abs).into_iter().fold(0.0, f32::max) / 65536.0
}

/// The z-buffer test with detail priority: `rank`'s fragment at depth `z` replaces the held
/// one (depth `held_z`, rank `held`) when it is nearer, except that between fragments of one
/// detail group within `tol` of each other the higher priority wins. Anything else nearer
/// than the tolerance keeps its sample.
#[must_use]
#[inline]
pub fn detail_wins(z: f32, rank: DetailRank, tol: f32, held_z: f32, held: DetailRank) -> bool {
    if rank.related(held) && (z - held_z).abs() <= tol && rank.priority != held.priority {
        rank.priority > held.priority
    } else {
        z > held_z
    }
}

/// Depth test of the samples `depth`/`visible` of one row, at offsets `dx0 + i step` from the
/// tile origin: triangle `k` takes those it is nearer at (all, when `painter`).
#[allow(clippy::too_many_arguments)]
#[inline(always)] // into the AVX2 build of the tile pass
fn depth_test_row(
    depth: &mut [f32],
    visible: &mut [u32],
    z_row: f32,
    zx: f32,
    dx0: f32,
    step: f32,
    k: u32,
    painter: bool,
) {
    let mut d = depth.chunks_exact_mut(LANES);
    let mut v = visible.chunks_exact_mut(LANES);
    let mut base = dx0;
    // Whole lanes with selects, so the loop vectorises; the remainder one by one.
    for (d, v) in (&mut d).zip(&mut v) {
        // Loaded into and stored from whole arrays: the selects stay branch-free.
        let (mut dl, mut vl) = ([0.0f32; LANES], [0u32; LANES]);
        dl.copy_from_slice(d);
        vl.copy_from_slice(v);
        for l in 0..LANES {
            let z = z_row + zx * (base + LANE_INDEX[l] * step);
            let take = painter || z > dl[l];
            dl[l] = if take { z } else { dl[l] };
            vl[l] = if take { k } else { vl[l] };
        }
        d.copy_from_slice(&dl);
        v.copy_from_slice(&vl);
        base += LANES as f32 * step;
    }
    for (l, (d, v)) in d
        .into_remainder()
        .iter_mut()
        .zip(v.into_remainder())
        .enumerate()
    {
        let z = z_row + zx * (base + LANE_INDEX[l] * step);
        if painter || z > *d {
            *d = z;
            *v = k;
        }
    }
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

/// The pixels `k0..k1` (of `0..n`) along a row where no edge value `e + k da` is negative,
/// exactly as stepping would find them; `None` if none. Each bound is estimated by a
/// truncated f64 division and corrected by exact integer tests (one or two steps): several
/// times cheaper than an i64 division.
#[inline]
fn covered_span(e: [i64; 3], da: [i64; 3], n: u32) -> Option<(u32, u32)> {
    let n = i64::from(n);
    let (mut lo, mut hi) = (0i64, n);
    for i in 0..3 {
        let (e, d) = (e[i], da[i]);
        if d > 0 {
            // Increasing: covered from the first k with e + k d >= 0.
            if e < 0 {
                let mut k = ((-e) as f64 / d as f64).min(n as f64) as i64;
                while k > 0 && e + (k - 1) * d >= 0 {
                    k -= 1;
                }
                while k < n && e + k * d < 0 {
                    k += 1;
                }
                lo = lo.max(k);
            }
        } else if d < 0 {
            // Decreasing: covered up to the last k with e + k d >= 0.
            if e < 0 {
                return None;
            }
            let mut k = (e as f64 / (-d) as f64).min(n as f64) as i64;
            while k > 0 && e + k * d < 0 {
                k -= 1;
            }
            while k + 1 < n && e + (k + 1) * d >= 0 {
                k += 1;
            }
            hi = hi.min(k + 1);
        } else if e < 0 {
            return None;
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
        params: &RasterParams,
    ) -> Self {
        let inv_w = if params.affine {
            [1.0; 3]
        } else {
            [v[0].inv_w, v[1].inv_w, v[2].inv_w]
        };
        let basis = setup.basis(origin);
        let mut attrs = [(0.0, 0.0, 0.0); N];
        let (mut lo, mut hi) = ([0.0; N], [0.0; N]);
        for k in (0..N).filter(|&k| params.interpolated.contains(k)) {
            let values = [a[0][k], a[1][k], a[2][k]];
            attrs[k] = basis.plane([0, 1, 2].map(|i| values[i] * inv_w[i]));
            lo[k] = values[0].min(values[1]).min(values[2]);
            hi[k] = values[0].max(values[1]).max(values[2]);
        }
        let depth = basis.plane([0, 1, 2].map(|i| v[i].view_depth * inv_w[i]));
        Self {
            attrs,
            depth,
            inv_w: basis.plane(inv_w),
            lo,
            hi,
        }
    }

    /// Attributes (those of `params.interpolated`; `EVERY` when that is all of them), view
    /// depth and (for the `derivatives` range) screen-space derivatives per pixel of `pixel`
    /// fixed-point units, at offsets (dx, dy) from the tile origin, into `span`, lane by lane.
    /// Attributes are clamped to the corners' range: rounding can neither leave it
    /// (no negative radiance) nor disturb a constant attribute. Derivatives (of the unclamped
    /// attributes) use the quotient rule on the planes, `d(A/W) = (dA - (A/W) dW) / W`, so
    /// they stay right at edge pixels where a finite difference would step outside.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
    fn eval<const EVERY: bool>(
        &self,
        dx: &[f32; LANES],
        dy: &[f32; LANES],
        span: &mut Span<N>,
        params: &RasterParams,
        pixel: f32,
    ) {
        let derivatives = params.derivatives;
        debug_assert!(
            params
                .interpolated
                .contains_all(derivatives.first..derivatives.end),
            "derivatives of attributes not interpolated"
        );
        debug_assert!(!EVERY || params.interpolated == Interpolated::ALL);
        let eval = |p: (f32, f32, f32), l: usize| p.0 + p.1 * dx[l] + p.2 * dy[l];
        let mut r = [0.0f32; LANES];
        for (l, r) in r.iter_mut().enumerate() {
            let w = eval(self.inv_w, l);
            // 0 where w <= 0 or NaN; 1 / +inf is 0 too (one compare keeps the loop vectorised).
            *r = if w > 0.0 { 1.0 / w } else { 0.0 };
        }
        for k in 0..N {
            if !EVERY && !params.interpolated.contains(k) {
                continue;
            }
            let (lo, hi) = (self.lo[k], self.hi[k]);
            for l in 0..LANES {
                let a = eval(self.attrs[k], l) * r[l];
                // f32::clamp as two selects (so it vectorises); NaN passes through.
                let a = if a < lo { lo } else { a };
                span.attrs[k][l] = if a > hi { hi } else { a };
            }
        }
        // Only the depth cue reads it.
        if params.depth_cue.is_some() {
            for l in 0..LANES {
                span.view_depth[l] = eval(self.depth, l) * r[l];
            }
        }
        if derivatives.any() {
            for k in derivatives.first..derivatives.end.min(N) {
                for l in 0..LANES {
                    let a = eval(self.attrs[k], l) * r[l];
                    span.ddx[k][l] = (self.attrs[k].1 - a * self.inv_w.1) * r[l] * pixel;
                    span.ddy[k][l] = (self.attrs[k].2 - a * self.inv_w.2) * r[l] * pixel;
                }
            }
        }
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
            derivatives: Derivatives::NONE,
            interpolated: Interpolated::ALL,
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
                        detail: crate::scene::DetailRank::NONE,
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
            detail: crate::scene::DetailRank::NONE,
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

    /// Triangles without area, or off the image, count as degenerate; at one sample per pixel
    /// a small one between pixel centres counts apart and shades nothing, while with more
    /// samples it is scanned (and may cover one).
    #[test]
    fn unseen_triangles_are_counted_by_reason() {
        let verts = [
            // A covering triangle.
            vertex(0.0, 0.0, 0.5),
            vertex(8.0, 0.0, 0.5),
            vertex(0.0, 8.0, 0.5),
            // Zero area: three collinear points.
            vertex(1.0, 1.0, 0.9),
            vertex(2.0, 2.0, 0.9),
            vertex(3.0, 3.0, 0.9),
            // Off the image.
            vertex(20.0, 20.0, 0.9),
            vertex(24.0, 20.0, 0.9),
            vertex(20.0, 24.0, 0.9),
            // Small, nearer, and between the centres of pixels (1, 1) and (2, 2).
            vertex(1.6, 1.6, 0.9),
            vertex(2.4, 1.6, 0.9),
            vertex(1.6, 2.4, 0.9),
        ];
        let tris: Vec<ViewTriangle> = (0..4)
            .map(|t| ViewTriangle {
                door: 0,
                detail: crate::scene::DetailRank::NONE,
                v: [3 * t, 3 * t + 1, 3 * t + 2],
                a: [t; 3],
                source: t,
                back: false,
            })
            .collect();
        let attrs = [[0.0f32], [1.0], [2.0], [3.0]];
        let mut color = vec![Vec3::ZERO; 64];
        let c = rasterize(
            &verts,
            &attrs,
            &tris,
            &params(8, 8, 1),
            |f| Vec3::splat(f.attrs[0] + 1.0),
            &mut color,
        );
        assert_eq!((c.triangles, c.degenerate, c.between_centres), (4, 2, 1));
        assert!(
            color.iter().all(|p| *p == Vec3::ZERO || *p == Vec3::ONE),
            "only triangle 0 shows"
        );
        let c = rasterize(
            &verts,
            &attrs,
            &tris,
            &params(8, 8, 4),
            |f| Vec3::splat(f.attrs[0] + 1.0),
            &mut color,
        );
        assert_eq!((c.degenerate, c.between_centres), (2, 0));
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
            detail: crate::scene::DetailRank::NONE,
            v: [0, 1, 2],
            a: [0, 1, 2],
            source: 0,
            back: false,
        }];
        let p = RasterParams {
            derivatives: Derivatives::of(0..3),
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
            detail: crate::scene::DetailRank::NONE,
            v: [0, 1, 2],
            a: [0, 1, 2],
            source: 0,
            back: false,
        }];
        let p = RasterParams {
            derivatives: Derivatives::of(0..3),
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
    fn stored_lanes_are_the_channels_of_each_lane() {
        let rgb: [[f32; LANES]; 3] =
            std::array::from_fn(|c| std::array::from_fn(|l| (10 * c + l) as f32 - 0.5));
        for len in 0..=LANES {
            let mut out = [Vec3::splat(-9.0); LANES + 1];
            store_lanes(&rgb, &mut out[..len]);
            for (l, o) in out.iter().enumerate() {
                let want = if l < len {
                    Vec3::new(rgb[0][l], rgb[1][l], rgb[2][l])
                } else {
                    Vec3::splat(-9.0)
                };
                assert_eq!(*o, want, "len {len}, lane {l}");
            }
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
    fn avx2_build_gives_the_baseline_bits() {
        let Some(avx2) = Isa::avx2() else {
            println!("avx2_build_gives_the_baseline_bits: no AVX2 on this CPU, only the baseline");
            assert_eq!(Isa::detect(), Isa::BASELINE);
            return;
        };
        // Perspective (varying 1/w), attributes, derivatives, 1 and 4 spp: every lane loop.
        let (mut verts, tris) = jittered_mesh();
        for (i, v) in verts.iter_mut().enumerate() {
            v.inv_w = 0.2 + (i % 7) as f32 * 0.1;
            v.view_depth = 1.0 / v.inv_w;
        }
        let attrs: Vec<[f32; 2]> = (0..verts.len())
            .map(|i| [i as f32 * 0.01, (i % 5) as f32])
            .collect();
        let tris: Vec<ViewTriangle> = tris
            .into_iter()
            .map(|t| ViewTriangle { a: t.v, ..t })
            .collect();
        for spp in [1, 4] {
            // A depth cue, so the span's interpolated view depth (read below) is filled.
            let p = RasterParams {
                derivatives: Derivatives::of(0..2),
                depth_cue: Some(DepthCue {
                    zf: 1.0,
                    zb: 6.0,
                    sf: 1.0,
                    sb: 0.2,
                    color: Vec3::new(0.1, 0.2, 0.3),
                }),
                ..params(100, 100, spp)
            };
            let run = |isa: Isa| {
                let mut color = vec![Vec3::ZERO; 100 * 100];
                let shade = |span: &Span<2>, out: &mut [Vec3]| {
                    for (l, o) in out.iter_mut().enumerate() {
                        let (a, d) = (span.attrs[0][l] / span.view_depth[l], span.ddx[1][l]);
                        *o = Vec3::new(a, d, span.attrs[1][l].sqrt() + span.ddy[0][l]);
                    }
                };
                let out = Output {
                    color: &mut color,
                    display: None,
                    volumes: None,
                };
                rasterize_spans_with(&verts, &attrs, &tris, &p, shade, out, isa);
                color
            };
            let bits = |c: Vec<Vec3>| -> Vec<[u32; 3]> {
                c.iter().map(|v| v.to_array().map(f32::to_bits)).collect()
            };
            let (baseline, with_avx2) = (bits(run(Isa::BASELINE)), bits(run(avx2)));
            assert!(baseline.iter().filter(|c| **c != [0; 3]).count() > 5000);
            // The view depth was interpolated (a / view_depth finite everywhere).
            assert!(baseline.iter().all(|c| f32::from_bits(c[0]).is_finite()));
            let first = baseline.iter().zip(&with_avx2).position(|(a, b)| a != b);
            assert_eq!(first, None, "spp {spp}: first pixel that differs");
        }
    }

    #[test]
    fn interpolating_a_subset_gives_those_attributes_bits() {
        // Attributes 0 and 2..4 (derivatives of 2..4) of a perspective mesh at 1 and 4 spp:
        // each pixel's values and derivatives are those of the whole payload's run.
        let (mut verts, tris) = jittered_mesh();
        for (i, v) in verts.iter_mut().enumerate() {
            v.inv_w = 0.2 + (i % 7) as f32 * 0.1;
        }
        let attrs: Vec<[f32; 5]> = (0..verts.len())
            .map(|i| {
                let x = i as f32;
                [
                    0.01 * x,
                    (i % 5) as f32,
                    0.3 * x.sin(),
                    2.0 - 0.02 * x,
                    x.cos(),
                ]
            })
            .collect();
        let tris: Vec<ViewTriangle> = tris
            .into_iter()
            .map(|t| ViewTriangle { a: t.v, ..t })
            .collect();
        let subset = Interpolated::of(0..1).with(2..4);
        for spp in [1, 4] {
            let run = |interpolated: Interpolated| {
                let p = RasterParams {
                    derivatives: Derivatives::of(2..4),
                    interpolated,
                    ..params(100, 100, spp)
                };
                let mut out = vec![[0u32; 6]; 100 * 100 * 2];
                let mut color = vec![Vec3::ZERO; 100 * 100];
                let cells = std::sync::Mutex::new(&mut out);
                rasterize(
                    &verts,
                    &attrs,
                    &tris,
                    &p,
                    |f| {
                        let values = [
                            f.attrs[0], f.attrs[2], f.attrs[3], f.ddx[2], f.ddy[3], f.ddx[3],
                        ];
                        let at = (f.y * 100 + f.x) as usize * 2 + usize::from(f.back);
                        cells.lock().unwrap()[at] = values.map(f32::to_bits);
                        Vec3::ZERO
                    },
                    &mut color,
                );
                out
            };
            let (whole, part) = (run(Interpolated::ALL), run(subset));
            assert!(whole.iter().filter(|c| **c != [0; 6]).count() > 5000);
            let first = whole.iter().zip(&part).position(|(a, b)| a != b);
            assert_eq!(first, None, "spp {spp}: first pixel that differs");
        }
    }

    #[test]
    fn fused_display_equals_the_display_pass() {
        use crate::display::overflow::apply_overflow;
        let (verts, tris) = jittered_mesh();
        // Past 1, negative, NaN and infinite values: every branch of overflow control.
        let shade = |f: &Fragment<0>| match f.source % 5 {
            0 => Vec3::new(3.0, 0.5, -1.0),
            1 => Vec3::new(f32::NAN, 0.2, 0.9),
            2 => Vec3::new(f32::INFINITY, 1.0, 0.0),
            _ => Vec3::splat(f.x as f32 * 0.02),
        };
        for mode in [
            OverflowMode::Clamp,
            OverflowMode::Tonemap,
            OverflowMode::Scale,
        ] {
            let overflow = Overflow {
                mode,
                exposure: 0.5,
            };
            let p = params(100, 100, 1);
            let mut color = vec![Vec3::ZERO; 100 * 100];
            rasterize(&verts, &[[0.0f32; 0]], &tris, &p, shade, &mut color);
            let mut expected = Vec::new();
            apply_overflow(&color, &overflow, &mut expected);
            let (mut fused_color, mut display) =
                (vec![Vec3::ZERO; 10_000], vec![Vec3::ZERO; 10_000]);
            let spans = |span: &Span<0>, out: &mut [Vec3]| {
                for (l, o) in out.iter_mut().enumerate() {
                    *o = shade(&span.fragment(l));
                }
            };
            let (_, written) = rasterize_spans_and_display(
                &verts,
                &[[0.0f32; 0]],
                &tris,
                &p,
                spans,
                (&mut fused_color, &mut display, &overflow),
                None,
            );
            let bits = |c: &[Vec3]| -> Vec<[u32; 3]> {
                c.iter().map(|v| v.to_array().map(f32::to_bits)).collect()
            };
            assert_eq!(bits(&fused_color), bits(&color), "{mode:?}");
            assert_eq!(written, mode != OverflowMode::Scale, "{mode:?}");
            if written {
                assert_eq!(bits(&display), bits(&expected), "{mode:?}");
            }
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
