//! Which pixels see an emitter: the mask [`foley_engine::metrics::compare_outside_emitters`]
//! leaves out (with its ring), so a render's error is measured on what the emitters light.

use foley_engine::accel::bvh::SceneBvh;
use foley_engine::batch::WorldBatch;
use foley_engine::scene::View;

use crate::ray_trace::primary::PrimaryRays;

/// One primary ray through each pixel centre of `view`; a pixel is an emitter pixel when the
/// nearest surface it meets has an emissive material. Row-major from the top, `width * height`.
/// Independent of the pipeline that rendered the image (the same geometry, the same camera),
/// so every pipeline's error is measured over the same pixels.
#[must_use]
pub fn emitter_pixels(batch: &WorldBatch, view: &View) -> Vec<bool> {
    let n = view.width as usize * view.height as usize;
    let emissive: Vec<bool> = batch
        .objects
        .iter()
        .map(|o| batch.source_materials[o.material as usize].is_emissive())
        .collect();
    if !emissive.iter().any(|e| *e) {
        return vec![false; n];
    }
    let bvh = SceneBvh::build(batch);
    let rays = PrimaryRays::new(view);
    let mut mask = Vec::with_capacity(n);
    for y in 0..view.height {
        for x in 0..view.width {
            let hit = rays
                .ray(x as f32 + 0.5, y as f32 + 0.5)
                .and_then(|ray| bvh.closest_hit(&ray, None));
            mask.push(
                hit.is_some_and(|h| emissive[batch.triangle_object[h.triangle as usize] as usize]),
            );
        }
    }
    mask
}
