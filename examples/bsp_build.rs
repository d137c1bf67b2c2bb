//! BSP list priority against polygon count: for random soups (intersecting triangles) and UV
//! spheres from 10^2 to 10^5 triangles, the first pass's build time, splits, depth and nodes,
//! then the median per-view frame time of `bsp-phong` (second pass only: the tree is kept)
//! against `zbuffer-phong` on the same scene, as a Markdown table.
//!
//! ```text
//! cargo run --release --example bsp_build [-- --frames N --size PIXELS]
//! ```

use std::time::Instant;

use bevy_ecs::prelude::*;
use foley_engine::features::scene_features;
use foley_engine::io::primitives::uv_sphere;
use foley_engine::report::RenderCounts;
use foley_engine::scene::{
    Camera, DirectionalLight, Material, Mesh, MeshData, Projection, RenderSettings, Transform,
};
use foley_pipelines::{PipelineName, build_recipe, prepare_world};
use glam::{Vec2, Vec3};

/// xorshift64*: a fixed-seed stream in [0, 1).
fn stream(seed: u64) -> impl FnMut() -> f32 {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        ((s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// `n` random triangles in [-1, 1]^3 whose size shrinks as n^(-1/3) (similar overlap at every n).
fn soup(n: usize, seed: u64) -> MeshData {
    let mut r = stream(seed);
    let size = 0.6 * (100.0 / n as f32).cbrt();
    let mut m = MeshData {
        positions: Vec::new(),
        normals: Vec::new(),
        uvs: Vec::new(),
        indices: Vec::new(),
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

/// A sphere of about `n` triangles (stacks x 2 stacks x 2 triangles).
fn sphere(n: usize) -> MeshData {
    let stacks = ((n as f32 / 4.0).sqrt().round() as u32).max(2);
    uv_sphere(1.0, stacks, 2 * stacks)
}

fn world_with(mesh: MeshData, size: u32) -> World {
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

/// Runs `pipeline` once (first pass), then `frames` times with nothing moved; returns the
/// counts of the first run and the median frame time, milliseconds.
fn frames(mesh: MeshData, size: u32, pipeline: PipelineName, frames: usize) -> (RenderCounts, f64) {
    let mut world = world_with(mesh, size);
    let features = scene_features(&mut world);
    let mut recipe = build_recipe(pipeline, &features).expect("a recipe");
    prepare_world(&mut world);
    recipe.run(&mut world);
    let first = world.resource::<RenderCounts>().clone();
    let mut times: Vec<f64> = (0..frames)
        .map(|_| {
            let t = Instant::now();
            recipe.run(&mut world);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    assert_eq!(
        world.resource::<RenderCounts>().get("bsp_rebuilt"),
        0,
        "a still scene rebuilt the tree"
    );
    times.sort_by(f64::total_cmp);
    (first, times[times.len() / 2])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: usize| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| v.parse().expect("a number"))
    };
    let n_frames = arg("--frames", 9);
    let size = arg("--size", 512) as u32;
    println!(
        "| scene | triangles | build ms | splits | depth | nodes | fragments | bsp frame ms | zbuffer frame ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .cloned()
        .unwrap_or_default();
    for kind in ["soup", "sphere"] {
        for n in [100, 1_000, 10_000, 100_000] {
            if !format!("{kind} {n} ").contains(&only) {
                continue;
            }
            let mesh = || {
                if kind == "soup" {
                    soup(n, 7)
                } else {
                    sphere(n)
                }
            };
            let triangles = mesh().indices.len() / 3;
            let (c, bsp) = frames(mesh(), size, PipelineName::BspPhong, n_frames);
            assert_eq!(c.get("bsp_rebuilt"), 1);
            let (_, zb) = frames(mesh(), size, PipelineName::ZBufferPhong, n_frames);
            println!(
                "| {kind} | {triangles} | {:.2} | {} | {} | {} | {} | {bsp:.2} | {zb:.2} |",
                c.get("bsp_build_microseconds") as f64 / 1e3,
                c.get("bsp_splits"),
                c.get("bsp_depth"),
                c.get("bsp_nodes"),
                c.get("bsp_polygons"),
            );
        }
    }
}
