//! The z-buffer rasterizer shared by every local pipeline and the radiosity display (FvDFH 15.4,
//! 16.2): homogeneous clipping with attributes made at new vertices, divide by w and viewport
//! mapping, then tiles in parallel with an exact fixed-point top-left fill rule, a reversed-z
//! depth buffer and perspective-correct interpolation of any attribute set.
//!
//! Generic over the interpolated payload `[f32; N]` (colours for flat and Gouraud, position and
//! normal for Phong, radiosity for its display), as euc is over its weighted-sum trait.

pub mod clip;
mod interpolated;
pub mod painter;
pub mod sampling;
pub mod stages;
mod stream;
pub mod tiles;
pub mod triangle;
pub mod viewport;

pub use clip::{ClipBatch, ClipCounts, ViewTriangle, clip_triangles_in_batch, outcode};
pub use interpolated::Interpolated;
pub use sampling::sample_offsets;
pub use tiles::{
    Derivatives, Fragment, LANES, RasterCounts, RasterParams, Span, Visibility, rasterize,
    rasterize_spans, store_lanes,
};
pub use triangle::{EdgeSetup, PlaneBasis, SUBPIXEL_BITS};
pub use viewport::{DepthFromClip, ScreenVertex, map_to_viewport};
