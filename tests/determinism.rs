//! Determinism (DESIGN 3 and 6): same input, same bytes, for any thread count; the seed alone
//! decides the jitter; and a schedule run again on the same world recomputes only what
//! changed (change detection: a camera move does not rebuild the world batch).

mod common;

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::io::load_scene;
use foley::engine::recipe::Recipe;
use foley::engine::report::RenderCounts;
use foley::engine::scene::{
    Camera, DirectionalLight, Framebuffer, Material, Mesh, RenderSettings, Transform, View,
};
use foley::pipelines::{PipelineName, build_recipe, prepare_world};

const SCENES: [&str; 2] = ["cornell-box", "phong-spheres"];

/// Renders with the CLI to `dir/name` and returns the file's bytes.
fn cli_bytes(
    dir: &std::path::Path,
    name: &str,
    scene: &str,
    pipeline: PipelineName,
    spp: u32,
    seed: u64,
    threads: usize,
) -> Vec<u8> {
    let path = at(dir, name);
    let (spp, seed, threads) = (spp.to_string(), seed.to_string(), threads.to_string());
    let out = run(&[
        "render",
        scene,
        "--pipeline",
        pipeline.name(),
        "--width",
        "64",
        "--spp",
        &spp,
        "--seed",
        &seed,
        "--threads",
        &threads,
        "-o",
        s(&path),
    ]);
    assert!(
        out.status.success(),
        "{scene} {pipeline}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::read(&path).expect("the image was written")
}

fn threads_give_identical_files(pipeline: PipelineName) {
    let dir = tempfile::tempdir().expect("temp dir");
    for scene in SCENES {
        for spp in [1, 4] {
            for ext in ["png", "exr"] {
                let one = cli_bytes(dir.path(), &format!("1.{ext}"), scene, pipeline, spp, 5, 1);
                let two = cli_bytes(dir.path(), &format!("2.{ext}"), scene, pipeline, spp, 5, 2);
                assert!(
                    one.len() > 100,
                    "{scene} {pipeline}: a {}-byte {ext}",
                    one.len()
                );
                assert!(
                    one == two,
                    "{scene} {pipeline} spp {spp}: --threads 1 and 2 give different {ext} files"
                );
            }
        }
    }
}

#[test]
fn one_and_two_threads_give_identical_files_flat() {
    threads_give_identical_files(PipelineName::ZBufferFlat);
}

#[test]
fn one_and_two_threads_give_identical_files_gouraud() {
    threads_give_identical_files(PipelineName::ZBufferGouraud);
}

#[test]
fn one_and_two_threads_give_identical_files_phong() {
    threads_give_identical_files(PipelineName::ZBufferPhong);
}

#[test]
fn one_and_two_threads_give_identical_files_bsp_phong() {
    threads_give_identical_files(PipelineName::BspPhong);
}

#[test]
fn same_seed_twice_gives_identical_files_and_different_seeds_do_not() {
    let dir = tempfile::tempdir().expect("temp dir");
    for pipeline in ZBUFFER {
        for scene in SCENES {
            let a = cli_bytes(dir.path(), "a.exr", scene, pipeline, 4, 11, 2);
            let b = cli_bytes(dir.path(), "b.exr", scene, pipeline, 4, 11, 2);
            assert!(a == b, "{scene} {pipeline}: the same seed twice differs");
            let c = cli_bytes(dir.path(), "c.exr", scene, pipeline, 4, 12, 2);
            assert!(
                a != c,
                "{scene} {pipeline}: seeds 11 and 12 give the same image"
            );
            // At 1 spp the sample is the pixel centre: the seed does not matter.
            let d = cli_bytes(dir.path(), "d.exr", scene, pipeline, 1, 11, 2);
            let e = cli_bytes(dir.path(), "e.exr", scene, pipeline, 1, 12, 2);
            assert!(d == e, "{scene} {pipeline}: the seed changed a 1 spp image");
        }
    }
}

#[test]
fn in_process_thread_counts_give_identical_colour() {
    for pipeline in ZBUFFER {
        for scene in SCENES {
            let colour = |threads: usize| {
                let opts = RenderOptions {
                    width: Some(48),
                    spp: 5,
                    seed: 9,
                    threads: Some(threads),
                    ..RenderOptions::new(scene, pipeline)
                };
                let out = foley::render(&opts).expect("renders");
                assert_eq!(out.report.threads, threads);
                out.framebuffer().clone()
            };
            let one = colour(1);
            for threads in [3, 8] {
                let other = colour(threads);
                assert_eq!(
                    one.color, other.color,
                    "{scene} {pipeline}: {threads} threads"
                );
                assert_eq!(
                    one.display, other.display,
                    "{scene} {pipeline}: {threads} threads"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// One world, one schedule, run again and again

/// A loaded scene with its pipeline's schedule built and initialised, ready to run repeatedly.
struct Prepared {
    world: World,
    recipe: Recipe,
}

impl Prepared {
    fn new(scene: &str, pipeline: PipelineName) -> Self {
        let mut world = World::new();
        load_scene(&mut world, scene).expect("built-in scene");
        for mut camera in world.query::<&mut Camera>().iter_mut(&mut world) {
            let aspect = camera.aspect();
            camera.width = 48;
            camera.height = (48.0 / aspect).round() as u32;
        }
        world.insert_resource(RenderSettings {
            spp: 4,
            seed: 2,
            ..RenderSettings::default()
        });
        let features = foley::render::features_of(&mut world);
        let mut recipe = build_recipe(pipeline, &features).expect("a z-buffer recipe");
        prepare_world(&mut world);
        recipe
            .schedule
            .initialize(&mut world)
            .expect("no ambiguities");
        Self { world, recipe }
    }

    /// Runs the schedule; returns the image and whether the world batch was rebuilt.
    fn run(&mut self) -> (Framebuffer, u64) {
        self.recipe.run(&mut self.world);
        let camera = self.world.resource::<View>().camera.expect("a camera");
        let fb = self
            .world
            .get::<Framebuffer>(camera)
            .expect("a framebuffer")
            .clone();
        let rebuilt = self.world.resource::<RenderCounts>().0["world_batch_rebuilt"];
        (fb, rebuilt)
    }

    fn first<C: Component>(&mut self) -> Entity {
        self.world
            .query_filtered::<Entity, With<C>>()
            .iter(&self.world)
            .min()
            .expect("an entity")
    }

    fn nudge(&mut self, entity: Entity, by: Vec3) {
        self.world
            .get_mut::<Transform>(entity)
            .expect("a transform")
            .translation += by;
    }
}

#[test]
fn running_the_schedule_again_recomputes_only_what_moved() {
    for pipeline in ZBUFFER {
        for scene in SCENES {
            let what = format!("{scene} {pipeline}");
            let mut p = Prepared::new(scene, pipeline);
            let (first, rebuilt) = p.run();
            assert_eq!(rebuilt, 1, "{what}: the first run builds the batch");
            assert!(
                first.color.iter().any(|c| *c != Vec3::ZERO),
                "{what}: black"
            );

            // Nothing moved: same image, batch kept.
            let (second, rebuilt) = p.run();
            assert_eq!(rebuilt, 0, "{what}: rebuilt with nothing changed");
            assert_eq!(first, second, "{what}: a second run differs");

            // A mesh moved: rebuilt, and the image changes.
            let mesh = p.first::<Mesh>();
            // Down: the first mesh may be the emitter, and above the ceiling it would be shadowed.
            p.nudge(mesh, Vec3::new(0.0, -0.05, 0.0));
            let (moved, rebuilt) = p.run();
            assert_eq!(rebuilt, 1, "{what}: a mesh moved without a rebuild");
            assert_ne!(
                moved.color, second.color,
                "{what}: moving a mesh changed nothing"
            );
            let (again, rebuilt) = p.run();
            assert_eq!(rebuilt, 0, "{what}: rebuilt again after the move");
            assert_eq!(again, moved, "{what}");

            // Only the camera moved: batch kept, new view.
            let camera = p.first::<Camera>();
            p.nudge(camera, Vec3::new(0.05, 0.0, 0.0));
            let (view, rebuilt) = p.run();
            assert_eq!(rebuilt, 0, "{what}: a camera move rebuilt the world batch");
            assert_ne!(
                view.color, again.color,
                "{what}: the camera move changed nothing"
            );

            // Moving it back gives the image before it moved, bit for bit.
            p.nudge(camera, Vec3::new(-0.05, 0.0, 0.0));
            let (back, rebuilt) = p.run();
            assert_eq!(rebuilt, 0, "{what}");
            assert_eq!(back, again, "{what}: back where it was, a different image");

            // A material changed: rebuilt (the batch holds folded materials).
            let mesh = p.first::<Mesh>();
            p.world.get_mut::<Material>(mesh).expect("a material").od *= 0.5;
            let (_, rebuilt) = p.run();
            assert_eq!(rebuilt, 1, "{what}: a material change without a rebuild");
        }
    }
}

/// Change detection end to end, for every first-pass cache: the world batch is marked changed
/// only when `transform_to_world` rebuilt it, and the caches rebuild on that change alone. So
/// running again with nothing moved, or with only the camera moved, rebuilds neither the BSP
/// tree nor its shadow trees nor the BVH, and a mesh move rebuilds (or refits) each of them. A
/// batch flagged on every run, or a cache blind to the flag, breaks a count below.
#[test]
fn first_pass_caches_rebuild_on_a_mesh_move_only() {
    let cases: [(PipelineName, &[&[&str]]); 2] = [
        (
            PipelineName::BspPhong,
            // Its default shadows: the shadow-volume BSP trees.
            &[&["bsp_rebuilt"], &["svbsp_built"]],
        ),
        (PipelineName::RayTrace, &[&["bvh_rebuilt", "bvh_refit"]]),
    ];
    for (pipeline, caches) in cases {
        let mut p = Prepared::new("cornell-box", pipeline);
        let rebuilt = |p: &mut Prepared| -> Vec<u64> {
            p.run();
            let counts = p.world.resource::<RenderCounts>();
            std::iter::once(counts.get("world_batch_rebuilt"))
                .chain(
                    caches
                        .iter()
                        .map(|keys| keys.iter().map(|k| counts.get(k)).sum()),
                )
                .collect()
        };
        let first = rebuilt(&mut p);
        assert!(
            first.iter().all(|n| *n > 0),
            "{pipeline}: the first run builds every cache {caches:?}: {first:?}"
        );
        let none = vec![0; first.len()];
        assert_eq!(rebuilt(&mut p), none, "{pipeline}: nothing moved");
        let camera = p.first::<Camera>();
        p.nudge(camera, Vec3::new(0.05, 0.0, 0.0));
        assert_eq!(rebuilt(&mut p), none, "{pipeline}: only the camera moved");
        let mesh = p.first::<Mesh>();
        p.nudge(mesh, Vec3::new(0.0, -0.05, 0.0));
        let moved = rebuilt(&mut p);
        assert!(
            moved.iter().all(|n| *n > 0),
            "{pipeline}: a mesh moved, {caches:?} kept: {moved:?}"
        );
        assert_eq!(rebuilt(&mut p), none, "{pipeline}: again after the move");
    }
}

#[test]
fn moving_a_light_relights_without_rebuilding_geometry() {
    for pipeline in ZBUFFER {
        let mut p = Prepared::new("phong-spheres", pipeline);
        let (before, _) = p.run();
        let light = p.first::<DirectionalLight>();
        p.world
            .get_mut::<Transform>(light)
            .expect("a transform")
            .rotation *= foley::engine::glam::Quat::from_rotation_y(0.3);
        let (after, rebuilt) = p.run();
        assert_eq!(rebuilt, 0, "{pipeline}: a light is not geometry");
        assert_ne!(
            before.color, after.color,
            "{pipeline}: the light move changed nothing"
        );
    }
}
