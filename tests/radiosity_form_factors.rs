//! Form factors against closed forms (Howell's catalogue; `tests/fixtures/analytic.json`):
//! parallel unit squares (C-11), perpendicular rectangles sharing an edge (C-14) and a
//! differential area to a coaxial disk (B-13), by the hemicube against its resolution and by
//! ray casting against its sample count, through the pipeline's own meshing.

mod common;

use bevy_ecs::prelude::*;
use common::polygons::polygon;
use common::*;
use foley::RenderOptions;
use foley::engine::batch::WorldBatch;
use foley::engine::glam::Vec3;
use foley::engine::scene::{Material, Transform};
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::RadiositySolution;
use foley::pipelines::radiosity::form_factor::{
    differential_area_to_disk, parallel_rectangles, perpendicular_rectangles,
};

/// Receiver (first) and source polygons, each its own object.
fn world_of(receiver: &[Vec3], source: &[Vec3]) -> World {
    let mut world = World::new();
    let m = Material::lambertian(Vec3::splat(0.5));
    let named = Material {
        name: "receiver".into(),
        ..m.clone()
    };
    spawn_mesh(&mut world, polygon(receiver), Transform::default(), named);
    spawn_mesh(&mut world, polygon(source), Transform::default(), m);
    ortho_camera(
        &mut world,
        Vec3::new(3.0, 2.0, 4.0),
        Vec3::ZERO,
        Vec3::Y,
        2.0,
        8,
        8,
    );
    world
}

/// `F` from the receiver object to the source object: the area-weighted sum of the patch
/// matrix's entries.
fn form_factor(world: World, settings: &[(&str, &str)]) -> f64 {
    let mut o = RenderOptions::new("form factors", PipelineName::Radiosity);
    for (k, v) in settings {
        o.settings.insert((*k).to_owned(), (*v).to_owned());
    }
    let out = render_with(world, &o);
    let s = out.world.resource::<RadiositySolution>();
    let batch = out.world.resource::<WorldBatch>();
    let receiver = |p: usize| {
        let o = &batch.objects[s.mesh.patch_object(p) as usize];
        batch.source_materials[o.material as usize].name == "receiver"
    };
    let f = s.patch_matrix();
    let m = &s.mesh;
    let (mut sum, mut area) = (0.0f64, 0.0f64);
    for i in 0..m.patch_count() {
        if !receiver(i) {
            continue;
        }
        let a = f64::from(m.patch_area[i]);
        area += a;
        for j in 0..m.patch_count() {
            if !receiver(j) {
                sum += a * f64::from(f.get(i, j));
            }
        }
    }
    assert_eq!(s.checks.self_max, 0.0);
    sum / area
}

fn parallel_squares() -> World {
    world_of(
        &[
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        &[
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
        ],
    )
}

fn perpendicular_rects() -> World {
    // A1 in z = 0 (width along x), A2 in x = 0 (height along z), sharing the edge on y.
    world_of(
        &[
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        &[
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(0.0, 0.0, 1.0),
        ],
    )
}

/// A tiny square facing +z under a 256-gon of radius `r` at height `h`, facing down.
fn disk(r: f32, h: f32) -> World {
    let s = 1e-3;
    let receiver = [
        Vec3::new(-s, -s, 0.0),
        Vec3::new(s, -s, 0.0),
        Vec3::new(s, s, 0.0),
        Vec3::new(-s, s, 0.0),
    ];
    let rim: Vec<Vec3> = (0..256)
        .rev()
        .map(|k| {
            let a = k as f32 / 256.0 * std::f32::consts::TAU;
            Vec3::new(r * a.cos(), r * a.sin(), h)
        })
        .collect();
    world_of(&receiver, &rim)
}

/// The exact factor from a differential area on the axis of a regular n-gon of circumradius
/// `r` at height `h` (the 256-gon standing in for the disk): by symmetry, n equal edge terms
/// `beta Gamma_z / 2 pi`.
fn ngon_on_axis(r: f64, h: f64, n: u32) -> f64 {
    let step = std::f64::consts::TAU / f64::from(n);
    let (r2, h2) = (r * r, h * h);
    let beta = ((r2 * step.cos() + h2) / (r2 + h2)).acos();
    f64::from(n) * beta * r2 * step.sin() / (std::f64::consts::TAU * (r2 + h2) * beta.sin())
}

struct Case {
    name: &'static str,
    world: fn() -> World,
    exact: f64,
}

fn cases() -> [Case; 3] {
    [
        Case {
            name: "parallel unit squares, d = 1 (C-11)",
            world: parallel_squares,
            exact: parallel_rectangles(1.0, 1.0, 1.0),
        },
        Case {
            name: "perpendicular unit squares sharing an edge (C-14)",
            world: perpendicular_rects,
            exact: perpendicular_rectangles(1.0, 1.0, 1.0),
        },
        Case {
            name: "differential area to a disk, r = 1, h = 1 (B-13)",
            world: || disk(1.0, 1.0),
            exact: ngon_on_axis(1.0, 1.0, 256),
        },
    ]
}

#[test]
fn closed_forms_match_the_catalogue() {
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/analytic.json"
        ))
        .expect("tests/fixtures/analytic.json"),
    )
    .expect("json");
    let values: Vec<f64> = json["form_factors"]
        .as_array()
        .expect("form_factors")
        .iter()
        .map(|f| f["value"].as_f64().expect("value"))
        .collect();
    assert!((values[0] - parallel_rectangles(1.0, 1.0, 1.0)).abs() < 1e-12);
    assert!((values[1] - perpendicular_rectangles(1.0, 1.0, 1.0)).abs() < 1e-12);
    // The 256-gon is the disk to within its inscribed-area defect.
    let (polygon, disk) = (
        ngon_on_axis(1.0, 1.0, 256),
        differential_area_to_disk(1.0, 1.0),
    );
    assert!((polygon / disk - 1.0).abs() < 2e-4, "{polygon} vs {disk}");
}

#[test]
fn hemicube_error_falls_with_resolution() {
    eprintln!("hemicube: |F - exact| / exact against resolution (receiver in 1/16 elements)");
    for case in cases() {
        let mut errors = Vec::new();
        for res in [8u32, 16, 32, 64, 128, 256] {
            let element = if case.name.starts_with("differential") {
                "10"
            } else {
                "0.0625"
            };
            let f = form_factor(
                (case.world)(),
                &[
                    ("patch_size", "10"),
                    ("element_size", element),
                    ("hemicube_resolution", &res.to_string()),
                ],
            );
            let err = (f - case.exact).abs() / case.exact;
            eprintln!(
                "  {:<52} res {res:>3}: F {f:.6} exact {:.6} rel err {err:.2e}",
                case.name, case.exact
            );
            errors.push(err);
        }
        assert!(errors[5] < errors[0], "{}: {errors:?}", case.name);
        assert!(errors[3] < 1e-2, "{} at 64: {errors:?}", case.name);
        assert!(errors[5] < 3e-3, "{} at 256: {errors:?}", case.name);
    }
}

#[test]
fn ray_cast_error_falls_with_samples() {
    eprintln!("ray cast: |F - exact| / exact against samples per element (one element per patch)");
    for case in cases() {
        let mut errors = Vec::new();
        for samples in [1u32, 4, 16, 64, 256] {
            let f = form_factor(
                (case.world)(),
                &[
                    ("patch_size", "10"),
                    ("form_factor", "raycast"),
                    ("ray_samples", &samples.to_string()),
                ],
            );
            let err = (f - case.exact).abs() / case.exact;
            eprintln!(
                "  {:<52} samples {samples:>3}: F {f:.6} rel err {err:.2e}",
                case.name
            );
            errors.push(err);
        }
        if case.name.starts_with("differential") {
            // The point-to-polygon factor is exact for a differential area.
            assert!(errors.iter().all(|e| *e < 1e-4), "{errors:?}");
        } else {
            assert!(errors[4] < errors[0], "{}: {errors:?}", case.name);
            assert!(errors[4] < 1e-2, "{}: {errors:?}", case.name);
        }
    }
}

#[test]
fn patches_touching_at_an_edge_stay_finite_with_fine_elements() {
    // Elements down to 1/64 m against the shared edge, where the point-to-polygon integrand is
    // singular: finite, and close to the closed form.
    let exact = perpendicular_rectangles(1.0, 1.0, 1.0);
    for method in ["raycast", "hemicube"] {
        let f = form_factor(
            perpendicular_rects(),
            &[
                ("patch_size", "10"),
                ("element_size", "0.015625"),
                ("form_factor", method),
                ("ray_samples", "1"),
                ("hemicube_resolution", "64"),
            ],
        );
        assert!(
            f.is_finite() && (f - exact).abs() / exact < 2e-2,
            "{method}: {f} vs {exact}"
        );
    }
}
