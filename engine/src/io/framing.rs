//! Default camera framing (stub, being written).
use bevy_ecs::prelude::*;
/// Adds a camera framing the scene's bounds if the world has none.
pub fn ensure_camera(_world: &mut World) { todo!() }
