//! The chapter's pipeline stages as chained `SystemSet`s (FvDFH 16.13; the lecture's step list).
//!
//! Local pipelines run these in order; each variant's doc says what holds after it.

use bevy_ecs::prelude::*;

/// The stage outline of a pipeline's per-view pass.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StageSystems {
    /// After this set, the view, the lights (point, directional, Warn, area samples) and the list
    /// of mesh instances are known. Order does not matter to a z-buffer.
    TraverseDatabase,
    /// After this set, every `GlobalTransform` is current and the world-space geometry batch
    /// (positions, normals, triangles, bounds) matches the world.
    ModelingTransform,
    /// First pass of `radiosity` (view-independent): after this set the surfaces are meshed into
    /// patches, the form factors are known, the system is solved and the vertex radiosities
    /// are the new database the display pass reads.
    Radiosity,
    /// After this set, objects wholly outside the view volume are dropped (before any lighting
    /// is spent on them) and every remaining triangle knows which side the eye sees.
    TrivialAcceptReject,
    /// After this set, lighting evaluated in world space is attached where the shading frequency
    /// asks for it (per polygon for flat, per vertex for Gouraud; nothing for Phong).
    Lighting,
    /// After this set, every accepted vertex is in clip space.
    ViewingTransform,
    /// After this set, every triangle lies inside the view volume; new vertices carry attributes
    /// interpolated at the cut.
    Clip,
    /// After this set, every vertex is in pixel coordinates with depth z/w and 1/w.
    DivideAndViewport,
    /// After this set, the camera's framebuffer holds linear radiance: scan conversion, z-buffer,
    /// interpolation, per-pixel lighting (Phong) and depth cue, fused per tile.
    Rasterize,
    /// Ray tracing (`raytrace`): after this set, the camera's framebuffer holds the linear
    /// radiance of the rays traced through each pixel (primary, shadow, reflected, refracted).
    RayTrace,
    /// After this set, the framebuffer's display image is displayable (overflow control).
    Display,
}

impl StageSystems {
    /// Every stage, in pipeline order.
    pub const ORDER: [Self; 11] = [
        Self::TraverseDatabase,
        Self::ModelingTransform,
        Self::Radiosity,
        Self::TrivialAcceptReject,
        Self::Lighting,
        Self::ViewingTransform,
        Self::Clip,
        Self::DivideAndViewport,
        Self::Rasterize,
        Self::RayTrace,
        Self::Display,
    ];

    /// Stable snake_case name (report JSON).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::TraverseDatabase => "traverse_database",
            Self::ModelingTransform => "modeling_transform",
            Self::TrivialAcceptReject => "trivial_accept_reject",
            Self::Lighting => "lighting",
            Self::ViewingTransform => "viewing_transform",
            Self::Clip => "clip",
            Self::DivideAndViewport => "divide_and_viewport",
            Self::Rasterize => "rasterize",
            Self::RayTrace => "ray_trace",
            Self::Radiosity => "radiosity",
            Self::Display => "display",
        }
    }
}
