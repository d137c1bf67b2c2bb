//! The rows progressive refinement computes shot by shot (Cohen et al. 1988), instead of a
//! precomputed matrix: a hemicube over the shooting patch's centre recording elements
//! (`F_pe`, patch to element), or the ray-cast column `F_ep` of every element to the patch
//! (the analytic point-to-polygon factor with ray visibility, Wallace et al. 1989).

use foley_engine::accel::SceneBvh;
use glam::Vec3;

use super::hemicube::{DeltaFormFactors, HemicubeScene, HemicubeScratch, hemicube_row};
use super::meshing::PatchMesh;
use super::ray_cast::ray_cast_column;
use super::solve::shooting::ShootingSolution;
use super::solve::{ShootingSystem, ShotFactors, Step, Stopping, solve_shooting};
use super::{FormFactorMethod, RadiositySettings};

/// Bytes one shot's row and buffers hold, besides the per-element state: the row (one f32 per
/// element), the hemicube's cells (depth and id) and its per-vertex and per-triangle scratch.
#[must_use]
pub fn shot_bytes(elements: f64, triangles: f64, vertices: f64, resolution: u32) -> f64 {
    let cells = 2.0 * f64::from(resolution).powi(2) * 8.0;
    4.0 * elements + cells + vertices * (12.0 + 16.0 + 1.0) + triangles
}

/// Shoots `element_emission` through `mesh` by progressive refinement with the form-factor
/// method of `settings`, one row per shot. `visibility` is the scene BVH (ray casting only).
#[allow(clippy::too_many_arguments)]
pub fn shoot_progressively(
    mesh: &PatchMesh,
    element_reflectance: &[Vec3],
    element_emission: &[Vec3],
    settings: &RadiositySettings,
    extent: f32,
    visibility: Option<&SceneBvh>,
    stop: &Stopping,
    record_every: u64,
    observe: &mut dyn FnMut(&Step),
) -> ShootingSolution {
    let sys = ShootingSystem {
        element_area: &mesh.element_area,
        element_reflectance,
        element_emission,
        element_patch: &mesh.element_patch,
        patch_area: &mesh.patch_area,
    };
    match (settings.form_factor, visibility) {
        (FormFactorMethod::RayCast, Some(bvh)) => {
            let offset = 1e-4 * extent;
            let visible = |a: Vec3, b: Vec3| bvh.visible(a, b);
            solve_shooting(
                &sys,
                ShotFactors::ToPatch,
                stop,
                record_every,
                &mut |p, row| ray_cast_column(mesh, p, settings.ray_samples, offset, &visible, row),
                observe,
            )
        }
        _ => {
            let scene = HemicubeScene::to_elements(mesh, 1e-5 * extent);
            let deltas = DeltaFormFactors::new(settings.hemicube_resolution);
            let mut scratch = HemicubeScratch::default();
            solve_shooting(
                &sys,
                ShotFactors::FromPatch,
                stop,
                record_every,
                &mut |p, row| {
                    hemicube_row(
                        &scene,
                        &deltas,
                        mesh.patch_centre[p],
                        mesh.patch_normal[p],
                        p as u32,
                        &mut scratch,
                        row,
                    );
                },
                observe,
            )
        }
    }
}
