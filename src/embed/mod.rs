//! Embedding foley in a program's own frame loop (a game's): its world, its components and
//! systems, foley's pipeline run once per frame by a [`Renderer`] (or by `FoleyPlugin` in a
//! `bevy_app` App, feature `plugin`), and a viewer's input and overlay ([`Viewer`]).

mod font;
mod frame_stats;
mod frame_times;
mod orbit;
mod renderer;
mod viewer;

pub use font::{GLYPH_HEIGHT, GLYPH_WIDTH, draw_text};
pub use frame_stats::FrameStats;
pub use frame_times::FrameTimes;
pub use orbit::Orbit;
pub use renderer::Renderer;
pub use viewer::{
    Input, Key, OVERLAY_COLOR, OVERLAY_ROWS, RADIANS_PER_PIXEL, Viewer, ZOOM_PER_STEP,
};
