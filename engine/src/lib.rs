//! foley_engine: what two or more pipelines of the illumination-and-shading chapter share.
//!
//! Foley, van Dam, Feiner & Hughes, *Computer Graphics: Principles and Practice*, ch. 16
//! (ch. 14 of the introductory edition). The scene is one `bevy_ecs::World` ([`scene`]); the
//! illumination equation lives once in [`lighting`]; the z-buffer rasterizer in [`raster`];
//! overflow control and image encoding in [`display`]; glTF and built-in scenes in [`io`].

pub mod accel;
pub mod batch;
pub mod bezier;
pub mod displacement;
pub mod display;
pub mod error;
pub mod features;
pub mod io;
pub mod lighting;
pub mod memory;
pub mod metrics;
pub mod par;
pub mod raster;
pub mod recipe;
pub mod report;
pub mod scene;
pub mod shading;
pub mod shadow;
mod simd;
pub mod stage;
pub mod texture;

pub use glam;
