//! Benchmarks of the list-priority pipeline `bsp-phong` (FvDFH 15.5.2; issue 5), on the scenes
//! of `foley_pipelines::bsp::scenes`: random soups of intersecting triangles and UV spheres.
//!
//! - `bsp build`: the first pass, `build_tree` over the world batch, from 10^2 to 10^5
//!   triangles, each case in a seq/par pair (a one-thread pool against the default pool; the
//!   tree is the same, tested in `build.rs`);
//! - `bsp frame`: one frame of a still scene (the tree kept), `bsp-phong` against
//!   `zbuffer-phong` on the same scene at 512x512, 10^3 and 10^4 triangles.
//!
//! Each answer is checked before it is timed: the tree validates against its batch, the soups
//! split and the spheres barely; a frame keeps the tree, draws triangles and lights the image.
//! `cargo run --release --example bsp_build` prints splits, depth and fragments beside these.
//!
//! Run with `cargo bench --bench bsp`.

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput};
use foley_engine::batch::WorldBatch;
use foley_engine::report::RenderCounts;
use foley_engine::scene::{Framebuffer, MeshData};
use foley_pipelines::PipelineName;
use foley_pipelines::bsp::build::build_tree;
use foley_pipelines::bsp::scenes::{first_frame, soup, sphere};

/// Frame size, pixels.
const SIZE: u32 = 512;

fn scene(kind: &str, n: usize) -> MeshData {
    match kind {
        "soup" => soup(n, 7),
        _ => sphere(n),
    }
}

fn build_benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("bsp build");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a pool");
    for kind in ["soup", "sphere"] {
        for n in [100, 1_000, 10_000, 100_000] {
            let (world, _) = first_frame(scene(kind, n), 16, PipelineName::BspPhong);
            let batch = world.resource::<WorldBatch>().clone();
            let tree = build_tree(&batch);
            tree.validate(&batch).expect("a valid tree");
            let triangles = batch.triangles.len() as u64;
            if kind == "soup" {
                assert!(tree.stats.splits > triangles, "a soup splits");
            } else {
                assert!(tree.stats.splits < triangles, "a sphere barely splits");
            }
            g.throughput(Throughput::Elements(triangles));
            g.bench_function(BenchmarkId::new(format!("{kind}/seq"), n), |b| {
                b.iter(|| one_thread.install(|| build_tree(&batch)))
            });
            g.bench_function(BenchmarkId::new(format!("{kind}/par"), n), |b| {
                b.iter(|| build_tree(&batch))
            });
        }
    }
    g.finish();
}

fn frame_benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("bsp frame");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for kind in ["soup", "sphere"] {
        for n in [1_000, 10_000] {
            for pipeline in [PipelineName::BspPhong, PipelineName::ZBufferPhong] {
                let (mut world, mut recipe) = first_frame(scene(kind, n), SIZE, pipeline);
                recipe.run(&mut world);
                let counts = world.resource::<RenderCounts>();
                assert_eq!(counts.get("bsp_rebuilt"), 0, "a still scene keeps the tree");
                assert!(counts.get("triangles_drawn") > 0);
                let lit = world
                    .query::<&Framebuffer>()
                    .iter(&world)
                    .map(|fb| fb.color.iter().filter(|c| c.max_element() > 0.01).count())
                    .sum::<usize>();
                assert!(lit > (SIZE * SIZE / 20) as usize, "{lit} lit pixels");
                g.bench_function(
                    BenchmarkId::new(format!("{kind}/{}", pipeline.name()), n),
                    |b| b.iter(|| recipe.run(&mut world)),
                );
            }
        }
    }
    g.finish();
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    build_benches(&mut c);
    frame_benches(&mut c);
    c.final_summary();
}
