//! The light rig a scene with no light gets (issue 13, item 4), as glTF viewers light a file
//! that brings none: a directional key light from the camera's upper left, carried by the
//! camera so it keeps lighting what the camera sees, and a little ambient. Free of scene units:
//! a directional light's irradiance does not fall off with distance.

use std::f32::consts::PI;

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::{Ambient, Camera, DirectionalLight, Transform};

/// The key light's irradiance, W/m^2: a white Lambertian surface (`k_d O_d = 1/pi`, glTF's
/// default material) facing it shows 1.0.
pub const KEY_IRRADIANCE: f32 = PI;

/// The ambient `I_a` of the rig.
pub const DEFAULT_AMBIENT: f32 = 0.05;

/// The key light's direction of travel in the camera's frame (the camera looks along -Z):
/// from above, from the left and from behind the eye.
pub const KEY_DIRECTION_IN_VIEW: Vec3 = Vec3::new(1.0, -1.0, -1.0);

/// Marks the entities of the rig, so a caller can find or remove them.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DefaultLight;

/// Adds the rig: the key light (shadows on) as a child of the first camera (lowest `order`,
/// as the CLI renders), or in world space along [`KEY_DIRECTION_IN_VIEW`] if there is no
/// camera, and `I_a =` [`DEFAULT_AMBIENT`].
pub fn spawn_default_lights(world: &mut World) {
    let camera = world
        .query::<(Entity, &Camera)>()
        .iter(world)
        .min_by_key(|(e, c)| (c.order, *e))
        .map(|(e, _)| e);
    let up = Vec3::Y;
    let key = (
        Transform::looking_at(Vec3::ZERO, KEY_DIRECTION_IN_VIEW, up),
        DirectionalLight {
            irradiance: Vec3::splat(KEY_IRRADIANCE),
            shadows: true,
        },
        DefaultLight,
    );
    let light = world.spawn(key).id();
    if let Some(camera) = camera {
        world.entity_mut(light).insert(ChildOf(camera));
    }
    world.insert_resource(Ambient(Vec3::splat(DEFAULT_AMBIENT)));
}
