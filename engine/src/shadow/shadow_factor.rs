//! The illumination equation with S_i from the shadow maps (FvDFH 16.4): the hook every
//! shading frequency calls in place of the unshadowed sum.

use glam::Vec3;

use super::ShadowMaps;
use crate::lighting::unlit_intensity;
use crate::lighting::{LocalModel, SceneLights, SurfacePoint, illuminate_scene, light_terms};

/// `I = L_e + I_a k_a O_d + sum_i S_i f_att,i I_p,i [...]` over every light of the scene, S_i
/// read from `maps` for the lights that have one; without maps (none given, or none drawn),
/// [`illuminate_scene`] itself.
#[must_use]
#[inline]
pub fn illuminate_scene_shadowed(
    model: &LocalModel,
    point: &SurfacePoint,
    ambient: Vec3,
    lights: &SceneLights,
    maps: Option<&ShadowMaps>,
) -> Vec3 {
    let Some(maps) = maps.filter(|m| m.is_active()) else {
        return illuminate_scene(model, point, ambient, lights);
    };
    let mut intensity = unlit_intensity(model, ambient);
    for (k, light) in lights.iter().enumerate() {
        light_terms(
            model,
            point,
            std::iter::once(light),
            |light, incident, reflected| {
                let s = if light.shadows {
                    let n_dot_l = point.normal.dot(incident.to_light);
                    maps.visibility(k, point.position, point.normal, n_dot_l)
                } else {
                    1.0
                };
                intensity += s * incident.attenuated_intensity * reflected;
            },
        );
    }
    intensity
}
