//! The ambient light `I_a` in a radiosity scene: the local pipelines add `k_a O_d I_a` for the
//! light that arrives from everywhere; radiosity computes the light that arrives from the other
//! surfaces, so the ambient term stands only for what arrives from the open environment. A
//! uniform environment of radiance `I_a` gives an element the irradiance `pi I_a` times the
//! share of its hemisphere that sees no patch, `1 - sum_j F_ej` (the row sum's deficit): none
//! in a closed room, nearly all on an object alone (the default rig's I_a = 0.05 then fills the
//! side the key light misses, as it does in the local pipelines).

use glam::Vec3;
use rayon::prelude::*;

use super::matrix::FormFactorMatrix;

/// The radiosity `rho_e pi I_a (1 - sum_j F_ej)` each element reflects of the environment
/// (`reflectance` per element, `form_factors` element-to-patch).
#[must_use]
pub fn reflected_ambient_light(
    form_factors: &FormFactorMatrix,
    reflectance: &[Vec3],
    ambient: Vec3,
) -> Vec<Vec3> {
    let seen: Vec<f32> = (0..reflectance.len())
        .into_par_iter()
        .map(|e| form_factors.row(e).iter().sum())
        .collect();
    reflected_ambient_light_seen(&seen, reflectance, ambient)
}

/// As [`reflected_ambient_light`], from each element's row sum `seen = sum_j F_ej` (computed
/// without a matrix by rays, [`super::openings::seen_by_rays`]).
#[must_use]
pub fn reflected_ambient_light_seen(
    seen: &[f32],
    reflectance: &[Vec3],
    ambient: Vec3,
) -> Vec<Vec3> {
    seen.par_iter()
        .zip(reflectance)
        .map(|(&seen, &rho)| {
            // A closed room's rows sum to 1 within rounding (and the hemicube's cells): a
            // deficit below a thousandth is no opening.
            let open = (1.0 - seen).clamp(0.0, 1.0);
            let open = if open < 1e-3 { 0.0 } else { open };
            rho * std::f32::consts::PI * ambient * open
        })
        .collect()
}
