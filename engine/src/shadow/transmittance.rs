//! The second map of a shadow-map face: transmittance through transparent occluders (the
//! issue's "second map", after the ray tracer's shadow rays, each crossing of a transparent
//! surface multiplying S_i by its `k_t O_t`, per channel).
//!
//! The face's depth map holds the opaque occluders only; this layer holds, per texel, the
//! product of `k_t O_t` of the transparent surfaces nearer the light than that opaque depth,
//! and the closeness of the nearest of them. A point behind that nearest transparent surface
//! gets the whole product: a point between two transparent layers of one texel is dimmed by
//! both (one product per texel, not a list of depths). Drawn with the same rasterizer, after
//! the depth map, only in faces some transparent occluder lands in; the opaque lookups do not
//! change.

use glam::Vec3;
use rayon::prelude::*;

use super::depth_map::{DepthFace, band_rows_range};

/// Per texel: the product of `k_t O_t` of the transparent surfaces nearer the light than the
/// opaque depth, and the closeness of the nearest of them (`-inf` where there is none).
#[derive(Clone, Debug, PartialEq)]
pub struct TransmittanceLayer {
    /// The product, per channel.
    pub product: Vec<Vec3>,
    /// The nearest transparent surface's closeness.
    pub nearest: Vec<f32>,
}

impl DepthFace {
    /// Draws the transparent occluders into the face's [`TransmittanceLayer`] after
    /// [`DepthFace::draw`] drew the opaque ones: triangle `k` lets `lets(k)` through (`None`:
    /// not drawn here). Texels behind the opaque depth are left alone (the light is already
    /// stopped). The product is order-independent up to rounding, and each band multiplies in
    /// triangle order, so the layer is the same bytes for any thread count. No layer is kept
    /// when no transparent surface lands in front of the opaque depth.
    pub fn draw_transmittance(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        lets: impl Fn(usize) -> Option<Vec3> + Sync,
    ) {
        let n = (self.size * self.size) as usize;
        let mut layer = TransmittanceLayer {
            product: vec![Vec3::ONE; n],
            nearest: vec![f32::NEG_INFINITY; n],
        };
        let projected = self.project(positions, triangles, (|k| lets(k).is_some(), |_| false));
        let (size, band_rows) = (self.size, self.band_rows());
        let chunk = band_rows * size as usize;
        let touched = self
            .closeness
            .par_chunks(chunk)
            .zip(layer.product.par_chunks_mut(chunk))
            .zip(layer.nearest.par_chunks_mut(chunk))
            .enumerate()
            .map(|(band, ((opaque, product), nearest))| {
                let rows = band_rows_range(band, band_rows, opaque.len(), size);
                let mut touched = false;
                projected.draw_band(triangles, rows, &lets, |o, z, lets| {
                    if z > opaque[o]
                        && let Some(t) = lets
                    {
                        product[o] *= t;
                        nearest[o] = nearest[o].max(z);
                        touched = true;
                    }
                });
                touched
            })
            .reduce(|| false, |a, b| a || b);
        self.transmittance = touched.then_some(layer);
    }

    /// The light that reaches world point `p` past this face's occluders, per channel: as
    /// [`DepthFace::visibility`], each tap 0 behind an opaque occluder, else the
    /// transmittance product where the point lies behind the texel's nearest transparent
    /// surface, else 1.
    #[must_use]
    #[inline]
    pub fn transmittance(&self, p: Vec3, normal: Vec3, n_dot_l: f32) -> Vec3 {
        let Some(layer) = &self.transmittance else {
            return Vec3::splat(self.visibility(p, normal, n_dot_l));
        };
        let Some((c, fx, fy)) = self.lookup(p, normal, n_dot_l) else {
            return Vec3::ONE;
        };
        self.filter(fx, fy, |i| {
            if self.closeness[i] > c {
                Vec3::ZERO
            } else if layer.nearest[i] > c {
                layer.product[i]
            } else {
                Vec3::ONE
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use glam::Mat3;

    use super::*;
    use crate::shadow::depth_map::FaceProjection;

    /// A face looking down -y from 2 m over the origin, 90 degrees across, 64 texels.
    fn down_face() -> DepthFace {
        let m = Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y).transpose();
        DepthFace::new(
            Vec3::new(0.0, 2.0, 0.0),
            m,
            FaceProjection::Perspective {
                scale: 1.0,
                near: 2e-3,
            },
            64,
        )
    }

    fn quad(y: f32, x: (f32, f32), z: (f32, f32)) -> [Vec3; 4] {
        [
            Vec3::new(x.0, y, z.0),
            Vec3::new(x.1, y, z.0),
            Vec3::new(x.1, y, z.1),
            Vec3::new(x.0, y, z.1),
        ]
    }

    /// Two transparent panes stacked at 1.2 m and 1 m over x < 0, an opaque one at 0.5 m
    /// over z > 0.3: the floor below both panes gets the product, below one pane (or under
    /// a pane, above the opaque one) that pane's k_t O_t, under the opaque one 0; each pane's
    /// own top is not dimmed by itself; outside everything 1.
    #[test]
    fn the_product_of_the_panes_in_front_of_the_opaque_depth() {
        let (a, b) = (Vec3::new(0.5, 0.5, 0.5), Vec3::new(1.0, 0.5, 0.25));
        let mut positions = Vec::new();
        positions.extend(quad(1.2, (-0.8, 0.0), (-0.8, 0.8)));
        positions.extend(quad(1.0, (-0.8, 0.4), (-0.8, 0.8)));
        positions.extend(quad(0.5, (-0.8, 0.8), (0.3, 0.8)));
        let triangles: Vec<[u32; 3]> = (0..3u32)
            .flat_map(|q| [[4 * q, 4 * q + 1, 4 * q + 2], [4 * q, 4 * q + 2, 4 * q + 3]])
            .collect();
        let lets = |k: usize| match k / 2 {
            0 => Some(a),
            1 => Some(b),
            _ => None,
        };
        let mut face = down_face();
        face.draw(&positions, &triangles, |k| lets(k).is_none(), |_| false);
        face.draw_transmittance(&positions, &triangles, lets);
        assert!(face.transmittance.is_some());
        let on = |x: f32, y: f32, z: f32| face.transmittance(Vec3::new(x, y, z), Vec3::Y, 1.0);
        // The filter weights equal taps: equal up to rounding.
        let close = |s: Vec3, t: Vec3| assert!((s - t).abs().max_element() < 1e-6, "{s} {t}");
        // The panes' shadows on the floor span x < 0 and x < 0.8 (similar triangles).
        close(on(-0.5, 0.0, -0.5), a * b);
        close(on(0.4, 0.0, -0.5), b);
        close(on(1.2, 0.0, -0.5), Vec3::ONE);
        // Under the opaque pane (its shadow spans z > 0.4 on the floor): 0 whatever is above.
        close(on(-0.5, 0.0, 1.0), Vec3::ZERO);
        // The opaque pane's top, under both transparent panes; each pane's own top.
        close(on(-0.2, 0.5, 0.5), a * b);
        close(on(0.2, 1.0, -0.2), Vec3::ONE);
        close(on(-0.2, 1.2, -0.2), Vec3::ONE);
    }

    /// Without a transparent occluder no layer is kept, and the lookup is the opaque one.
    #[test]
    fn no_layer_without_transparent_occluders() {
        let positions = quad(1.0, (-0.25, 0.25), (-0.25, 0.25));
        let triangles = [[0, 1, 2], [0, 2, 3]];
        let mut face = down_face();
        face.draw(&positions, &triangles, |_| true, |_| false);
        face.draw_transmittance(&positions, &triangles, |_| None);
        assert!(face.transmittance.is_none());
        for x in [0.0, 0.45, 0.55] {
            let p = Vec3::new(x, 0.0, 0.0);
            assert_eq!(
                face.transmittance(p, Vec3::Y, 0.9),
                Vec3::splat(face.visibility(p, Vec3::Y, 0.9))
            );
        }
    }
}
