//! The illumination equation at [`LANES`] points at once, for point and directional lights
//! without shadows: per-pixel Phong's common frame (a few punctual lights over a span), with
//! each step a whole-array expression so the lanes run in SIMD registers.
//!
//! Each lane gets the bits [`super::illuminate_unshadowed`] gives its point: the same
//! operations in the same order (glam's `dot`, `length`, `normalize_or` and `try_normalize`
//! spelt out), the branches as selects.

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
    std::array::from_fn(|l| (a[0][l] * b[0][l]) + (a[1][l] * b[1][l]) + (a[2][l] * b[2][l]))
}

/// The light's direction `L` and `f_att I_p` at each lane, and the lanes it reaches (a point
/// light not at the point itself), as [`LightSource::incident`].
#[inline(always)]
fn incident(light: &LightSource, position: &Lanes3) -> (Lanes3, Lanes3, [bool; LANES]) {
    let i = light.intensity.to_array();
    if light.kind == LightKind::Directional {
        let l = (-light.frame.z_axis).to_array();
        return (
            l.map(|c| [c; LANES]),
            i.map(|c| [c; LANES]),
            [true; LANES],
        );
    }
    let p = light.position.to_array();
    let offset: Lanes3 = std::array::from_fn(|c| std::array::from_fn(|l| p[c] - position[c][l]));
    let d2 = dot(&offset, &offset);
    let distance: [f32; LANES] = d2.map(f32::sqrt);
    let reach = distance.map(|d| d > 0.0 && d.is_finite());
    let inv = distance.map(|d| 1.0 / d);
    let to_light = offset.map(|o| std::array::from_fn(|l| o[l] * inv[l]));
    let factor = distance.map(|d| light.attenuation.factor(d));
    let att = i.map(|c| factor.map(|f| c * f));
    (to_light, att, reach)
}

/// `I = L_e + I_a k_a O_d + sum_i f_att,i I_p,i [k_d O_d max(N.L_i, 0) + k_s O_s spec_i]` at
/// each lane (S_i = 1), `lights` being point and directional ([`lanes_take`]); `normal` unit,
/// `to_eye` unit (V).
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
    let mut out: Lanes3 = unlit.map(|c| [c; LANES]);
    let (kd, ks) = (model.kd_od.to_array(), model.ks_os.to_array());
    for light in lights {
        let (to_light, att, reach) = incident(light, position);
        let n_dot_l = dot(normal, &to_light);
        // lambert's max(N.L, 0), and a light that gives nothing is skipped (NaN too).
        let take: [bool; LANES] = std::array::from_fn(|l| reach[l] && n_dot_l[l] > 0.0);
        let spec = if model.has_specular {
            let c = match model.specular {
                SpecularModel::Phong => {
                    // R = 2 N (N.L) - L, then R.V.
                    let r: Lanes3 = std::array::from_fn(|k| {
                        std::array::from_fn(|l| 2.0 * n_dot_l[l] * normal[k][l] - to_light[k][l])
                    });
                    dot(&r, to_eye)
                }
                SpecularModel::Halfway => {
                    // H = (L + V) / |L + V|, 0 where L + V has no direction.
                    let sum: Lanes3 = std::array::from_fn(|k| {
                        std::array::from_fn(|l| to_light[k][l] + to_eye[k][l])
                    });
                    let rcp = dot(&sum, &sum).map(|d| 1.0 / d.sqrt());
                    let h: Lanes3 = sum.map(|s| std::array::from_fn(|l| s[l] * rcp[l]));
                    let c = dot(normal, &h);
                    std::array::from_fn(|l| {
                        if rcp[l].is_finite() && rcp[l] > 0.0 {
                            c[l]
                        } else {
                            0.0
                        }
                    })
                }
            };
            power_lanes(c, model.n)
        } else {
            [0.0; LANES]
        };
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
