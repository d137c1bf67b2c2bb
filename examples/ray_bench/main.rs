//! Ray throughput of the `raytrace` pipeline's BVH (issue 3's benchmark): closest-hit primary
//! rays and any-hit shadow rays per second into the 998,284-triangle UV sphere (radius 1, 708
//! stacks, 706 slices; camera at (0, 0, 3) looking at the origin, vfov 45 degrees, 1024x1024)
//! and into the Cornell box, the same into a 1M-triangle terrain seen at a grazing angle, the
//! BVH build time, and full Whitted frames at 512x512. `--only TEXT` keeps the rows whose label
//! contains TEXT.
//!
//! ```text
//! cargo run --release --example ray_bench [-- --frames N] [--only TEXT]
//! ```
//!
//! `--anchor DIR` instead traces the triangles and rays Embree is given by
//! `benches/anchors/embree_side_by_side.py`, the same way (see `anchor.rs`).

mod anchor;

use std::f32::consts::PI;
use std::time::Instant;

use bevy_ecs::prelude::*;
use foley::render::{RenderOptions, render, render_world};
use foley_engine::accel::{PACKET, Ray, SceneBvh};
use foley_engine::batch::WorldBatch;
use foley_engine::io::LoadedScene;
use foley_engine::io::primitives::uv_sphere;
use foley_engine::scene::{
    Camera, DirectionalLight, Material, Mesh, MeshData, Projection, Transform, View,
};
use foley_pipelines::PipelineName;
use foley_pipelines::ray_trace::primary::PrimaryRays;
use glam::Vec3;
use rayon::prelude::*;

/// A 708 x 708-cell heightfield (1,002,528 triangles) of rolling hills, 20 m across.
fn terrain() -> MeshData {
    let n = 708u32;
    let height = |x: f32, z: f32| {
        0.8 * (0.7 * x).sin() * (0.5 * z).cos()
            + 0.25 * (2.3 * x + 1.1 * z).sin()
            + 0.08 * (7.1 * x).cos() * (6.3 * z).sin()
    };
    let mut m = MeshData {
        positions: Vec::new(),
        normals: Vec::new(),
        uvs: Vec::new(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: Vec::new(),
    };
    for j in 0..=n {
        for i in 0..=n {
            let (x, z) = (
                20.0 * i as f32 / n as f32 - 10.0,
                20.0 * j as f32 / n as f32 - 10.0,
            );
            m.positions.push(Vec3::new(x, height(x, z), z));
            m.normals.push(Vec3::Y);
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = j * (n + 1) + i;
            let (b, c, d) = (a + 1, a + n + 1, a + n + 2);
            m.indices.extend([a, c, b, b, c, d]);
        }
    }
    m
}

/// The 1M sphere of the issue's Embree figures (camera at (0, 0, 3)), or the terrain seen
/// from above one edge, looking across it.
fn sphere_world(terrain_scene: bool) -> World {
    let mut world = World::new();
    let (mesh, eye) = if terrain_scene {
        (terrain(), Vec3::new(0.0, 4.0, 12.0))
    } else {
        (uv_sphere(1.0, 708, 706), Vec3::new(0.0, 0.0, 3.0))
    };
    world.spawn((
        Transform::IDENTITY,
        Mesh(std::sync::Arc::new(mesh)),
        Material::lambertian(Vec3::splat(0.8)),
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(1.0, 1.0, 2.0), Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(3.0),
            shadows: true,
        },
    ));
    world.spawn((
        Transform::looking_at(eye, Vec3::ZERO, Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 45.0 * PI / 180.0,
                znear: 0.01,
                zfar: None,
            },
            width: 1024,
            height: 1024,
            order: 0,
        },
    ));
    world
}

/// CPU seconds this process has used (user + system, from `/proc/self/stat`; 0 elsewhere).
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let fields: Vec<&str> = s.rsplit_once(')')?.1.split_whitespace().collect();
            let ticks =
                fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(0.0)
}

/// Median wall seconds of `frames` runs of `f`, and the CPU seconds per run (so a shared
/// machine's contention shows: wall x threads well above CPU means we waited for a core).
fn median(frames: usize, mut f: impl FnMut()) -> (f64, f64) {
    let cpu = cpu_seconds();
    let mut t: Vec<f64> = (0..frames)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    let cpu = (cpu_seconds() - cpu) / frames as f64;
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], cpu)
}

fn throughput(label: &str, world: &World, frames: usize) {
    let bvh = world.resource::<SceneBvh>();
    let view = world.resource::<View>();
    let batch = world.resource::<WorldBatch>();
    let rays = PrimaryRays::new(view);
    let (w, h) = (view.width, view.height);
    // In 8x8 tiles, as the renderer's rows would be cut for cache coherence.
    let tiled = std::env::var("TILED").is_ok();
    let primary: Vec<Ray> = (0..w * h)
        .map(|i| {
            if tiled {
                let (tile, k) = (i / 64, i % 64);
                let tiles_x = w / 8;
                ((tile % tiles_x) * 8 + k % 8, (tile / tiles_x) * 8 + k / 8)
            } else {
                (i % w, i / w)
            }
        })
        .filter_map(|(x, y)| rays.ray(x as f32 + 0.5, y as f32 + 0.5))
        .collect();
    let mut hits = 0usize;
    let t_primary = median(frames, || {
        hits = primary
            .par_iter()
            .filter(|r| bvh.closest_hit(r, None).is_some())
            .count();
    });
    // Shadow rays from every primary hit towards a light direction.
    let to_light = Vec3::new(0.3, 1.0, 0.5).normalize();
    let shadow: Vec<(Ray, u32)> = primary
        .par_iter()
        .filter_map(|r| {
            let hit = bvh.closest_hit(r, None)?;
            let p = r.at(hit.t);
            let n = batch.face_normal(hit.triangle).normalize_or_zero();
            let n = if n.dot(r.direction) > 0.0 { -n } else { n };
            Some((
                Ray::new(p + n * 1e-4, to_light, 0.0, f32::INFINITY).ok()?,
                hit.triangle,
            ))
        })
        .collect();
    let t_shadow = median(frames, || {
        let _ = shadow
            .par_iter()
            .filter(|(r, skip)| bvh.occluded(r, Some(*skip)))
            .count();
    });
    // The same through the packet path: primary rays in 4x2 pixel blocks (8x8 tiles of them
    // with TILED), traced PACKET at a time; shadow rays from their hits in the same order.
    let block: Vec<Ray> = (0..w * h)
        .map(|i| {
            let (b, k) = (i / 8, i % 8);
            let (bx, by) = if tiled {
                // 2x4 blocks per 8x8 tile.
                let (tile, j) = (b / 8, b % 8);
                let tiles_x = w / 8;
                ((tile % tiles_x) * 2 + j % 2, (tile / tiles_x) * 4 + j / 2)
            } else {
                (b % (w / 4), b / (w / 4))
            };
            (bx * 4 + k % 4, by * 2 + k / 4)
        })
        .filter_map(|(x, y)| rays.ray(x as f32 + 0.5, y as f32 + 0.5))
        .collect();
    let chunk = PACKET * 32;
    let mut block_hits = vec![None; block.len()];
    let t_packet = median(frames, || {
        block
            .par_chunks(chunk)
            .zip(block_hits.par_chunks_mut(chunk))
            .for_each(|(r, h)| bvh.closest_hit_packet(r, None, h));
    });
    let packet_hits = block_hits.iter().filter(|h| h.is_some()).count();
    assert_eq!(packet_hits, hits, "the packet path finds the same hits");
    let (block_shadow, block_skip): (Vec<Ray>, Vec<Option<u32>>) = block
        .iter()
        .zip(&block_hits)
        .filter_map(|(r, hit)| {
            let hit = (*hit)?;
            let p = r.at(hit.t);
            let n = batch.face_normal(hit.triangle).normalize_or_zero();
            let n = if n.dot(r.direction) > 0.0 { -n } else { n };
            Some((
                Ray::new(p + n * 1e-4, to_light, 0.0, f32::INFINITY).ok()?,
                Some(hit.triangle),
            ))
        })
        .unzip();
    let mut blocked = vec![false; block_shadow.len()];
    let t_packet_shadow = median(frames, || {
        block_shadow
            .par_chunks(chunk)
            .zip(block_skip.par_chunks(chunk))
            .zip(blocked.par_chunks_mut(chunk))
            .for_each(|((r, s), b)| bvh.occluded_packet(r, s, b));
    });
    let threads = rayon::current_num_threads() as f64;
    let rate = |n: usize, t: (f64, f64)| (n as f64 / t.0 / 1e6, n as f64 / t.1 * threads / 1e6);
    let (p_wall, p_cpu) = rate(primary.len(), t_primary);
    let (s_wall, s_cpu) = rate(shadow.len(), t_shadow);
    let (pp_wall, pp_cpu) = rate(block.len(), t_packet);
    let (ps_wall, ps_cpu) = rate(block_shadow.len(), t_packet_shadow);
    println!(
        "| {label} | {} | {:.1} ms | {} | {p_wall:.2} | {s_wall:.2} | {p_cpu:.2} | {s_cpu:.2} | {pp_wall:.2} | {ps_wall:.2} | {pp_cpu:.2} | {ps_cpu:.2} |",
        bvh.len(),
        bvh.build_seconds * 1e3,
        hits,
    );
}

/// The command line (see the module doc).
#[derive(clap::Parser)]
struct Args {
    /// Frames per Whitted case (the median is kept).
    #[arg(long, default_value_t = 5)]
    frames: usize,
    /// Keep the rows whose label contains TEXT.
    #[arg(long, value_name = "TEXT")]
    only: Option<String>,
    /// Trace the anchor's triangles and rays from DIR instead (see `anchor.rs`).
    #[arg(long, value_name = "DIR")]
    anchor: Option<std::path::PathBuf>,
    /// Anchor: timed repetitions of each query.
    #[arg(long, default_value_t = 3)]
    reps: usize,
    /// Anchor: thread counts, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Anchor: queries (single, p8, occ1, occ8), comma separated.
    #[arg(long, value_delimiter = ',', default_value = "single,p8,occ1,occ8")]
    modes: Vec<String>,
    /// Anchor: ray sets (files SET_o.bin, SET_d.bin), comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "primary,primary_tiled,bounce,random"
    )]
    sets: Vec<String>,
    /// Anchor: only the first N rays of each set (0: all).
    #[arg(long, default_value_t = 0)]
    limit: usize,
    /// Anchor: leave out the nodes and triangles per ray (for instruction counts).
    #[arg(long)]
    no_stats: bool,
}

fn main() {
    let args: Args = clap::Parser::parse();
    if let Some(dir) = args.anchor {
        let a = anchor::AnchorArgs {
            dir,
            reps: args.reps,
            threads: args.threads,
            modes: args.modes,
            sets: args.sets,
            limit: args.limit,
            stats: !args.no_stats,
        };
        if let Err(e) = anchor::run(&a) {
            eprintln!("ray_bench: {e}");
            std::process::exit(1);
        }
        return;
    }
    let Args { frames, only, .. } = args;
    let wanted = |label: &str| only.as_deref().is_none_or(|o| label.contains(o));
    println!(
        "threads: {}\n\n| scene | triangles | BVH build | hits | primary Mrays/s | shadow Mrays/s | primary per CPU x threads | shadow per CPU x threads | packet primary Mrays/s | packet shadow Mrays/s | packet primary per CPU x threads | packet shadow per CPU x threads |\n|---|---|---|---|---|---|---|---|---|---|---|---|",
        rayon::current_num_threads()
    );
    let primary_only = |scene: &str| {
        let mut o = RenderOptions::new(scene, PipelineName::RayTrace);
        o.settings.insert("max_depth".into(), "0".into());
        o
    };
    for (label, terrain_scene) in [("sphere-1M", false), ("terrain-1M", true)] {
        if !wanted(label) {
            continue;
        }
        let loaded = LoadedScene {
            name: label.into(),
            warnings: Vec::new(),
        };
        let out = render_world(sphere_world(terrain_scene), &loaded, &primary_only(label))
            .expect("the 1M scene renders");
        throughput(&format!("{label} 1024x1024"), &out.world, frames);
        if terrain_scene {
            continue;
        }
        // Refit after a move (same topology) against the build.
        let mut world = out.world;
        let mut batch = world.resource::<WorldBatch>().clone();
        for p in &mut batch.positions {
            *p += Vec3::new(0.01, 0.0, 0.0);
        }
        let mut bvh = world.resource_mut::<SceneBvh>();
        let built = bvh.build_seconds;
        let start = Instant::now();
        let refitted = bvh.refit(&batch);
        println!(
            "\n{label} refit after a move: {:.1} ms (kept: {refitted}) vs build {:.1} ms\n",
            start.elapsed().as_secs_f64() * 1e3,
            built * 1e3
        );
    }
    if wanted("cornell-box 1024") {
        let mut o = primary_only("cornell-box");
        o.width = Some(1024);
        o.height = Some(1024);
        let out = render(&o).expect("the Cornell box renders");
        throughput("cornell-box 1024x1024", &out.world, frames);
    }

    println!("\n| Whitted frame 512x512 | seconds | rays | Mrays/s |\n|---|---|---|---|");
    for scene in ["cornell-box", "glass-and-mirror"] {
        if !wanted(&format!("{scene} 512 whitted")) {
            continue;
        }
        let mut o = RenderOptions::new(scene, PipelineName::RayTrace);
        o.width = Some(512);
        o.height = Some(512);
        let mut last = None;
        let (t, _) = median(frames, || last = Some(render(&o).expect("renders")));
        let report = last.expect("rendered").report;
        let rays = report.counts.get("rays").copied().unwrap_or(0);
        println!(
            "| {scene} | {:.3} | {rays} | {:.2} |",
            t,
            rays as f64 / t / 1e6
        );
    }
}
