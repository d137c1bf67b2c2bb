//! glTF import (stub, being written).
use std::path::Path;
use bevy_ecs::prelude::*;
use super::LoadedScene;
use crate::error::SceneError;
/// Loads a `.gltf`/`.glb` file.
pub fn load_gltf_file(_world: &mut World, _path: &Path) -> Result<LoadedScene, SceneError> { todo!() }
/// Loads glTF bytes; `name` names the source in errors, `base_dir` resolves external URIs.
pub fn load_gltf_slice(_world: &mut World, _bytes: &[u8], _name: &str, _base_dir: Option<&Path>) -> Result<LoadedScene, SceneError> { todo!() }
