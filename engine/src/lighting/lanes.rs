//! The illumination equation at [`LANES`] points at once, for point and directional lights
//! without shadows: per-pixel Phong's common frame (a few punctual lights over a span), with
//! each step a whole-array expression so the lanes run in SIMD registers.
//!
//! Each lane gets the bits [`super::illuminate_unshadowed`] gives its point: the same
//! operations in the same order (glam's `dot`, `length`, `normalize_or` and `try_normalize`
//! spelt out), the branches as selects, their conditions joined with `&` (a `&&` is a branch
//! per lane, which keeps the lane loops from vectorising).

use glam::Vec3;

use super::equation::{LocalModel, unlit_intensity};
use super::sources::{LightKind, LightSource};
use super::specular::power_lanes;
use crate::raster::LANES;
use crate::scene::SpecularModel;

/// Three coordinates per lane.
pub type Lanes3 = [[f32; LANES]; 3];

/// Whether [`illuminate_lanes`] takes every one of `lights` (point and directional lights;
/// a Warn light's cone and flaps take the scalar equation).
#[must_use]
#[inline]
pub fn lanes_take(lights: &[LightSource]) -> bool {
    lights.iter().all(|l| l.kind != LightKind::Warn)
}

/// `dot(a, b)` per lane, in glam's order.
#[inline(always)]
fn dot(a: &Lanes3, b: &Lanes3) -> [f32; LANES] {
    let mut d = [0.0f32; LANES];
    for l in 0..LANES {
        d[l] = (a[0][l] * b[0][l]) + (a[1][l] * b[1][l]) + (a[2][l] * b[2][l]);
    }
    d
}

/// The light's direction `L` and `f_att I_p` at each lane, and the lanes it reaches (a point
/// light not at the point itself, as 1 or 0), as [`LightSource::incident`].
#[inline(always)]
fn incident(light: &LightSource, position: &Lanes3) -> (Lanes3, Lanes3, [f32; LANES]) {
    let i = light.intensity.to_array();
    let mut to_light = [[0.0f32; LANES]; 3];
    let mut att = [[0.0f32; LANES]; 3];
    let mut reach = [1.0f32; LANES];
    if light.kind == LightKind::Directional {
        let d = (-light.frame.z_axis).to_array();
        for k in 0..3 {
            to_light[k] = [d[k]; LANES];
            att[k] = [i[k]; LANES];
        }
        return (to_light, att, reach);
    }
    let p = light.position.to_array();
    let mut offset = [[0.0f32; LANES]; 3];
    for k in 0..3 {
        for l in 0..LANES {
            offset[k][l] = p[k] - position[k][l];
        }
    }
    let d2 = dot(&offset, &offset);
    for l in 0..LANES {
        let d = d2[l].sqrt();
        reach[l] = if (d > 0.0) & d.is_finite() { 1.0 } else { 0.0 };
        let inv = 1.0 / d;
        let f = light.attenuation.factor(d);
        for k in 0..3 {
            to_light[k][l] = offset[k][l] * inv;
            att[k][l] = i[k] * f;
        }
    }
    (to_light, att, reach)
}

/// `I = L_e + I_a k_a O_d + sum_i f_att,i I_p,i [k_d O_d max(N.L_i, 0) + k_s O_s spec_i]` at
/// each lane (S_i = 1), `lights` being point and directional ([`lanes_take`]); `normal` unit,
/// `to_eye` unit (V). Plain loops over fixed-size arrays (`array::from_fn`'s closures were
/// left as calls per element).
#[must_use]
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
#[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
pub fn illuminate_lanes(
    model: &LocalModel,
    (position, normal, to_eye): (&Lanes3, &Lanes3, &Lanes3),
    ambient: Vec3,
    lights: &[LightSource],
) -> Lanes3 {
    debug_assert!(lanes_take(lights));
    let unlit = unlit_intensity(model, ambient).to_array();
    let mut out = [[0.0f32; LANES]; 3];
    for k in 0..3 {
        out[k] = [unlit[k]; LANES];
    }
    let (kd, ks) = (model.kd_od.to_array(), model.ks_os.to_array());
    for light in lights {
        let (to_light, att, reach) = incident(light, position);
        let n_dot_l = dot(normal, &to_light);
        // lambert's max(N.L, 0), and a light that gives nothing is skipped (NaN too).
        let mut take = [false; LANES];
        for l in 0..LANES {
            take[l] = (reach[l] > 0.0) & (n_dot_l[l] > 0.0);
        }
        let mut spec = [0.0f32; LANES];
        if model.has_specular {
            let mut c = [0.0f32; LANES];
            match model.specular {
                SpecularModel::Phong => {
                    // R = 2 N (N.L) - L, then R.V.
                    let mut r = [[0.0f32; LANES]; 3];
                    for k in 0..3 {
                        for l in 0..LANES {
                            r[k][l] = 2.0 * n_dot_l[l] * normal[k][l] - to_light[k][l];
                        }
                    }
                    c = dot(&r, to_eye);
                }
                SpecularModel::Halfway => {
                    // H = (L + V) / |L + V|, 0 where L + V has no direction.
                    let mut sum = [[0.0f32; LANES]; 3];
                    for k in 0..3 {
                        for l in 0..LANES {
                            sum[k][l] = to_light[k][l] + to_eye[k][l];
                        }
                    }
                    let len2 = dot(&sum, &sum);
                    let mut h = [[0.0f32; LANES]; 3];
                    let mut rcp = [0.0f32; LANES];
                    for l in 0..LANES {
                        rcp[l] = 1.0 / len2[l].sqrt();
                        for k in 0..3 {
                            h[k][l] = sum[k][l] * rcp[l];
                        }
                    }
                    let n_dot_h = dot(normal, &h);
                    for l in 0..LANES {
                        // `rcp * 0 == 0`: finite (a form that vectorises).
                        let ok = (rcp[l] > 0.0) & (rcp[l] * 0.0 == 0.0);
                        c[l] = if ok { n_dot_h[l] } else { 0.0 };
                    }
                }
            }
            spec = power_lanes(c, model.n);
        }
        for k in 0..3 {
            for l in 0..LANES {
                let mut reflected = kd[k] * n_dot_l[l];
                if model.has_specular {
                    reflected += ks[k] * spec[l];
                }
                let lit = out[k][l] + att[k][l] * reflected;
                out[k][l] = if take[l] { lit } else { out[k][l] };
            }
        }
    }
    out
}
