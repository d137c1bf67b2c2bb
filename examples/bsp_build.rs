//! BSP list priority against polygon count: for random soups (intersecting triangles) and UV
//! spheres from 10^2 to 10^5 triangles, the first pass's build time, splits, depth and nodes,
//! then the median (and fastest) per-view frame time of `bsp-phong` (second pass only: the tree is kept)
//! against `zbuffer-phong` on the same scene, as a Markdown table. `--stages` adds the median
//! milliseconds per stage of each pipeline's frame; `--only "soup 10000 "` picks rows.
//!
//! ```text
//! cargo run --release --example bsp_build [-- --frames N --size PIXELS --stages --only ROW]
//! ```

use std::time::Instant;

use foley_engine::recipe::StageClock;
use foley_engine::report::RenderCounts;
use foley_engine::scene::MeshData;
use foley_pipelines::PipelineName;
use foley_pipelines::bsp::scenes::{first_frame, soup, sphere};

/// What a pipeline's frames measured.
struct Frames {
    /// Counts of the first run (the one that builds the tree).
    first: RenderCounts,
    /// Median frame time, milliseconds.
    median_ms: f64,
    /// Fastest frame, milliseconds (the least disturbed by other load).
    min_ms: f64,
    /// Median milliseconds per stage (stages over 0.05 ms), in stage order.
    stages: Vec<(String, f64)>,
}

/// Runs `pipeline` once (first pass), then `frames` times with nothing moved.
fn frames(mesh: MeshData, size: u32, pipeline: PipelineName, frames: usize) -> Frames {
    let (mut world, mut recipe) = first_frame(mesh, size, pipeline);
    let first = world.resource::<RenderCounts>().clone();
    let mut times = Vec::new();
    let mut per_stage: Vec<Vec<(String, f64)>> = Vec::new();
    for _ in 0..frames {
        let t = Instant::now();
        recipe.run(&mut world);
        let end = Instant::now();
        times.push((end - t).as_secs_f64() * 1e3);
        let clock = world.resource::<StageClock>();
        per_stage.push(
            clock
                .stage_seconds_within(t, end)
                .into_iter()
                .map(|(s, secs)| (format!("{s:?}"), secs * 1e3))
                .collect(),
        );
    }
    assert_eq!(
        world.resource::<RenderCounts>().get("bsp_rebuilt"),
        0,
        "a still scene rebuilt the tree"
    );
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let stages = per_stage[0]
        .iter()
        .enumerate()
        .map(|(k, (name, _))| {
            (
                name.clone(),
                median(per_stage.iter().map(|s| s[k].1).collect()),
            )
        })
        .filter(|(_, ms)| *ms > 0.05)
        .collect();
    Frames {
        first,
        min_ms: times.iter().copied().fold(f64::INFINITY, f64::min),
        median_ms: median(times),
        stages,
    }
}

/// The command line (see the module doc).
#[derive(clap::Parser)]
struct Args {
    /// Frames per pipeline and scene (the median is kept).
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u64).range(1..))]
    frames: u64,
    /// Image side in pixels.
    #[arg(long, default_value_t = 512)]
    size: u32,
    /// Add the median milliseconds per stage of each pipeline's frame.
    #[arg(long)]
    stages: bool,
    /// Keep the rows whose "KIND N " label contains ROW (e.g. "soup 10000 ").
    #[arg(long, value_name = "ROW", default_value = "")]
    only: String,
    /// One z-buffer frame only, to profile the second pass alone.
    #[arg(long)]
    bsp_only: bool,
}

fn main() {
    let Args {
        frames: n_frames,
        size,
        stages: show_stages,
        only,
        bsp_only,
    } = clap::Parser::parse();
    let n_frames = n_frames as usize;
    println!(
        "| scene | triangles | build ms | splits | depth | nodes | fragments | bsp frame ms (min) | zbuffer frame ms (min) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut stage_lines = Vec::new();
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
            let bsp = frames(mesh(), size, PipelineName::BspPhong, n_frames);
            assert_eq!(bsp.first.get("bsp_rebuilt"), 1);
            // `--bsp-only`: one z-buffer frame, to profile the second pass alone.
            let zb_frames = if bsp_only { 1 } else { n_frames };
            let zb = frames(mesh(), size, PipelineName::ZBufferPhong, zb_frames);
            let c = &bsp.first;
            println!(
                "| {kind} | {triangles} | {:.2} | {} | {} | {} | {} | {:.2} ({:.2}) | {:.2} ({:.2}) |",
                c.get("bsp_build_microseconds") as f64 / 1e3,
                c.get("bsp_splits"),
                c.get("bsp_depth"),
                c.get("bsp_nodes"),
                c.get("bsp_polygons"),
                bsp.median_ms,
                bsp.min_ms,
                zb.median_ms,
                zb.min_ms,
            );
            for (name, f) in [("bsp", &bsp), ("zbuffer", &zb)] {
                let s: Vec<String> = f
                    .stages
                    .iter()
                    .map(|(s, ms)| format!("{s} {ms:.2}"))
                    .collect();
                let c = &f.first;
                stage_lines.push(format!(
                    "{kind} {n} {name}: {} (nodes visited {}, subtrees hidden {}, polygons hidden {}, triangles drawn {}, samples covered {}, shaded {})",
                    s.join(", "),
                    c.get("bsp_nodes_visited"),
                    c.get("bsp_subtrees_hidden"),
                    c.get("bsp_polygons_hidden"),
                    c.get("triangles_drawn"),
                    c.get("samples_covered"),
                    c.get("samples_shaded"),
                ));
            }
        }
    }
    if show_stages {
        println!();
        for l in stage_lines {
            println!("{l}");
        }
    }
}
