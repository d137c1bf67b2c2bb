//! The `displaced-sphere` built-in: one egg-crate height map on two spheres, bump-mapped on the
//! left (Blinn 1978: only the shading normal tilts) and displaced on the right (the surface
//! moves), over a floor, under a shadowing point light. The chapter's point about bump mapping
//! shows side by side: the bumped sphere's silhouette and shadow stay round, the displaced
//! sphere's are bumpy.

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::builtin::{BUMP_SPHERE_TESSELLATION, bump_sphere_height_map};
use super::primitives::{grid_plane, uv_sphere};
use crate::displacement::Displacement;
use crate::scene::{
    Ambient, Attenuation, Camera, DepthCue, Material, Mesh, Overflow, PointLight, Projection,
    Transform,
};
use crate::texture::{BumpMap, SurfaceTextures, TextureMap};

/// Metres per unit texel value on both spheres: bumps 12 cm high on 1 m spheres, enough to see
/// on the displaced silhouette at the default 400 x 300.
pub const DISPLACED_SPHERE_SCALE: f32 = 0.12;

/// Midpoint subdivisions of the displaced sphere (16x its triangles: 8 vertices per bump around
/// the equator).
pub const DISPLACED_SPHERE_SUBDIVIDE: u32 = 2;

/// Spawns the scene (see the module docs).
pub fn spawn_displaced_sphere(world: &mut World) {
    let (stacks, slices) = BUMP_SPHERE_TESSELLATION;
    let map = TextureMap::new(Arc::new(bump_sphere_height_map()));
    let clay = Material {
        ks: 0.3,
        n: 30.0,
        ..Material::lambertian(Vec3::new(0.85, 0.5, 0.3))
    };
    world.spawn((
        Transform::from_translation(Vec3::new(-1.25, 1.0, 0.0)),
        Mesh::new(uv_sphere(1.0, stacks, slices)),
        Material {
            name: "bumped".to_owned(),
            textures: SurfaceTextures {
                bump: Some(BumpMap {
                    map: map.clone(),
                    scale: DISPLACED_SPHERE_SCALE,
                }),
                ..SurfaceTextures::default()
            },
            ..clay.clone()
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(1.25, 1.0, 0.0)),
        Mesh::new(uv_sphere(1.0, stacks, slices)),
        Material {
            name: "displaced".to_owned(),
            ..clay
        },
        Displacement {
            map,
            scale: DISPLACED_SPHERE_SCALE,
            subdivide: DISPLACED_SPHERE_SUBDIVIDE,
        },
    ));
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(8.0, 6.0, 1, 1)),
        Material {
            name: "floor".to_owned(),
            ..Material::lambertian(Vec3::splat(0.7))
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(-2.0, 5.0, 3.5)),
        PointLight {
            intensity: Vec3::splat(120.0),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 2.0, 6.0), Vec3::new(0.0, 0.8, 0.0), Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 35f32.to_radians(),
                znear: 0.05,
                zfar: Some(100.0),
            },
            width: 400,
            height: 300,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.05)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}
