//! Whitted ray tracing (FvDFH 16.12, Whitted 1980), the seed's ray-tracing pipeline:
//!
//! 1. Traverse database.
//! 2. Modeling transform, then the first pass: the BVH (rebuilt only when geometry changed).
//! 3. Ray trace: primary rays through every pixel, the illumination equation at the nearest
//!    hit with a shadow ray per light, reflected and refracted rays recursively.
//! 4. Display.
//!
//! `--set` keys: `max_depth` (secondary generations, default 5), `min_weight` (a ray weighing
//! less in its pixel is not cast, default 0.001), `distance_scaling` (the seed's `1/distance`
//! on `I_r` and `I_t`, default false), `adaptive` (Whitted's adaptive supersampling instead of
//! `--spp`, default false), `adaptive_threshold` (contrast, default 0.1), `adaptive_depth`
//! (subdivision levels, default 3).

pub mod adaptive;
pub mod differentials;
pub mod image;
pub mod primary;
pub mod recipe;
pub mod refraction;
pub mod shadow;
pub mod whitted;

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use foley_engine::accel::SceneBvh;
use foley_engine::features::SceneFeatures;
use foley_engine::recipe::Recipe;

use crate::{PipelineError, parse_setting};

/// The `--set` keys of `raytrace`.
pub const SETTING_KEYS: &[&str] = &[
    "max_depth",
    "min_weight",
    "distance_scaling",
    "adaptive",
    "adaptive_threshold",
    "adaptive_depth",
];

/// The settings of `raytrace`.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct TraceSettings {
    /// Most secondary generations below a primary ray.
    pub max_depth: u32,
    /// Smallest weight of a ray in its pixel worth casting.
    pub min_weight: f32,
    /// Scale `I_r` and `I_t` by `min(1, 1/distance)` (the seed's option).
    pub distance_scaling: bool,
    /// Whitted's adaptive supersampling instead of stratified samples.
    pub adaptive: bool,
    /// Contrast above which a square is subdivided.
    pub adaptive_threshold: f32,
    /// Subdivision levels below a pixel.
    pub adaptive_depth: u32,
}

impl Default for TraceSettings {
    fn default() -> Self {
        Self {
            max_depth: 5,
            min_weight: 1e-3,
            distance_scaling: false,
            adaptive: false,
            adaptive_threshold: 0.1,
            adaptive_depth: 3,
        }
    }
}

/// Reads the `--set` keys of `raytrace`.
pub fn configure(world: &mut World, s: &BTreeMap<String, String>) -> Result<(), PipelineError> {
    let d = TraceSettings::default();
    let settings = TraceSettings {
        max_depth: parse_setting(
            s,
            "max_depth",
            d.max_depth,
            |v| *v <= 64,
            "an integer in 0..=64",
        )?,
        min_weight: parse_setting(
            s,
            "min_weight",
            d.min_weight,
            |v: &f32| (0.0..=1.0).contains(v),
            "a number in [0, 1]",
        )?,
        distance_scaling: parse_setting(
            s,
            "distance_scaling",
            d.distance_scaling,
            |_| true,
            "true or false",
        )?,
        adaptive: parse_setting(s, "adaptive", d.adaptive, |_| true, "true or false")?,
        adaptive_threshold: parse_setting(
            s,
            "adaptive_threshold",
            d.adaptive_threshold,
            |v: &f32| *v > 0.0 && *v <= 1.0,
            "a contrast in (0, 1]",
        )?,
        adaptive_depth: parse_setting(
            s,
            "adaptive_depth",
            d.adaptive_depth,
            |v| *v <= 6,
            "an integer in 0..=6",
        )?,
    };
    world.insert_resource(settings);
    Ok(())
}

/// Inserts the resources of `raytrace`.
pub fn prepare_world(world: &mut World) {
    world.init_resource::<SceneBvh>();
    world.init_resource::<TraceSettings>();
}

/// The schedule of `raytrace`.
pub fn recipe(features: &SceneFeatures) -> Result<Recipe, PipelineError> {
    Ok(recipe::recipe(features))
}
