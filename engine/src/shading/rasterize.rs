//! Rasterize stage for pipelines whose payload is already a colour (flat, Gouraud, radiosity).

use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemParam;
use glam::Vec3;

use crate::batch::WorldBatch;
use crate::display::overflow::{DisplayWritten, mark_display_written};
use crate::raster::stages::ViewBatch;
use crate::raster::tiles::{CounterFaces, rasterize_spans_and_display};
use crate::raster::{Derivatives, Interpolated, RasterParams, Span, Visibility, store_lanes};
use crate::report::RenderCounts;
use crate::scene::{DepthCue, Framebuffer, Overflow, RenderSettings, View};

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
        derivatives: Derivatives::NONE,
        interpolated: Interpolated::ALL,
        visibility: Visibility::ZBuffer,
    }
}

/// Writes rasterization counts.
pub fn record_raster_counts(counts: &mut RenderCounts, c: crate::raster::RasterCounts) {
    counts.set("triangles_degenerate", c.degenerate);
    counts.set("triangles_between_centres", c.between_centres);
    counts.set("samples_covered", c.samples_covered);
    counts.set("samples_shaded", c.samples_shaded);
}

/// Where a rasterize system writes: the camera's framebuffer, and the mark that its display
/// was written too (overflow control per tile; [`DisplayWritten`]).
#[derive(SystemParam)]
pub struct RasterTarget<'w, 's> {
    pub(crate) framebuffers: Query<'w, 's, &'static mut Framebuffer>,
    overflow: Option<Res<'w, Overflow>>,
    written: Option<ResMut<'w, DisplayWritten>>,
    commands: Commands<'w, 's>,
}

impl RasterTarget<'_, '_> {
    /// The z-buffer tile pass over `batch` into `camera`'s framebuffer (its display sized like
    /// its image and written in the same pass, then marked written), shading spans with
    /// `shade`; records the raster counts. With `volumes`, the tiles count their faces and
    /// the spans carry which lights each sample is in the shadow of.
    pub fn draw_spans<const N: usize, F>(
        &mut self,
        camera: Entity,
        batch: &ViewBatch<N>,
        params: &RasterParams,
        counts: &mut RenderCounts,
        (shade, volumes): (F, Option<CounterFaces<'_>>),
    ) where
        F: Fn(&Span<N>, &mut [Vec3]) + Sync,
    {
        let overflow = self.overflow.as_deref().copied().unwrap_or_default();
        let Ok(mut fb) = self.framebuffers.get_mut(camera) else {
            return;
        };
        let fb = &mut *fb;
        if fb.display.len() != fb.color.len() {
            fb.display.clear();
            fb.display.resize(fb.color.len(), Vec3::ZERO);
        }
        let (c, written) = rasterize_spans_and_display(
            &batch.screen,
            &batch.clip.attrs,
            &batch.clip.triangles,
            params,
            shade,
            (&mut fb.color, &mut fb.display, &overflow),
            volumes,
        );
        record_raster_counts(counts, c);
        mark_display_written(
            self.written.as_mut().map(|w| w.reborrow()),
            &mut self.commands,
            written.then_some(camera),
            overflow,
        );
    }
}

/// Rasterize: z-buffer, interpolated colour, black on the back of one-sided surfaces; the
/// display's overflow control per tile.
pub fn rasterize_colors<const DEPTH_CUE: bool>(
    view: Res<View>,
    settings: Res<RenderSettings>,
    cue: Option<Res<DepthCue>>,
    world: Res<WorldBatch>,
    batch: Res<ViewBatch<3>>,
    mut counts: ResMut<RenderCounts>,
    mut target: RasterTarget,
) {
    let Some(camera) = view.camera else { return };
    let params = raster_params::<DEPTH_CUE>(&view, &settings, cue.as_deref());
    let world = &*world;
    target.draw_spans(
        camera,
        &batch,
        &params,
        &mut counts,
        (
            // Inlined into the tile pass, in its AVX2 build too.
            #[inline(always)]
            |span: &Span<3>, out: &mut [Vec3]| {
                if span.back && !world.triangle_material(span.source).double_sided {
                    out.fill(Vec3::ZERO);
                } else {
                    store_lanes(&span.attrs, out);
                }
            },
            None,
        ),
    );
}
