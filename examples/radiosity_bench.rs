//! Radiosity on the Cornell box at about 1,000 and 10,000 patches, each run once (issue 4's
//! benchmarks): hemicube and ray-cast form factors, every solver's iterations and time, and the
//! image's relative L2 error against run time as the patch size varies, against a reference made
//! by converging the 10,000-patch solution to a residual of 1e-6 (the project's own answer,
//! not a path tracer's: it shares the method's bias, see the README).
//!
//! `cargo run --release --example radiosity_bench [-- --quick]` (quick: skips 10,000 patches).

use std::time::Instant;

use bevy_ecs::prelude::*;
use foley::engine::io::{LoadedScene, load_scene};
use foley::engine::metrics::compare;
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::recipe::solve_with;
use foley::pipelines::radiosity::solve::Stopping;
use foley::pipelines::radiosity::{RadiositySolution, SolverKind};
use foley::{RenderOptions, render_world};

const SIZE: u32 = 128;

/// Renders the Cornell box with `settings`; returns the image, the solution and wall seconds.
fn run(settings: &[(&str, &str)]) -> (Vec<foley::engine::glam::Vec3>, RadiositySolution, f64) {
    let mut world = World::new();
    let loaded: LoadedScene = load_scene(&mut world, "cornell-box").expect("built-in");
    let mut o = RenderOptions::new("cornell-box", PipelineName::Radiosity);
    o.width = Some(SIZE);
    o.height = Some(SIZE);
    for (k, v) in settings {
        o.settings.insert((*k).to_owned(), (*v).to_owned());
    }
    let out = render_world(world, &loaded, &o).expect("renders");
    let image = out.framebuffer().color.clone();
    let s = out.world.resource::<RadiositySolution>().clone();
    (image, s, out.report.seconds)
}

fn solvers(s: &RadiositySolution) {
    let threads = rayon::current_num_threads();
    for tol in [1e-3, 1e-6] {
        for kind in [
            SolverKind::Jacobi,
            SolverKind::GaussSeidel,
            SolverKind::Progressive,
        ] {
            let stop = Stopping {
                tolerance: tol,
                max_iterations: if kind == SolverKind::Progressive {
                    100 * s.mesh.patch_count() as u64
                } else {
                    10_000
                },
                deadline: None,
            };
            let t = Instant::now();
            let sol = solve_with(s, kind, &stop, &mut |_| {});
            println!(
                "    {:<13} tol {tol:.0e}: {:>6} iterations, {:>8.1} ms ({threads} threads), residual {:.2e}, {}",
                kind.name(),
                sol.iterations,
                t.elapsed().as_secs_f64() * 1e3,
                sol.residual,
                sol.status.name()
            );
        }
    }
}

/// The command line (see the module doc).
#[derive(clap::Parser)]
struct Args {
    /// Skip the 10,000-patch run (converge the reference at 0.1 m patches).
    #[arg(long)]
    quick: bool,
}

fn main() {
    let Args { quick } = clap::Parser::parse();
    let threads = rayon::current_num_threads();
    println!("Cornell box, {SIZE}x{SIZE}, {threads} threads");
    let fine = if quick { "0.1" } else { "0.05" };
    // The ~10,000-patch run: form factors once, then the solvers, then the reference.
    let (reference, s, seconds) = run(&[("patch_size", fine), ("tolerance", "1e-6")]);
    let n = s.mesh.patch_count();
    println!(
        "patch_size {fine}: {n} patches, hemicube 64: form factors {:.2} s = {:.3} ms per hemicube per core; total {seconds:.2} s; F {:.0} MB; row sums {:.4}..{:.4}, reciprocity {:.4}",
        s.seconds.form_factors,
        s.seconds.form_factors * 1e3 * threads as f64 / s.mesh.element_count() as f64,
        s.element_form_factors.bytes() as f64 / 1e6,
        s.checks.row_sum_min,
        s.checks.row_sum_max,
        s.checks.reciprocity,
    );
    solvers(&s);
    drop(s);

    // ~1,000 patches: both form-factor methods and every solver.
    for method in ["hemicube", "raycast"] {
        let (_, s, seconds) = run(&[("patch_size", "0.15"), ("form_factor", method)]);
        println!(
            "patch_size 0.15, {method}: {} patches, form factors {:.3} s ({:.3} ms per row per core), total {seconds:.3} s, row sums {:.4}..{:.4} (mean {:.4}), reciprocity {:.4}",
            s.mesh.patch_count(),
            s.seconds.form_factors,
            s.seconds.form_factors * 1e3 * threads as f64 / s.mesh.element_count() as f64,
            s.checks.row_sum_min,
            s.checks.row_sum_max,
            s.checks.row_sum_mean,
            s.checks.reciprocity,
        );
        solvers(&s);
    }

    // Error against run time as the patch size and hemicube resolution vary.
    println!("error against the {n}-patch reference (rel L2 of the {SIZE}x{SIZE} image):");
    for (patch, res) in [
        ("0.5", "32"),
        ("0.4", "64"),
        ("0.3", "64"),
        ("0.25", "64"),
        ("0.2", "64"),
        ("0.15", "64"),
        ("0.1", "64"),
    ] {
        let (image, s, seconds) = run(&[("patch_size", patch), ("hemicube_resolution", res)]);
        let e = compare(&image, &reference);
        println!(
            "  patch_size {patch:<5} res {res:<3} {:>5} patches: {seconds:>7.3} s, rel L2 {:.4}, rmse {:.4}",
            s.mesh.patch_count(),
            e.rel_l2,
            e.rmse
        );
    }
}
