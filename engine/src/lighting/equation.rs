//! The illumination equation itself, with every term (FvDFH eq. 16.14 plus emission and S_i).

use glam::Vec3;

use super::diffuse::lambert;
use super::sources::{Incident, LightSource, SceneLights};
use super::specular::specular_term;
use crate::scene::{Material, SpecularModel};

/// A material's coefficients folded for the hot loops (products precomputed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalModel {
    /// L_e, W/(sr m^2).
    pub emission: Vec3,
    /// k_a O_d.
    pub ka_od: Vec3,
    /// k_d O_d.
    pub kd_od: Vec3,
    /// k_s O_s.
    pub ks_os: Vec3,
    /// Specular exponent n.
    pub n: f32,
    /// Phong or halfway.
    pub specular: SpecularModel,
    /// Whether the back side is lit (normal flipped) rather than black.
    pub double_sided: bool,
    /// Whether k_s O_s is non-zero (the specular term is skipped otherwise).
    pub has_specular: bool,
}

impl LocalModel {
    /// Folds a material's coefficients.
    #[must_use]
    pub fn from_material(m: &Material) -> Self {
        Self {
            emission: m.emission,
            ka_od: m.ka * m.od,
            kd_od: m.kd * m.od,
            ks_os: m.ks * m.os,
            n: m.n,
            specular: m.specular,
            double_sided: m.double_sided,
            has_specular: (m.ks * m.os).max_element() > 0.0,
        }
    }
}

/// Where the equation is evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Position, world space.
    pub position: Vec3,
    /// Unit normal on the side being seen (flipped for the back of a double-sided surface).
    pub normal: Vec3,
    /// Unit vector towards the eye, V.
    pub to_eye: Vec3,
}

/// `I = L_e + I_a k_a O_d + sum_i S_i f_att,i I_p,i [k_d O_d max(N.L_i, 0) + k_s O_s spec_i]`.
///
/// `shadow` gives S_i (per channel, so transparent occluders can tint) for a light and what it
/// delivers; it is only called for lights that can contribute (N.L > 0). When `N.L <= 0` both
/// the diffuse and the specular term of that light are 0.
#[must_use]
#[inline]
pub fn illuminate<'a>(
    model: &LocalModel,
    point: &SurfacePoint,
    ambient: Vec3,
    lights: impl Iterator<Item = &'a LightSource>,
    mut shadow: impl FnMut(&LightSource, &Incident) -> Vec3,
) -> Vec3 {
    let mut intensity = unlit_intensity(model, ambient);
    light_terms(model, point, lights, |light, incident, reflected| {
        let s = if light.shadows {
            shadow(light, incident)
        } else {
            Vec3::ONE
        };
        intensity += s * incident.attenuated_intensity * reflected;
    });
    intensity
}

/// The part of [`illuminate`] no light contributes: `L_e + I_a k_a O_d`.
#[must_use]
#[inline]
pub fn unlit_intensity(model: &LocalModel, ambient: Vec3) -> Vec3 {
    model.emission + ambient * model.ka_od
}

/// The lights' terms of [`illuminate`], in order: for each light that can contribute (N.L > 0),
/// `term(light, incident, reflected)` with `reflected = k_d O_d (N.L) + k_s O_s spec`, the
/// light's share being `S_i * incident.attenuated_intensity * reflected`. For callers that
/// find every S_i at once (a packet of shadow rays) before summing.
#[inline]
pub fn light_terms<'a>(
    model: &LocalModel,
    point: &SurfacePoint,
    lights: impl Iterator<Item = &'a LightSource>,
    mut term: impl FnMut(&'a LightSource, &Incident, Vec3),
) {
    let has_specular = model.has_specular;
    for light in lights {
        let Some(incident) = light.incident(point.position) else {
            continue;
        };
        let n_dot_l = lambert(point.normal, incident.to_light);
        if n_dot_l <= 0.0 {
            continue;
        }
        let mut reflected = model.kd_od * n_dot_l;
        if has_specular {
            let spec = specular_term(
                model.specular,
                point.normal,
                incident.to_light,
                point.to_eye,
                model.n,
            );
            reflected += model.ks_os * spec;
        }
        term(light, &incident, reflected);
    }
}

/// [`illuminate`] with every S_i = 1 (no shadows computed).
#[must_use]
#[inline]
pub fn illuminate_unshadowed<'a>(
    model: &LocalModel,
    point: &SurfacePoint,
    ambient: Vec3,
    lights: impl Iterator<Item = &'a LightSource>,
) -> Vec3 {
    illuminate(model, point, ambient, lights, |_, _| Vec3::ONE)
}

/// [`illuminate_unshadowed`] over every light of the scene, the area-light samples through their
/// batched form when the material has no specular term (the sum is the same equation).
#[must_use]
#[inline]
pub fn illuminate_scene(
    model: &LocalModel,
    point: &SurfacePoint,
    ambient: Vec3,
    lights: &SceneLights,
) -> Vec3 {
    match &lights.area_batch {
        Some(batch) if !model.has_specular => {
            illuminate_unshadowed(model, point, ambient, lights.punctual.iter())
                + model.kd_od * batch.diffuse_sum(point.position, point.normal)
        }
        _ => illuminate_unshadowed(model, point, ambient, lights.iter()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lighting::sources::LightKind;
    use crate::scene::{Attenuation, Flaps};
    use glam::Mat3;

    fn point_light(position: Vec3, intensity: f32, attenuation: Attenuation) -> LightSource {
        LightSource {
            kind: LightKind::Point,
            position,
            frame: Mat3::IDENTITY,
            intensity: Vec3::splat(intensity),
            attenuation,
            p: 0.0,
            cos_cone: None,
            smooth: None,
            flaps: Flaps::default(),
            one_sided: false,
            shadows: true,
            emitter: None,
        }
    }

    fn lambertian(rho: f32) -> LocalModel {
        LocalModel::from_material(&Material::lambertian(Vec3::splat(rho)))
    }

    #[test]
    fn lambertian_plane_under_point_light() {
        // I = k_d O_d I_p cos(theta) / d^2.
        let light = point_light(Vec3::new(1.0, 2.0, 0.0), 10.0, Attenuation::InverseSquare);
        let point = SurfacePoint {
            position: Vec3::ZERO,
            normal: Vec3::Y,
            to_eye: Vec3::Y,
        };
        let i = illuminate_unshadowed(&lambertian(0.5), &point, Vec3::ZERO, [light].iter());
        let d2 = 5.0f32;
        let cos = 2.0 / d2.sqrt();
        let expected = 0.5 / std::f32::consts::PI * 10.0 * cos / d2;
        assert!((i.x - expected).abs() < 1e-6, "{i} vs {expected}");
    }

    #[test]
    fn ambient_and_emission_add() {
        let mut m = Material::lambertian(Vec3::new(0.2, 0.4, 0.6));
        m.ka = 0.5;
        m.emission = Vec3::splat(3.0);
        let model = LocalModel::from_material(&m);
        let point = SurfacePoint {
            position: Vec3::ZERO,
            normal: Vec3::Y,
            to_eye: Vec3::Y,
        };
        let i = illuminate_unshadowed(&model, &point, Vec3::splat(2.0), std::iter::empty());
        assert!((i - (Vec3::splat(3.0) + Vec3::new(0.2, 0.4, 0.6))).length() < 1e-6);
    }

    #[test]
    fn lights_behind_the_surface_add_nothing_even_specular() {
        let mut m = Material::lambertian(Vec3::ONE);
        m.ks = 1.0;
        m.n = 1.0;
        let model = LocalModel::from_material(&m);
        let light = point_light(Vec3::new(0.0, -1.0, 0.0), 1.0, Attenuation::InverseSquare);
        let point = SurfacePoint {
            position: Vec3::ZERO,
            normal: Vec3::Y,
            to_eye: -Vec3::Y,
        };
        let i = illuminate_unshadowed(&model, &point, Vec3::ZERO, [light].iter());
        assert_eq!(i, Vec3::ZERO);
    }

    #[test]
    fn many_lights_sum_and_shadow_scales() {
        let a = point_light(
            Vec3::new(0.0, 1.0, 0.0),
            1.0,
            Attenuation::Chapter {
                c1: 1.0,
                c2: 0.0,
                c3: 0.0,
            },
        );
        let point = SurfacePoint {
            position: Vec3::ZERO,
            normal: Vec3::Y,
            to_eye: Vec3::Y,
        };
        let model = lambertian(1.0);
        let one = illuminate_unshadowed(&model, &point, Vec3::ZERO, [a].iter());
        let five = illuminate_unshadowed(&model, &point, Vec3::ZERO, [a; 5].iter());
        assert!((five - 5.0 * one).length() < 1e-5);
        let half = illuminate(&model, &point, Vec3::ZERO, [a].iter(), |_, _| {
            Vec3::splat(0.5)
        });
        assert!((half - 0.5 * one).length() < 1e-6);
    }
}
