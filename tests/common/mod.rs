//! Scene-building and image helpers shared by the integration tests.

#![allow(dead_code)]

pub mod data_uri;
pub mod furnace;
pub mod polygons;
pub mod quad_gltf;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use bevy_ecs::prelude::*;
use foley::engine::glam::{Quat, Vec3};
use foley::engine::io::LoadedScene;
use foley::engine::scene::{
    Ambient, Camera, Framebuffer, Material, Mesh, MeshData, Projection, Transform,
};
use foley::pipelines::{PipelineName, build_recipe, prepare_world};
use foley::{RenderOptions, RenderOutput, render_world};

/// The pipelines that are built (the z-buffer ones).
pub const ZBUFFER: [PipelineName; 3] = [
    PipelineName::ZBufferFlat,
    PipelineName::ZBufferGouraud,
    PipelineName::ZBufferPhong,
];

/// `world`'s radiosity recipe set up as a render sets it up (features, resources, settings,
/// the schedule initialised), for tests that run its frames one by one.
pub fn radiosity_recipe(world: &mut World) -> foley::engine::recipe::Recipe {
    let features = foley::render::features_of(world);
    let mut recipe = build_recipe(PipelineName::Radiosity, &features).expect("recipe");
    prepare_world(world);
    foley::pipelines::configure(PipelineName::Radiosity, world).expect("settings");
    recipe.schedule.initialize(world).expect("no ambiguities");
    recipe
}

/// Renders a hand-built `world` with `pipeline` at the camera's own size, 1 spp.
pub fn render(world: World, pipeline: PipelineName) -> RenderOutput {
    render_with(world, &RenderOptions::new("test", pipeline))
}

/// Renders a hand-built `world` with `opts`.
pub fn render_with(world: World, opts: &RenderOptions) -> RenderOutput {
    let loaded = LoadedScene {
        name: opts.scene.clone(),
        warnings: Vec::new(),
    };
    render_world(world, &loaded, opts).unwrap_or_else(|e| panic!("{}: {e}", opts.pipeline))
}

/// A copy of the framebuffer's linear colours and size.
pub fn image(out: &RenderOutput) -> Framebuffer {
    out.framebuffer().clone()
}

/// An orthographic camera at `eye` looking at `target`, half-extent `half` metres vertically,
/// `w` x `h` pixels.
pub fn ortho_camera(
    world: &mut World,
    eye: Vec3,
    target: Vec3,
    up: Vec3,
    half: f32,
    w: u32,
    h: u32,
) -> Entity {
    world
        .spawn((
            Transform::looking_at(eye, target, up),
            Camera {
                projection: Projection::Orthographic {
                    xmag: half * w as f32 / h as f32,
                    ymag: half,
                    znear: 0.01,
                    zfar: 100.0,
                },
                width: w,
                height: h,
                order: 0,
            },
        ))
        .id()
}

/// A perspective camera at `eye` looking at `target`, `w` x `h` pixels.
#[allow(clippy::too_many_arguments)]
pub fn perspective_camera(
    world: &mut World,
    eye: Vec3,
    target: Vec3,
    up: Vec3,
    yfov: f32,
    znear: f32,
    w: u32,
    h: u32,
) -> Entity {
    world
        .spawn((
            Transform::looking_at(eye, target, up),
            Camera {
                projection: Projection::Perspective {
                    yfov,
                    znear,
                    zfar: Some(1000.0),
                },
                width: w,
                height: h,
                order: 0,
            },
        ))
        .id()
}

/// Spawns `data` with `transform` and `material`.
pub fn spawn_mesh(
    world: &mut World,
    data: MeshData,
    transform: Transform,
    material: Material,
) -> Entity {
    world.spawn((transform, Mesh::new(data), material)).id()
}

/// A world with the ambient `I_a` set (and nothing else).
pub fn world_with_ambient(ambient: Vec3) -> World {
    let mut world = World::new();
    world.insert_resource(Ambient(ambient));
    world
}

/// A single quad of side `side` in the plane z = 0, centred on the origin, two triangles
/// (0,1,2), (0,2,3). `facing_z = true`: counter-clockwise seen from +Z with normals +Z;
/// otherwise the same triangles with the winding reversed and normals -Z (the mirror setup).
pub fn quad_z(side: f32, facing_z: bool) -> MeshData {
    let h = 0.5 * side;
    let positions = vec![
        Vec3::new(-h, -h, 0.0),
        Vec3::new(h, -h, 0.0),
        Vec3::new(h, h, 0.0),
        Vec3::new(-h, h, 0.0),
    ];
    let (normal, indices) = if facing_z {
        (Vec3::Z, vec![0, 1, 2, 0, 2, 3])
    } else {
        (Vec3::NEG_Z, vec![0, 2, 1, 0, 3, 2])
    };
    MeshData {
        positions,
        normals: vec![normal; 4],
        uvs: Vec::new(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices,
    }
}

/// Rotation taking +Y to `normal` (for the +Y-facing grid plane).
pub fn y_to(normal: Vec3) -> Quat {
    Quat::from_rotation_arc(Vec3::Y, normal.normalize())
}

/// Asserts every linear colour and every displayed colour is finite, and linear ones >= 0.
pub fn assert_finite_non_negative(fb: &Framebuffer, what: &str) {
    for (i, c) in fb.color.iter().enumerate() {
        assert!(
            c.is_finite() && c.min_element() >= 0.0,
            "{what}: pixel ({}, {}) is {c}",
            i as u32 % fb.width,
            i as u32 / fb.width
        );
    }
    for (i, c) in fb.display.iter().enumerate() {
        assert!(
            c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= 1.0,
            "{what}: display pixel {i} is {c}"
        );
    }
}

/// Relative difference of two colours (max over channels), with `floor` guarding tiny values.
pub fn rel_diff(a: Vec3, b: Vec3, floor: f32) -> f32 {
    ((a - b).abs() / b.abs().max(Vec3::splat(floor))).max_element()
}

/// Wraps every root entity of `world` (those with a `Transform` and no parent) under a new
/// parent with `transform`; returns the parent.
pub fn wrap_roots(world: &mut World, transform: Transform) -> Entity {
    let roots: Vec<Entity> = world
        .query_filtered::<Entity, (With<Transform>, Without<ChildOf>)>()
        .iter(world)
        .collect();
    let parent = world.spawn(transform).id();
    for root in roots {
        world.entity_mut(root).insert(ChildOf(parent));
    }
    parent
}

/// The `foley` binary.
pub fn foley() -> Command {
    Command::new(env!("CARGO_BIN_EXE_foley"))
}

/// Runs `foley` with `args`.
pub fn run(args: &[&str]) -> Output {
    foley().args(args).output().expect("the foley binary runs")
}

/// `path` as a `&str` (temp paths are UTF-8 here).
pub fn s(path: &Path) -> &str {
    path.to_str().expect("UTF-8 path")
}

/// `dir/name`.
pub fn at(dir: &Path, name: &str) -> PathBuf {
    dir.join(name)
}

/// The built-in `scene` at `size` x `size` pixels with the schedule of `pipeline` built and
/// initialised, for tests that run frames by hand (change detection, reuse).
pub fn scheduled_builtin(
    scene: &str,
    pipeline: PipelineName,
    size: u32,
) -> (World, foley::engine::recipe::Recipe) {
    let mut world = World::new();
    foley::engine::io::load_scene(&mut world, scene).expect("built-in scene");
    for mut camera in world.query::<&mut Camera>().iter_mut(&mut world) {
        camera.width = size;
        camera.height = size;
    }
    world.insert_resource(foley::engine::scene::RenderSettings::default());
    let features = foley::render::features_of(&mut world);
    let mut recipe = foley::pipelines::build_recipe(pipeline, &features).expect("a recipe");
    foley::pipelines::prepare_world(&mut world);
    recipe
        .schedule
        .initialize(&mut world)
        .expect("no ambiguities");
    (world, recipe)
}

/// The built-in Cornell box, its camera moved to `camera_z` if given, every root wrapped under
/// a parent with `wrap` if given.
pub fn cornell_world(wrap: Option<Transform>, camera_z: Option<f32>) -> World {
    let mut world = World::new();
    foley::engine::io::load_scene(&mut world, "cornell-box").expect("built-in scene");
    if let Some(z) = camera_z {
        for mut t in world
            .query_filtered::<&mut Transform, With<Camera>>()
            .iter_mut(&mut world)
        {
            t.translation.z = z;
        }
    }
    if let Some(transform) = wrap {
        wrap_roots(&mut world, transform);
    }
    world
}

/// A temporary folder for the files a test writes (removed when dropped).
pub struct Scratch(pub tempfile::TempDir);

impl Scratch {
    pub fn new() -> Self {
        Self(tempfile::tempdir().expect("temp dir"))
    }

    /// Writes `bytes` as `name` in the folder; its path.
    pub fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let path = self.0.path().join(name);
        std::fs::write(&path, bytes).expect("write");
        path
    }

    /// Writes `gltf` as `scene.gltf`; its path.
    pub fn scene(&self, gltf: &serde_json::Value) -> PathBuf {
        self.write("scene.gltf", gltf.to_string().as_bytes())
    }
}
