//! A game's frame loop with foley as its renderer: the game's own world, components and
//! schedule (bodies with a `Velocity` bouncing in the Cornell box, `Spinner` cubes, particles
//! with a `Lifetime` spawned and despawned), an orbiting camera, and the pipeline switched at
//! run time through all six. The simulation steps every `--sim-every` frames (a fixed timestep
//! slower than the frame rate, as games run physics); on the frames between, only the camera
//! moved, and the counts show what bevy's change detection let each pipeline reuse.
//!
//! `cargo run --release --example game_loop -- --frames 300 --size 256`

use std::f32::consts::TAU;

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use clap::Parser;
use foley::embed::{FrameStats, FrameTimes, Orbit, Renderer};
use foley::engine::glam::{Quat, Vec3};
use foley::engine::io::framing::world_bounds;
use foley::engine::io::load_scene;
use foley::engine::io::primitives::{cuboid, uv_sphere};
use foley::engine::scene::{Camera, Framebuffer, Material, Mesh, Transform};
use foley::pipelines::PipelineName;
use foley::{FoleyError, RenderOptions};

/// The game's options.
#[derive(Parser, Clone, Debug)]
#[command(about = "A game loop rendered by foley, switching pipelines at run time")]
struct Args {
    /// Frames to run.
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    frames: u32,
    /// Image side, pixels.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(8..=4096))]
    size: u32,
    /// The level: a built-in scene or a glTF file.
    #[arg(long, default_value = "cornell-box")]
    scene: String,
    /// Frames per pipeline before switching to the next of the six.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..))]
    switch_every: u32,
    /// Only this pipeline (no switching).
    #[arg(long)]
    pipeline: Option<String>,
    /// Frames per simulation step (1: the bodies move every frame).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    sim_every: u32,
    /// Simulation steps between particle spawns.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    spawn_every: u32,
    /// Pipeline settings, as the CLI's `--set KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    settings: Vec<String>,
    /// Print only the summary, not a line per frame.
    #[arg(long)]
    quiet: bool,
    /// Write the last frame of each pipeline's block to DIR/PIPELINE.png (DIR must exist).
    #[arg(long, value_name = "DIR")]
    png: Option<std::path::PathBuf>,
}

/// Metres per second of a body.
#[derive(Component, Clone, Copy, Debug)]
struct Velocity(Vec3);

/// Turns its entity about `axis` at `rate` radians per second.
#[derive(Component, Clone, Copy, Debug)]
struct Spinner {
    axis: Vec3,
    rate: f32,
}

/// Simulation steps left before the entity is despawned.
#[derive(Component, Clone, Copy, Debug)]
struct Lifetime(u32);

/// A body's radius, metres: it bounces off the level's bounds at that distance.
#[derive(Component, Clone, Copy, Debug)]
struct Radius(f32);

/// Spawn periods a particle lives: a whole number, so particles expire on the steps new ones
/// spawn and the steps between only move things; odd, so the particle that expires is of the
/// other kind than the one born (cubes and spheres alternate) and the step changes the
/// triangle count.
const PARTICLE_PERIODS: u32 = 3;

/// Seconds per frame of the game's clock (60 frames a second).
const FRAME_SECONDS: f32 = 1.0 / 60.0;

/// The game's clock and what this frame's simulation step did.
#[derive(Resource, Clone, Debug, Default)]
struct GameClock {
    frame: u32,
    sim_every: u32,
    spawn_every: u32,
    step: u32,
    spawned: u32,
    despawned: u32,
}

/// The level's inside (where bodies bounce) and the camera's rig.
#[derive(Resource, Clone, Copy, Debug)]
struct Level {
    min: Vec3,
    max: Vec3,
    camera: Entity,
    home: Orbit,
}

/// The game's own schedule, run before foley's each frame.
#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
struct GameUpdate;

/// The game's systems, in order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum GameSystems {
    /// After this set, the bodies have moved one step and particles were born and expired.
    Simulate,
    /// After this set, the camera is at this frame's place on its orbit.
    Camera,
}

/// Whether this frame runs a simulation step.
fn simulation_step(clock: Res<GameClock>) -> bool {
    clock.frame.is_multiple_of(clock.sim_every)
}

/// Starts the step's bookkeeping.
fn begin_step(mut clock: ResMut<GameClock>) {
    clock.step += 1;
    clock.spawned = 0;
    clock.despawned = 0;
}

/// Spawns a particle (a cube, then a sphere, in turn) from the level's floor every
/// `spawn_every` steps.
fn spawn_particles(mut commands: Commands, mut clock: ResMut<GameClock>, level: Res<Level>) {
    if !clock.step.is_multiple_of(clock.spawn_every) {
        return;
    }
    let k = clock.step as f32;
    let centre = 0.5 * (level.min + level.max);
    let size = level.max - level.min;
    let half = 0.03 * size.min_element();
    let at = Vec3::new(
        centre.x + 0.3 * size.x * (0.7 * k).sin(),
        level.min.y + 2.0 * half,
        centre.z + 0.3 * size.z * (1.3 * k).cos(),
    );
    let shape = if (clock.step / clock.spawn_every).is_multiple_of(2) {
        cuboid(Vec3::splat(half))
    } else {
        uv_sphere(half, 4, 6)
    };
    commands.spawn((
        Transform::from_translation(at),
        Mesh::new(shape),
        Material::lambertian(Vec3::new(0.9, 0.5, 0.1)),
        Velocity(Vec3::new(0.0, 0.8 * size.y, 0.0)),
        Radius(half),
        Lifetime(PARTICLE_PERIODS * clock.spawn_every),
    ));
    clock.spawned += 1;
}

/// Moves the bodies one step, reflecting their velocity off the level's walls.
fn move_bodies(
    clock: Res<GameClock>,
    level: Res<Level>,
    mut bodies: Query<(&mut Transform, &mut Velocity, &Radius)>,
) {
    let dt = FRAME_SECONDS * clock.sim_every as f32;
    for (mut transform, mut velocity, radius) in &mut bodies {
        let (lo, hi) = (level.min + radius.0, level.max - radius.0);
        let mut p = transform.translation + velocity.0 * dt;
        for axis in 0..3 {
            if p[axis] < lo[axis] {
                p[axis] = 2.0 * lo[axis] - p[axis];
                velocity.0[axis] = velocity.0[axis].abs();
            } else if p[axis] > hi[axis] {
                p[axis] = 2.0 * hi[axis] - p[axis];
                velocity.0[axis] = -velocity.0[axis].abs();
            }
        }
        transform.translation = p.clamp(lo, hi);
    }
}

/// Turns the spinners one step.
fn spin(clock: Res<GameClock>, mut spinners: Query<(&mut Transform, &Spinner)>) {
    let dt = FRAME_SECONDS * clock.sim_every as f32;
    for (mut transform, spinner) in &mut spinners {
        transform.rotation = (Quat::from_axis_angle(spinner.axis, spinner.rate * dt)
            * transform.rotation)
            .normalize();
    }
}

/// Counts the particles' lifetimes down and despawns the expired.
fn expire(
    mut commands: Commands,
    mut clock: ResMut<GameClock>,
    mut particles: Query<(Entity, &mut Lifetime)>,
) {
    for (entity, mut lifetime) in &mut particles {
        lifetime.0 = lifetime.0.saturating_sub(1);
        if lifetime.0 == 0 {
            commands.entity(entity).despawn();
            clock.despawned += 1;
        }
    }
}

/// Swings the camera along its orbit, every frame.
fn orbit_camera(clock: Res<GameClock>, level: Res<Level>, mut cameras: Query<&mut Transform>) {
    let t = clock.frame as f32 * FRAME_SECONDS;
    let mut orbit = level.home;
    orbit.rotate(0.35 * (TAU * t / 4.0).sin(), 0.1 * (TAU * t / 3.0).sin());
    if let Ok(mut transform) = cameras.get_mut(level.camera) {
        *transform = orbit.transform();
    }
}

/// The game's schedule: a simulation step on the frames it runs, then the camera.
fn game_schedule() -> Schedule {
    let mut schedule = Schedule::new(GameUpdate);
    schedule.configure_sets((GameSystems::Simulate, GameSystems::Camera).chain());
    schedule.add_systems(
        // Expiry before spawning: a particle born at step s is despawned at step s + lifetime.
        (begin_step, expire, spawn_particles, move_bodies, spin)
            .chain()
            .in_set(GameSystems::Simulate)
            .run_if(simulation_step),
    );
    schedule.add_systems(orbit_camera.in_set(GameSystems::Camera));
    schedule
}

/// The level with the game's bodies: two bouncing spheres and two spinning cubes.
fn build_world(args: &Args) -> Result<(World, Level), FoleyError> {
    let mut world = World::new();
    load_scene(&mut world, &args.scene)?;
    let (min, max) = world_bounds(&mut world)
        .ok_or_else(|| FoleyError::Usage(format!("{}: the level has no mesh", args.scene)))?;
    let camera = world
        .query::<(Entity, &Camera)>()
        .iter(&world)
        .min_by_key(|(e, c)| (c.order, *e))
        .map(|(e, _)| e)
        .ok_or_else(|| FoleyError::Usage(format!("{}: the level has no camera", args.scene)))?;
    world.entity_mut(camera).remove::<ChildOf>();
    let eye = world
        .get::<Transform>(camera)
        .map_or(Vec3::Z, |t| t.translation);
    let centre = 0.5 * (min + max);
    let size = max - min;
    let r = 0.1 * size.min_element();
    for (k, colour) in [Vec3::new(0.2, 0.4, 0.9), Vec3::new(0.9, 0.9, 0.9)]
        .into_iter()
        .enumerate()
    {
        let sign = if k == 0 { -1.0 } else { 1.0 };
        world.spawn((
            Transform::from_translation(
                centre + Vec3::new(sign * 0.25 * size.x, 0.0, 0.1 * size.z),
            ),
            Mesh::new(uv_sphere(r, 8, 12)),
            Material {
                ks: 0.3,
                n: 20.0,
                ..Material::lambertian(colour * 0.8)
            },
            Velocity(size * Vec3::new(0.4 * sign, 0.3, 0.25)),
            Radius(r),
        ));
        world.spawn((
            Transform::from_translation(
                centre + Vec3::new(0.0, sign * 0.2 * size.y, -0.2 * size.z),
            ),
            Mesh::new(cuboid(Vec3::splat(0.6 * r))),
            Material::lambertian(Vec3::new(0.3, 0.8, 0.3)),
            Spinner {
                axis: Vec3::new(0.3, 1.0, sign * 0.2).normalize(),
                rate: 1.5,
            },
        ));
    }
    world.insert_resource(GameClock {
        frame: 0,
        sim_every: args.sim_every,
        spawn_every: args.spawn_every,
        ..GameClock::default()
    });
    let level = Level {
        min,
        max,
        camera,
        home: Orbit::through(eye, centre),
    };
    world.insert_resource(level);
    Ok((world, level))
}

/// One frame of the run.
#[derive(Clone, Debug)]
struct FrameRecord {
    stats: FrameStats,
    /// The first frame of its pipeline's block (just switched).
    switched: bool,
    /// A simulation step ran this frame.
    simulated: bool,
    /// Particles spawned and despawned this frame.
    spawned: u32,
    despawned: u32,
    /// Bodies alive after the frame, and whether all are inside the level.
    bodies: usize,
    inside: bool,
    /// Mean of the displayed image (all channels).
    mean: f64,
}

/// The pipeline of frame `frame`.
fn pipeline_of(args: &Args, fixed: Option<PipelineName>, frame: u32) -> PipelineName {
    fixed.unwrap_or(PipelineName::ALL[(frame / args.switch_every) as usize % 6])
}

/// Runs the game for `args.frames` frames.
fn run(args: &Args) -> Result<Vec<FrameRecord>, FoleyError> {
    let fixed = args.pipeline.as_deref().map(str::parse).transpose()?;
    let (mut world, level) = build_world(args)?;
    let mut options = RenderOptions::new(&args.scene, pipeline_of(args, fixed, 0));
    options.width = Some(args.size);
    options.height = Some(args.size);
    for kv in &args.settings {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| FoleyError::Usage(format!("--set {kv}: expected KEY=VALUE")))?;
        options.settings.insert(k.to_owned(), v.to_owned());
    }
    let mut renderer = Renderer::new(&mut world, options)?;
    let mut game = game_schedule();
    let mut records = Vec::with_capacity(args.frames as usize);
    for frame in 0..args.frames {
        world.resource_mut::<GameClock>().frame = frame;
        let pipeline = pipeline_of(args, fixed, frame);
        let switched = frame == 0 || pipeline != renderer.pipeline();
        renderer.set_pipeline(pipeline);
        game.run(&mut world);
        let clock = world.resource::<GameClock>().clone();
        let simulated = frame.is_multiple_of(clock.sim_every);
        let stats = renderer.render(&mut world)?;
        let fb = world
            .get::<Framebuffer>(stats.camera)
            .expect("rendered camera has a framebuffer");
        let mean = fb
            .display
            .iter()
            .map(|c| f64::from(c.x + c.y + c.z))
            .sum::<f64>()
            / (3 * fb.display.len().max(1)) as f64;
        let (lo, hi) = (level.min - 1e-4, level.max + 1e-4);
        let mut bodies = world.query_filtered::<&Transform, With<Velocity>>();
        let inside = bodies
            .iter(&world)
            .all(|t| t.translation.cmpge(lo).all() && t.translation.cmple(hi).all());
        let bodies = bodies.iter(&world).len();
        let last_of_block =
            frame + 1 == args.frames || pipeline_of(args, fixed, frame + 1) != pipeline;
        if let Some(dir) = args.png.as_ref().filter(|_| last_of_block) {
            let path = dir.join(format!("{pipeline}.png"));
            let fb = world.get::<Framebuffer>(stats.camera).expect("rendered");
            foley::engine::io::image_io::write_png(&path, fb)?;
        }
        // As bevy_app does after its schedules: removed-component messages age out.
        world.clear_trackers();
        records.push(FrameRecord {
            stats,
            switched,
            simulated,
            spawned: if simulated { clock.spawned } else { 0 },
            despawned: if simulated { clock.despawned } else { 0 },
            bodies,
            inside,
            mean,
        });
    }
    Ok(records)
}

/// What the frame rebuilt, in the counts' words.
fn rebuilt(stats: &FrameStats) -> String {
    let mut parts = Vec::new();
    for (key, word) in [
        ("world_batch_rebuilt", "batch"),
        ("bvh_rebuilt", "bvh-rebuilt"),
        ("bvh_refit", "bvh-refit"),
        ("bsp_rebuilt", "bsp"),
        ("radiosity_first_pass", "first-pass"),
    ] {
        if stats.count(key) > 0 {
            parts.push(word.to_owned());
        }
    }
    if stats.count("shadow_maps_built") > 0 {
        parts.push(format!("{} shadow maps", stats.count("shadow_maps_built")));
    }
    if parts.is_empty() {
        "nothing (view only)".to_owned()
    } else {
        parts.join(", ")
    }
}

/// Prints the summary: times overall and per pipeline, and what change detection reused.
fn print_summary(records: &[FrameRecord]) {
    let ms = |t: Option<f64>| t.map_or(f64::NAN, |t| t * 1e3);
    let all = FrameTimes(records.iter().map(|r| r.stats.seconds).collect());
    println!(
        "{} frames: median {:.2} ms, p95 {:.2} ms",
        records.len(),
        ms(all.median()),
        ms(all.p95())
    );
    println!(
        "{:<16} {:>6} {:>9} {:>9}  {:>13} {:>13}  reuse on still frames (only the camera moved)",
        "pipeline", "frames", "median", "p95", "still median", "step median"
    );
    for pipeline in PipelineName::ALL {
        let of: Vec<&FrameRecord> = records
            .iter()
            .filter(|r| r.stats.pipeline == pipeline)
            .collect();
        let Some(first) = of.first() else { continue };
        let times = |keep: &dyn Fn(&FrameRecord) -> bool| {
            FrameTimes(
                of.iter()
                    .filter(|r| keep(r))
                    .map(|r| r.stats.seconds)
                    .collect(),
            )
        };
        let every = times(&|_| true);
        let still = times(&|r| !r.simulated && !r.switched);
        let step = times(&|r| r.simulated && !r.switched);
        let sum = |key: &str, keep: &dyn Fn(&FrameRecord) -> bool| -> u64 {
            of.iter()
                .filter(|r| keep(r))
                .map(|r| r.stats.count(key))
                .sum()
        };
        let n_still = of.iter().filter(|r| !r.simulated && !r.switched).count();
        let mut reuse = vec![format!(
            "world batch kept {}/{n_still}",
            n_still as u64 - sum("world_batch_rebuilt", &|r| !r.simulated && !r.switched)
        )];
        let is = |k: &str| first.stats.counts.contains_key(k);
        if is("bvh_refit") {
            reuse.push(format!(
                "bvh: {} rebuilt, {} refit, {} kept",
                sum("bvh_rebuilt", &|_| true),
                sum("bvh_refit", &|_| true),
                of.len() as u64 - sum("bvh_rebuilt", &|_| true) - sum("bvh_refit", &|_| true)
            ));
        }
        if sum("shadow_maps_built", &|_| true) + sum("shadow_maps_reused", &|_| true) > 0 {
            reuse.push(format!(
                "shadow maps {} built, {} reused",
                sum("shadow_maps_built", &|_| true),
                sum("shadow_maps_reused", &|_| true)
            ));
        }
        if is("bsp_rebuilt") {
            reuse.push(format!(
                "bsp rebuilt {}/{}",
                sum("bsp_rebuilt", &|_| true),
                of.len()
            ));
        }
        if is("svbsp_reused") {
            reuse.push(format!("svbsp reused {}", sum("svbsp_reused", &|_| true)));
        }
        if is("radiosity_first_pass") {
            reuse.push(format!(
                "first pass {}/{}",
                sum("radiosity_first_pass", &|_| true),
                of.len()
            ));
        }
        reuse.push(format!(
            "{} systems, {} left out",
            first.stats.systems, first.stats.left_out
        ));
        println!(
            "{:<16} {:>6} {:>6.2} ms {:>6.2} ms  {:>10.2} ms {:>10.2} ms  {}",
            pipeline.name(),
            of.len(),
            ms(every.median()),
            ms(every.p95()),
            ms(still.median()),
            ms(step.median()),
            reuse.join("; ")
        );
    }
}

fn main() {
    let args = Args::parse();
    match run(&args) {
        Ok(records) => {
            if !args.quiet {
                for (k, r) in records.iter().enumerate() {
                    println!(
                        "frame {k:>4} {:<16} {:>8.2} ms  mean {:.3}  {} bodies  {}{}  rebuilt: {}",
                        r.stats.pipeline.name(),
                        r.stats.seconds * 1e3,
                        r.mean,
                        r.bodies,
                        if r.simulated { "step" } else { "view" },
                        match (r.spawned, r.despawned) {
                            (0, 0) => String::new(),
                            (s, d) => format!(" +{s}/-{d}"),
                        },
                        rebuilt(&r.stats)
                    );
                }
            }
            print_summary(&records);
            if records.iter().any(|r| !r.inside) {
                eprintln!("game_loop: a body left the level");
                std::process::exit(1);
            }
        }
        Err(e) => {
            eprintln!("game_loop: {e}");
            std::process::exit(1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 30 frames at 48 px, five per pipeline, a step every other frame, a particle every other
    /// step.
    fn short_run() -> Vec<FrameRecord> {
        let args = Args::parse_from([
            "game_loop",
            "--frames",
            "30",
            "--size",
            "48",
            "--switch-every",
            "5",
            "--set",
            "shadow_map_size=256",
        ]);
        run(&args).expect("the game runs")
    }

    #[test]
    fn thirty_frames_through_six_pipelines_reuse_what_did_not_change() {
        let records = short_run();
        let mut seen = std::collections::HashMap::new();
        let (mut refits, mut rebuilds) = (0, 0);
        let mut triangles = None;
        for (k, r) in records.iter().enumerate() {
            let s = &r.stats;
            let what = format!("frame {k} ({})", s.pipeline);
            // The features never change: each schedule is assembled on its pipeline's first
            // frame only.
            assert_eq!(s.schedule_built, !seen.contains_key(&s.pipeline), "{what}");
            *seen.entry(s.pipeline).or_insert(0) += 1;
            assert!(r.mean > 0.01, "{what}: the image is black ({})", r.mean);
            assert!(r.inside, "{what}: a body left the level");
            let previous = triangles;
            if s.pipeline == PipelineName::RayTrace {
                triangles = Some(s.count("bvh_triangles"));
            }
            if r.switched {
                continue;
            }
            let triangles = previous;
            if r.simulated {
                assert_eq!(s.count("world_batch_rebuilt"), 1, "{what}: bodies moved");
                if s.pipeline == PipelineName::RayTrace {
                    assert_eq!(s.count("bvh_rebuilt") + s.count("bvh_refit"), 1, "{what}");
                    if triangles != Some(s.count("bvh_triangles")) {
                        assert_eq!(s.count("bvh_rebuilt"), 1, "{what}: the topology changed");
                        rebuilds += 1;
                    } else {
                        refits += s.count("bvh_refit");
                    }
                }
            } else {
                // Only the camera moved: nothing view-independent is redone.
                assert_eq!(s.count("world_batch_rebuilt"), 0, "{what}");
                assert_eq!(s.count("bvh_rebuilt") + s.count("bvh_refit"), 0, "{what}");
                assert_eq!(s.count("bsp_rebuilt"), 0, "{what}");
                assert_eq!(s.count("radiosity_first_pass"), 0, "{what}");
                assert_eq!(s.count("shadow_maps_built"), 0, "{what}");
                if s.pipeline.name().starts_with("zbuffer") {
                    assert!(
                        s.count("shadow_maps_reused") > 0,
                        "{what}: no shadow map reused"
                    );
                }
            }
        }
        assert_eq!(seen.len(), 6, "{seen:?}");
        assert!(
            refits > 0,
            "no frame of raytrace only moved bodies and refit the BVH"
        );
        assert!(rebuilds > 0, "no frame of raytrace changed the topology");
        // Particles born and expired: the live count is what the game spawned minus what it
        // despawned, on top of the two bouncing spheres.
        let spawned: u32 = records.iter().map(|r| r.spawned).sum();
        let despawned: u32 = records.iter().map(|r| r.despawned).sum();
        assert!(
            spawned > 0 && despawned > 0,
            "{spawned} spawned, {despawned} despawned"
        );
        let last = records.last().expect("frames");
        assert_eq!(last.bodies, 2 + (spawned - despawned) as usize);
    }
}
