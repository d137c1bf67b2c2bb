//! One face of a shadow map: the first pass of the two-pass z-buffer (Williams 1978; FvDFH
//! 16.4.4). The scene is z-buffered from the light with the project's rasterizer pieces
//! (homogeneous clipping, the fixed-point top-left triangle setup), keeping only the depth of
//! the surface nearest the light; the second pass asks, at a shading point, whether something
//! lies between it and the light, with percentage-closer filtering (Reeves, Salesin and Cook
//! 1987) and a bias that scales with the texel (normal offset plus slope-scaled depth).
//!
//! Depth is kept as *closeness* c, larger nearer the light, so an empty texel is -inf:
//! perspective faces store the reversed `near / w` the rasterizer interpolates, orthographic
//! ones `1 - (w - near) / range`.

use std::ops::{Add, Mul};

use glam::{Mat3, Vec3, Vec4};
use rayon::prelude::*;

use super::filter::ShadowFilter;
use super::owners::{EMPTY, TileOwners};
use super::shortcut_counts::ShortcutCounts;
use super::transmittance::TransmittanceLayer;
use crate::raster::clip::clip_triangle_positions;
use crate::raster::{EdgeSetup, LANES, SUBPIXEL_BITS, ScreenVertex, outcode};

/// Normal offset of the shading point, in texels: the bilinear filter reads a 2-texel footprint,
/// and a point lifted by that footprint (times sin theta) clears its own surface at any angle.
pub const NORMAL_OFFSET_TEXELS: f32 = 2.0;
/// Constant depth bias, in texels (the rasterizer's rounding of depth is far below it).
pub const DEPTH_BIAS_TEXELS: f32 = 0.5;
/// Slope-scaled depth bias, in texels per unit of tan(theta), theta the angle of incidence.
pub const SLOPE_BIAS_TEXELS: f32 = 1.0;
/// tan(theta) is bounded here (theta about 84 degrees): beyond it the normal offset carries
/// the bias alone, so grazing light does not lift shadows off their casters.
pub const MAX_SLOPE: f32 = 10.0;
/// Relative depth bias for f32 rounding of the depth planes (the scene's scale drops out).
pub(super) const RELATIVE_BIAS: f32 = 1e-5;

/// How a face maps the light's frame to its clip space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaceProjection {
    /// From a point: `x = scale u / w`, `y = scale v / w`, closeness `near / w`.
    Perspective {
        /// `1 / tan(half-angle)` of the face (both axes).
        scale: f32,
        /// Near plane distance along w, metres (> 0).
        near: f32,
    },
    /// Parallel (a directional light): `x = scale (u - cu)`, `y = scale (v - cv)`, closeness
    /// `1 - (w - near) / range`.
    Orthographic {
        /// Centre of the face in (u, v), metres.
        centre: [f32; 2],
        /// `1 / half-extent`, per metre.
        scale: f32,
        /// Depth of the nearest plane kept, metres along w.
        near: f32,
        /// Depth range kept, metres (> 0).
        range: f32,
    },
}

/// One square depth image seen from a light.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthFace {
    /// Where the face's frame sits (the light's position; any point for orthographic).
    pub origin: Vec3,
    /// Rows u, v, w: `local = light_from_world * (p - origin)`, w along the view.
    pub light_from_world: Mat3,
    /// The projection.
    pub projection: FaceProjection,
    /// Texels across (and down).
    pub size: u32,
    /// Closeness per texel, row-major, y down; `-inf` where nothing was drawn.
    pub closeness: Vec<f32>,
    /// A cube map's face: a point that its normal offset carries past the face's edge (into
    /// the neighbour's field) reads the edge's texels instead of counting as lit, which left a
    /// dotted lit seam across shadows.
    pub seamless: bool,
    /// What the transparent occluders nearer the light than `closeness` let through, where
    /// any does ([`TransmittanceLayer`]); `None`: every occluder of the face is opaque.
    pub transmittance: Option<TransmittanceLayer>,
    /// The surface nearest the light per tile, and how near ([`TileOwners`]), for the
    /// shortcuts of [`DepthFace::visibility_lanes`]; `None` before drawing or for a wide face.
    pub owners: Option<TileOwners>,
    /// How the depth test reads its taps (set before drawing: the owners' reach depends on it).
    pub filter: ShadowFilter,
}

impl DepthFace {
    /// An empty face (nothing drawn yet).
    #[must_use]
    pub fn new(
        origin: Vec3,
        light_from_world: Mat3,
        projection: FaceProjection,
        size: u32,
    ) -> Self {
        debug_assert!(size >= 2);
        Self {
            origin,
            light_from_world,
            projection,
            size,
            closeness: vec![f32::NEG_INFINITY; (size * size) as usize],
            seamless: false,
            transmittance: None,
            owners: None,
            filter: ShadowFilter::Bilinear,
        }
    }

    /// Local coordinates (u, v, w) of a world point.
    #[must_use]
    #[inline]
    pub fn local(&self, p: Vec3) -> Vec3 {
        self.light_from_world * (p - self.origin)
    }

    /// Clip-space position of a local point (reversed depth, as the views use).
    #[must_use]
    #[inline]
    fn clip(&self, l: Vec3) -> Vec4 {
        match self.projection {
            FaceProjection::Perspective { scale, near } => {
                Vec4::new(scale * l.x, scale * l.y, near, l.z)
            }
            FaceProjection::Orthographic {
                centre,
                scale,
                near,
                range,
            } => Vec4::new(
                scale * (l.x - centre[0]),
                scale * (l.y - centre[1]),
                1.0 - (l.z - near) / range,
                1.0,
            ),
        }
    }

    /// Closeness of depth `w` (metres along the view).
    #[must_use]
    #[inline]
    fn closeness_of(&self, w: f32) -> f32 {
        match self.projection {
            FaceProjection::Perspective { near, .. } => near / w,
            FaceProjection::Orthographic { near, range, .. } => 1.0 - (w - near) / range,
        }
    }

    /// The world size of one texel at local point `l`, metres.
    #[must_use]
    #[inline]
    pub fn texel_size(&self, l: Vec3) -> f32 {
        let s = self.size as f32;
        match self.projection {
            // The ray's length, not its depth, so corner texels are not underestimated.
            FaceProjection::Perspective { scale, .. } => 2.0 * l.length() / (scale * s),
            FaceProjection::Orthographic { scale, .. } => 2.0 / (scale * s),
        }
    }

    /// Draws the triangles `keep` accepts into the face (both sides: a surface occludes
    /// whichever side the light sees), except the back faces (as the light sees them) of the
    /// triangles `solid` marks: those of solids the light is outside of, whose front faces
    /// hold the same depths ([`super::solid`]). Rows are split into bands drawn in parallel;
    /// each texel keeps the greatest closeness, so the result does not depend on the order.
    pub fn draw(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        keep: impl Fn(usize) -> bool + Sync,
        solid: impl Fn(usize) -> bool + Sync,
    ) {
        let projected = self.project(positions, triangles, (keep, solid));
        let (size, band_rows) = (self.size, self.band_rows());
        self.closeness
            .par_chunks_mut(band_rows * size as usize)
            .enumerate()
            .for_each(|(band, texels)| {
                let rows = band_rows_range(band, band_rows, texels.len(), size);
                projected.draw_band(
                    triangles,
                    rows,
                    |_| (),
                    |o, z, ()| {
                        let t = &mut texels[o];
                        if z > *t {
                            *t = z;
                        }
                    },
                );
            });
    }

    /// [`Self::draw`], recording the surface nearest the light per tile ([`TileOwners`]):
    /// `id(triangle)` is its coplanar group ([`super::planes`]), the first of equal depths in
    /// triangle order kept, so the same for any thread count.
    pub fn draw_recording_owners(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        (keep, solid): (impl Fn(usize) -> bool + Sync, impl Fn(usize) -> bool + Sync),
        id: impl Fn(usize) -> u32 + Sync,
    ) {
        let projected = self.project(positions, triangles, (keep, solid));
        let (size, band_rows) = (self.size, self.band_rows());
        let mut ids = vec![EMPTY; self.closeness.len()];
        let chunk = band_rows * size as usize;
        self.closeness
            .par_chunks_mut(chunk)
            .zip(ids.par_chunks_mut(chunk))
            .enumerate()
            .for_each(|(band, (texels, ids))| {
                let rows = band_rows_range(band, band_rows, texels.len(), size);
                // The group once per triangle, not per texel.
                projected.draw_band(triangles, rows, &id, |o, z, group| {
                    let t = &mut texels[o];
                    if z > *t {
                        *t = z;
                        ids[o] = group;
                    }
                });
            });
        self.owners = TileOwners::new(self, &ids);
    }

    /// Rows per band of a parallel draw.
    #[must_use]
    pub(super) fn band_rows(&self) -> usize {
        // Rounded up: at most 8 bands for any size, which `bin_by_band`'s masks hold.
        self.size.div_ceil(8).max(16).min(self.size) as usize
    }

    /// The vertices through the face's projection, and the triangles `keep` accepts binned by
    /// band of rows, for [`Projected::draw_band`], but for the back faces of those `solid`
    /// marks ([`Self::draw`]).
    #[must_use]
    pub(super) fn project(
        &self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        (keep, solid): (impl Fn(usize) -> bool + Sync, impl Fn(usize) -> bool + Sync),
    ) -> Projected {
        let size = self.size;
        // One pass over the vertices: clip coordinates, outcode and texel position together.
        let vertices: Vec<FaceVertex> = positions
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                let clip = self.clip(self.local(*p));
                FaceVertex {
                    clip,
                    screen: to_screen(clip, size),
                    code: outcode(clip),
                }
            })
            .collect();
        let band_rows = self.band_rows();
        // A triangle turned to the light (counter-clockwise seen from it) is clockwise in the
        // face's texels (y down) when the light's frame is a rotation (det 1), else the
        // reverse: the sign of the snapped area the rasterizer sets up from.
        let front_clockwise = self.light_from_world.determinant() > 0.0;
        let bands = bin_by_band(
            triangles,
            &vertices,
            (keep, solid, front_clockwise),
            band_rows,
            size,
        );
        Projected {
            size,
            vertices,
            band_rows,
            bands,
        }
    }

    /// The fraction of the light that reaches world point `p` (unit `normal` on the lit side,
    /// `n_dot_l = N.L > 0`) past this face's occluders: percentage-closer filtering of the
    /// depth test by [`Self::filter`] (2x2 taps weighted bilinearly, or the one nearest).
    /// Points outside the face, or nearer the light than its near plane, are lit.
    #[must_use]
    #[inline]
    pub fn visibility(&self, p: Vec3, normal: Vec3, n_dot_l: f32) -> f32 {
        let Some((c, fx, fy)) = self.lookup(p, normal, n_dot_l) else {
            return 1.0;
        };
        // Lit unless something in the map is nearer the light than the point.
        self.filter(fx, fy, |i| if self.closeness[i] > c { 0.0 } else { 1.0 })
    }

    /// Where the depth test of world point `p` reads the face: the point's biased closeness
    /// and its filter's texel coordinates; `None` where it is lit (outside the face, or
    /// nearer the light than its near plane).
    #[inline]
    pub(super) fn lookup(&self, p: Vec3, normal: Vec3, n_dot_l: f32) -> Option<(f32, f32, f32)> {
        let texel = self.texel_size(self.local(p));
        // Normal offset: lift the point off its own surface by the filter's footprint.
        let sin_theta = (1.0 - n_dot_l * n_dot_l).max(0.0).sqrt();
        let lifted = p + normal * (NORMAL_OFFSET_TEXELS * texel * sin_theta.max(0.25));
        let l = self.local(lifted);
        let (x, y) = match self.projection {
            FaceProjection::Perspective { scale, near } => {
                if l.z <= near {
                    return None;
                }
                (scale * l.x / l.z, scale * l.y / l.z)
            }
            FaceProjection::Orthographic { centre, scale, .. } => {
                (scale * (l.x - centre[0]), scale * (l.y - centre[1]))
            }
        };
        if !(x.abs() <= 1.0 && y.abs() <= 1.0) && (!self.seamless || x.is_nan() || y.is_nan()) {
            return None;
        }
        let (x, y) = (x.clamp(-1.0, 1.0), y.clamp(-1.0, 1.0));
        // Slope-scaled depth bias: a texel spans tan(theta) texels of depth on the surface.
        let tan_theta = (sin_theta / n_dot_l.max(1e-6)).min(MAX_SLOPE);
        let bias =
            texel * (DEPTH_BIAS_TEXELS + SLOPE_BIAS_TEXELS * tan_theta) + RELATIVE_BIAS * l.z.abs();
        let s = self.size as f32;
        Some((
            self.closeness_of(l.z - bias),
            (x + 1.0) * 0.5 * s - 0.5,
            (1.0 - y) * 0.5 * s - 0.5,
        ))
    }

    /// The taps around texel coordinates `(fx, fy)` (>= -0.5) by [`Self::filter`]: the 2x2
    /// weighted bilinearly, or the one holding the point; `tap(texel index)` is the test at
    /// one texel.
    #[inline]
    pub(super) fn filter<T>(&self, fx: f32, fy: f32, tap: impl Fn(usize) -> T) -> T
    where
        T: Copy + Add<Output = T> + Mul<f32, Output = T>,
    {
        if self.filter == ShadowFilter::Nearest {
            // floor(f + 1/2) by truncation (f + 1/2 >= 0).
            let last = self.size as usize - 1;
            let (x, y) = (
                ((fx + 0.5) as usize).min(last),
                ((fy + 0.5) as usize).min(last),
            );
            return tap(y * (last + 1) + x);
        }
        // floor by truncation: fx, fy >= -0.5 here, so +1 keeps them positive (without SSE4.1,
        // `floor` is a call into libm, 6% of a shadowed frame).
        let (x0, y0) = ((fx + 1.0) as i32 - 1, (fy + 1.0) as i32 - 1);
        let (wx, wy) = (fx - x0 as f32, fy - y0 as f32);
        let last = self.size as i32 - 1;
        let at = |xi: i32, yi: i32| {
            let (xi, yi) = (xi.clamp(0, last), yi.clamp(0, last));
            tap((yi * (last + 1) + xi) as usize)
        };
        let top = at(x0, y0) * (1.0 - wx) + at(x0 + 1, y0) * wx;
        let bottom = at(x0, y0 + 1) * (1.0 - wx) + at(x0 + 1, y0 + 1) * wx;
        top * (1.0 - wy) + bottom * wy
    }

    /// [`Self::visibility`] at every lane of `lanes` whose bit is set in `mask`, written to
    /// `s[lane]` (the other lanes keep theirs): the same arithmetic lane by lane, in three
    /// passes so that the two of pure arithmetic run in vector registers in a rasterizer's
    /// AVX2 build (the projection is chosen by selects, not branches), and only the texel
    /// reads between them go lane by lane.
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    #[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
    pub fn visibility_lanes(
        &self,
        lanes: &ShadowLanes,
        mask: u32,
        s: &mut [f32; LANES],
        tally: &mut ShortcutCounts,
    ) {
        if let Some(v) = self.decided_by_tiles(lanes, mask) {
            for (l, s) in s.iter_mut().enumerate() {
                if mask & (1 << l) != 0 {
                    *s = v;
                }
            }
            if v == 1.0 {
                tally.span_lit += 1;
            } else {
                tally.span_dark += 1;
            }
            return;
        }
        tally.looked_up += 1;
        tally.lanes += u64::from(mask.count_ones());
        let m = self.light_from_world;
        let o = self.origin;
        let size = self.size as f32;
        let (perspective, scale, near, centre, ortho_near, range) = match self.projection {
            FaceProjection::Perspective { scale, near } => (true, scale, near, [0.0; 2], 0.0, 1.0),
            FaceProjection::Orthographic {
                centre,
                scale,
                near,
                range,
            } => (false, scale, f32::NEG_INFINITY, centre, near, range),
        };
        let (mx, my, mz) = (m.x_axis, m.y_axis, m.z_axis);
        // Pass 1: each lane's texel coordinates, bilinear weights and biased closeness, one
        // component at a time (the arithmetic of `Mat3 * Vec3` and `length`, in their order,
        // so the scalar path's bits) and selects rather than branches, so that it vectorises.
        let (mut fx, mut fy, mut c) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        let mut inside = [false; LANES];
        for l in 0..LANES {
            let (px, py, pz) = (lanes.point[0][l], lanes.point[1][l], lanes.point[2][l]);
            let (nx, ny, nz) = (lanes.normal[0][l], lanes.normal[1][l], lanes.normal[2][l]);
            let n_dot_l = lanes.n_dot_l[l];
            let (dx, dy, dz) = (px - o.x, py - o.y, pz - o.z);
            let lx = mx.x * dx + my.x * dy + mz.x * dz;
            let ly = mx.y * dx + my.y * dy + mz.y * dz;
            let lz = mx.z * dx + my.z * dy + mz.z * dz;
            let length = (lx * lx + ly * ly + lz * lz).sqrt();
            let reach = if perspective { length } else { 1.0 };
            let texel = 2.0 * reach / (scale * size);
            let sin_theta = (1.0 - n_dot_l * n_dot_l).max(0.0).sqrt();
            let lift = NORMAL_OFFSET_TEXELS * texel * sin_theta.max(0.25);
            let (ex, ey, ez) = (
                (px + nx * lift) - o.x,
                (py + ny * lift) - o.y,
                (pz + nz * lift) - o.z,
            );
            let qx = mx.x * ex + my.x * ey + mz.x * ez;
            let qy = mx.y * ex + my.y * ey + mz.y * ez;
            let qz = mx.z * ex + my.z * ey + mz.z * ez;
            let (x, y) = if perspective {
                (scale * qx / qz, scale * qy / qz)
            } else {
                (scale * (qx - centre[0]), scale * (qy - centre[1]))
            };
            inside[l] = (qz > near)
                & ((x.abs() <= 1.0) & (y.abs() <= 1.0)
                    | (self.seamless & !x.is_nan() & !y.is_nan()));
            let tan_theta = (sin_theta / n_dot_l.max(1e-6)).min(MAX_SLOPE);
            let bias = texel * (DEPTH_BIAS_TEXELS + SLOPE_BIAS_TEXELS * tan_theta)
                + RELATIVE_BIAS * qz.abs();
            let w = qz - bias;
            c[l] = if perspective {
                near / w
            } else {
                1.0 - (w - ortho_near) / range
            };
            // Outside the face the coordinates are clamped to it and the result discarded.
            fx[l] = ((x.clamp(-1.0, 1.0) + 1.0) * 0.5 * size - 0.5).max(-0.5);
            fy[l] = ((1.0 - y.clamp(-1.0, 1.0)) * 0.5 * size - 0.5).max(-0.5);
        }
        let last = self.size as usize - 1;
        if self.filter == ShadowFilter::Nearest {
            // Pass 2 alone: the depth test at the texel holding each lane's point; the texel
            // indices and the test across the lanes at once, only the reads lane by lane.
            // floor(f + 1/2) by truncation (0 <= f + 1/2 <= 16384, the largest face) in i32,
            // which converts eight lanes in one instruction (`as usize` took a dozen a lane).
            let top = last as i32;
            let mut at = [0u32; LANES];
            for l in 0..LANES {
                let (x, y) = (
                    ((fx[l] + 0.5) as i32).min(top),
                    ((fy[l] + 0.5) as i32).min(top),
                );
                at[l] = (y * (top + 1) + x) as u32;
            }
            let mut occluder = [0.0f32; LANES];
            for l in 0..LANES {
                occluder[l] = self.closeness[at[l] as usize];
            }
            for l in 0..LANES {
                let v = if inside[l] & (occluder[l] > c[l]) {
                    0.0
                } else {
                    1.0
                };
                s[l] = if (mask >> l) & 1 != 0 { v } else { s[l] };
            }
            return;
        }
        // Pass 2: the depth test at the four texels around each lane's point.
        let mut lit = [[0.0f32; 4]; LANES];
        for l in 0..LANES {
            // floor by truncation (fx, fy >= -0.5): without SSE4.1 `floor` is a libm call.
            let (x0, y0) = ((fx[l] + 1.0) as usize, (fy[l] + 1.0) as usize);
            let xs = [x0.saturating_sub(1), x0.min(last)];
            let ys = [y0.saturating_sub(1), y0.min(last)];
            for (j, (xi, yi)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
                let occluder = self.closeness[ys[yi] * (last + 1) + xs[xi]];
                // Lit unless something in the map is nearer the light than the point.
                lit[l][j] = if occluder > c[l] { 0.0 } else { 1.0 };
            }
        }
        // Pass 3: percentage-closer filtering, bilinearly weighted.
        for l in 0..LANES {
            let (x0, y0) = ((fx[l] + 1.0) as i32 - 1, (fy[l] + 1.0) as i32 - 1);
            let (wx, wy) = (fx[l] - x0 as f32, fy[l] - y0 as f32);
            let [a, b, d, e] = lit[l];
            let top = a * (1.0 - wx) + b * wx;
            let bottom = d * (1.0 - wx) + e * wx;
            let v = if inside[l] {
                top * (1.0 - wy) + bottom * wy
            } else {
                1.0
            };
            if mask & (1 << l) != 0 {
                s[l] = v;
            }
        }
    }
}

/// Rows `y_lo..y_hi` of band `band` (`texels` long) of a face `size` texels across.
#[must_use]
pub(super) fn band_rows_range(
    band: usize,
    band_rows: usize,
    texels: usize,
    size: u32,
) -> (i32, i32) {
    let y_lo = (band * band_rows) as i32;
    (y_lo, y_lo + (texels / size as usize) as i32)
}

/// A scene's vertex projected to one face.
#[derive(Clone, Copy)]
struct FaceVertex {
    clip: Vec4,
    screen: ScreenVertex,
    code: u8,
}

/// A scene's vertices projected to one face, and per band of rows the triangles that may
/// cover it.
pub(super) struct Projected {
    size: u32,
    vertices: Vec<FaceVertex>,
    band_rows: usize,
    /// Per band, in triangle order, the triangles kept and not outside the face whose rows
    /// may reach it (every band for one the face's frustum clips).
    bands: Vec<Vec<u32>>,
}

/// The triangles `keep` accepts of each band of `band_rows` rows ([`Projected::bands`]): each
/// band's draw then visits its own triangles, not all of them (a 1M-triangle cube face has 8
/// bands).
fn bin_by_band(
    triangles: &[[u32; 3]],
    vertices: &[FaceVertex],
    (keep, solid, front_clockwise): (
        impl Fn(usize) -> bool + Sync,
        impl Fn(usize) -> bool + Sync,
        bool,
    ),
    band_rows: usize,
    size: u32,
) -> Vec<Vec<u32>> {
    let n = (size as usize).div_ceil(band_rows);
    if n > 8 {
        // (No such face: `band_rows` makes at most 8 bands.)
        let kept: Vec<u32> = (0..triangles.len() as u32)
            .filter(|k| keep(*k as usize))
            .collect();
        return vec![kept; n];
    }
    let all = ((1u32 << n) - 1) as u8;
    let masks: Vec<u8> = triangles
        .par_iter()
        .enumerate()
        .with_min_len(4096)
        .map(|(k, tri)| {
            let c = tri.map(|i| vertices[i as usize].code);
            if c[0] & c[1] & c[2] != 0 || !keep(k) {
                return 0;
            }
            if c[0] | c[1] | c[2] != 0 {
                return all;
            }
            let v = tri.map(|i| &vertices[i as usize].screen);
            // The rows of the texel centres inside its snapped corners' box, as `fill_band`'s
            // set-up finds them: none for most triangles of a fine mesh (smaller than a
            // texel), which then visit no band.
            let Some((clockwise, _, [x0, y0, x1, y1])) = EdgeSetup::oriented_boxes(v, size, size)
            else {
                return 0;
            };
            // (A clipped triangle, above, is kept whichever way it faces.)
            if x0 >= x1 || y0 >= y1 || (clockwise != front_clockwise && solid(k)) {
                return 0;
            }
            let first = (y0 as usize / band_rows).min(n - 1);
            let last = ((y1 - 1) as usize / band_rows).min(n - 1);
            (((1u32 << (last - first + 1)) - 1) << first) as u8
        })
        .collect();
    // One pass over the masks (most are 0: outside the face or holding no texel centre),
    // each list sized first and filled in triangle order.
    let mut sizes = [0usize; 8];
    for m in &masks {
        let mut m = *m;
        while m != 0 {
            sizes[m.trailing_zeros() as usize] += 1;
            m &= m - 1;
        }
    }
    let mut lists: Vec<Vec<u32>> = sizes[..n].iter().map(|s| Vec::with_capacity(*s)).collect();
    for (k, m) in masks.iter().enumerate() {
        let mut m = *m;
        while m != 0 {
            lists[m.trailing_zeros() as usize].push(k as u32);
            m &= m - 1;
        }
    }
    lists
}

impl Projected {
    /// Rasterizes the triangles kept over rows `y_lo..y_hi` (clipped where they cross the
    /// face's frustum), calling `texel(offset in the band, closeness, tag)` at every texel
    /// centre they cover, `tag(triangle)` taken once per triangle.
    pub(super) fn draw_band<T: Copy>(
        &self,
        triangles: &[[u32; 3]],
        (y_lo, y_hi): (i32, i32),
        tag: impl Fn(usize) -> T,
        mut texel: impl FnMut(usize, f32, T),
    ) {
        let size = self.size;
        let band = y_lo as usize / self.band_rows;
        for &k in &self.bands[band] {
            let tri = &triangles[k as usize];
            let c = tri.map(|i| self.vertices[i as usize].code);
            if c[0] & c[1] & c[2] != 0 {
                continue;
            }
            if c[0] | c[1] | c[2] == 0 {
                let v = tri.map(|i| self.vertices[i as usize].screen);
                let lo = v[0].y.min(v[1].y).min(v[2].y);
                let hi = v[0].y.max(v[1].y).max(v[2].y);
                if hi < y_lo as f32 || lo > y_hi as f32 {
                    continue;
                }
                let t = tag(k as usize);
                fill_band(v, size, (y_lo, y_hi), |o, z| texel(o, z, t));
            } else {
                let corners = tri.map(|i| self.vertices[i as usize].clip);
                let (poly, len) = clip_triangle_positions(corners, c[0] | c[1] | c[2]);
                let t = tag(k as usize);
                for j in 1..len.saturating_sub(1) {
                    let v = [poly[0], poly[j], poly[j + 1]].map(|c| to_screen(c, size));
                    fill_band(v, size, (y_lo, y_hi), |o, z| texel(o, z, t));
                }
            }
        }
    }
}

/// Shading points at the lanes of a span, as the shadow maps read them: positions, unit
/// normals on the lit side and `N.L` toward the light looked up (`point[axis][lane]`).
#[derive(Clone, Copy, Debug)]
pub struct ShadowLanes<'a> {
    /// World positions.
    pub point: &'a [[f32; LANES]; 3],
    /// Unit normals.
    pub normal: &'a [[f32; LANES]; 3],
    /// `N.L`, > 0 on the lanes looked up.
    pub n_dot_l: &'a [f32; LANES],
    /// The world-batch triangle every lane is on (one span), or
    /// [`super::owners::NO_SOURCE`].
    pub source: u32,
}

/// Divide by w and map to the face's texels (y down).
#[inline]
fn to_screen(c: Vec4, size: u32) -> ScreenVertex {
    let inv_w = if c.w != 0.0 { 1.0 / c.w } else { 0.0 };
    let half = 0.5 * size as f32;
    ScreenVertex {
        x: (c.x * inv_w + 1.0) * half,
        y: (1.0 - c.y * inv_w) * half,
        z: c.z * inv_w,
        inv_w,
        view_depth: c.w,
    }
}

/// Calls `texel(offset in the band, closeness)` at every texel centre of rows `y_lo..y_hi`
/// one screen triangle covers (top-left rule, the rasterizer's fixed-point setup).
#[inline]
fn fill_band(
    v: [ScreenVertex; 3],
    size: u32,
    (y_lo, y_hi): (i32, i32),
    mut texel: impl FnMut(usize, f32),
) {
    let Some(setup) = EdgeSetup::new([&v[0], &v[1], &v[2]], size, size) else {
        return;
    };
    // Only the texels whose centres lie in the triangle's box can be covered.
    let [x0, by0, x1, by1] = setup.centres;
    if x0 >= x1 {
        return;
    }
    let (y0, y1) = (by0.max(y_lo), by1.min(y_hi));
    if y0 >= y1 {
        return;
    }
    let one = 1i64 << SUBPIXEL_BITS;
    let (z_o, zx, zy) = setup.plane([v[0].z, v[1].z, v[2].z], (0, 0));
    let step_e = setup.a.map(|a| a * one);
    let step_z = zx * one as f32;
    for y in y0..y1 {
        // Texel centres.
        let py = (i64::from(y) << SUBPIXEL_BITS) + one / 2;
        let px = (i64::from(x0) << SUBPIXEL_BITS) + one / 2;
        let mut e = setup.edges(px, py);
        let mut z = z_o + zx * px as f32 + zy * py as f32;
        let row = ((y - y_lo) as u32 * size) as usize;
        for x in x0..x1 {
            if (e[0] | e[1] | e[2]) >= 0 {
                texel(row + x as usize, z);
            }
            e = [e[0] + step_e[0], e[1] + step_e[1], e[2] + step_e[2]];
            z += step_z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A face looking down -y from `height` over the origin, 90 degrees across.
    fn down_face(height: f32, size: u32) -> DepthFace {
        // Rows u = x, v = z, w = -y.
        let m = Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y).transpose();
        DepthFace::new(
            Vec3::new(0.0, height, 0.0),
            m,
            FaceProjection::Perspective {
                scale: 1.0,
                near: 1e-3 * height,
            },
            size,
        )
    }

    fn quad(y: f32, half: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        (
            vec![
                Vec3::new(-half, y, -half),
                Vec3::new(half, y, -half),
                Vec3::new(half, y, half),
                Vec3::new(-half, y, half),
            ],
            vec![[0, 2, 1], [0, 3, 2]],
        )
    }

    #[test]
    fn a_square_occluder_shadows_what_is_below_it_and_only_that() {
        for scale in [1e-4f32, 1.0, 1e6] {
            let mut face = down_face(2.0 * scale, 256);
            let (p, t) = quad(1.0 * scale, 0.25 * scale);
            face.draw(&p, &t, |_| true, |_| false);
            let floor = |x: f32| Vec3::new(x * scale, 0.0, 0.0);
            // Under the occluder (its shadow on the floor spans |x| < 0.5).
            assert_eq!(face.visibility(floor(0.0), Vec3::Y, 1.0), 0.0, "{scale}");
            assert_eq!(face.visibility(floor(0.45), Vec3::Y, 0.9), 0.0, "{scale}");
            // Outside it.
            assert_eq!(face.visibility(floor(0.55), Vec3::Y, 0.9), 1.0, "{scale}");
            // The occluder's own top is lit (no acne).
            let top = Vec3::new(0.1 * scale, 1.0 * scale, 0.0);
            assert_eq!(face.visibility(top, Vec3::Y, 1.0), 1.0, "{scale}");
        }
    }

    #[test]
    fn lanes_give_the_scalar_visibility() {
        // A perspective face and an orthographic one, over an occluder's shadow edge.
        let mut faces = vec![down_face(2.0, 64)];
        let m = Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y).transpose();
        faces.push(DepthFace::new(
            Vec3::new(0.0, 3.0, 0.0),
            m,
            FaceProjection::Orthographic {
                centre: [0.0, 0.0],
                scale: 1.0,
                near: 0.0,
                range: 4.0,
            },
            64,
        ));
        // And a cube map's face, which clamps to its edge instead of lighting what is past it.
        let mut seamless = down_face(2.0, 64);
        seamless.seamless = true;
        faces.push(seamless);
        // Each of them read through the one nearest tap too.
        let nearest: Vec<DepthFace> = faces
            .iter()
            .map(|f| DepthFace {
                filter: ShadowFilter::Nearest,
                ..f.clone()
            })
            .collect();
        faces.extend(nearest);
        let (p, t) = quad(1.0, 0.25);
        for face in &mut faces {
            face.draw(&p, &t, |_| true, |_| false);
        }
        let mut state = 12345u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        for face in &faces {
            for _ in 0..64 {
                let mut point = [[0.0; LANES]; 3];
                let mut normal = [[0.0; LANES]; 3];
                let mut n_dot_l = [0.0; LANES];
                for l in 0..LANES {
                    // Floor points across the shadow's edge (|x| = 0.5), some outside the face.
                    (point[0][l], point[1][l], point[2][l]) =
                        (3.0 * next() - 1.5, 0.2 * next(), 3.0 * next() - 1.5);
                    let n = Vec3::new(next() - 0.5, 1.0, next() - 0.5).normalize();
                    (normal[0][l], normal[1][l], normal[2][l]) = (n.x, n.y, n.z);
                    n_dot_l[l] = 0.05 + 0.95 * next();
                }
                let lanes = ShadowLanes {
                    point: &point,
                    normal: &normal,
                    n_dot_l: &n_dot_l,
                    source: crate::shadow::owners::NO_SOURCE,
                };
                let mut s = [-1.0; LANES];
                face.visibility_lanes(&lanes, 0b1011_1111, &mut s, &mut ShortcutCounts::default());
                for l in 0..LANES {
                    let p = Vec3::new(point[0][l], point[1][l], point[2][l]);
                    let n = Vec3::new(normal[0][l], normal[1][l], normal[2][l]);
                    let expected = if l == 6 {
                        -1.0
                    } else {
                        face.visibility(p, n, n_dot_l[l])
                    };
                    assert_eq!(s[l], expected, "lane {l} at {p}");
                }
            }
        }
    }

    /// The nearest filter reads the one texel holding the point: across the occluder's
    /// shadow edge a point is 0 or 1, never between, and it is the bilinear filter's value
    /// wherever that is 0 or 1 at the texel's centre.
    #[test]
    fn the_nearest_filter_reads_the_texel_holding_the_point() {
        let mut bilinear = down_face(2.0, 64);
        let (p, t) = quad(1.0, 0.25);
        bilinear.draw(&p, &t, |_| true, |_| false);
        let nearest = DepthFace {
            filter: ShadowFilter::Nearest,
            ..bilinear.clone()
        };
        let (mut partial, mut steps) = (0, 0);
        for k in 0..400 {
            // Floor points across the shadow's edge at x = 0.5 (a texel is 1/16 m there).
            let p = Vec3::new(0.3 + 0.4 * k as f32 / 400.0, 0.0, 0.1);
            let (b, n) = (
                bilinear.visibility(p, Vec3::Y, 0.95),
                nearest.visibility(p, Vec3::Y, 0.95),
            );
            assert!(n == 0.0 || n == 1.0, "{n} at {p}");
            partial += usize::from(b > 0.0 && b < 1.0);
            if b == 0.0 || b == 1.0 {
                assert_eq!(n, b, "at {p}");
            }
            steps +=
                usize::from(k > 0 && n != nearest.visibility(p - 0.001 * Vec3::X, Vec3::Y, 0.95));
        }
        assert!(partial > 10, "{partial} filtered values between 0 and 1");
        assert_eq!(steps, 1, "one step from shadowed to lit");
    }

    #[test]
    fn a_cube_face_reads_its_edge_past_the_edge() {
        // An occluder covering the whole face: a point just past the face's edge is lit for a
        // single face (outside the light's field) and shadowed for a cube map's face (its
        // normal offset carried it across the seam; the neighbour face would shadow it).
        let mut face = down_face(2.0, 64);
        let (p, t) = quad(1.0, 2.0);
        face.draw(&p, &t, |_| true, |_| false);
        let past = Vec3::new(2.02, 0.0, 0.0);
        assert_eq!(face.visibility(past, Vec3::Y, 0.7), 1.0);
        face.seamless = true;
        assert_eq!(face.visibility(past, Vec3::Y, 0.7), 0.0);
    }

    /// Binning the triangles by band changes nothing: a face of 256 texels (8 bands of 32
    /// rows) drawn with the bins equals the same draw with every triangle offered to every
    /// band, for small triangles on and across band edges, long ones over many bands and
    /// ones the face's frustum clips.
    #[test]
    fn binning_by_band_changes_no_texel() {
        let mut face = down_face(2.0, 256);
        let mut state = 31u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let (mut positions, mut triangles) = (Vec::new(), Vec::new());
        for k in 0..3000u32 {
            // Sizes from a few texels to past the face's edge (it spans 4 m at the floor).
            let size = [0.01, 0.05, 0.5, 3.0][k as usize % 4] * (0.2 + next());
            let c = Vec3::new(4.4 * next() - 2.2, next(), 4.4 * next() - 2.2);
            for _ in 0..3 {
                positions.push(c + size * Vec3::new(next() - 0.5, 0.2 * next(), next() - 0.5));
            }
            triangles.push([3 * k, 3 * k + 1, 3 * k + 2]);
        }
        face.draw(&positions, &triangles, |k| k % 7 != 0, |_| false);
        let mut projected = face.project(&positions, &triangles, (|k| k % 7 != 0, |_| false));
        assert_eq!(projected.bands.len(), 8);
        assert!(projected.bands.iter().all(|b| b.len() < triangles.len()));
        projected.bands = vec![(0..triangles.len() as u32).filter(|k| k % 7 != 0).collect(); 8];
        let mut every = vec![f32::NEG_INFINITY; face.closeness.len()];
        for (band, texels) in every.chunks_mut(32 * 256).enumerate() {
            let rows = band_rows_range(band, 32, texels.len(), 256);
            projected.draw_band(
                &triangles,
                rows,
                |_| (),
                |o, z, ()| {
                    texels[o] = texels[o].max(z);
                },
            );
        }
        let drawn = every.iter().filter(|c| c.is_finite()).count();
        assert!(drawn > 30_000, "{drawn} texels drawn");
        assert_eq!(face.closeness, every);
    }

    #[test]
    fn drawing_is_the_same_in_any_order() {
        let mut a = down_face(2.0, 64);
        let mut b = down_face(2.0, 64);
        let (mut p, mut t) = quad(1.0, 0.25);
        let (p2, t2) = quad(0.5, 0.6);
        t.extend(t2.iter().map(|tri| tri.map(|i| i + 4)));
        p.extend(p2);
        a.draw(&p, &t, |_| true, |_| false);
        let reversed: Vec<[u32; 3]> = t.iter().rev().copied().collect();
        b.draw(&p, &reversed, |_| true, |_| false);
        assert_eq!(a.closeness, b.closeness);
    }
}
