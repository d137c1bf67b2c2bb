//! Punctual lights in a radiosity scene (DESIGN 6): their energy is shot onto the patches
//! first. Each element receives the irradiance `H = sum_l f_att I_p max(N.L, 0) S_l` of every
//! point, directional and Warn light (the same `LightSource::incident` the local pipelines use),
//! and reflects `rho H`, which then joins its emission as radiosity still to be distributed.

use foley_engine::lighting::sources::{LightKind, LightSource};
use glam::Vec3;
use rayon::prelude::*;

use super::meshing::PatchMesh;

/// The radiosity `rho_e H_e` each element reflects of the punctual lights' direct light
/// (`reflectance` per element).
/// `unoccluded(a, b)` is the shadow test for lights that cast shadows; ends are lifted off the
/// surface by `offset`; a directional light is tested towards a point `far` metres away.
/// `reflectance` holds each element's rho.
#[must_use]
pub fn reflected_direct_light<V>(
    mesh: &PatchMesh,
    reflectance: &[Vec3],
    lights: &[LightSource],
    offset: f32,
    far: f32,
    unoccluded: &V,
) -> Vec<Vec3>
where
    V: Fn(Vec3, Vec3) -> bool + Sync,
{
    (0..mesh.element_count())
        .into_par_iter()
        .map(|e| {
            let p = mesh.element_centre[e];
            let n = mesh.element_normal(e);
            reflectance[e] * irradiance_at(p, n, lights, offset, far, unoccluded)
        })
        .collect()
}

/// The irradiance `H = sum_l f_att I_p max(N.L, 0) S_l` at `p` with unit normal `n` from
/// `lights` (`LightSource::incident`, as the local pipelines light); the shadow test
/// `unoccluded(a, b)` for lights that cast shadows, from `p` lifted by `offset` along `n`, a
/// directional light tested towards a point `far` metres away.
#[inline]
pub fn irradiance_at<'a, V>(
    p: Vec3,
    n: Vec3,
    lights: impl IntoIterator<Item = &'a LightSource>,
    offset: f32,
    far: f32,
    unoccluded: &V,
) -> Vec3
where
    V: Fn(Vec3, Vec3) -> bool,
{
    let mut h = Vec3::ZERO;
    for light in lights {
        let Some(inc) = light.incident(p) else {
            continue;
        };
        let cos = n.dot(inc.to_light);
        if cos <= 0.0 {
            continue;
        }
        if light.shadows {
            let target = match light.kind {
                LightKind::Directional => p + inc.to_light * far,
                _ => light.position,
            };
            if !unoccluded(p + n * offset, target) {
                continue;
            }
        }
        h += inc.attenuated_intensity * cos;
    }
    h
}
