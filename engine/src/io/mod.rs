//! Scenes in and images out: glTF import, built-in scenes, PNG/EXR output, references.

pub mod builtin;
pub mod detail_check;
pub mod detail_house;
pub mod displaced_sphere;
pub mod extras;
pub mod file_access;
pub mod framing;
pub mod gltf_import;
pub mod image_io;
pub mod normals;
pub mod output_file;
pub mod primitives;
pub mod tangents;
pub mod teapot;
pub mod texture_decode;

use std::path::Path;

use bevy_ecs::prelude::*;

use crate::error::SceneError;

/// What loading a scene told us besides the entities it spawned.
#[derive(Clone, Debug, Default)]
pub struct LoadedScene {
    /// Scene name (file stem or built-in name).
    pub name: String,
    /// Each unsupported feature met, named once.
    pub warnings: Vec<String>,
}

/// Loads `source` into `world`: a `.gltf`/`.glb` path, or a built-in scene name
/// (see [`builtin::NAMES`]). Spawns entities (meshes, materials, lights, cameras) and inserts
/// the scene resources (`Ambient`, `DepthCue`, `Overflow`). If the scene has no camera, one is
/// added that frames its bounds.
pub fn load_scene(world: &mut World, source: &str) -> Result<LoadedScene, SceneError> {
    load_scene_with(world, source, false)
}

/// [`load_scene`], with `allow_outside_paths` deciding whether a file's URIs may name files
/// outside its folder ([`file_access::FileAccess::allow_outside`]).
pub fn load_scene_with(
    world: &mut World,
    source: &str,
    allow_outside_paths: bool,
) -> Result<LoadedScene, SceneError> {
    let path = Path::new(source);
    let is_file = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"));
    let loaded = if is_file {
        gltf_import::load_gltf_file_with(world, path, allow_outside_paths)?
    } else if let Some(loaded) = builtin::load_builtin(world, source)? {
        loaded
    } else {
        return Err(SceneError::Unknown {
            name: source.to_owned(),
            known: builtin::NAMES.join(", "),
        });
    };
    framing::ensure_camera(world);
    Ok(loaded)
}
