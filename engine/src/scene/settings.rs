//! Scene-wide resources: ambient light, depth cue, overflow control and render settings.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use glam::Vec3;

/// The ambient intensity I_a (RGB). Default 0 (DESIGN 6).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct Ambient(pub Vec3);

/// Atmospheric attenuation (depth cueing): distances from the eye along the view axis.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct DepthCue {
    /// Front distance z_f (> 0); nearer than it the scale is `sf`.
    pub zf: f32,
    /// Back distance z_b (> zf); beyond it the scale is `sb`.
    pub zb: f32,
    /// Front scale s_f in [0, 1].
    pub sf: f32,
    /// Back scale s_b in [0, 1].
    pub sb: f32,
    /// Depth-cue colour I_dc.
    pub color: Vec3,
}

/// What display does with intensities past the displayable maximum (1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OverflowMode {
    /// Per pixel, per channel clamp to 1.
    #[default]
    Clamp,
    /// Whole image divided by its maximum channel (if above 1).
    Scale,
    /// Exposure in stops, then Reinhard on luminance.
    Tonemap,
}

/// Overflow control (display stage).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct Overflow {
    /// The mode.
    pub mode: OverflowMode,
    /// Exposure in stops (tonemap only).
    pub exposure: f32,
}

/// Settings of a render: image size, sampling, and each pipeline's own keys (`--set`).
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Samples per pixel (stratified jitter when > 1).
    pub spp: u32,
    /// Seed for per-pixel jitter.
    pub seed: u64,
    /// Interpolate attributes affinely in screen space (shows the perspective artefact).
    pub affine: bool,
    /// Pipeline-specific settings by name.
    pub extra: BTreeMap<String, String>,
    /// Progressive refinement: coarse images first, each step recorded in the convergence list.
    pub progressive: bool,
    /// Stop refining after this many wall seconds (progressive pipelines).
    pub time_budget: Option<f64>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            spp: 1,
            seed: 0,
            affine: false,
            extra: BTreeMap::new(),
            progressive: false,
            time_budget: None,
        }
    }
}
