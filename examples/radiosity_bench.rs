//! Radiosity on the Cornell box at about 1,000 and 10,000 patches, each run once (issue 4's
//! benchmarks): hemicube and ray-cast form factors, every solver's iterations and time, and the
//! image's relative L2 error against run time as the patch size varies, against a reference made
//! by converging the 10,000-patch solution to a residual of 1e-6 (the project's own answer,
//! not a path tracer's: it shares the method's bias, see the README).
//!
//! `cargo run --release --example radiosity_bench [-- --quick]` (quick: skips 10,000 patches).
//!
//! `-- --first-image`: progressive refinement without a matrix at about 10^3, 10^4 and 10^5
//! elements: seconds to the first image (the report's `radiosity_first_image_microseconds`:
//! one shot and its image with the ambient term, from the scene loaded; 128^2 display),
//! milliseconds per shot, what a 60 s budget reaches at 10^4 and 10^5, and each run's peak
//! memory.
//!
//! `-- --hemicube`: one thread's milliseconds per hemicube (64 cells across, over an element's
//! centre) at about 10^3, 10^4 and 10^5 elements, on every 97th element, culled and unculled
//! alternately (their rows checked equal bit for bit).
//!
//! `-- --hierarchical EPSILON`: hierarchical radiosity at about 10^4 and 10^5 elements at that
//! `link_epsilon`: links, nodes, bytes, seconds and peak memory.
//!
//! `-- --errors REF.exr`: the Cornell box at the reference's size, 16 spp, for each solver and
//! setting: seconds (everything) and the relative L2 outside the emitters (and whole-image)
//! against REF (e.g. `examples/path_reference` at high spp).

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

/// Peak resident memory of this process so far (Linux `VmHWM`), bytes.
fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Renders the Cornell box with `settings` and an optional time budget; returns the solution
/// and the report.
fn run_report(
    settings: &[(&str, &str)],
    budget: Option<f64>,
) -> (RadiositySolution, foley::engine::report::RenderReport) {
    let mut world = World::new();
    let loaded: LoadedScene = load_scene(&mut world, "cornell-box").expect("built-in");
    let mut o = RenderOptions::new("cornell-box", PipelineName::Radiosity);
    (o.width, o.height, o.time_budget) = (Some(SIZE), Some(SIZE), budget);
    for (k, v) in settings {
        o.settings.insert((*k).to_owned(), (*v).to_owned());
    }
    let out = render_world(world, &loaded, &o).expect("renders");
    let s = out.world.resource::<RadiositySolution>().clone();
    (s, out.report)
}

/// Resets the process's peak resident memory to its current size (Linux `clear_refs` 5), so
/// the next [`peak_memory`] is one run's.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Time to the first image of matrix-free progressive refinement (the report's
/// `radiosity_first_image_microseconds`: one shot and its image with the ambient term, from
/// the scene loaded), the cost of its shots, and at 10^4 and 10^5 elements what a 60 s budget
/// reaches.
fn first_images() {
    println!("progressive refinement, no matrix, hemicube 64, display {SIZE}x{SIZE}:");
    // The Cornell box has about 26.1 / patch_size^2 patches.
    for patch in ["0.16", "0.051", "0.0161"] {
        reset_peak();
        let (s, report) = run_report(
            &[
                ("solver", "progressive"),
                ("patch_size", patch),
                ("max_iterations", "1"),
            ],
            None,
        );
        let n = s.mesh.element_count();
        let first = report.counts["radiosity_first_image_microseconds"] as f64 * 1e-6;
        let peak = peak_memory().map_or(f64::NAN, |b| b as f64 / 1e6);
        let shots = 64;
        let (s64, r64) = run_report(
            &[
                ("solver", "progressive"),
                ("patch_size", patch),
                ("max_iterations", &shots.to_string()),
            ],
            None,
        );
        let per_shot = (s64.seconds.solve - s.seconds.solve) / f64::from(shots - 1);
        let unshot = s64.solution.as_ref().map_or(f64::NAN, |x| x.residual);
        println!(
            "  patch_size {patch:<6} {n:>6} elements: first image {first:.3} s (meshing {:.3} s, \
             solve with the image {:.1} ms; whole render {:.3} s), {:.2} ms per shot, {shots} \
             shots {:.2} s leave {:.1}% unshot; peak memory {peak:.0} MB",
            s.seconds.meshing,
            s.seconds.solve * 1e3,
            report.seconds,
            per_shot * 1e3,
            r64.seconds,
            unshot * 100.0,
        );
    }
    for patch in ["0.051", "0.0161"] {
        reset_peak();
        let (s, report) = run_report(
            &[("solver", "progressive"), ("patch_size", patch)],
            Some(60.0),
        );
        let sol = s.solution.as_ref().expect("solved");
        let peak = peak_memory().map_or(f64::NAN, |b| b as f64 / 1e6);
        println!(
            "  patch_size {patch:<6} {:>6} elements, 60 s budget: {} shots, {:.2}% unshot ({}), \
             total {:.1} s; peak memory {peak:.0} MB",
            s.mesh.element_count(),
            sol.iterations,
            sol.residual * 100.0,
            sol.status.name(),
            report.seconds,
        );
    }
}

/// One thread's milliseconds per hemicube at about 10^3, 10^4 and 10^5 elements, over the
/// centres of every 97th element (floor, walls, ceiling, blocks and light alike), culled by
/// the hierarchy and unculled (every triangle on every face) alternately, each row checked
/// equal bit for bit.
fn hemicubes() {
    use foley::pipelines::radiosity::hemicube::{
        DeltaFormFactors, HemicubeScene, HemicubeScratch, hemicube_row, hemicube_row_unculled,
    };
    println!("hemicube 64 over element centres, one thread, culled / unculled alternately:");
    for patch in ["0.16", "0.051", "0.0161"] {
        let (_, s, _) = run(&[
            ("solver", "progressive"),
            ("patch_size", patch),
            ("max_iterations", "1"),
        ]);
        let m = &s.mesh;
        let t = Instant::now();
        let scene = HemicubeScene::new(m, 1e-5 * 2.0);
        let setup = t.elapsed().as_secs_f64();
        let deltas = DeltaFormFactors::new(64);
        let mut scratch = HemicubeScratch::default();
        let mut row = vec![0.0f32; m.patch_count()];
        let mut unculled = vec![0.0f32; m.patch_count()];
        let (mut culled_s, mut unculled_s, mut count) = (0.0, 0.0, 0usize);
        for e in (0..m.element_count()).step_by(97) {
            let (c, n, p) = (m.element_centre[e], m.element_normal(e), m.element_patch[e]);
            row.fill(0.0);
            let t = Instant::now();
            hemicube_row(&scene, &deltas, c, n, p, &mut scratch, &mut row);
            culled_s += t.elapsed().as_secs_f64();
            unculled.fill(0.0);
            let t = Instant::now();
            hemicube_row_unculled(&scene, &deltas, c, n, p, &mut scratch, &mut unculled);
            unculled_s += t.elapsed().as_secs_f64();
            assert!(
                row.iter()
                    .zip(&unculled)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "element {e}: the culled row differs"
            );
            count += 1;
        }
        println!(
            "  patch_size {patch:<6} {:>6} elements, {:>6} triangles: {:.3} ms per hemicube \
             culled, {:.3} ms unculled ({count} hemicubes, rows equal; hierarchy {} nodes, \
             scene setup {:.1} ms)",
            m.element_count(),
            m.triangles.len(),
            culled_s / count as f64 * 1e3,
            unculled_s / count as f64 * 1e3,
            scene.cull.nodes(),
            setup * 1e3,
        );
    }
}

/// Hierarchical radiosity at about 4 x 10^3, 10^4 and 10^5 elements: links, nodes and their
/// bytes, the seconds of the links and of the solve, and the process's peak memory; Gauss-Seidel
/// on the dense matrix beside it at 4 x 10^3 (where the default rule changes solver).
fn hierarchical(epsilon: &str) {
    println!("hierarchical radiosity, link_epsilon {epsilon}, display {SIZE}x{SIZE}:");
    let (_, s, seconds) = run(&[("solver", "gauss-seidel"), ("patch_size", "0.08")]);
    println!(
        "  gauss-seidel, patch_size 0.08: {} elements, total {seconds:.2} s (form factors {:.2} s)",
        s.mesh.element_count(),
        s.seconds.form_factors
    );
    for patch in ["0.08", "0.051", "0.0195"] {
        reset_peak();
        let (_, s, seconds) = run(&[
            ("solver", "hierarchical"),
            ("patch_size", patch),
            ("link_epsilon", epsilon),
        ]);
        let peak = peak_memory().map_or(f64::NAN, |b| b as f64 / 1e6);
        let sol = s.solution.as_ref().expect("solved");
        println!(
            "  patch_size {patch:<6} {:>6} elements: {} nodes, {} links, {:.0} MB of nodes and \
             links; meshing {:.2} s, links {:.2} s, solve {:.2} s ({} sweeps, {}), total \
             {seconds:.2} s; peak memory {peak:.0} MB",
            s.mesh.element_count(),
            s.hierarchy.nodes.len(),
            s.links.links.len(),
            (s.hierarchy.bytes() + s.links.bytes()) as f64 / 1e6,
            s.seconds.meshing,
            s.seconds.form_factors,
            s.seconds.solve,
            sol.iterations,
            sol.status.name(),
        );
    }
}

/// Error outside the emitters against `reference` for each solver and setting.
fn errors(reference: &std::path::Path) {
    let (w, h, _) = foley::engine::io::image_io::read_exr(reference).expect("reference EXR");
    println!(
        "Cornell box {w}x{h}, 16 spp, against {}: rel L2 outside the emitters (whole image)",
        reference.display()
    );
    println!("| solver | setting | elements | seconds | outside the emitters | whole image |");
    println!("|---|---|---|---|---|---|");
    let cases: &[(&str, &[(&str, &str)])] = &[
        ("gauss-seidel", &[("patch_size", "0.2")]),
        ("gauss-seidel", &[("patch_size", "0.1")]),
        (
            "gauss-seidel",
            &[("patch_size", "0.2"), ("element_size", "0.1")],
        ),
        (
            "gauss-seidel",
            &[("patch_size", "0.2"), ("form_factor", "raycast")],
        ),
        (
            "gauss-seidel",
            &[("patch_size", "0.1"), ("form_factor", "raycast")],
        ),
        ("jacobi", &[("patch_size", "0.2")]),
        ("progressive", &[("patch_size", "0.2")]),
        ("progressive", &[("patch_size", "0.1")]),
        (
            "progressive",
            &[("patch_size", "0.2"), ("element_size", "0.1")],
        ),
        (
            "progressive",
            &[("patch_size", "0.1"), ("element_size", "0.05")],
        ),
        (
            "progressive",
            &[("patch_size", "0.2"), ("form_factor", "raycast")],
        ),
        (
            "progressive",
            &[("patch_size", "0.1"), ("form_factor", "raycast")],
        ),
    ];
    for (solver, settings) in cases {
        let mut world = World::new();
        let loaded: LoadedScene = load_scene(&mut world, "cornell-box").expect("built-in");
        let mut o = RenderOptions::new("cornell-box", PipelineName::Radiosity);
        (o.width, o.height, o.spp) = (Some(w), Some(h), 16);
        o.reference = Some(reference.to_path_buf());
        o.settings.insert("solver".into(), (*solver).into());
        for (k, v) in *settings {
            o.settings.insert((*k).to_owned(), (*v).to_owned());
        }
        let out = render_world(world, &loaded, &o).expect("renders");
        let r = &out.report;
        let setting: Vec<String> = settings.iter().map(|(k, v)| format!("{k}={v}")).collect();
        println!(
            "| {solver} | {} | {} | {:.2} | {:.2}% ({} px) | {:.2}% |",
            setting.join(" "),
            r.counts["elements"],
            r.seconds,
            r.error_outside_emitters
                .map_or(f64::NAN, |e| e.rel_l2 * 100.0),
            r.error_outside_emitters.map_or(0, |e| e.pixels),
            r.error.map_or(f64::NAN, |e| e.rel_l2 * 100.0),
        );
    }
}

/// The command line (see the module doc).
#[derive(clap::Parser)]
struct Args {
    /// Skip the 10,000-patch run (converge the reference at 0.1 m patches).
    #[arg(long)]
    quick: bool,
    /// Only time the first image of matrix-free progressive refinement at 10^3-10^5 elements.
    #[arg(long)]
    first_image: bool,
    /// Only measure error against run time per solver and setting against this reference
    /// (linear EXR).
    #[arg(long, value_name = "REF.exr")]
    errors: Option<std::path::PathBuf>,
    /// Only time one hemicube at about 10^3, 10^4 and 10^5 elements.
    #[arg(long)]
    hemicube: bool,
    /// Only time hierarchical radiosity at about 10^4 and 10^5 elements, at this link_epsilon.
    #[arg(long, value_name = "EPSILON")]
    hierarchical: Option<String>,
}

fn main() {
    let Args {
        quick,
        first_image,
        errors: reference,
        hierarchical: epsilon,
        hemicube,
    } = clap::Parser::parse();
    if hemicube {
        hemicubes();
        return;
    }
    if let Some(epsilon) = epsilon {
        hierarchical(&epsilon);
        return;
    }
    if first_image {
        first_images();
        return;
    }
    if let Some(reference) = reference {
        errors(&reference);
        return;
    }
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
