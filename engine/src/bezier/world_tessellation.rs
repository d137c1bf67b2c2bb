//! Traverse database (raytrace, bsp-phong, radiosity): each Bezier surface tessellated once to
//! a chord error in metres, so the first passes built on the mesh (BVH, BSP tree, radiosity
//! meshing) stay view independent; tessellated again only when the surface or its transform
//! changed.

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::{
    BezierSurface, BezierTessellation, TessellationCounts, TessellationMode, TessellationTolerance,
    flatness_level, patch_levels, tessellate_patches,
};
use crate::batch::WorldOrigin;
use crate::report::RenderCounts;
use crate::scene::{GlobalTransform, Mesh};

/// The chord tolerance, metres, for a surface whose world-space patches are `patches`: the
/// given one, else a thousandth of the surface's largest world extent.
#[must_use]
pub fn world_tolerance(given: Option<f32>, patches: &[super::BicubicPatch]) -> f32 {
    given.unwrap_or_else(|| {
        let (lo, hi) = patches
            .iter()
            .flat_map(|p| p.points)
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p), hi.max(p))
            });
        1e-3 * (hi - lo).max_element()
    })
}

/// Tessellates each [`BezierSurface`] to its world tolerance (see the module docs). Counts as
/// [`tessellate_bezier_for_view`](super::tessellate_bezier_for_view).
#[allow(clippy::type_complexity)]
pub fn tessellate_bezier_to_tolerance(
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
    let given = tolerance.as_ref().and_then(|t| t.world);
    let mut done = TessellationCounts::default();
    for (surface, global, mut mesh, mut tessellation) in &mut surfaces {
        let world = surface.world_patches(&origin, &global);
        let metres = world_tolerance(given, &world);
        let mode = TessellationMode::World { tolerance: metres };
        if tessellation.mode != mode || surface.is_changed() || global.is_changed() {
            let levels: Vec<_> = world
                .iter()
                .map(|p| patch_levels(p, &|b| flatness_level(b, metres)))
                .collect();
            if levels != tessellation.levels || tessellation.mode != mode || surface.is_changed() {
                *mesh = Mesh::new(tessellate_patches(&surface.local_patches(), &levels));
                *tessellation = BezierTessellation { mode, levels };
                done.retessellated += 1;
            }
        }
        done.add(&mesh, &tessellation);
    }
    done.record(&mut counts);
}
