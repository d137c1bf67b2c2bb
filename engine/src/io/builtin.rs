//! Built-in scenes (stub, being written).
use bevy_ecs::prelude::*;
use super::LoadedScene;
use crate::error::SceneError;
/// Built-in scene names.
pub const NAMES: &[&str] = &["cornell-box", "phong-spheres", "warn-lights"];
/// Loads a built-in scene by name; `Ok(None)` if the name is not built in.
pub fn load_builtin(_world: &mut World, _name: &str) -> Result<Option<LoadedScene>, SceneError> { todo!() }
