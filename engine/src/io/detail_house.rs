//! The built-in `detail-house`: the seed's house for detail polygons (FvDFH 16.3.1). Walls
//! and a gabled roof on a lawn; the front wall carries a door and two windows as detail
//! polygons lying exactly in its plane, and each window a glass pane as a detail of the
//! window frame (a chain of two). Lit by a low sun from the front left and a little ambient.

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::scene::{
    Ambient, Camera, DepthCue, DetailOf, DirectionalLight, Material, Mesh, MeshData, Overflow,
    Projection, Transform,
};

/// Front wall: `x` in `[-HALF_WIDTH, HALF_WIDTH]`, `y` in `[0, EAVES]`, at `z = 0`, facing +z.
pub const HALF_WIDTH: f32 = 2.0;
/// Wall height, metres.
pub const EAVES: f32 = 2.5;
/// House depth (the back wall at `z = -DEPTH`).
pub const DEPTH: f32 = 4.0;
/// Ridge height.
pub const RIDGE: f32 = 3.8;
/// The door: `[x0, y0, x1, y1]` on the front wall.
pub const DOOR: [f32; 4] = [-0.45, 0.0, 0.45, 1.95];
/// The windows' frames on the front wall.
pub const WINDOWS: [[f32; 4]; 2] = [[-1.65, 0.95, -0.85, 1.85], [0.85, 0.95, 1.65, 1.85]];
/// Frame width around each pane.
pub const FRAME: f32 = 0.07;

/// A planar polygon `corners` (counter-clockwise from the front, convex) as a fan.
#[must_use]
pub fn polygon(corners: &[Vec3]) -> MeshData {
    let n = (corners[1] - corners[0])
        .cross(corners[2] - corners[0])
        .normalize_or_zero();
    let indices = (1..corners.len() as u32 - 1)
        .flat_map(|k| [0, k, k + 1])
        .collect();
    MeshData {
        positions: corners.to_vec(),
        normals: vec![n; corners.len()],
        indices,
        ..MeshData::default()
    }
}

/// A rectangle `[x0, y0, x1, y1]` in the plane `z`, facing +z.
#[must_use]
pub fn front_rectangle([x0, y0, x1, y1]: [f32; 4], z: f32) -> MeshData {
    polygon(&[
        Vec3::new(x0, y0, z),
        Vec3::new(x1, y0, z),
        Vec3::new(x1, y1, z),
        Vec3::new(x0, y1, z),
    ])
}

fn matte(name: &str, od: Vec3) -> Material {
    Material {
        name: name.to_owned(),
        ..Material::lambertian(od)
    }
}

/// Spawns the house, its sun and its camera.
pub fn spawn_detail_house(world: &mut World) {
    let (w, d, e, r) = (HALF_WIDTH, DEPTH, EAVES, RIDGE);
    let wall = matte("wall", Vec3::new(0.80, 0.72, 0.55));
    // The front wall with its gable, one convex pentagon.
    let front = world
        .spawn((
            Transform::IDENTITY,
            Mesh::new(polygon(&[
                Vec3::new(-w, 0.0, 0.0),
                Vec3::new(w, 0.0, 0.0),
                Vec3::new(w, e, 0.0),
                Vec3::new(0.0, r, 0.0),
                Vec3::new(-w, e, 0.0),
            ])),
            wall.clone(),
        ))
        .id();
    let back = polygon(&[
        Vec3::new(w, 0.0, -d),
        Vec3::new(-w, 0.0, -d),
        Vec3::new(-w, e, -d),
        Vec3::new(0.0, r, -d),
        Vec3::new(w, e, -d),
    ]);
    let left = polygon(&[
        Vec3::new(-w, 0.0, -d),
        Vec3::new(-w, 0.0, 0.0),
        Vec3::new(-w, e, 0.0),
        Vec3::new(-w, e, -d),
    ]);
    let right = polygon(&[
        Vec3::new(w, 0.0, 0.0),
        Vec3::new(w, 0.0, -d),
        Vec3::new(w, e, -d),
        Vec3::new(w, e, 0.0),
    ]);
    for mesh in [back, left, right] {
        world.spawn((Transform::IDENTITY, Mesh::new(mesh), wall.clone()));
    }
    // The roof overhangs by 0.25 m at the eaves and the gables.
    let (o, eave_y) = (0.25, e - 0.25 * (r - e) / w);
    let roof = matte("roof", Vec3::new(0.55, 0.16, 0.10));
    for side in [-1.0f32, 1.0] {
        let eave = side * (w + o);
        let mut corners = [
            Vec3::new(eave, eave_y, o),
            Vec3::new(0.0, r, o),
            Vec3::new(0.0, r, -d - o),
            Vec3::new(eave, eave_y, -d - o),
        ];
        if side > 0.0 {
            corners.reverse();
        }
        world.spawn((
            Transform::IDENTITY,
            Mesh::new(polygon(&corners)),
            roof.clone(),
        ));
    }
    // The lawn.
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(polygon(&[
            Vec3::new(-12.0, 0.0, 12.0),
            Vec3::new(12.0, 0.0, 12.0),
            Vec3::new(12.0, 0.0, -12.0),
            Vec3::new(-12.0, 0.0, -12.0),
        ])),
        matte("lawn", Vec3::new(0.20, 0.45, 0.15)),
    ));
    // Detail polygons exactly in the front wall's plane z = 0.
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(front_rectangle(DOOR, 0.0)),
        matte("door", Vec3::new(0.35, 0.18, 0.08)),
        DetailOf(front),
    ));
    for window in WINDOWS {
        let frame = world
            .spawn((
                Transform::IDENTITY,
                Mesh::new(front_rectangle(window, 0.0)),
                matte("window frame", Vec3::splat(0.9)),
                DetailOf(front),
            ))
            .id();
        let [x0, y0, x1, y1] = window;
        world.spawn((
            Transform::IDENTITY,
            Mesh::new(front_rectangle(
                [x0 + FRAME, y0 + FRAME, x1 - FRAME, y1 - FRAME],
                0.0,
            )),
            Material {
                name: "window pane".to_owned(),
                ks: 0.3,
                n: 60.0,
                kr: 0.0,
                ..Material::lambertian(Vec3::new(0.12, 0.2, 0.35))
            },
            DetailOf(frame),
        ));
    }
    world.spawn((
        Transform::looking_at(Vec3::new(-1.0, 1.2, 1.4), Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(2.6),
            shadows: true,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(3.6, 2.2, 8.0), Vec3::new(0.0, 1.6, -1.0), Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 40f32.to_radians(),
                znear: 0.1,
                zfar: None,
            },
            width: 320,
            height: 240,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.25)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}
