//! Worlds of flat polygons for the radiosity tests: fans, boxes' faces, plain materials.

use bevy_ecs::prelude::*;
use foley::engine::glam::Vec3;
use foley::engine::scene::{Material, MeshData, Transform};

use super::{ortho_camera, spawn_mesh};

/// A convex polygon as a triangle fan, counter-clockwise about its front.
pub fn polygon(corners: &[Vec3]) -> MeshData {
    let n = (corners[1] - corners[0])
        .cross(corners[2] - corners[0])
        .normalize();
    MeshData {
        positions: corners.to_vec(),
        normals: vec![n; corners.len()],
        uvs: Vec::new(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: (1..corners.len() as u32 - 1)
            .flat_map(|k| [0, k, k + 1])
            .collect(),
    }
}

/// The six faces of the box `[lo, hi]`, counter-clockwise seen from inside.
pub fn box_faces(lo: Vec3, hi: Vec3) -> Vec<[Vec3; 4]> {
    let c = |x: bool, y: bool, z: bool| {
        Vec3::new(
            if x { hi.x } else { lo.x },
            if y { hi.y } else { lo.y },
            if z { hi.z } else { lo.z },
        )
    };
    let centre = 0.5 * (lo + hi);
    let mut faces = vec![
        [
            c(false, false, false),
            c(true, false, false),
            c(true, true, false),
            c(false, true, false),
        ],
        [
            c(false, false, true),
            c(true, false, true),
            c(true, true, true),
            c(false, true, true),
        ],
        [
            c(false, false, false),
            c(false, true, false),
            c(false, true, true),
            c(false, false, true),
        ],
        [
            c(true, false, false),
            c(true, true, false),
            c(true, true, true),
            c(true, false, true),
        ],
        [
            c(false, false, false),
            c(true, false, false),
            c(true, false, true),
            c(false, false, true),
        ],
        [
            c(false, true, false),
            c(true, true, false),
            c(true, true, true),
            c(false, true, true),
        ],
    ];
    for f in &mut faces {
        let n = (f[1] - f[0]).cross(f[2] - f[0]);
        let mid = 0.25 * (f[0] + f[1] + f[2] + f[3]);
        if n.dot(centre - mid) < 0.0 {
            f.reverse();
        }
    }
    faces
}

/// A Lambertian material of reflectance `rho` emitting `emission` (named by both).
pub fn material(rho: f32, emission: f32) -> Material {
    Material {
        name: format!("rho {rho} L_e {emission}"),
        emission: Vec3::splat(emission),
        ..Material::lambertian(Vec3::splat(rho))
    }
}

/// A world with the given polygons (one entity each) and a 16^2 orthographic camera.
pub fn world_of(polygons: &[(Vec<Vec3>, Material)]) -> World {
    let mut world = World::new();
    for (corners, m) in polygons {
        spawn_mesh(
            &mut world,
            polygon(corners),
            Transform::default(),
            m.clone(),
        );
    }
    ortho_camera(
        &mut world,
        Vec3::new(0.5, 0.5, 5.0),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::Y,
        1.0,
        16,
        16,
    );
    world
}
