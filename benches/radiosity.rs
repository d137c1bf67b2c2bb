//! Benchmarks of the radiosity pipeline on the built-in Cornell box at about 1,000 patches
//! (issue 4): one 64x64 hemicube (the target is at most 1 ms per patch per core), the ray-cast
//! rows of one element, and each solver to a relative residual of 1e-3 on the same system
//! (Gauss-Seidel's target: at most 6 sweeps). Each answer is checked before it is timed. The
//! 10,000-patch case runs once, not in a loop: `cargo run --release --example radiosity_bench`.
//!
//! Run with `cargo bench --bench radiosity`.

use std::time::Duration;

use bevy_ecs::prelude::*;
use criterion::Criterion;
use foley::engine::io::load_scene;
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::hemicube::{
    DeltaFormFactors, HemicubeScene, HemicubeScratch, hemicube_row,
};
use foley::pipelines::radiosity::recipe::solve_with;
use foley::pipelines::radiosity::solve::{Status, Stopping};
use foley::pipelines::radiosity::{RadiositySolution, SolverKind};
use foley::{RenderOptions, render_world};

fn cornell(patch_size: &str) -> RadiositySolution {
    let mut world = World::new();
    let loaded = load_scene(&mut world, "cornell-box").expect("built-in");
    let mut o = RenderOptions::new("cornell-box", PipelineName::Radiosity);
    o.width = Some(64);
    o.height = Some(64);
    o.settings.insert("patch_size".into(), patch_size.into());
    let out = render_world(world, &loaded, &o).expect("renders");
    out.world.resource::<RadiositySolution>().clone()
}

fn benches(c: &mut Criterion) {
    let s = cornell("0.15");
    let n = s.mesh.patch_count();
    assert!((800..1500).contains(&n), "{n} patches");
    let scene = HemicubeScene::new(&s.mesh, 1e-5 * 2.0);
    let deltas = DeltaFormFactors::new(64);
    let mut scratch = HemicubeScratch::default();
    let mut row = vec![0.0f32; n];
    // The answer first: the floor's centre element sees about as much as its stored row.
    let e = n / 2;
    hemicube_row(
        &scene,
        &deltas,
        s.mesh.element_centre[e],
        s.mesh.element_normal(e),
        s.mesh.element_patch[e],
        &mut scratch,
        &mut row,
    );
    assert_eq!(row.as_slice(), s.element_form_factors.row(e));
    let mut g = c.benchmark_group(format!("radiosity cornell {n} patches"));
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    g.bench_function("hemicube 64x64, one patch, one core", |b| {
        b.iter(|| {
            row.fill(0.0);
            hemicube_row(
                &scene,
                &deltas,
                s.mesh.element_centre[e],
                s.mesh.element_normal(e),
                s.mesh.element_patch[e],
                &mut scratch,
                &mut row,
            );
        });
    });
    for kind in [
        SolverKind::Jacobi,
        SolverKind::GaussSeidel,
        SolverKind::Progressive,
    ] {
        let stop = Stopping {
            tolerance: 1e-3,
            max_iterations: 1_000_000,
            deadline: None,
        };
        let sol = solve_with(&s, kind, &stop, &mut |_| {});
        assert_eq!(sol.status, Status::Converged);
        if kind == SolverKind::GaussSeidel {
            assert!(sol.iterations <= 6, "{} sweeps", sol.iterations);
        }
        g.bench_function(
            format!("{} to 1e-3 ({} iterations)", kind.name(), sol.iterations),
            |b| b.iter(|| solve_with(&s, kind, &stop, &mut |_| {})),
        );
    }
    g.finish();
}

criterion::criterion_group!(radiosity, benches);
criterion::criterion_main!(radiosity);
