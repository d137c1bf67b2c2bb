//! The closed furnace: the six inward faces of the cube [-1, 1]^3, each emitting L_e and
//! reflecting rho, so every surface's radiance is L_e / (1 - rho); seen from inside.

use bevy_ecs::prelude::*;
use foley::engine::glam::{Quat, Vec3};
use foley::engine::io::primitives::grid_plane;
use foley::engine::scene::{Camera, Material, Mesh, Projection, Transform};

/// The furnace with walls of reflectance `rho` emitting `le`, and a `size` x `size`
/// perspective camera inside looking into a corner.
pub fn furnace(rho: f32, le: f32, size: u32) -> World {
    let mut world = World::new();
    let material = Material {
        emission: Vec3::splat(le),
        double_sided: false,
        ..Material::lambertian(Vec3::splat(rho))
    };
    // grid_plane lies in y = 0 facing +Y; rotate that normal onto each inward direction.
    for inward in [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ] {
        world.spawn((
            Transform {
                translation: -inward,
                rotation: Quat::from_rotation_arc(Vec3::Y, inward),
                scale: Vec3::ONE,
            },
            Mesh::new(grid_plane(2.0, 2.0, 1, 1)),
            material.clone(),
        ));
    }
    world.spawn((
        Transform::looking_at(
            Vec3::new(0.3, -0.2, 0.6),
            Vec3::new(-1.0, 0.4, -1.0),
            Vec3::Y,
        ),
        Camera {
            projection: Projection::Perspective {
                yfov: 1.4,
                znear: 0.01,
                zfar: None,
            },
            width: size,
            height: size,
            order: 0,
        },
    ));
    world
}
