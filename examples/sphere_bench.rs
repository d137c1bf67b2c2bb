//! Where a z-buffer frame's time goes: renders the 998,284-triangle UV sphere (and the Cornell
//! box) with each z-buffer pipeline, frame after frame as a game would, and prints a Markdown
//! table of the median frame time, triangles/s, pixels/s and the per-stage split read from the
//! `StageClock` (FvDFH 16.13's stage list).
//!
//! The cases and the two variants are those of `benches/zbuffer.rs` (keep them in step):
//! `static` renders with nothing moved (the modeling transform keeps its cached `WorldBatch`),
//! `moving` rotates one mesh by a tiny angle every frame (the batch is rebuilt each frame).
//!
//! ```text
//! cargo run --release --example sphere_bench [-- [--frames N] [--only TEXT]]
//! ```
//!
//! `--area-samples N` samples the Cornell box's area light N times (16 by default).
//! `--textured` gives every non-emissive material the built-in `textured-checker` texture
//! (repeated 8 times across the uvs, anisotropic filtering), and meshes without uvs (the
//! Cornell box's) planar ones, in metres across each face: the textured systems' cost against
//! the same run without the flag. `--variant static|moving` runs one variant (to profile it).
//! `--shadows off|map|volume` sets `--set shadows=MODE` and gives the sphere a floor 1 m below it
//! and a point light with shadows above it instead of the directional light (`off` draws the same
//! scene with S_i = 1, the frame the shadowed one is compared against); the Cornell box's light
//! casts shadows in every mode.
//! `--set KEY=VALUE` passes a render setting (e.g. `shadow_map_size=1024`), as the CLI's `--set`.
//! `--anchor` draws the peers' scenes instead (`examples/anchor_scenes`: `scenes.py`'s sphere and
//! Cornell box at 1024x1024, with `llvmpipe_raster.py`'s camera, one directional light and
//! shading), Gouraud and Phong, the frames the anchor harness's `llvmpipe_raster.py` times.
//! `--only TEXT` keeps the cases whose label contains TEXT (e.g. `"sphere-1M 1024x1024"`, to
//! profile one case under `perf record`).

#[path = "anchor_scenes/mod.rs"]
mod anchor_scenes;

use std::f32::consts::PI;
use std::time::Instant;

use anchor_scenes::AnchorScene;
use bevy_ecs::prelude::*;
use foley_engine::features::scene_features;
use foley_engine::io::load_scene;
use foley_engine::io::primitives::{grid_plane, uv_sphere};
use foley_engine::recipe::{Recipe, StageClock};
use foley_engine::report::RenderCounts;
use foley_engine::scene::{
    Ambient, AreaLight, Attenuation, Camera, DirectionalLight, Framebuffer, Material, Mesh,
    Overflow, PointLight, Projection, RenderSettings, Transform,
};
use foley_engine::stage::StageSystems;
use foley_pipelines::{PipelineName, build_recipe, prepare_world};
use glam::{Quat, Vec3};

const SPHERE_STACKS: u32 = 708;
const SPHERE_SLICES: u32 = 706;
const SPHERE_TRIANGLES: usize = 998_284;
const NUDGE: f32 = 1e-4;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SceneKind {
    CornellBox,
    Sphere,
    /// A scene of the peers' `scenes.py`, lit as llvmpipe lights it (`--anchor`).
    Anchor(AnchorScene),
}

/// One row of the table: a scene, a pipeline, an image size.
struct Case {
    scene: SceneKind,
    pipeline: PipelineName,
    width: u32,
    height: u32,
}

impl Case {
    /// `scene WxH pipeline`.
    fn label(&self) -> String {
        let scene = match self.scene {
            SceneKind::CornellBox => "cornell-box",
            SceneKind::Sphere => "sphere-1M",
            SceneKind::Anchor(s) => s.name(),
        };
        format!("{scene} {}x{} {}", self.width, self.height, self.pipeline)
    }
}

/// Median of one variant's frames.
struct Measured {
    seconds: f64,
    stages: Vec<(StageSystems, f64)>,
    rebuilt: u64,
    /// Fastest frame, seconds (on a shared machine, the nearest to an uncontended one).
    fastest: f64,
    /// Median over frames of the time this process's threads waited for a CPU, seconds.
    waited: f64,
    /// Median over frames of the CPU time this process's threads ran, seconds.
    on_cpu: f64,
}

/// Nanoseconds the threads of this process have run on a CPU and waited on a run queue so
/// far, from Linux's `/proc/self/task/*/schedstat` (0 where that is not available). The wait
/// is a sign that other processes took part of a frame (the main thread and rayon's workers
/// also queue behind each other when there are more of them than cores).
fn schedstat_ns() -> (u64, u64) {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return (0, 0);
    };
    tasks
        .filter_map(Result::ok)
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| {
            let mut f = s.split_whitespace().map(|x| x.parse::<u64>().ok());
            Some((f.next()??, f.next()??))
        })
        .fold((0, 0), |(a, b), (c, d)| (a + c, b + d))
}

fn spawn_sphere(world: &mut World, sphere: &Mesh, shadowed: bool) {
    world.spawn((
        Transform::IDENTITY,
        sphere.clone(),
        Material {
            name: "sphere".into(),
            od: Vec3::splat(0.8),
            ks: 0.3,
            n: 32.0,
            ..Material::default()
        },
    ));
    let to_light = Vec3::new(1.0, 1.0, 2.0).normalize();
    if shadowed {
        // A floor the sphere's shadow falls on, and a point light above and in front.
        world.spawn((
            Transform::from_translation(Vec3::new(0.0, -1.0, 0.0)),
            Mesh::new(grid_plane(8.0, 8.0, 1, 1)),
            Material {
                name: "floor".into(),
                od: Vec3::splat(0.7),
                ..Material::default()
            },
        ));
        world.spawn((
            Transform::from_translation(3.0 * to_light + Vec3::Y),
            PointLight {
                intensity: Vec3::splat(30.0),
                attenuation: Attenuation::InverseSquare,
                shadows: true,
            },
        ));
    } else {
        world.spawn((
            Transform::looking_at(to_light, Vec3::ZERO, Vec3::Y),
            DirectionalLight {
                irradiance: Vec3::splat(3.0),
                shadows: false,
            },
        ));
    }
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 45.0 * PI / 180.0,
                znear: 0.1,
                zfar: Some(100.0),
            },
            width: 1,
            height: 1,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.05)));
    world.insert_resource(Overflow::default());
}

/// The world and recipe of `case`, built and initialised (nothing rendered), the mesh the
/// `moving` variant rotates, its rest pose, and the scene's triangle count.
fn build<'a>(
    case: &Case,
    sphere: impl FnOnce() -> &'a Mesh,
    area_samples: Option<u32>,
    textured: bool,
    shadows: Option<&str>,
    set: &[(String, String)],
) -> (World, Recipe, Entity, Transform, usize) {
    let mut world = World::new();
    match case.scene {
        SceneKind::CornellBox => {
            load_scene(&mut world, "cornell-box").expect("the built-in Cornell box loads");
            if let Some(n) = area_samples {
                for mut area in world.query::<&mut AreaLight>().iter_mut(&mut world) {
                    area.samples = n;
                }
            }
        }
        SceneKind::Sphere => spawn_sphere(&mut world, sphere(), shadows.is_some()),
        SceneKind::Anchor(scene) => {
            anchor_scenes::spawn(&mut world, scene);
        }
    }
    for mut camera in world.query::<&mut Camera>().iter_mut(&mut world) {
        (camera.width, camera.height) = (case.width, case.height);
    }
    if textured {
        // The Cornell box's meshes have no uvs (one texel everywhere would time the filter's
        // overhead alone): planar ones, in metres along the two axes across each normal.
        for mut mesh in world.query::<&mut Mesh>().iter_mut(&mut world) {
            if mesh.0.uvs.is_empty() {
                let mut data = (*mesh.0).clone();
                data.uvs = data
                    .positions
                    .iter()
                    .zip(&data.normals)
                    .map(|(p, n)| {
                        let n = n.abs();
                        if n.x >= n.y && n.x >= n.z {
                            glam::Vec2::new(p.z, p.y)
                        } else if n.y >= n.z {
                            glam::Vec2::new(p.x, p.z)
                        } else {
                            glam::Vec2::new(p.x, p.y)
                        }
                    })
                    .collect();
                *mesh = Mesh::new(data);
            }
        }
        let texture = std::sync::Arc::new(foley_engine::io::builtin::checker_texture());
        for mut m in world.query::<&mut Material>().iter_mut(&mut world) {
            if !m.is_emissive() {
                let mut map = foley_engine::texture::TextureMap::new(texture.clone());
                map.transform = foley_engine::texture::UvTransform::new(
                    glam::Vec2::ZERO,
                    0.0,
                    glam::Vec2::splat(8.0),
                );
                m.textures.base_color = Some(map);
            }
        }
    }
    let mut settings = RenderSettings::default();
    if let Some(mode) = shadows {
        settings.extra.insert("shadows".into(), mode.into());
    }
    settings.extra.extend(set.iter().cloned());
    world.insert_resource(settings);
    let features = scene_features(&mut world);
    let mut recipe = build_recipe(case.pipeline, &features).expect("z-buffer pipelines exist");
    prepare_world(&mut world);
    recipe
        .schedule
        .initialize(&mut world)
        .expect("the schedule builds without ambiguities");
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
        .map(|m| m.0.triangle_count())
        .sum();
    (world, recipe, moved, rest, triangles)
}

/// `x` with an SI prefix, 3 significant digits.
fn si(x: f64) -> String {
    let (scale, prefix) = [(1e9, "G"), (1e6, "M"), (1e3, "k")]
        .into_iter()
        .find(|(s, _)| x >= *s)
        .unwrap_or((1.0, ""));
    let v = x / scale;
    let digits = if v >= 100.0 {
        0
    } else if v >= 10.0 {
        1
    } else {
        2
    };
    format!("{v:.digits$} {prefix}")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Renders `frames` frames (after two to warm up), moving the mesh each frame when `moving`.
fn measure(
    world: &mut World,
    recipe: &mut Recipe,
    moved: Entity,
    rest: Transform,
    frames: usize,
    moving: bool,
) -> Measured {
    let mut totals = Vec::with_capacity(frames);
    let mut waits = Vec::with_capacity(frames);
    let mut ran_times = Vec::with_capacity(frames);
    let mut per_stage: Vec<(StageSystems, Vec<f64>)> = StageSystems::ORDER
        .iter()
        .map(|s| (*s, Vec::with_capacity(frames)))
        .collect();
    let mut rebuilt = 0;
    for frame in 0..frames + 2 {
        if moving {
            let angle = if frame % 2 == 0 { NUDGE } else { 0.0 };
            world
                .get_mut::<Transform>(moved)
                .expect("the moved mesh has a Transform")
                .rotation = rest.rotation * Quat::from_rotation_y(angle);
        }
        let (ran_before, waited_before) = schedstat_ns();
        let start = Instant::now();
        recipe.run(world);
        let seconds = start.elapsed().as_secs_f64();
        let (ran_after, waited_after) = schedstat_ns();
        let waited = 1e-9 * waited_after.saturating_sub(waited_before) as f64;
        let ran = 1e-9 * ran_after.saturating_sub(ran_before) as f64;
        if frame < 2 {
            continue;
        }
        totals.push(seconds);
        waits.push(waited);
        ran_times.push(ran);
        rebuilt += world.resource::<RenderCounts>().get("world_batch_rebuilt");
        for (stage, t) in world.resource::<StageClock>().stage_seconds() {
            if let Some((_, v)) = per_stage.iter_mut().find(|(s, _)| *s == stage) {
                v.push(t);
            }
        }
    }
    Measured {
        fastest: totals.iter().copied().fold(f64::INFINITY, f64::min),
        seconds: median(totals),
        stages: per_stage
            .into_iter()
            .map(|(s, v)| (s, if v.is_empty() { 0.0 } else { median(v) }))
            .collect(),
        rebuilt,
        waited: median(waits),
        on_cpu: median(ran_times),
    }
}

/// The command line (see the module doc).
#[derive(clap::Parser)]
struct Args {
    /// Frames per case (the median is kept).
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u64).range(1..))]
    frames: u64,
    /// Keep the cases whose label contains TEXT.
    #[arg(long, value_name = "TEXT")]
    only: Option<String>,
    /// Samples of the Cornell box's area light (16 by default).
    #[arg(long, value_name = "N")]
    area_samples: Option<u32>,
    /// Give every non-emissive material the built-in checker texture.
    #[arg(long)]
    textured: bool,
    /// Shadow method; the sphere gets a floor and a point light.
    #[arg(long, value_parser = ["off", "map", "volume"])]
    shadows: Option<String>,
    /// Run only this variant (e.g. to profile the static frame alone).
    #[arg(long, value_parser = ["static", "moving"])]
    variant: Option<String>,
    /// A render setting, as the CLI's --set.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = foley::key_value::parse_key_value)]
    set: Vec<(String, String)>,
    /// Draw the peers' scenes (scenes.py's sphere and Cornell box, llvmpipe's light and
    /// shading) at 1024x1024 instead.
    #[arg(long)]
    anchor: bool,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

fn main() {
    let Args {
        frames,
        only,
        area_samples,
        textured,
        shadows,
        variant,
        set,
        anchor,
        bench: _,
    } = clap::Parser::parse();
    let frames = frames as usize;

    use PipelineName::*;
    let mut cases = Vec::new();
    for pipeline in [ZBufferFlat, ZBufferGouraud, ZBufferPhong] {
        cases.push(Case {
            scene: SceneKind::CornellBox,
            pipeline,
            width: 512,
            height: 512,
        });
    }
    for pipeline in [ZBufferFlat, ZBufferGouraud, ZBufferPhong] {
        cases.push(Case {
            scene: SceneKind::Sphere,
            pipeline,
            width: 1920,
            height: 1080,
        });
    }
    for pipeline in [ZBufferGouraud, ZBufferPhong] {
        cases.push(Case {
            scene: SceneKind::Sphere,
            pipeline,
            width: 1024,
            height: 1024,
        });
    }
    for pipeline in [ZBufferFlat, ZBufferGouraud, ZBufferPhong] {
        cases.push(Case {
            scene: SceneKind::CornellBox,
            pipeline,
            width: 1024,
            height: 1024,
        });
    }
    if anchor {
        cases.clear();
        for scene in [AnchorScene::Sphere, AnchorScene::Cornell] {
            for pipeline in [ZBufferGouraud, ZBufferPhong] {
                cases.push(Case {
                    scene: SceneKind::Anchor(scene),
                    pipeline,
                    width: 1024,
                    height: 1024,
                });
            }
        }
    }
    cases.retain(|case| {
        only.as_deref()
            .is_none_or(|text| case.label().contains(text))
    });

    // Built only when a case draws it (profiles of the Cornell box stay free of it).
    let sphere = std::sync::LazyLock::new(|| {
        let sphere = Mesh::new(uv_sphere(1.0, SPHERE_STACKS, SPHERE_SLICES));
        assert_eq!(sphere.0.triangle_count(), SPHERE_TRIANGLES);
        sphere
    });
    println!(
        "{} rayon threads, median of {frames} frames (after 2 warm-up frames), times in ms; \
         fastest: the fastest frame; CPU: on-CPU time summed over this process's threads per \
         frame (idle rayon workers spin a little, so it is an upper bound on the work); CPU \
         wait: run-queue wait summed likewise (other processes, and the main thread sharing \
         the cores with rayon's workers)\n",
        rayon::current_num_threads()
    );
    print!("| case | variant | frame | fastest | tri/s | pixel/s |");
    for stage in StageSystems::ORDER {
        print!(" {} |", stage.name());
    }
    println!(" dominant | CPU | CPU wait |");
    println!(
        "|---|---|---:|---:|---:|---:|{}---|---:|---:|",
        "---:|".repeat(StageSystems::ORDER.len())
    );
    // What the area samples' shortcuts decided in each case's last frame, after the table.
    let mut shortcuts = Vec::new();
    for case in &cases {
        let (mut world, mut recipe, moved, rest, triangles) = build(
            case,
            || &*sphere,
            area_samples,
            textured,
            shadows.as_deref(),
            &set,
        );
        let label = case.label();
        for moving in [false, true] {
            if variant
                .as_deref()
                .is_some_and(|v| (v == "moving") != moving)
            {
                continue;
            }
            let m = measure(&mut world, &mut recipe, moved, rest, frames, moving);
            // Static frames must reuse the batch, moving frames must rebuild it.
            let expected_rebuilds = if moving { frames as u64 } else { 0 };
            assert_eq!(
                m.rebuilt, expected_rebuilds,
                "{label}: world batch rebuilds"
            );
            let fb = world
                .query::<&Framebuffer>()
                .iter(&world)
                .next()
                .expect("a rendered camera has a framebuffer");
            assert!(
                fb.color.iter().any(|c| c.max_element() > 0.0),
                "{label}: black image"
            );
            let pixels = f64::from(case.width) * f64::from(case.height);
            print!(
                "| {label} | {} | {:.2} | {:.2} | {} | {} |",
                if moving { "moving" } else { "static" },
                1e3 * m.seconds,
                1e3 * m.fastest,
                si(triangles as f64 / m.seconds),
                si(pixels / m.seconds),
            );
            for (_, t) in &m.stages {
                print!(" {:.2} |", 1e3 * t);
            }
            let (dominant, t) = m
                .stages
                .iter()
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .expect("nine stages");
            let share = 100.0 * t / m.stages.iter().map(|(_, t)| t).sum::<f64>();
            println!(
                " {} {share:.0}% | {:.2} | {:.2} |",
                dominant.name(),
                1e3 * m.on_cpu,
                1e3 * m.waited
            );
            let counts = world.resource::<RenderCounts>();
            let c = |name| counts.get(name);
            if c("shadow_span_samples") > 0 {
                let asked = c("shadow_span_samples") as f64;
                let share = |name| 100.0 * c(name) as f64 / asked;
                shortcuts.push(format!(
                    "{label} {}: (span, sample) pairs {}: {:.1}% decided by image-tile quads \
                     ({} quads), {:.1}% lit and {:.1}% shadowed by the span's tiles, {:.1}% \
                     tested lane by lane; {:.2} lane lookups per shaded sample",
                    if moving { "moving" } else { "static" },
                    c("shadow_span_samples"),
                    share("shadow_span_samples_by_quad"),
                    c("shadow_quads"),
                    share("shadow_span_samples_lit"),
                    share("shadow_span_samples_dark"),
                    share("shadow_span_samples_looked_up"),
                    c("shadow_lane_lookups") as f64 / c("samples_shaded").max(1) as f64,
                ));
            }
        }
    }
    for line in shortcuts {
        println!("\nshadow shortcuts, {line}");
    }
}
