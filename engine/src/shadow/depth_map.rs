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

use glam::{Mat3, Vec3, Vec4};
use rayon::prelude::*;

use crate::raster::clip::clip_triangle_positions;
use crate::raster::{EdgeSetup, SUBPIXEL_BITS, ScreenVertex, outcode};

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
const RELATIVE_BIAS: f32 = 1e-5;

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
    /// whichever side the light sees). Rows are split into bands drawn in parallel; each
    /// texel keeps the greatest closeness, so the result does not depend on the order.
    pub fn draw(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        keep: impl Fn(usize) -> bool + Sync,
    ) {
        let size = self.size;
        let clip: Vec<Vec4> = positions
            .par_iter()
            .with_min_len(4096)
            .map(|p| self.clip(self.local(*p)))
            .collect();
        let codes: Vec<u8> = clip
            .par_iter()
            .with_min_len(4096)
            .map(|c| outcode(*c))
            .collect();
        let screen: Vec<ScreenVertex> = clip
            .par_iter()
            .with_min_len(4096)
            .map(|c| to_screen(*c, size))
            .collect();
        let band_rows = (size / 8).max(16).min(size) as usize;
        self.closeness
            .par_chunks_mut(band_rows * size as usize)
            .enumerate()
            .for_each(|(band, texels)| {
                let y_lo = (band * band_rows) as i32;
                let y_hi = y_lo + (texels.len() / size as usize) as i32;
                for (k, tri) in triangles.iter().enumerate() {
                    let c = tri.map(|i| codes[i as usize]);
                    if c[0] & c[1] & c[2] != 0 || !keep(k) {
                        continue;
                    }
                    if c[0] | c[1] | c[2] == 0 {
                        let v = tri.map(|i| screen[i as usize]);
                        let lo = v[0].y.min(v[1].y).min(v[2].y);
                        let hi = v[0].y.max(v[1].y).max(v[2].y);
                        if hi < y_lo as f32 || lo > y_hi as f32 {
                            continue;
                        }
                        fill_band(v, size, (y_lo, y_hi), texels);
                    } else {
                        let corners = tri.map(|i| clip[i as usize]);
                        let (poly, len) = clip_triangle_positions(corners, c[0] | c[1] | c[2]);
                        for j in 1..len.saturating_sub(1) {
                            let v = [poly[0], poly[j], poly[j + 1]].map(|c| to_screen(c, size));
                            fill_band(v, size, (y_lo, y_hi), texels);
                        }
                    }
                }
            });
    }

    /// The fraction of the light that reaches world point `p` (unit `normal` on the lit side,
    /// `n_dot_l = N.L > 0`) past this face's occluders: 2x2 percentage-closer filtering of the
    /// depth test, weighted bilinearly. Points outside the face, or nearer the light than its
    /// near plane, are lit.
    #[must_use]
    #[inline]
    pub fn visibility(&self, p: Vec3, normal: Vec3, n_dot_l: f32) -> f32 {
        let texel = self.texel_size(self.local(p));
        // Normal offset: lift the point off its own surface by the filter's footprint.
        let sin_theta = (1.0 - n_dot_l * n_dot_l).max(0.0).sqrt();
        let lifted = p + normal * (NORMAL_OFFSET_TEXELS * texel * sin_theta.max(0.25));
        let l = self.local(lifted);
        let (x, y) = match self.projection {
            FaceProjection::Perspective { scale, near } => {
                if l.z <= near {
                    return 1.0;
                }
                (scale * l.x / l.z, scale * l.y / l.z)
            }
            FaceProjection::Orthographic { centre, scale, .. } => {
                (scale * (l.x - centre[0]), scale * (l.y - centre[1]))
            }
        };
        if !(x.abs() <= 1.0 && y.abs() <= 1.0) {
            return 1.0;
        }
        // Slope-scaled depth bias: a texel spans tan(theta) texels of depth on the surface.
        let tan_theta = (sin_theta / n_dot_l.max(1e-6)).min(MAX_SLOPE);
        let bias =
            texel * (DEPTH_BIAS_TEXELS + SLOPE_BIAS_TEXELS * tan_theta) + RELATIVE_BIAS * l.z.abs();
        let c = self.closeness_of(l.z - bias);
        let s = self.size as f32;
        let fx = (x + 1.0) * 0.5 * s - 0.5;
        let fy = (1.0 - y) * 0.5 * s - 0.5;
        let (x0, y0) = (fx.floor(), fy.floor());
        let (wx, wy) = (fx - x0, fy - y0);
        let last = self.size as i32 - 1;
        let at = |xi: i32, yi: i32| {
            let (xi, yi) = (xi.clamp(0, last), yi.clamp(0, last));
            let occluder = self.closeness[(yi * (last + 1) + xi) as usize];
            // Lit unless something in the map is nearer the light than the point.
            if occluder > c { 0.0 } else { 1.0 }
        };
        let (x0, y0) = (x0 as i32, y0 as i32);
        let top = at(x0, y0) * (1.0 - wx) + at(x0 + 1, y0) * wx;
        let bottom = at(x0, y0 + 1) * (1.0 - wx) + at(x0 + 1, y0 + 1) * wx;
        top * (1.0 - wy) + bottom * wy
    }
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

/// Z-buffers one screen triangle's closeness into rows `y_lo..y_hi` (`texels` holds exactly
/// those rows), keeping the greatest.
#[inline]
fn fill_band(v: [ScreenVertex; 3], size: u32, (y_lo, y_hi): (i32, i32), texels: &mut [f32]) {
    let Some(setup) = EdgeSetup::new([&v[0], &v[1], &v[2]], size, size) else {
        return;
    };
    let [x0, by0, x1, by1] = setup.bbox;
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
                let t = &mut texels[row + x as usize];
                if z > *t {
                    *t = z;
                }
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
            face.draw(&p, &t, |_| true);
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
    fn drawing_is_the_same_in_any_order() {
        let mut a = down_face(2.0, 64);
        let mut b = down_face(2.0, 64);
        let (mut p, mut t) = quad(1.0, 0.25);
        let (p2, t2) = quad(0.5, 0.6);
        t.extend(t2.iter().map(|tri| tri.map(|i| i + 4)));
        p.extend(p2);
        a.draw(&p, &t, |_| true);
        let reversed: Vec<[u32; 3]> = t.iter().rev().copied().collect();
        b.draw(&p, &reversed, |_| true);
        assert_eq!(a.closeness, b.closeness);
    }
}
