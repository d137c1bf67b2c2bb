//! Rasterize stage for pipelines whose payload is already a colour (flat, Gouraud, radiosity).

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::batch::WorldBatch;
use crate::raster::stages::ViewBatch;
use crate::raster::{RasterParams, Span, Visibility, rasterize_spans};
use crate::report::RenderCounts;
use crate::scene::{DepthCue, Framebuffer, RenderSettings, View};

/// The raster parameters of this view; the depth cue only when `DEPTH_CUE` (the schedule
/// chooses the variant from the scene's features).
#[must_use]
pub fn raster_params<const DEPTH_CUE: bool>(
    view: &View,
    settings: &RenderSettings,
    cue: Option<&DepthCue>,
) -> RasterParams {
    RasterParams {
        width: view.width,
        height: view.height,
        spp: settings.spp.max(1),
        seed: settings.seed,
        affine: settings.affine,
        depth_cue: if DEPTH_CUE { cue.copied() } else { None },
        derivatives: false,
        visibility: Visibility::ZBuffer,
    }
}

/// Writes rasterization counts.
pub fn record_raster_counts(counts: &mut RenderCounts, c: crate::raster::RasterCounts) {
    counts.set("triangles_degenerate", c.degenerate);
    counts.set("samples_covered", c.samples_covered);
    counts.set("samples_shaded", c.samples_shaded);
}

/// Rasterize: z-buffer, interpolated colour, black on the back of one-sided surfaces.
#[allow(clippy::too_many_arguments)]
pub fn rasterize_colors<const DEPTH_CUE: bool>(
    view: Res<View>,
    settings: Res<RenderSettings>,
    cue: Option<Res<DepthCue>>,
    world: Res<WorldBatch>,
    batch: Res<ViewBatch<3>>,
    mut counts: ResMut<RenderCounts>,
    mut framebuffers: Query<&mut Framebuffer>,
) {
    let Some(camera) = view.camera else { return };
    let Ok(mut fb) = framebuffers.get_mut(camera) else {
        return;
    };
    let params = raster_params::<DEPTH_CUE>(&view, &settings, cue.as_deref());
    let world = &*world;
    let c = rasterize_spans(
        &batch.screen,
        &batch.clip.attrs,
        &batch.clip.triangles,
        &params,
        // Inlined into the tile pass, in its AVX2 build too.
        #[inline(always)]
        |span: &Span<3>, out: &mut [Vec3]| {
            if span.back && !world.triangle_material(span.source).double_sided {
                out.fill(Vec3::ZERO);
            } else {
                let [r, g, b] = &span.attrs;
                for (l, o) in out.iter_mut().enumerate() {
                    *o = Vec3::new(r[l], g[l], b[l]);
                }
            }
        },
        &mut fb.color,
    );
    record_raster_counts(&mut counts, c);
}
