//! The two-pass radiosity pipeline (FvDFH 16.13, Cohen and Greenberg 1985, Cohen et al. 1988):
//! meshing, form factors, solve (view-independent), then z-buffer + Gouraud display.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use foley_engine::features::SceneFeatures;
use foley_engine::recipe::Recipe;

use crate::{PipelineError, PipelineName};

/// The `--set` keys of `radiosity`.
pub const SETTING_KEYS: &[&str] = &[];

/// Reads the `--set` keys of `radiosity`.
pub fn configure(
    _world: &mut World,
    _settings: &BTreeMap<String, String>,
) -> Result<(), PipelineError> {
    Ok(())
}

/// Inserts the resources of `radiosity`.
pub fn prepare_world(_world: &mut World) {}

/// The schedule of `radiosity`.
pub fn recipe(_features: &SceneFeatures) -> Result<Recipe, PipelineError> {
    Err(PipelineError::NotImplemented(PipelineName::Radiosity))
}
