//! A live viewer's frame loop without its window: input events turned into the orbit and the
//! pipeline, a frame rendered into a `0RGB` `u32` buffer (what minifb and softbuffer show) with
//! the pipeline and frame time drawn over it. `examples/viewer.rs` adds the window.

use bevy_ecs::prelude::*;
use foley_engine::display::srgb::encode_srgb8;
use foley_engine::io::framing::world_bounds;
use foley_engine::scene::{Camera, Framebuffer, GlobalTransform, Transform};
use foley_pipelines::PipelineName;

use super::{FrameStats, GLYPH_HEIGHT, Orbit, Renderer, draw_text};
use crate::{FoleyError, RenderOptions};

/// Radians the eye turns per pixel of mouse drag.
pub const RADIANS_PER_PIXEL: f32 = 0.01;

/// Distance factor per wheel step (a step out; a step in divides by it).
pub const ZOOM_PER_STEP: f32 = 1.1;

/// Colour of the overlay text (`0RGB`).
pub const OVERLAY_COLOR: u32 = 0x00ff_ff40;

/// Scale of the overlay's font pixels.
const OVERLAY_SCALE: usize = 2;

/// Rows at the top of the image the overlay may draw on (its two lines and their margins).
pub const OVERLAY_ROWS: u32 = (2 + (GLYPH_HEIGHT + 2) * OVERLAY_SCALE + GLYPH_HEIGHT + 1) as u32;

/// A viewer's key, as the window maps it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    /// `1`..`6`: the pipeline of that place in [`PipelineName::ALL`].
    Pipeline(usize),
    /// `S`: the next shading of the z-buffer (flat -> Gouraud -> Phong -> flat); from another
    /// pipeline, flat.
    Shading,
    /// `R`: the camera back where the scene put it.
    Reset,
}

/// One input event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Input {
    /// A key pressed.
    Key(Key),
    /// The mouse dragged by (dx, dy) pixels with the button held: the eye orbits so the scene
    /// follows the mouse (dragging right moves the eye to its left, dragging down lowers it).
    Drag(f32, f32),
    /// Wheel steps (positive: towards the target).
    Zoom(f32),
}

/// The viewer's state over a world holding a scene.
pub struct Viewer {
    /// The renderer (its pipeline is the one shown).
    pub renderer: Renderer,
    /// The camera's orbit.
    pub orbit: Orbit,
    home: Orbit,
    camera: Entity,
    moved: bool,
    last: Option<FrameStats>,
}

impl Viewer {
    /// A viewer of `world` with `options`; the camera (the lowest `order`) orbits the centre of
    /// the scene's bounds, starting where the scene put it.
    ///
    /// # Errors
    /// As [`Renderer::new`]; a scene without a camera.
    pub fn new(world: &mut World, options: RenderOptions) -> Result<Self, FoleyError> {
        let scene = options.scene.clone();
        let renderer = Renderer::new(world, options)?;
        let bounds = world_bounds(world);
        let camera = world
            .query::<(Entity, &Camera)>()
            .iter(world)
            .min_by_key(|(e, c)| (c.order, *e))
            .map(|(e, _)| e)
            .ok_or_else(|| FoleyError::Usage(format!("{scene}: the scene has no camera")))?;
        let eye = world
            .get::<GlobalTransform>(camera)
            .map_or(foley_engine::glam::Vec3::Z, GlobalTransform::translation);
        let target = bounds.map_or(foley_engine::glam::Vec3::ZERO, |(lo, hi)| 0.5 * (lo + hi));
        // The orbit writes the camera's world transform: a camera under a node is lifted out.
        world.entity_mut(camera).remove::<ChildOf>();
        let orbit = Orbit::through(eye, target);
        Ok(Self {
            renderer,
            orbit,
            home: orbit,
            camera,
            moved: true,
            last: None,
        })
    }

    /// The camera entity the viewer moves.
    #[must_use]
    pub fn camera(&self) -> Entity {
        self.camera
    }

    /// The last frame's stats.
    #[must_use]
    pub fn last(&self) -> Option<&FrameStats> {
        self.last.as_ref()
    }

    /// Applies one input event (the camera moves at the next frame).
    pub fn handle(&mut self, input: Input) {
        match input {
            Input::Key(Key::Pipeline(k)) => {
                if let Some(p) = PipelineName::ALL.get(k.wrapping_sub(1)) {
                    self.renderer.set_pipeline(*p);
                }
            }
            Input::Key(Key::Shading) => {
                let next = match self.renderer.pipeline() {
                    PipelineName::ZBufferFlat => PipelineName::ZBufferGouraud,
                    PipelineName::ZBufferGouraud => PipelineName::ZBufferPhong,
                    _ => PipelineName::ZBufferFlat,
                };
                self.renderer.set_pipeline(next);
            }
            Input::Key(Key::Reset) => {
                self.orbit = self.home;
                self.moved = true;
            }
            Input::Drag(dx, dy) if dx != 0.0 || dy != 0.0 => {
                self.orbit
                    .rotate(-dx * RADIANS_PER_PIXEL, -dy * RADIANS_PER_PIXEL);
                self.moved = true;
            }
            Input::Drag(..) => {}
            Input::Zoom(steps) => {
                self.orbit.zoom(ZOOM_PER_STEP.powf(-steps));
                self.moved = true;
            }
        }
    }

    /// Renders a frame and writes it into `buffer` (resized to the camera's width x height,
    /// `0RGB`, sRGB-encoded), with the pipeline and the frame's milliseconds drawn at the
    /// top-left. The camera's `Transform` is written only when the orbit moved, so a still
    /// frame re-runs nothing view-dependent either.
    ///
    /// # Errors
    /// As [`Renderer::render`].
    pub fn frame(
        &mut self,
        world: &mut World,
        buffer: &mut Vec<u32>,
    ) -> Result<&FrameStats, FoleyError> {
        if std::mem::take(&mut self.moved) {
            *world
                .get_mut::<Transform>(self.camera)
                .expect("the viewer's camera has a transform") = self.orbit.transform();
        }
        let stats = self.renderer.render(world)?;
        world.clear_trackers();
        let fb = world
            .get::<Framebuffer>(stats.camera)
            .expect("a rendered camera has a framebuffer");
        let width = fb.width as usize;
        buffer.clear();
        buffer.extend(
            encode_srgb8(&fb.display)
                .chunks_exact(3)
                .map(|c| u32::from(c[0]) << 16 | u32::from(c[1]) << 8 | u32::from(c[2])),
        );
        let text = format!("{} {:.1} ms", stats.pipeline, stats.seconds * 1e3);
        draw_text(buffer, width, (2, 2), OVERLAY_SCALE, &text, OVERLAY_COLOR);
        let keys = "1-6 pipeline s shading r reset";
        let below = 2 + (GLYPH_HEIGHT + 2) * OVERLAY_SCALE;
        draw_text(buffer, width, (2, below), 1, keys, OVERLAY_COLOR);
        Ok(self.last.insert(stats))
    }
}
