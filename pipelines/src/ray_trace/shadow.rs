//! The shadow factor S_i (the seed's pseudocode (3)): how much of a light's contribution reaches
//! a point, continuous through transparent occluders, each crossing multiplying by its
//! `k_t O_t`, 0 at the first opaque one. Light rays are not refracted on their way (as the
//! chapter says), so a light inside a glass sphere still lights the room, dimmed.

use foley_engine::accel::{Ray, SceneBvh};
use foley_engine::batch::WorldBatch;
use glam::Vec3;

/// Transmittance per channel along `ray` (from a surface towards a light, up to the light),
/// ignoring `skip` (the triangle the ray leaves).
#[must_use]
pub fn transmittance(bvh: &SceneBvh, batch: &WorldBatch, ray: &Ray, skip: u32) -> Vec3 {
    let mut s = Vec3::ONE;
    bvh.for_each_hit(ray, Some(skip), |hit| {
        let object = &batch.objects[batch.triangle_object[hit.triangle as usize] as usize];
        let m = &batch.source_materials[object.material as usize];
        if m.kt > 0.0 {
            s *= (m.kt * m.ot).min(Vec3::ONE);
            s.max_element() > 0.0
        } else {
            s = Vec3::ZERO;
            false
        }
    });
    s
}
