//! Scenes of known shape for measuring the BSP pipeline against polygon count (issue 5): random
//! soups of intersecting triangles (many splits) and UV spheres (convex, few), lit and viewed
//! the same way, shared by `examples/bsp_build.rs` and `benches/bsp.rs`.

use bevy_ecs::prelude::*;
use foley_engine::features::scene_features;
use foley_engine::io::primitives::uv_sphere;
use foley_engine::recipe::Recipe;
use foley_engine::scene::{
    Camera, DirectionalLight, Material, Mesh, MeshData, Projection, RenderSettings, Transform,
};
use glam::{Vec2, Vec3};

use crate::{PipelineName, build_recipe, prepare_world};

/// xorshift64*: a fixed-seed stream in [0, 1).
pub fn stream(seed: u64) -> impl FnMut() -> f32 {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        ((s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// `n` random triangles in [-1, 1]^3 whose size shrinks as n^(-1/3), so each overlaps about as
/// many others at every n; flat normals, one mesh.
#[must_use]
pub fn soup(n: usize, seed: u64) -> MeshData {
    let mut r = stream(seed);
    let size = 0.6 * (100.0 / n as f32).cbrt();
    let mut m = MeshData {
        positions: Vec::with_capacity(3 * n),
        normals: Vec::with_capacity(3 * n),
        uvs: Vec::with_capacity(3 * n),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: Vec::with_capacity(3 * n),
    };
    for _ in 0..n {
        let mut v = || Vec3::new(r(), r(), r()) * 2.0 - Vec3::ONE;
        let c = v();
        let t = [c + size * v(), c + size * v(), c + size * v()];
        let normal = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or(Vec3::Z);
        let base = m.positions.len() as u32;
        m.positions.extend_from_slice(&t);
        m.normals.extend([normal; 3]);
        m.uvs.extend([Vec2::ZERO, Vec2::X, Vec2::Y]);
        m.indices.extend([base, base + 1, base + 2]);
    }
    m
}

/// A unit UV sphere of about `n` triangles (`stacks x 2 stacks x 2`).
#[must_use]
pub fn sphere(n: usize) -> MeshData {
    let stacks = ((n as f32 / 4.0).sqrt().round() as u32).max(2);
    uv_sphere(1.0, stacks, 2 * stacks)
}

/// A world holding `mesh` (double-sided, specular), one directional light and a perspective
/// camera of `size` x `size` pixels at about 3.5 m looking at the origin.
#[must_use]
pub fn world_with(mesh: MeshData, size: u32) -> World {
    let mut world = World::new();
    world.spawn((
        Transform::default(),
        Mesh::new(mesh),
        Material {
            od: Vec3::new(0.8, 0.6, 0.4),
            ks: 0.3,
            n: 20.0,
            double_sided: true,
            ..Material::default()
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.5, 1.0, 2.0), Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(3.0),
            shadows: false,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.3, 0.4, 3.5), Vec3::ZERO, Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 0.8,
                znear: 0.05,
                zfar: Some(100.0),
            },
            width: size,
            height: size,
            order: 0,
        },
    ));
    world.insert_resource(RenderSettings::default());
    world
}

/// [`world_with`] `mesh`, and `pipeline`'s recipe for it, run once (for `bsp-phong`, the run
/// that builds the tree): every later run is a frame of a still scene.
#[must_use]
pub fn first_frame(mesh: MeshData, size: u32, pipeline: PipelineName) -> (World, Recipe) {
    let mut world = world_with(mesh, size);
    let features = scene_features(&mut world);
    let mut recipe = build_recipe(pipeline, &features).expect("a recipe for a plain mesh");
    prepare_world(&mut world);
    recipe.run(&mut world);
    (world, recipe)
}
