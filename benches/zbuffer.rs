//! End-to-end benchmarks of the z-buffer pipelines (FvDFH 16.13), one frame the way a game
//! runs it: the world and the recipe are built once, outside the timed loop, and each iteration
//! is one `recipe.run(&mut world)`.
//!
//! Every case is timed in two variants:
//!
//! - `static`: nothing moves between frames, so the modeling transform finds the cached
//!   `WorldBatch` fresh and skips its rebuild (traverse, the per-view stages, rasterize and
//!   display still run every frame);
//! - `moving`: one mesh's `Transform` is rotated by a tiny angle every frame (alternating
//!   between `+1e-4` rad and its rest pose), so its `GlobalTransform` changes and the modeling
//!   transform rebuilds the whole `WorldBatch` each frame. (Only marking the `Transform`
//!   changed would not do: `propagate_transforms` writes the `GlobalTransform` with
//!   `set_if_neq`, so an unchanged value leaves the batch cached.)
//!
//! Cases: every z-buffer pipeline on the built-in Cornell box at 512x512 and on a 998,284
//! triangle UV sphere at 1920x1080, and the comparisons against Mesa llvmpipe on a 2-core
//! machine at 1024x1024 (sphere Gouraud 130 ms, Cornell Gouraud 3.4 ms, Cornell Phong 8.6 ms).
//! Each case's answer is checked before it is timed: the triangle count, that the modeling
//! transform was cached or rebuilt as the variant says, and that the image is lit (for the
//! sphere, the radiance at its centre against the closed form).
//!
//! Run with `cargo bench --bench zbuffer`; `cargo run --release --example sphere_bench` prints
//! the per-stage split of the same cases.

use std::f32::consts::{FRAC_1_PI, PI};
use std::time::Duration;

use bevy_ecs::prelude::*;
use criterion::{Criterion, SamplingMode, Throughput};
use foley_engine::features::scene_features;
use foley_engine::io::load_scene;
use foley_engine::io::primitives::uv_sphere;
use foley_engine::recipe::Recipe;
use foley_engine::report::RenderCounts;
use foley_engine::scene::{
    Ambient, Camera, DirectionalLight, Framebuffer, Material, Mesh, Overflow, Projection,
    RenderSettings, Transform, View,
};
use foley_pipelines::{PipelineName, build_recipe, prepare_world};
use glam::{Quat, Vec3};

/// The z-buffer pipelines.
const ZBUFFER: [PipelineName; 3] = [
    PipelineName::ZBufferFlat,
    PipelineName::ZBufferGouraud,
    PipelineName::ZBufferPhong,
];

/// The sphere's tessellation: `2 * 708 * 706 - 2 * 706` triangles.
const SPHERE_STACKS: u32 = 708;
const SPHERE_SLICES: u32 = 706;
const SPHERE_TRIANGLES: u64 = 998_284;
/// The sphere's camera distance on +Z, metres, and vertical field of view, degrees.
const SPHERE_EYE_Z: f32 = 3.0;
const SPHERE_YFOV_DEG: f32 = 45.0;
/// The sphere's light: direction towards the light (unnormalised), irradiance W/m^2.
const SPHERE_TO_LIGHT: Vec3 = Vec3::new(1.0, 1.0, 2.0);
const SPHERE_IRRADIANCE: f32 = 3.0;
/// The sphere's material and the scene's ambient I_a.
const SPHERE_OD: f32 = 0.8;
const SPHERE_KS: f32 = 0.3;
const SPHERE_N: f32 = 32.0;
const SPHERE_AMBIENT: f32 = 0.05;

/// The rotation of the `moving` variant, radians.
const NUDGE: f32 = 1e-4;

/// Which scene a case renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SceneKind {
    /// The built-in Cornell box with its own camera.
    CornellBox,
    /// The UV sphere lit by one directional light.
    Sphere,
}

/// A world and its recipe, built once, rendered once per frame.
struct Frame {
    world: World,
    recipe: Recipe,
    camera: Entity,
    /// The mesh entity the `moving` variant rotates, and its rest pose.
    moved: Entity,
    rest: Transform,
    frames: u64,
    /// Triangles in the scene.
    triangles: u64,
}

impl Frame {
    /// Loads or spawns `scene`, sizes its camera to `width` x `height`, builds and initialises
    /// `pipeline`'s recipe (nothing rendered yet).
    fn new(
        scene: SceneKind,
        sphere: &Mesh,
        pipeline: PipelineName,
        width: u32,
        height: u32,
    ) -> Self {
        let mut world = World::new();
        match scene {
            SceneKind::CornellBox => {
                load_scene(&mut world, "cornell-box").expect("the built-in Cornell box loads");
            }
            SceneKind::Sphere => spawn_sphere(&mut world, sphere),
        }
        for mut camera in world.query::<&mut Camera>().iter_mut(&mut world) {
            (camera.width, camera.height) = (width, height);
        }
        world.insert_resource(RenderSettings::default());
        let features = scene_features(&mut world);
        let mut recipe = build_recipe(pipeline, &features).expect("z-buffer pipelines exist");
        prepare_world(&mut world);
        recipe
            .schedule
            .initialize(&mut world)
            .expect("the schedule builds without ambiguities");

        // Neither scene is depth-cued: the plain rasterize variant must run.
        let systems = recipe.system_names();
        assert!(
            systems.iter().any(|s| s.starts_with("rasterize_"))
                && !systems.iter().any(|s| s.ends_with("_depth_cued")),
            "{scene:?} {pipeline}: systems {systems:?}"
        );

        // Rotate the first non-emissive mesh (the sphere, or a Cornell box wall or block).
        let (moved, rest) = world
            .query::<(Entity, &Transform, &Material, &Mesh)>()
            .iter(&world)
            .filter(|(.., m, _)| !m.is_emissive())
            .map(|(e, t, ..)| (e, *t))
            .min_by_key(|(e, _)| *e)
            .expect("the scene has a non-emissive mesh");
        let triangles = world
            .query::<&Mesh>()
            .iter(&world)
            .map(|m| m.0.triangle_count() as u64)
            .sum();
        let camera = world
            .query_filtered::<Entity, With<Camera>>()
            .iter(&world)
            .next()
            .expect("the scene has a camera");
        Self {
            world,
            recipe,
            camera,
            moved,
            rest,
            frames: 0,
            triangles,
        }
    }

    /// One frame with nothing moved.
    fn render_static(&mut self) {
        self.recipe.run(&mut self.world);
    }

    /// One frame after rotating the moved mesh (alternately nudged and at rest).
    fn render_moving(&mut self) {
        self.frames += 1;
        let angle = if self.frames % 2 == 1 { NUDGE } else { 0.0 };
        let mut transform = self
            .world
            .get_mut::<Transform>(self.moved)
            .expect("the moved mesh has a Transform");
        transform.rotation = self.rest.rotation * Quat::from_rotation_y(angle);
        self.recipe.run(&mut self.world);
    }

    fn framebuffer(&self) -> &Framebuffer {
        self.world
            .get::<Framebuffer>(self.camera)
            .expect("a rendered camera has a framebuffer")
    }

    fn counts(&self) -> &RenderCounts {
        self.world.resource::<RenderCounts>()
    }

    /// Asserts the last frame's answer: all triangles went in, the world batch was rebuilt
    /// exactly when `rebuilt`, and the image is lit (and for the sphere, right at its centre).
    fn check(&self, scene: SceneKind, pipeline: PipelineName, rebuilt: bool) {
        let counts = self.counts();
        let what = format!("{scene:?} {pipeline}");
        if scene == SceneKind::Sphere {
            assert_eq!(self.triangles, SPHERE_TRIANGLES, "{what}: sphere triangles");
        }
        assert_eq!(
            counts.get("triangles_in"),
            self.triangles,
            "{what}: triangles in"
        );
        assert!(counts.get("triangles_drawn") > 0, "{what}: nothing drawn");
        assert_eq!(
            counts.get("world_batch_rebuilt"),
            rebuilt as u64,
            "{what}: world batch rebuilt"
        );

        let view = self.world.resource::<View>();
        let fb = self.framebuffer();
        assert_eq!(
            (fb.width, fb.height),
            (view.width, view.height),
            "{what}: size"
        );
        let lit = fb.color.iter().filter(|c| c.max_element() > 1e-3).count() as f64
            / fb.color.len() as f64;
        let min_lit = match scene {
            SceneKind::CornellBox => 0.5,
            SceneKind::Sphere => 0.15,
        };
        assert!(
            lit > min_lit,
            "{what}: only {:.1}% of pixels lit",
            100.0 * lit
        );
        assert!(
            fb.color.iter().all(|c| c.is_finite()),
            "{what}: non-finite radiance"
        );

        if scene == SceneKind::Sphere {
            let centre = fb.pixel(fb.width / 2, fb.height / 2);
            let expected = sphere_centre_radiance();
            assert!(
                (centre - Vec3::splat(expected)).abs().max_element() < 0.01,
                "{what}: centre radiance {centre}, expected {expected}"
            );
            assert_eq!(fb.pixel(0, 0), Vec3::ZERO, "{what}: background is black");
        }
    }
}

/// The closed-form radiance at the sphere's centre pixel, facing the eye (N = V = +Z):
/// `I_a k_a O_d + E k_d O_d N.L + E k_s (R.V)^n`.
fn sphere_centre_radiance() -> f32 {
    let l = SPHERE_TO_LIGHT.normalize();
    let n_dot_l = l.z;
    let r_dot_v = 2.0 * n_dot_l * n_dot_l - l.z;
    SPHERE_AMBIENT * SPHERE_OD
        + SPHERE_IRRADIANCE
            * (FRAC_1_PI * SPHERE_OD * n_dot_l + SPHERE_KS * r_dot_v.max(0.0).powf(SPHERE_N))
}

/// Spawns the sphere scene: the sphere at the origin, one directional light, a perspective
/// camera on +Z looking at the origin.
fn spawn_sphere(world: &mut World, sphere: &Mesh) {
    world.spawn((
        Transform::IDENTITY,
        sphere.clone(),
        Material {
            name: "sphere".into(),
            od: Vec3::splat(SPHERE_OD),
            ks: SPHERE_KS,
            n: SPHERE_N,
            ..Material::default()
        },
    ));
    // A directional light shines along its local -Z.
    let to_light = SPHERE_TO_LIGHT.normalize();
    world.spawn((
        Transform::looking_at(to_light, Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(SPHERE_IRRADIANCE),
            shadows: false,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 0.0, SPHERE_EYE_Z), Vec3::ZERO, Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: SPHERE_YFOV_DEG * PI / 180.0,
                znear: 0.1,
                zfar: Some(100.0),
            },
            width: 1,
            height: 1,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(SPHERE_AMBIENT)));
    world.insert_resource(Overflow::default());
}

/// Benchmarks `pipeline` on `scene` at `width` x `height`, static and moving, under
/// `{prefix}{pipeline}/static|moving` in `group`'s name space.
#[allow(clippy::too_many_arguments)]
fn bench_case(
    c: &mut Criterion,
    group: &str,
    prefix: &str,
    scene: SceneKind,
    sphere: &Mesh,
    pipeline: PipelineName,
    width: u32,
    height: u32,
) {
    let mut frame = Frame::new(scene, sphere, pipeline, width, height);
    // The first frame builds the batch; then check both variants before timing them.
    frame.render_static();
    frame.check(scene, pipeline, true);
    frame.render_static();
    frame.check(scene, pipeline, false);
    frame.render_moving();
    frame.check(scene, pipeline, true);
    frame.render_moving();
    frame.check(scene, pipeline, true);

    let mut g = c.benchmark_group(group);
    if scene == SceneKind::Sphere {
        // Frames of 0.1 s and more: the same iteration count per sample, not 1..=n ramps.
        g.sampling_mode(SamplingMode::Flat);
        g.throughput(Throughput::Elements(frame.triangles));
    } else {
        g.throughput(Throughput::Elements(u64::from(width) * u64::from(height)));
    }
    g.bench_function(format!("{prefix}{pipeline}/static"), |b| {
        b.iter(|| frame.render_static())
    });
    g.bench_function(format!("{prefix}{pipeline}/moving"), |b| {
        b.iter(|| frame.render_moving())
    });
    g.finish();
}

fn main() {
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let sphere = Mesh::new(uv_sphere(1.0, SPHERE_STACKS, SPHERE_SLICES));

    // Throughput: pixels/s for the Cornell box, triangles/s for the sphere.
    for pipeline in ZBUFFER {
        bench_case(
            &mut c,
            "cornell-box-512x512",
            "",
            SceneKind::CornellBox,
            &sphere,
            pipeline,
            512,
            512,
        );
    }
    for pipeline in ZBUFFER {
        bench_case(
            &mut c,
            "sphere-1M-1920x1080",
            "",
            SceneKind::Sphere,
            &sphere,
            pipeline,
            1920,
            1080,
        );
    }
    // Against Mesa llvmpipe on 2 cores: sphere Gouraud 130 ms, Cornell Gouraud 3.4 ms, Cornell
    // Phong 8.6 ms.
    let llvmpipe = "vs-llvmpipe-1024x1024";
    bench_case(
        &mut c,
        llvmpipe,
        "sphere-1M/",
        SceneKind::Sphere,
        &sphere,
        PipelineName::ZBufferGouraud,
        1024,
        1024,
    );
    for pipeline in [PipelineName::ZBufferGouraud, PipelineName::ZBufferPhong] {
        bench_case(
            &mut c,
            llvmpipe,
            "cornell-box/",
            SceneKind::CornellBox,
            &sphere,
            pipeline,
            1024,
            1024,
        );
    }

    c.final_summary();
}
