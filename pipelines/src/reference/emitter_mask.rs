//! Which pixels an emitter covers, and a 1-pixel ring around them: the error "outside the
//! emitters" leaves them out, since an emitter's own pixels (L_e, far brighter than anything it
//! lights) and its anti-aliased edge otherwise dominate the L2 norm.

use foley_engine::accel::SceneBvh;
use foley_engine::batch::WorldBatch;

use crate::ray_trace::primary::PrimaryRays;

/// Positions within a pixel the mask probes: the centre and four points near the corners, so
/// an emitter covering part of a pixel marks it.
const PROBES: [(f32, f32); 5] = [(0.5, 0.5), (0.1, 0.1), (0.9, 0.1), (0.1, 0.9), (0.9, 0.9)];

/// `true` for a pixel where a probe's camera ray first hits an emitting triangle (from a side
/// that emits) or whose 8-neighbour does.
#[must_use]
pub fn emitter_mask(
    batch: &WorldBatch,
    bvh: &SceneBvh,
    primary: &PrimaryRays,
    (width, height): (u32, u32),
) -> Vec<bool> {
    let seen: Vec<bool> = (0..width * height)
        .map(|p| {
            let (px, py) = ((p % width) as f32, (p / width) as f32);
            PROBES.iter().any(|&(dx, dy)| {
                primary.ray(px + dx, py + dy).is_some_and(|ray| {
                    bvh.closest_hit(&ray, None).is_some_and(|hit| {
                        let model = batch.triangle_material(hit.triangle);
                        let n = super::emitters::geometric_normal(batch, hit.triangle);
                        model.emission.max_element() > 0.0
                            && (model.double_sided || n.dot(ray.direction) < 0.0)
                    })
                })
            })
        })
        .collect();
    let (w, h) = (width as i64, height as i64);
    (0..w * h)
        .map(|p| {
            let (x, y) = (p % w, p / w);
            (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (nx, ny) = (x + dx, y + dy);
                    (0..w).contains(&nx) && (0..h).contains(&ny) && seen[(ny * w + nx) as usize]
                })
            })
        })
        .collect()
}
