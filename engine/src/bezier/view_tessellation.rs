//! Traverse database (z-buffer pipelines): each Bezier surface tessellated for the view, every
//! control curve to a chord error of [`TessellationTolerance::pixels`] on screen, and again only
//! when the view or the surface changed enough to move some level by more than
//! [`RETESSELLATE_RATIO`](super::RETESSELLATE_RATIO).

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::{
    BezierSurface, BezierTessellation, PatchLevels, TessellationCounts, TessellationMode,
    TessellationTolerance, changed_enough, flatness_level, patch_levels, tessellate_patches,
};
use crate::batch::WorldOrigin;
use crate::report::RenderCounts;
use crate::scene::{GlobalTransform, Mesh, View};

/// Metres per pixel at the nearest point of a control curve `b` (world space, relative to the
/// origin): the curve lies in its control points' hull, so its nearest point is no nearer than
/// the nearest control point. `None` when the whole curve is behind the eye (it is not seen).
#[must_use]
pub fn metres_per_pixel(view: &View, b: &[Vec3; 4]) -> Option<f32> {
    // view_from_clip's (1, 1) is tan(yfov / 2) (perspective) or ymag (orthographic).
    let half = view.view_from_clip.y_axis.y.abs();
    let pixels = view.height.max(1) as f32;
    if view.orthographic {
        return Some(2.0 * half / pixels);
    }
    let nearest = b
        .iter()
        .map(|p| (*p - view.eye).dot(view.forward))
        .fold(f32::INFINITY, f32::min);
    let farthest = b
        .iter()
        .map(|p| (*p - view.eye).dot(view.forward))
        .fold(f32::NEG_INFINITY, f32::max);
    if farthest <= 0.0 {
        return None;
    }
    // A curve through the eye plane gets the finest level the clamp allows.
    Some(2.0 * nearest.max(0.0) * half / pixels)
}

/// The levels of every patch of `patches` (world space) for `view` at `pixels` of chord error.
#[must_use]
pub fn view_levels(view: &View, patches: &[super::BicubicPatch], pixels: f32) -> Vec<PatchLevels> {
    let level_of = |b: &[Vec3; 4]| match metres_per_pixel(view, b) {
        Some(mpp) => flatness_level(b, pixels * mpp),
        None => 1,
    };
    patches.iter().map(|p| patch_levels(p, &level_of)).collect()
}

/// Tessellates each [`BezierSurface`] for the view (see the module docs). Counts:
/// `bezier_triangles` (all surfaces), `bezier_retessellated` (surfaces tessellated this run),
/// `bezier_max_level`.
#[allow(clippy::type_complexity)]
pub fn tessellate_bezier_for_view(
    view: Res<View>,
    origin: Res<WorldOrigin>,
    tolerance: Option<Res<TessellationTolerance>>,
    mut counts: ResMut<RenderCounts>,
    mut surfaces: Query<(
        Ref<BezierSurface>,
        Ref<GlobalTransform>,
        &mut Mesh,
        &mut BezierTessellation,
    )>,
) {
    let pixels = tolerance.as_ref().map_or(0.5, |t| t.pixels);
    let mode = TessellationMode::View { pixels };
    // select_view writes the view only when it differs: unchanged, nothing needs a look.
    let view_changed = view.is_changed()
        || origin.is_changed()
        || tolerance.as_ref().is_some_and(|t| t.is_changed());
    let mut done = TessellationCounts::default();
    for (surface, global, mut mesh, mut tessellation) in &mut surfaces {
        let stale = tessellation.mode != mode || surface.is_changed() || global.is_changed();
        if view.camera.is_some() && (stale || view_changed) {
            let world = surface.world_patches(&origin, &global);
            let levels = view_levels(&view, &world, pixels);
            if stale || changed_enough(&tessellation.levels, &levels) {
                *mesh = Mesh::new(tessellate_patches(&surface.local_patches(), &levels));
                *tessellation = BezierTessellation { mode, levels };
                done.retessellated += 1;
            }
        }
        done.add(&mesh, &tessellation);
    }
    done.record(&mut counts);
}
