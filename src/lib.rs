//! foley: the illumination-and-shading chapter of Foley, van Dam, Feiner & Hughes as
//! interchangeable `bevy_ecs` schedules over one world. This crate is the driver the CLI, the
//! tests and the benchmarks share: load a scene, pick a pipeline, render, report.

pub mod bench;
pub mod compare;
pub mod embed;
pub mod key_value;
#[cfg(feature = "plugin")]
pub mod plugin;
pub mod reference;
pub mod render;

pub use foley_engine as engine;
pub use foley_pipelines as pipelines;
pub use render::{FoleyError, RenderOptions, RenderOutput, render, render_world};
