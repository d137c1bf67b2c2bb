//! The radiosity pipeline against known answers (issue 4): a closed box with B = E / (1 - rho)
//! for rho up to 0.999 and iteration counts against ln(tol) / ln(rho), the sphere's
//! F_ij = A_j / A with every solver, Gauss-Seidel against Jacobi, the ambient term of progressive
//! refinement, the Cornell box, change detection of the two passes, stiff and degenerate input,
//! and determinism across thread counts.

mod common;

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use common::polygons::{box_faces, material, world_of};
use common::*;
use foley::RenderOptions;
use foley::engine::glam::{DVec3, Vec3};
use foley::engine::io::load_scene;
use foley::engine::report::RenderCounts;
use foley::engine::scene::{Camera, Material, MeshData, Patch, RenderSettings, Transform, View};
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::matrix::FormFactorMatrix;
use foley::pipelines::radiosity::solve::progressive::ambient_term;
use foley::pipelines::radiosity::solve::{
    RadiosityEquation, Status, Stopping, solve_gauss_seidel, solve_jacobi, solve_progressive,
};
use foley::pipelines::radiosity::{RadiositySolution, SolverKind};

/// A patch `side` square at height `h` facing the centre of an emitting wall `2 half` square
/// in z = 0 (facing +z, E = pi L_e): the stiff case of a tiny element beside a large one.
struct TinyPatch {
    half: f32,
    h: f32,
    side: f32,
    rho: f32,
    l_e: f32,
}

/// 1 mm, 1 m from a 10 m wall.
const TINY_PATCH: TinyPatch = TinyPatch {
    half: 5.0,
    h: 1.0,
    side: 1e-3,
    rho: 0.5,
    l_e: 1.0,
};

impl TinyPatch {
    /// The wall and the patch with their materials.
    fn polygons(&self) -> Vec<(Vec<Vec3>, Material)> {
        let (half, h, s2) = (self.half, self.h, self.side / 2.0);
        let wall = vec![
            Vec3::new(-half, -half, 0.0),
            Vec3::new(half, -half, 0.0),
            Vec3::new(half, half, 0.0),
            Vec3::new(-half, half, 0.0),
        ];
        let patch = vec![
            Vec3::new(-s2, -s2, h),
            Vec3::new(-s2, s2, h),
            Vec3::new(s2, s2, h),
            Vec3::new(s2, -s2, h),
        ];
        vec![
            (wall, material(0.0, self.l_e)),
            (patch, material(self.rho, 0.0)),
        ]
    }

    /// The closed-form factor from the (differential) patch to the wall: four corner
    /// rectangles.
    fn form_factor(&self) -> f64 {
        let corner = |a: f64, b: f64, c: f64| {
            let (x, y) = (a / c, b / c);
            1.0 / (2.0 * std::f64::consts::PI)
                * (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
                    + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan())
        };
        let (half, h) = (f64::from(self.half), f64::from(self.h));
        4.0 * corner(half, half, h)
    }

    /// The patch's B in `s` is rho E F within 1%.
    fn assert_received(&self, s: &RadiositySolution, label: &str) {
        let exact = self.form_factor();
        let expected = f64::from(self.rho) * std::f64::consts::PI * f64::from(self.l_e) * exact;
        let tiny = (0..s.mesh.element_count())
            .find(|&e| s.mesh.element_area[e] < 1e-5)
            .expect("the tiny element");
        let b = f64::from(s.element_radiosity[tiny].x);
        assert!(
            (b / expected - 1.0).abs() < 0.01,
            "{label}: B {b} vs rho E F = {expected} (F = {exact})"
        );
    }
}

fn options(settings: &[(&str, &str)]) -> RenderOptions {
    let mut o = RenderOptions::new("test", PipelineName::Radiosity);
    o.settings = settings
        .iter()
        .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
        .collect::<BTreeMap<_, _>>();
    o
}

/// Renders and returns the solution with the report's counts.
fn solve(world: World, settings: &[(&str, &str)]) -> (RadiositySolution, foley::RenderOutput) {
    let out = render_with(world, &options(settings));
    (out.world.resource::<RadiositySolution>().clone(), out)
}

/// The Cornell box at 64 x 64 with `settings`.
fn cornell(settings: &[(&str, &str)]) -> (RadiositySolution, foley::RenderOutput) {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let mut o = options(settings);
    o.width = Some(64);
    o.height = Some(64);
    let out = render_with(world, &o);
    (out.world.resource::<RadiositySolution>().clone(), out)
}

#[test]
fn closed_box_reaches_e_over_one_minus_rho_with_iterations_as_ln_tol_over_ln_rho() {
    let tol: f64 = 1e-6;
    eprintln!("rho      solver        iterations  ln(tol)/ln(rho)  max |B/(E/(1-rho)) - 1|");
    for rho in [0.5f32, 0.9, 0.99, 0.999] {
        let e = 1.0f32;
        let faces: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
            .into_iter()
            .map(|f| (f.to_vec(), material(rho, e / std::f32::consts::PI)))
            .collect();
        let predicted = (tol.ln() / f64::from(rho).ln()).ceil();
        let mut counts = Vec::new();
        for solver in ["jacobi", "gauss-seidel", "progressive"] {
            // Progressive refinement's shots each move one patch: allow many.
            let cap = if solver == "progressive" {
                "10000000"
            } else {
                "100000"
            };
            let (s, out) = solve(
                world_of(&faces),
                &[
                    ("patch_size", "0.5"),
                    ("solver", solver),
                    ("tolerance", "1e-6"),
                    ("max_iterations", cap),
                ],
            );
            let sol = s.solution.as_ref().expect("solved");
            assert_eq!(sol.status, Status::Converged, "rho {rho} {solver}");
            // Every row of a closed box sums to 1 (progressive refinement keeps no matrix).
            if solver != "progressive" {
                assert!((s.checks.row_sum_min - 1.0).abs() < 1e-5, "{:?}", s.checks);
                assert!((s.checks.row_sum_max - 1.0).abs() < 1e-5, "{:?}", s.checks);
                assert_eq!(s.checks.self_max, 0.0);
            }
            let exact = e / (1.0 - rho);
            let worst = sol
                .radiosity
                .iter()
                .map(|b| (f64::from(b.x) / f64::from(exact) - 1.0).abs())
                .fold(0.0, f64::max);
            // The residual tolerance bounds the error by tol / (1 - rho), plus f32 rounding.
            let bound = 1e-6 / (1.0 - f64::from(rho)) * 4.0 + 2e-4;
            // Progressive refinement shoots by hemicubes over the patches: F_pe from a patch's
            // centre, with reciprocity for the elements' share, sums to A_e over the shooters
            // only within the hemicube's discretisation (a few 1e-3), so B is uniform to that;
            // shooting conserves energy, so the area mean (the energy balance below) is exact
            // and that error is not amplified by 1 / (1 - rho).
            let b_bound = if solver == "progressive" { 5e-3 } else { bound };
            assert!(
                worst < b_bound,
                "rho {rho} {solver}: error {worst} > {b_bound}"
            );
            // Energy balance: emitted power = absorbed power, sum A E = sum A (1-rho) H.
            let emitted: f64 = s.mesh.patch_area.iter().map(|&a| f64::from(a * e)).sum();
            let absorbed: f64 = (0..s.mesh.patch_count())
                .map(|p| {
                    let h = f64::from(sol.radiosity[p].x - e) / f64::from(rho);
                    f64::from(s.mesh.patch_area[p]) * f64::from(1.0 - rho) * h
                })
                .sum();
            assert!(
                (absorbed / emitted - 1.0).abs() < bound,
                "rho {rho} {solver}: absorbed {absorbed} emitted {emitted}"
            );
            assert_eq!(out.report.counts["radiosity_converged"], 1);
            eprintln!(
                "{rho:<8} {solver:<13} {:>10}  {predicted:>15}  {worst:.2e}",
                sol.iterations
            );
            counts.push(sol.iterations);
        }
        // Jacobi on a uniform closed box shrinks the residual by exactly rho per sweep
        // (B = E, then each sweep adds one more bounce: the residual after k sweeps is
        // rho^(k+1) ||E||), so it needs ln(tol)/ln(rho) sweeps, less one.
        assert!(
            // (f32 row sums a few 1e-7 below 1 shave a sweep or two off the stiffest case)
            (counts[0] as f64 - predicted).abs() <= 2.0 + 5e-4 * predicted,
            "rho {rho}: Jacobi {} sweeps, ln(tol)/ln(rho) = {predicted}",
            counts[0]
        );
        // The issue expects "Gauss-Seidel needs about ln(tol)/ln(rho) sweeps": that is Jacobi's
        // count (one bounce per sweep); the counting is right (sweeps, as Jacobi's match) and
        // Gauss-Seidel needs about half. Why: the slow error is the near-constant mode of F
        // (eigenvalue 1 in a closed scene). In a sweep, patch i gathers the part of its row
        // below the diagonal from values already updated in this sweep; F of a uniform box is
        // symmetric, so that is half the row on average. For an error e in that mode,
        // lambda e = rho (L lambda e + U e) with L 1 = U 1 = 1/2 gives
        // lambda = rho / (2 - rho) = rho^2 (1 + O((1 - rho)^2)): Gauss-Seidel's step squares
        // Jacobi's, and needs ln(tol) / ln(rho / (2 - rho)), about ln(tol) / (2 ln rho), sweeps
        // (6908 at rho = 0.999, tol 1e-6; measured 7000, within 2%: the rate holds once the
        // error has settled into that mode). The same holds for two facing plates, where the GS step is
        // exactly rho^2, and (numerically) for the 6-face box at every rho here.
        let gs_predicted = (tol.ln() / (f64::from(rho) / (2.0 - f64::from(rho))).ln()).ceil();
        eprintln!("{rho:<8} gauss-seidel predicted ln(tol)/ln(rho/(2-rho)) = {gs_predicted}");
        assert!(
            (counts[1] as f64 - gs_predicted).abs() <= 2.0 + 0.05 * gs_predicted,
            "rho {rho}: Gauss-Seidel {} sweeps, ln(tol)/ln(rho/(2-rho)) = {gs_predicted}",
            counts[1]
        );
        assert!(counts[1] <= counts[0], "rho {rho}: Gauss-Seidel {counts:?}");
    }
}

/// Unequal patches on a sphere: F_ij = A_j / A for every pair (the patch sees itself too).
fn sphere_system(n: usize) -> (FormFactorMatrix, Vec<f32>, Vec<Vec3>, Vec<Vec3>) {
    let area: Vec<f32> = (0..n).map(|i| 0.1 + (i * 7 % 13) as f32 * 0.37).collect();
    let total: f32 = area.iter().sum();
    let mut f = FormFactorMatrix::zeros(n, n);
    for row in f.data.chunks_exact_mut(n) {
        for (x, a) in row.iter_mut().zip(&area) {
            *x = a / total;
        }
    }
    let emission = (0..n)
        .map(|i| {
            Vec3::new(
                (i % 3) as f32,
                (i % 5) as f32 * 0.5,
                if i == 4 { 9.0 } else { 0.0 },
            )
        })
        .collect();
    (f, area, vec![Vec3::splat(0.7); n], emission)
}

#[test]
fn inside_a_sphere_every_solver_meets_e_plus_rho_b_mean() {
    let (f, area, rho, emission) = sphere_system(40);
    let eq = RadiosityEquation {
        form_factors: &f,
        area: &area,
        reflectance: &rho,
        emission: &emission,
    };
    let total: f32 = area.iter().sum();
    let e_mean: Vec3 = area
        .iter()
        .zip(&emission)
        .map(|(a, e)| *a * *e)
        .sum::<Vec3>()
        / total;
    let b_mean = e_mean / (1.0 - 0.7);
    let stop = Stopping {
        tolerance: 1e-7,
        max_iterations: 1_000_000,
        deadline: None,
    };
    for (name, sol) in [
        ("jacobi", solve_jacobi(&eq, &stop, &mut |_| {})),
        ("gauss-seidel", solve_gauss_seidel(&eq, &stop, &mut |_| {})),
        ("progressive", solve_progressive(&eq, &stop, 0, &mut |_| {})),
    ] {
        assert_eq!(sol.status, Status::Converged, "{name}");
        for (i, b) in sol.radiosity.iter().enumerate() {
            let want = emission[i] + 0.7 * b_mean;
            assert!(
                rel_diff(*b, want, 1e-3) < 1e-4,
                "{name} patch {i}: {b} vs {want}"
            );
        }
    }
}

#[test]
fn hemicube_inside_a_meshed_sphere_gives_a_j_over_a() {
    // An inward-facing UV sphere: the hemicube from each facet sees F_ij close to A_j / A.
    let mut sphere = foley::engine::io::primitives::uv_sphere(1.0, 10, 16);
    for t in sphere.indices.chunks_exact_mut(3) {
        t.swap(1, 2);
    }
    let mut world = World::new();
    spawn_mesh(&mut world, sphere, Transform::default(), material(0.5, 0.1));
    ortho_camera(&mut world, Vec3::ZERO, -Vec3::Z, Vec3::Y, 1.0, 16, 16);
    let (s, _) = solve(
        world,
        &[("patch_size", "10"), ("hemicube_resolution", "128")],
    );
    let f = s.patch_matrix();
    let total: f32 = s.mesh.patch_area.iter().sum();
    let (mut diff, mut sum) = (0.0f64, 0.0f64);
    for i in 0..f.rows {
        for j in 0..f.cols {
            if i != j {
                let exact = f64::from(s.mesh.patch_area[j] / total);
                diff += (f64::from(f.get(i, j)) - exact).abs();
                sum += exact;
            }
        }
    }
    let rel = diff / sum;
    eprintln!(
        "sphere of {} facets: mean |F_ij - A_j/A| / (A_j/A) = {rel:.4}",
        f.rows
    );
    // Flat facets are not the sphere, and each misses itself (A_i/A): a few percent.
    assert!(rel < 0.08, "{rel}");
    assert!(s.checks.row_sum_max <= 1.0 + 1e-5, "{:?}", s.checks);
}

#[test]
fn gauss_seidel_needs_fewer_sweeps_than_jacobi_and_at_most_6_on_the_cornell_box() {
    let (s, _) = cornell(&[("patch_size", "0.15")]);
    let patches = s.mesh.patch_count();
    assert!(patches > 800, "{patches}");
    let stop = Stopping {
        tolerance: 1e-3,
        max_iterations: 1000,
        deadline: None,
    };
    let solve_as =
        |k: SolverKind| foley::pipelines::radiosity::recipe::solve_with(&s, k, &stop, &mut |_| {});
    let gs = solve_as(SolverKind::GaussSeidel);
    let jacobi = solve_as(SolverKind::Jacobi);
    let shots = foley::pipelines::radiosity::recipe::solve_with(
        &s,
        SolverKind::Progressive,
        &Stopping {
            max_iterations: 1_000_000,
            ..stop
        },
        &mut |_| {},
    );
    eprintln!(
        "Cornell box, {patches} patches, tol 1e-3: Gauss-Seidel {} sweeps, Jacobi {}, progressive {} shots",
        gs.iterations, jacobi.iterations, shots.iterations
    );
    assert!(gs.iterations < jacobi.iterations);
    assert!(gs.iterations <= 6, "{}", gs.iterations);
    for x in [&gs, &jacobi, &shots] {
        assert_eq!(x.status, Status::Converged);
    }
}

#[test]
fn the_ambient_term_brings_early_progressive_images_closer_to_the_converged_one() {
    let (s, _) = cornell(&[("patch_size", "0.2")]);
    let eq = RadiosityEquation {
        form_factors: s.patch_matrix(),
        area: &s.mesh.patch_area,
        reflectance: &s.patch_reflectance,
        emission: &s.patch_emission,
    };
    let stop = Stopping {
        tolerance: 1e-6,
        max_iterations: 1_000_000,
        deadline: None,
    };
    let converged = solve_gauss_seidel(&eq, &stop, &mut |_| {}).radiosity;
    let error = |b: &[DVec3]| {
        let (mut d, mut n) = (0.0f64, 0.0f64);
        for i in 0..b.len() {
            let a = f64::from(eq.area[i]);
            d += a * (b[i] - converged[i].as_dvec3()).length_squared();
            n += a * converged[i].as_dvec3().length_squared();
        }
        (d / n).sqrt()
    };
    let mut rows = Vec::new();
    let early = Stopping {
        tolerance: 1e-9,
        max_iterations: 64,
        deadline: None,
    };
    solve_progressive(&eq, &early, 0, &mut |step| {
        let plain = error(step.radiosity);
        let amb = ambient_term(eq.area, eq.reflectance, step.unshot_radiosity);
        let with: Vec<DVec3> = step
            .radiosity
            .iter()
            .zip(eq.reflectance)
            .map(|(b, r)| *b + r.as_dvec3() * amb)
            .collect();
        rows.push((step.iteration, plain, error(&with)));
    });
    eprintln!("shot  rel L2 without ambient  with ambient");
    for (k, plain, with) in &rows {
        eprintln!("{k:>4}  {plain:>22.4}  {with:>12.4}");
        assert!(
            with < plain,
            "shot {k}: with ambient {with} >= without {plain}"
        );
    }
    assert!(rows.len() >= 6);
}

#[test]
fn cornell_box_image_is_finite_coloured_and_its_checks_pass() {
    let (s, out) = cornell(&[]);
    let fb = image(&out);
    assert_finite_non_negative(&fb, "radiosity cornell");
    // The red wall (left) is red, the green wall (right) green.
    let left = fb.pixel(4, 32);
    let right = fb.pixel(59, 32);
    assert!(left.x > 2.0 * left.y, "{left}");
    assert!(right.y > 2.0 * right.x, "{right}");
    // The light seen directly has its radiance L_e (18.387 in red).
    let light = fb.pixel(32, 9);
    assert!((light.x - 18.387).abs() < 0.5, "{light}");
    let c = &out.report.counts;
    assert_eq!(c["form_factor_self_max_ppm"], 0);
    assert!(c["form_factor_row_sum_max_ppm"] <= 1_000_010, "{c:?}");
    assert_eq!(c["form_factor_invalid"], 0);
    assert_eq!(c["radiosity_converged"], 1);
    assert!(s.mesh.validate().is_ok());
    // Patch components carry the solution.
    let mut out = out;
    let patches: Vec<Patch> = out
        .world
        .query::<&Patch>()
        .iter(&out.world)
        .cloned()
        .collect();
    assert_eq!(patches.len(), s.mesh.patch_count());
    assert!(
        patches
            .iter()
            .all(|p| p.radiosity.is_finite() && p.area > 0.0)
    );
    let emitters = patches.iter().filter(|p| p.emission.x > 50.0).count();
    assert!(emitters > 0);
}

#[test]
fn raycast_and_hemicube_agree_on_the_cornell_box() {
    let (h, hout) = cornell(&[("patch_size", "0.25")]);
    let (r, rout) = cornell(&[
        ("patch_size", "0.25"),
        ("form_factor", "raycast"),
        ("ray_samples", "4"),
    ]);
    let (hb, rb) = (
        &h.solution.as_ref().unwrap().radiosity,
        &r.solution.as_ref().unwrap().radiosity,
    );
    let (mut d, mut n) = (0.0f64, 0.0f64);
    for i in 0..hb.len() {
        d += f64::from(h.mesh.patch_area[i]) * (hb[i] - rb[i]).as_dvec3().length_squared();
        n += f64::from(h.mesh.patch_area[i]) * hb[i].as_dvec3().length_squared();
    }
    let rel = (d / n).sqrt();
    eprintln!(
        "hemicube vs raycast radiosities: rel L2 {rel:.4}; reciprocity hemicube {:.4}, raycast {:.4}",
        h.checks.reciprocity, r.checks.reciprocity
    );
    assert!(rel < 0.05, "{rel}");
    // Few visibility rays per pair count a partly hidden patch whole or not at all: row sums
    // scatter a little around their true values.
    eprintln!("raycast row sums {:?}", r.checks);
    assert!(r.checks.row_sum_max < 1.1);
    assert_finite_non_negative(&image(&hout), "hemicube");
    assert_finite_non_negative(&image(&rout), "raycast");
}

#[test]
fn a_camera_move_reruns_only_the_display_pass() {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    for mut camera in world.query::<&mut Camera>().iter_mut(&mut world) {
        camera.width = 32;
        camera.height = 32;
    }
    world.insert_resource(RenderSettings::default());
    let mut recipe = radiosity_recipe(&mut world);
    let mut run = |world: &mut World| {
        recipe.run(world);
        let c = world.resource::<RenderCounts>();
        let camera = world.resource::<View>().camera.expect("camera");
        let fb = world
            .get::<foley::engine::scene::Framebuffer>(camera)
            .unwrap()
            .clone();
        (
            c.get("radiosity_first_pass"),
            c.get("radiosity_first_pass_runs"),
            fb,
        )
    };
    let (ran, runs, first) = run(&mut world);
    assert_eq!((ran, runs), (1, 1));
    let camera = world
        .query_filtered::<Entity, With<Camera>>()
        .iter(&world)
        .next()
        .unwrap();
    world.get_mut::<Transform>(camera).unwrap().translation.x += 0.3;
    let (ran, runs, moved) = run(&mut world);
    assert_eq!((ran, runs), (0, 1), "a camera move reran the first pass");
    assert_ne!(first.color, moved.color);
    let patches = world.query::<&Patch>().iter(&world).count();
    // A material changed: the first pass reruns.
    let mesh = world
        .query_filtered::<Entity, With<Material>>()
        .iter(&world)
        .next()
        .unwrap();
    world.get_mut::<Material>(mesh).unwrap().od *= 0.5;
    let (ran, runs, _) = run(&mut world);
    assert_eq!((ran, runs), (1, 2));
    assert_eq!(
        world.query::<&Patch>().iter(&world).count(),
        patches,
        "patches replaced"
    );
    let (ran, runs, _) = run(&mut world);
    assert_eq!((ran, runs), (0, 2));
}

#[test]
fn stiff_and_degenerate_scenes_stay_finite() {
    // rho = 0: B = E exactly (nothing is reflected).
    let faces: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
        .into_iter()
        .enumerate()
        .map(|(i, f)| (f.to_vec(), material(0.0, if i == 0 { 1.0 } else { 0.0 })))
        .collect();
    let (s, _) = solve(world_of(&faces), &[("patch_size", "0.5")]);
    let sol = s.solution.as_ref().unwrap();
    for (p, b) in sol.radiosity.iter().enumerate() {
        assert!((*b - s.patch_emission[p]).abs().max_element() < 1e-6);
    }

    // No emitters: black, not NaN.
    let dark: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
        .into_iter()
        .map(|f| (f.to_vec(), material(0.8, 0.0)))
        .collect();
    for solver in ["jacobi", "gauss-seidel", "progressive"] {
        let (s, out) = solve(
            world_of(&dark),
            &[("patch_size", "0.5"), ("solver", solver)],
        );
        assert!(s.vertex_radiance.iter().all(|l| *l == Vec3::ZERO));
        let fb = image(&out);
        assert!(fb.color.iter().all(|c| *c == Vec3::ZERO), "{solver}");
    }

    // A tiny patch on a large floor under a light, and degenerate triangles beside them.
    let floor = vec![
        Vec3::new(-10.0, 0.0, 10.0),
        Vec3::new(10.0, 0.0, 10.0),
        Vec3::new(10.0, 0.0, -10.0),
        Vec3::new(-10.0, 0.0, -10.0),
    ];
    let tiny = vec![
        Vec3::new(0.0, 1e-3, 0.0),
        Vec3::new(1e-3, 1e-3, 0.0),
        Vec3::new(1e-3, 1e-3, -1e-3),
        Vec3::new(0.0, 1e-3, -1e-3),
    ];
    let light = vec![
        Vec3::new(-1.0, 3.0, -1.0),
        Vec3::new(1.0, 3.0, -1.0),
        Vec3::new(1.0, 3.0, 1.0),
        Vec3::new(-1.0, 3.0, 1.0),
    ];
    let make = || {
        let mut world = world_of(&[
            (floor.clone(), material(0.9, 0.0)),
            (tiny.clone(), material(0.5, 0.0)),
            (light.clone(), material(0.0, 10.0)),
        ]);
        let sliver = MeshData {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::Y],
            normals: vec![Vec3::Z; 4],
            uvs: Vec::new(),
            uvs1: Vec::new(),
            colors: Vec::new(),
            tangents: Vec::new(),
            indices: vec![0, 1, 2, 0, 0, 3],
        };
        spawn_mesh(&mut world, sliver, Transform::default(), material(0.5, 0.0));
        world
    };
    for method in ["hemicube", "raycast"] {
        let (s, out) = solve(make(), &[("patch_size", "2"), ("form_factor", method)]);
        assert_eq!(s.mesh.degenerate, 2, "{method}");
        assert!(
            s.checks.row_sum_max <= 1.0 + 1e-4,
            "{method} {:?}",
            s.checks
        );
        assert_eq!(s.checks.invalid, 0);
        let sol = s.solution.as_ref().unwrap();
        assert!(sol.radiosity.iter().all(|b| b.is_finite()));
        let tiny_patch = (0..s.mesh.patch_count())
            .find(|&p| s.mesh.patch_area[p] < 1e-5)
            .expect("the tiny patch");
        assert!(
            sol.radiosity[tiny_patch].x > 0.0,
            "{method}: the tiny patch is lit"
        );
        assert_finite_non_negative(&image(&out), method);
    }
}

#[test]
fn divergence_is_reported_not_hung() {
    // Row sums of 1.01 with rho = 0.999: rho F has spectral radius above 1.
    let n = 12;
    let mut f = FormFactorMatrix::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            if i != j {
                f.data[i * n + j] = 1.01 / (n - 1) as f32;
            }
        }
    }
    let area = vec![1.0; n];
    let rho = vec![Vec3::splat(0.999); n];
    let e = vec![Vec3::ONE; n];
    let eq = RadiosityEquation {
        form_factors: &f,
        area: &area,
        reflectance: &rho,
        emission: &e,
    };
    let stop = Stopping {
        tolerance: 1e-3,
        max_iterations: 10_000_000,
        deadline: None,
    };
    for sol in [
        solve_jacobi(&eq, &stop, &mut |_| {}),
        solve_gauss_seidel(&eq, &stop, &mut |_| {}),
        solve_progressive(&eq, &stop, 0, &mut |_| {}),
    ] {
        assert_eq!(sol.status, Status::Diverged);
        assert!(sol.iterations < 100_000, "{}", sol.iterations);
    }
}

#[test]
fn reflectance_of_one_is_refused_naming_the_material() {
    let faces: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
        .into_iter()
        .map(|f| {
            let mut m = material(0.5, 0.1);
            m.name = "too-bright".into();
            m.od = Vec3::new(0.5, 1.2, 0.5);
            (f.to_vec(), m)
        })
        .collect();
    let loaded = foley::engine::io::LoadedScene {
        name: "test".into(),
        warnings: Vec::new(),
    };
    let err = foley::render_world(world_of(&faces), &loaded, &options(&[]))
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("too-bright") && err.contains("rho"), "{err}");
    for (k, v) in [
        ("solver", "cholesky"),
        ("hemicube_resolution", "63"),
        ("patch_size", "-1"),
        ("tolerance", "2"),
        ("form_factor", "magic"),
        ("patch_size", "0.0001"),
    ] {
        let fine = vec![(faces[0].0.clone(), material(0.5, 0.1))];
        let err = foley::render_world(world_of(&fine), &loaded, &options(&[(k, v)]))
            .err()
            .unwrap_or_else(|| panic!("{k}={v} accepted"))
            .to_string();
        assert!(err.contains(k), "{k}={v}: {err}");
    }
}

#[test]
fn same_image_for_any_thread_count() {
    for method in ["hemicube", "raycast"] {
        let render_on = |threads: usize| {
            let mut world = World::new();
            load_scene(&mut world, "cornell-box").expect("built-in");
            let mut o = options(&[("patch_size", "0.3"), ("form_factor", method)]);
            o.width = Some(48);
            o.height = Some(48);
            o.threads = Some(threads);
            let out = render_with(world, &o);
            (
                image(&out).color,
                out.world
                    .resource::<RadiositySolution>()
                    .element_form_factors
                    .clone(),
            )
        };
        let (a, fa) = render_on(1);
        let (b, fb) = render_on(3);
        assert!(
            fa == fb,
            "{method}: form factors differ across thread counts"
        );
        assert!(a == b, "{method}: images differ across thread counts");
    }
}

#[test]
fn punctual_lights_are_shot_onto_the_patches_with_shadows() {
    // A floor under a point light of 1 W/sr at 1 m, with a small occluding card between them
    // off-centre: B = rho I cos^3(theta) / h^2 where lit, 0 in the card's shadow.
    let floor = vec![
        Vec3::new(-2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, -2.0),
        Vec3::new(-2.0, 0.0, -2.0),
    ];
    // A card facing up at y = 0.5 over x in [0.5, 1], z in [-0.25, 0.25]: its shadow falls on
    // x in [1, 2] of the floor.
    let card = vec![
        Vec3::new(0.5, 0.5, 0.25),
        Vec3::new(1.0, 0.5, 0.25),
        Vec3::new(1.0, 0.5, -0.25),
        Vec3::new(0.5, 0.5, -0.25),
    ];
    let mut world = world_of(&[(floor, material(0.5, 0.0)), (card, material(0.0, 0.0))]);
    world.spawn((
        Transform::from_translation(Vec3::new(0.0, 1.0, 0.0)),
        foley::engine::scene::PointLight {
            intensity: Vec3::ONE,
            attenuation: foley::engine::scene::Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    let (s, out) = solve(world, &[("patch_size", "0.125")]);
    assert!(
        out.report
            .systems
            .iter()
            .any(|n| n == "shoot_punctual_lights")
    );
    let sol = s.solution.as_ref().unwrap();
    let mut lit = 0;
    for p in 0..s.mesh.patch_count() {
        let c = s.mesh.patch_centre[p];
        if c.y.abs() > 1e-6 {
            continue;
        }
        let d2 = c.length_squared() - 2.0 * c.y + 1.0;
        let cos = 1.0 / d2.sqrt();
        let direct = 0.5 * cos / d2;
        let b = sol.radiosity[p].x;
        let in_shadow = c.x > 1.1 && c.x < 1.9 && c.z.abs() < 0.2 * c.x;
        if in_shadow {
            assert!(
                b < 0.05 * direct,
                "patch at {c} is in the card's shadow: {b}"
            );
        } else if c.x < 0.4 {
            // Only the floor reflects (the card is black): B is the direct term alone.
            assert!(
                (b - direct).abs() < 0.03 * direct,
                "patch at {c}: {b} vs {direct}"
            );
            lit += 1;
        }
    }
    assert!(lit > 100, "{lit}");
}

/// Relative L2 between two images.
fn image_rel_l2(a: &[Vec3], b: &[Vec3]) -> f64 {
    let (mut d, mut n) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        d += (*x - *y).as_dvec3().length_squared();
        n += y.as_dvec3().length_squared();
    }
    (d / n).sqrt()
}

#[test]
fn double_sided_walls_wound_outward_light_like_one_sided_walls_wound_inward() {
    // The Cornell box as built in (one-sided, every face wound towards the room), and the same
    // box with every non-emitting surface wound the other way and made double-sided: the room
    // sees the back sides, which must receive and reflect as the fronts did.
    let render = |flip: bool| {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        if flip {
            let mut q = world.query::<(&mut foley::engine::scene::Mesh, &mut Material)>();
            for (mut mesh, mut m) in q.iter_mut(&mut world) {
                if m.emission != Vec3::ZERO {
                    continue;
                }
                let mut data = (*mesh.0).clone();
                for t in data.indices.chunks_exact_mut(3) {
                    t.swap(1, 2);
                }
                for n in &mut data.normals {
                    *n = -*n;
                }
                *mesh = foley::engine::scene::Mesh(std::sync::Arc::new(data));
                m.double_sided = true;
            }
        }
        let mut o = options(&[("patch_size", "0.25")]);
        o.width = Some(64);
        o.height = Some(64);
        let out = render_with(world, &o);
        let s = out.world.resource::<RadiositySolution>().clone();
        (s, image(&out).color)
    };
    let (one, one_image) = render(false);
    let (two, two_image) = render(true);
    let rel = image_rel_l2(&two_image, &one_image);
    eprintln!(
        "double-sided outward walls vs one-sided inward walls: image rel L2 {rel:.2e} ({} vs {} patches)",
        two.mesh.patch_count(),
        one.mesh.patch_count()
    );
    assert!(rel < 0.01, "{rel}");
    // Every double-sided polygon is meshed on both sides.
    let emitting = (0..one.mesh.patch_count())
        .filter(|&p| one.patch_emission[p] != Vec3::ZERO)
        .count();
    assert_eq!(
        two.mesh.patch_count(),
        2 * one.mesh.patch_count() - emitting,
        "patches per side"
    );
    assert!(
        two_image
            .iter()
            .all(|c| c.is_finite() && c.min_element() >= 0.0)
    );
    // The outer sides of the room face nothing: they get no light.
    let sol = two.solution.as_ref().unwrap();
    let f = two.patch_matrix();
    let outer: Vec<usize> = (0..two.mesh.patch_count())
        .filter(|&p| f.row(p).iter().all(|x| *x == 0.0))
        .collect();
    assert!(!outer.is_empty());
    assert!(outer.iter().all(|&p| sol.radiosity[p] == Vec3::ZERO));
}

#[test]
fn progressive_images_are_written_and_every_solver_scores_its_steps_against_a_reference() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cornell_options = |settings: &[(&str, &str)]| {
        let mut o = options(settings);
        o.scene = "cornell-box".into();
        o.width = Some(32);
        o.height = Some(32);
        o
    };
    let run = |o: &RenderOptions| {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        render_with(world, o)
    };
    // The converged image as the reference.
    let reference = dir.path().join("ref.exr");
    let converged = run(&cornell_options(&[("tolerance", "1e-6")]));
    foley::engine::io::image_io::write_exr(&reference, &image(&converged)).expect("exr");
    let frames = dir.path().join("frames");
    for solver in ["progressive", "gauss-seidel", "jacobi"] {
        let _ = std::fs::remove_dir_all(&frames);
        let mut o = cornell_options(&[
            ("solver", solver),
            ("progressive_images", frames.to_str().unwrap()),
        ]);
        o.reference = Some(reference.clone());
        let out = run(&o);
        let conv = &out.report.convergence;
        let mut names: Vec<String> = std::fs::read_dir(&frames)
            .expect("frames written")
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        eprintln!(
            "{solver}: {} images, {} convergence points, errors {:?}",
            names.len(),
            conv.len(),
            conv.iter().map(|c| c.error).collect::<Vec<_>>()
        );
        assert_eq!(
            names.len() as u64,
            out.report.counts["progressive_images_written"]
        );
        // One image per convergence point with an error, named by its iteration.
        let scored: Vec<_> = conv.iter().filter(|c| c.error.is_some()).collect();
        assert_eq!(names.len(), scored.len(), "{solver}");
        for (name, c) in names.iter().zip(&scored) {
            assert_eq!(name, &format!("iteration_{:06}.png", c.iteration));
        }
        // Iterations strictly increase (no repeated last point); the error falls to the end.
        assert!(conv.windows(2).all(|w| w[0].iteration < w[1].iteration));
        let (first, last) = (
            scored[0].error.unwrap(),
            scored.last().unwrap().error.unwrap(),
        );
        assert!(last < first && last < 0.02, "{solver}: {first} -> {last}");
        assert!(names.len() >= 3, "{solver}");
    }
    // A directory that cannot be made is refused, naming the key.
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let bad = file.join("sub");
    let loaded = foley::engine::io::LoadedScene {
        name: "test".into(),
        warnings: Vec::new(),
    };
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let err = foley::render_world(
        world,
        &loaded,
        &options(&[("progressive_images", bad.to_str().unwrap())]),
    )
    .err()
    .expect("refused")
    .to_string();
    assert!(err.contains("progressive_images"), "{err}");
}

#[test]
fn a_spent_time_budget_is_reported_and_the_image_stays_finite() {
    for solver in ["progressive", "gauss-seidel"] {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        let mut o = options(&[("solver", solver), ("patch_size", "0.2")]);
        o.width = Some(32);
        o.height = Some(32);
        o.time_budget = Some(1e-9);
        let out = render_with(world, &o);
        let c = &out.report.counts;
        assert_eq!(c["radiosity_time_budget"], 1, "{solver}");
        assert_eq!(c["radiosity_converged"], 0, "{solver}");
        assert_finite_non_negative(&image(&out), solver);
    }
}

#[test]
fn an_unconverged_solve_says_what_its_image_shows() {
    // Four shots or sweeps leave most of the energy unsolved: the gathering solver's image is
    // too dark, progressive refinement's carries the unshot energy as the ambient term.
    for (solver, ambient, says) in [
        ("gauss-seidel", "on", "darker than the solution"),
        ("progressive", "off", "darker than the solution"),
        ("progressive", "on", "ambient term"),
    ] {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        let mut o = options(&[
            ("solver", solver),
            ("ambient", ambient),
            ("max_iterations", "4"),
        ]);
        o.width = Some(16);
        o.height = Some(16);
        let out = render_with(world, &o);
        assert_eq!(out.report.counts["radiosity_converged"], 0, "{solver}");
        let warnings: Vec<&String> = out
            .report
            .warnings
            .iter()
            .filter(|w| w.contains("did not converge"))
            .collect();
        assert_eq!(
            warnings.len(),
            1,
            "{solver} ambient {ambient}: {:?}",
            out.report.warnings
        );
        assert!(
            warnings[0].contains(says),
            "{solver} ambient {ambient}: {}",
            warnings[0]
        );
    }
}

/// `--reference`'s second figure: the emitter's pixels and a 1-pixel ring are left out. A
/// reference that differs from the render only on the emitter's pixels has a whole-image error
/// and none outside; one wrong wall pixel shows outside.
#[test]
fn reference_error_outside_the_emitters_leaves_out_the_emitter_and_its_ring() {
    use foley::engine::io::image_io::write_exr;
    use foley::engine::metrics::{EMITTER_RING, outside_emitters};
    use foley::pipelines::emitter_pixels::emitter_pixels;
    let (_, out) = cornell(&[]);
    let fb = out.framebuffer().clone();
    let emitter = emitter_pixels(
        out.world.resource::<foley::engine::batch::WorldBatch>(),
        out.world.resource::<View>(),
    );
    let n = emitter.len();
    let lit = emitter.iter().filter(|e| **e).count();
    // The ceiling light is in view, and small.
    assert!(lit > 0 && lit < n / 20, "{lit} emitter pixels of {n}");
    // Every emitter pixel is brighter than every pixel outside the mask (it is the light).
    let keep = outside_emitters(&emitter, fb.width, EMITTER_RING);
    let dimmest_emitter = (0..n)
        .filter(|&i| emitter[i])
        .map(|i| fb.color[i].max_element())
        .fold(f32::INFINITY, f32::min);
    let brightest_outside = (0..n)
        .filter(|&i| keep[i])
        .map(|i| fb.color[i].max_element())
        .fold(0.0, f32::max);
    assert!(
        dimmest_emitter > brightest_outside,
        "{dimmest_emitter} vs {brightest_outside}"
    );

    let dir = tempfile::tempdir().expect("temp dir");
    let reference_with = |change: &dyn Fn(&mut Vec<Vec3>)| {
        let mut r = fb.clone();
        change(&mut r.color);
        let path = dir.path().join("reference.exr");
        write_exr(&path, &r).expect("EXR");
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        let mut o = options(&[]);
        (o.width, o.height, o.reference) = (Some(64), Some(64), Some(path));
        render_with(world, &o).report
    };
    // Emitter pixels twice as bright in the reference.
    let report = reference_with(&|c| {
        for (p, e) in c.iter_mut().zip(&emitter) {
            if *e {
                *p *= 2.0;
            }
        }
    });
    let (whole, outside) = (
        report.error.unwrap(),
        report.error_outside_emitters.unwrap(),
    );
    assert!(whole.rel_l2 > 0.1, "{whole:?}");
    assert_eq!(outside.rel_l2, 0.0, "{outside:?}");
    assert_eq!(outside.pixels, keep.iter().filter(|k| **k).count());
    assert!(outside.pixels < n - lit, "the ring is left out too");
    // One kept pixel 50 % too bright: seen outside, with its closed-form norm.
    let i = (0..n)
        .rev()
        .find(|&i| keep[i] && fb.color[i].max_element() > 0.0)
        .unwrap();
    let report = reference_with(&|c| c[i] *= 1.5);
    let outside = report.error_outside_emitters.unwrap();
    let norm: f64 = (0..n)
        .filter(|&j| keep[j])
        .map(|j| {
            let r = fb.color[j] * if j == i { 1.5 } else { 1.0 };
            f64::from(r.length_squared())
        })
        .sum::<f64>()
        .sqrt();
    let expected = f64::from((fb.color[i] * 0.5).length()) / norm;
    assert!(
        (outside.rel_l2 - expected).abs() <= 1e-3 * expected,
        "{} vs {expected}",
        outside.rel_l2
    );
}

/// Area-weighted relative L2 distance between two element radiosity vectors.
fn element_distance(s: &RadiositySolution, a: &[Vec3], b: &[Vec3]) -> f64 {
    let (mut d, mut n) = (0.0f64, 0.0f64);
    for e in 0..a.len() {
        let w = f64::from(s.mesh.element_area[e]);
        d += w * f64::from((a[e] - b[e]).length_squared());
        n += w * f64::from(b[e].length_squared());
    }
    (d / n).sqrt()
}

/// Progressive refinement as Cohen et al. 1988 wrote it keeps no matrix: each shot computes
/// its own row. With ray-cast factors its column is the dense matrix's, so it meets
/// Gauss-Seidel's answer to the tolerance; with hemicubes over the shooters it meets it to the
/// hemicube's discretisation. Its memory is linear in the elements.
#[test]
fn progressive_refinement_shoots_without_a_matrix_and_meets_the_dense_solution() {
    for (method, bound) in [("raycast", 2e-3), ("hemicube", 0.03)] {
        let common = [
            ("form_factor", method),
            ("ray_samples", "1"),
            ("patch_size", "0.3"),
            ("element_size", "0.15"),
            ("tolerance", "1e-5"),
        ];
        let with = |solver: &str| {
            let mut s = common.to_vec();
            s.push(("solver", solver));
            s.push(("max_iterations", "10000000"));
            cornell(&s)
        };
        let (dense, _) = with("gauss-seidel");
        let (shot, out) = with("progressive");
        let elements = shot.mesh.element_count();
        assert!(elements > 2 * shot.mesh.patch_count(), "substructured");
        assert!(shot.element_form_factors.data.is_empty());
        assert!(shot.patch_form_factors.is_none());
        let bytes = out.report.counts["form_factor_bytes"];
        assert!(
            bytes < 64 * elements as u64 + (1 << 20),
            "{method}: {bytes} bytes of rows for {elements} elements"
        );
        assert!(dense.element_form_factors.bytes() > 4 * elements * shot.mesh.patch_count() - 1);
        assert_eq!(out.report.counts["radiosity_converged"], 1, "{method}");
        let d = element_distance(&dense, &shot.element_radiosity, &dense.element_radiosity);
        eprintln!(
            "{method}: {elements} elements, {} shots, rel L2 against Gauss-Seidel {d:.2e}",
            out.report.counts["iterations"]
        );
        assert!(d < bound, "{method}: {d} >= {bound}");
    }
}

/// The element cap is a memory estimate per solver: under a limit the dense matrix does not fit
/// but the links do, the default solver becomes hierarchical radiosity and an explicit
/// Gauss-Seidel is refused, naming the size; progressive refinement's rows fit in less still.
#[test]
fn the_memory_estimate_picks_the_solver_that_fits() {
    use foley::pipelines::radiosity::{RadiositySettings, memory_estimate};
    let s = RadiositySettings::default();
    // The Cornell box's 16.3 m^2 at patch_size 0.05: about 6,500 elements.
    let elements = 16.3 / 0.0025;
    let dense = memory_estimate(&s, elements, elements);
    let with = |solver| {
        memory_estimate(
            &RadiositySettings {
                solver,
                ..s.clone()
            },
            elements,
            elements,
        )
    };
    let (progressive, hierarchical) = (
        with(SolverKind::Progressive),
        with(SolverKind::Hierarchical),
    );
    assert!(
        progressive < hierarchical,
        "{progressive} vs {hierarchical}"
    );
    assert!(hierarchical * 4.0 < dense, "{hierarchical} vs {dense}");
    // Between the two, with a margin for the scene's true area (the geometric mean).
    let limit = (hierarchical * dense).sqrt() as u64;
    let run = |solver: Option<&str>| {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        let mut settings = vec![
            ("patch_size", "0.05"),
            ("max_iterations", "1"),
            ("link_epsilon", "0.05"),
        ];
        if let Some(solver) = solver {
            settings.push(("solver", solver));
        }
        let mut o = options(&settings);
        (o.width, o.height, o.max_memory) = (Some(16), Some(16), Some(limit));
        let loaded = foley::engine::io::LoadedScene {
            name: "cornell-box".into(),
            warnings: Vec::new(),
        };
        foley::render_world(world, &loaded, &o)
    };
    let out = run(None).expect("hierarchical fits");
    assert_eq!(
        out.world.resource::<RadiositySettings>().solver,
        SolverKind::Hierarchical
    );
    let err = run(Some("gauss-seidel"))
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("patch_size") && err.contains("dense"), "{err}");
}

/// Stiff geometry for every solver: a scene 10^6 m from the origin gives the same B as at the
/// origin (positions are rebased on `WorldOrigin` before meshing), and a 1 mm patch 1 m from a
/// 10 m emitting wall receives `rho E F` with F the closed form (Howell B-3 over the four
/// quadrants) within 1 %.
#[test]
fn far_scenes_and_tiny_patches_keep_their_radiosity_with_every_solver() {
    let far = Transform::from_translation(Vec3::new(1e6, -1e6, 1e6));
    for solver in ["gauss-seidel", "progressive"] {
        let settings = [("patch_size", "0.3"), ("solver", solver)];
        let here = render_with(cornell_world(None, None), &options(&settings));
        let there = render_with(cornell_world(Some(far), None), &options(&settings));
        let (a, b) = (
            here.world.resource::<RadiositySolution>(),
            there.world.resource::<RadiositySolution>(),
        );
        assert_eq!(a.mesh.element_count(), b.mesh.element_count(), "{solver}");
        let d = element_distance(a, &b.element_radiosity, &a.element_radiosity);
        assert!(d < 1e-3, "{solver}: 10^6 m away, rel L2 {d}");
    }

    // Progressive refinement by hemicube shoots from the wall's centre, where a 1 mm patch 1 m
    // away covers a hundredth of a cell: the hemicube's aliasing (Wallace et al. 1989), so it
    // is shot by ray casting here.
    for (solver, method) in [
        ("gauss-seidel", "hemicube"),
        ("gauss-seidel", "raycast"),
        ("progressive", "raycast"),
    ] {
        let (s, _) = solve(
            world_of(&TINY_PATCH.polygons()),
            &[
                ("patch_size", "20"),
                ("solver", solver),
                ("form_factor", method),
                ("ray_samples", "4"),
                ("hemicube_resolution", "256"),
            ],
        );
        TINY_PATCH.assert_received(&s, &format!("{solver} {method}"));
    }
}

/// The ambient `I_a` without a matrix: progressive refinement and hierarchical radiosity cast
/// rays for each element's `sum_j F_ej` (a hemicube each would cost the whole matrix). On a
/// floor and a wall meeting at a right angle, open above, every element's share of the sky
/// matches the closed form (the analytic point-to-polygon factor to the other surface, averaged
/// over the element) within the rays' stratified error, as the dense matrix's row sums do.
#[test]
fn the_ambient_light_without_a_matrix_sees_the_sky_the_closed_form_gives() {
    use foley::pipelines::radiosity::form_factor::point_to_polygon;
    let floor = vec![
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 0.0),
    ];
    let wall = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let (rho, i_a) = (0.6, 0.2);
    let with = |solver: &str| {
        let mut world = world_of(&[
            (floor.clone(), material(rho, 0.0)),
            (wall.clone(), material(rho, 0.0)),
        ]);
        world.insert_resource(foley::engine::scene::Ambient(Vec3::splat(i_a)));
        solve(world, &[("patch_size", "0.25"), ("solver", solver)])
    };
    let sky = std::f32::consts::PI * rho * i_a;
    let (dense, _) = with("gauss-seidel");
    for solver in ["progressive", "hierarchical"] {
        let (shot, out) = with(solver);
        assert!(shot.element_form_factors.data.is_empty(), "{solver}");
        let m = &shot.mesh;
        assert_eq!(
            out.report.counts["ambient_opening_rays"],
            m.element_count() as u64 * 256,
            "{solver}"
        );
        let (mut worst, mut sum) = (0.0f32, 0.0f32);
        for e in 0..m.element_count() {
            let n = m.element_normal(e);
            let other = if n.y > 0.5 { &wall } else { &floor };
            let c = m.element_corners[e].map(|v| m.positions[v as usize]);
            // The element's mean of the point factor: a 12 x 12 midpoint grid (bilinear quad).
            let mut exact = 0.0;
            for i in 0..12 {
                for j in 0..12 {
                    let (u, v) = ((i as f32 + 0.5) / 12.0, (j as f32 + 0.5) / 12.0);
                    let x = (c[0] * (1.0 - u) + c[1] * u) * (1.0 - v)
                        + (c[3] * (1.0 - u) + c[2] * u) * v;
                    exact += point_to_polygon(x, n, other) / 144.0;
                }
            }
            let seen = 1.0 - shot.element_emission[e].x / sky;
            worst = worst.max((seen - exact).abs());
            sum += (seen - exact).abs();
            // The dense matrix's hemicube rows say the same, within the hemicube's own error.
            let dense_seen = 1.0 - dense.element_emission[e].x / sky;
            assert!(
                (dense_seen - exact).abs() < 0.01,
                "element {e}: hemicube {dense_seen}, exact {exact}"
            );
        }
        let mean = sum / m.element_count() as f32;
        eprintln!("{solver}: opening against the closed form: worst {worst:.4}, mean {mean:.4}");
        assert!(
            worst < 0.03 && mean < 0.01,
            "{solver}: worst {worst}, mean {mean}"
        );
    }
}

/// Hierarchical radiosity (Hanrahan, Salzman and Aupperle 1991) at `link_epsilon` 0.001 meets
/// the dense solver on the same ~1,000 elements of the Cornell box within 0.5 % outside the
/// emitters (the dense matrix by ray casting with as many points: leaf-to-leaf links sample
/// the same points, so what differs is the hierarchy's coarser links), with links and nodes but
/// no matrix. (At the default 0.003: 0.76 %; at 0.01: 2.1 %.)
#[test]
fn hierarchical_radiosity_meets_the_dense_solution_outside_the_emitters() {
    use foley::engine::metrics::compare_outside_emitters;
    let common = [("patch_size", "0.2"), ("tolerance", "1e-4")];
    let with = |extra: &[(&str, &str)]| {
        let mut s = common.to_vec();
        s.extend_from_slice(extra);
        cornell(&s)
    };
    let (dense, dense_out) = with(&[
        ("solver", "gauss-seidel"),
        ("form_factor", "raycast"),
        ("ray_samples", "4"),
    ]);
    let (hier, out) = with(&[("solver", "hierarchical"), ("link_epsilon", "0.001")]);
    let elements = hier.mesh.element_count();
    assert!((800..1400).contains(&elements), "{elements} elements");
    assert_eq!(elements, dense.mesh.element_count());
    assert!(hier.element_form_factors.data.is_empty() && hier.patch_form_factors.is_none());
    let c = &out.report.counts;
    assert_eq!(c["radiosity_converged"], 1);
    let (links, nodes) = (c["hierarchical_links"], c["hierarchical_nodes"]);
    // The hierarchy: one leaf per element, fewer than 2 nodes per element.
    assert!(
        nodes as usize >= elements && (nodes as usize) < 2 * elements,
        "{nodes}"
    );
    // Memory: 12 bytes a link and about 100 a node, nothing quadratic.
    let bytes = c["hierarchical_bytes"];
    assert!(
        bytes <= 12 * links + 128 * nodes + 64 * elements as u64,
        "{bytes} bytes"
    );
    assert_eq!(c["form_factor_bytes"], bytes);
    let mask = foley::reference::emitter_mask_of(&out);
    let e = compare_outside_emitters(
        &image(&out).color,
        &image(&dense_out).color,
        &mask,
        image(&out).width,
    );
    eprintln!(
        "{elements} elements, {links} links, {nodes} nodes, {bytes} bytes: rel L2 outside the \
         emitters {:.4} ({} pixels)",
        e.rel_l2,
        mask.iter().filter(|m| !**m).count()
    );
    assert!(e.rel_l2 < 5e-3, "rel L2 {}", e.rel_l2);
}

/// The furnace for hierarchical radiosity: a closed box, every face emitting and reflecting,
/// has B = E / (1 - rho) everywhere; at rho 0.5 within 1 % on every element, at rho 0.999
/// (Jacobi sweeps need ln(tol) / ln(rho), about 6,900, over the cap of 1,000) within 1 % or
/// stopped at the cap with the warning. 1,536 elements at `link_epsilon` 0.001 (coarse links
/// give a leaf its node's mean form factor: at the default 0.003 the worst element is 2.5 %
/// off).
#[test]
fn hierarchical_radiosity_in_the_furnace_reaches_e_over_one_minus_rho_or_says_it_stopped() {
    for rho in [0.5f32, 0.999] {
        let e = 1.0f32;
        let faces: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
            .into_iter()
            .map(|f| (f.to_vec(), material(rho, e / std::f32::consts::PI)))
            .collect();
        let mut o = options(&[
            ("patch_size", "0.0625"),
            ("solver", "hierarchical"),
            ("link_epsilon", "0.001"),
        ]);
        (o.width, o.height) = (Some(16), Some(16));
        let out = render_with(world_of(&faces), &o);
        let s = out.world.resource::<RadiositySolution>();
        let exact = e / (1.0 - rho);
        let worst = s
            .element_radiosity
            .iter()
            .map(|b| (b.x / exact - 1.0).abs())
            .fold(0.0, f32::max);
        let status = s.solution.as_ref().expect("solved").status;
        let warned = out
            .report
            .warnings
            .iter()
            .any(|w| w.contains("did not converge"));
        eprintln!(
            "rho {rho}: {status:?} after {} sweeps, {} links, worst |B / (E/(1-rho)) - 1| = \
             {worst:.2e}",
            out.report.counts["iterations"], out.report.counts["hierarchical_links"]
        );
        if rho == 0.5 {
            assert_eq!(status, Status::Converged);
        }
        assert!(
            (status == Status::Converged && worst < 0.01)
                || (status == Status::IterationCap && warned),
            "rho {rho}: {status:?}, error {worst}, warned {warned}"
        );
    }
}

/// Stiff geometry for hierarchical radiosity: a 1 mm patch 1 m from a 10 m emitting wall
/// receives `rho E F` with F the closed form within 1 %, and the Cornell box 10^6 m from the
/// origin gives the same B.
#[test]
fn hierarchical_radiosity_keeps_tiny_patches_and_far_scenes() {
    let (s, _) = solve(
        world_of(&TINY_PATCH.polygons()),
        &[("patch_size", "20"), ("solver", "hierarchical")],
    );
    TINY_PATCH.assert_received(&s, "hierarchical");

    let far = Transform::from_translation(Vec3::new(1e6, -1e6, 1e6));
    let settings = [("patch_size", "0.3"), ("solver", "hierarchical")];
    let here = render_with(cornell_world(None, None), &options(&settings));
    let there = render_with(cornell_world(Some(far), None), &options(&settings));
    let (a, b) = (
        here.world.resource::<RadiositySolution>(),
        there.world.resource::<RadiositySolution>(),
    );
    assert_eq!(a.mesh.element_count(), b.mesh.element_count());
    assert_eq!(a.links.links.len(), b.links.links.len());
    let d = element_distance(a, &b.element_radiosity, &a.element_radiosity);
    eprintln!("10^6 m away: rel L2 {d:.2e}");
    assert!(d < 1e-3, "10^6 m away, rel L2 {d}");
}

#[test]
fn a_box_standing_in_the_furnace_is_cut_into_the_floor_and_keeps_b_at_e_over_one_minus_rho() {
    // The closed furnace (every surface emits E and reflects rho, so B = E / (1 - rho) on
    // every surface whatever the geometry), with a box standing on its floor: the floor is cut
    // along the box's footprint (D0 lines), the area and the closed form are kept.
    let (rho, e) = (0.5f32, 1.0f32);
    let m = material(rho, e / std::f32::consts::PI);
    let mut faces: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
        .into_iter()
        .map(|f| (f.to_vec(), m.clone()))
        .collect();
    let (lo, hi) = (Vec3::new(0.33, 0.0, 0.37), Vec3::new(0.61, 0.45, 0.7));
    // box_faces winds inward; the box's faces face out.
    faces.extend(box_faces(lo, hi).into_iter().map(|mut f| {
        f.reverse();
        (f.to_vec(), m.clone())
    }));
    let (s, out) = solve(world_of(&faces), &[("patch_size", "0.25")]);
    let counts = &out.report.counts;
    assert!(
        counts.get("contact_segments").copied().unwrap_or(0) >= 4,
        "{counts:?}"
    );
    assert!(
        counts
            .get("polygons_split_at_contacts")
            .copied()
            .unwrap_or(0)
            >= 1,
        "{counts:?}"
    );
    let mesh = &s.mesh;
    mesh.validate().unwrap();
    // The mesh keeps the surfaces' area: the room's 6 m^2 and the box's.
    let d = hi - lo;
    let area = 6.0 + 2.0 * (d.x * d.y + d.y * d.z + d.z * d.x);
    let meshed: f32 = mesh.element_area.iter().sum();
    assert!((meshed - area).abs() < 1e-4 * area, "{meshed} vs {area}");
    // No floor element straddles the footprint: each lies inside it or outside it.
    let inside = |p: Vec3| p.x > lo.x && p.x < hi.x && p.z > lo.z && p.z < hi.z;
    for el in 0..mesh.element_count() {
        if mesh.element_centre[el].y.abs() > 1e-5 {
            continue;
        }
        let corners: Vec<Vec3> = mesh.element_corners[el]
            .iter()
            .filter(|&&c| c != u32::MAX)
            .map(|&c| mesh.positions[c as usize])
            .collect();
        let strictly_inside = corners.iter().filter(|p| inside(**p)).count();
        let outside = corners
            .iter()
            .filter(|p| {
                p.x < lo.x - 1e-5 || p.x > hi.x + 1e-5 || p.z < lo.z - 1e-5 || p.z > hi.z + 1e-5
            })
            .count();
        assert!(
            strictly_inside == 0 || outside == 0,
            "floor element {el} straddles the footprint: {corners:?}"
        );
    }
    // Every element that is not pressed under the box (the floor's footprint and the box's
    // bottom face each other at distance 0) has B = E / (1 - rho).
    let exact = e / (1.0 - rho);
    let mut worst = 0.0f32;
    for (el, b) in s.element_radiosity.iter().enumerate() {
        let c = mesh.element_centre[el];
        if c.y.abs() < 1e-5 && inside(c) {
            continue;
        }
        worst = worst.max((b.x / exact - 1.0).abs());
    }
    assert!(worst < 0.02, "worst |B / (E / (1 - rho)) - 1| = {worst}");
}
