//! Whitted ray tracing (FvDFH 16.12, Whitted 1980): a BVH built once per geometry change, then
//! per view primary, shadow, reflected and refracted rays.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use foley_engine::features::SceneFeatures;
use foley_engine::recipe::Recipe;

use crate::{PipelineError, PipelineName};

/// The `--set` keys of `raytrace`.
pub const SETTING_KEYS: &[&str] = &[];

/// Reads the `--set` keys of `raytrace`.
pub fn configure(
    _world: &mut World,
    _settings: &BTreeMap<String, String>,
) -> Result<(), PipelineError> {
    Ok(())
}

/// Inserts the resources of `raytrace`.
pub fn prepare_world(_world: &mut World) {}

/// The schedule of `raytrace`.
pub fn recipe(_features: &SceneFeatures) -> Result<Recipe, PipelineError> {
    Err(PipelineError::NotImplemented(PipelineName::RayTrace))
}
