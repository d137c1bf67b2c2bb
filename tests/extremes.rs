//! Silently wrong at extremes (issue 15, item 5): cameras with a tiny near plane or far from
//! what they look at, nodes scaled to zero on one axis, in every pipeline, against the closed
//! form of a Lambertian quad under a directional light; and where f32 cannot hold the scene (a
//! camera scaled to zero, a scene 1e10 m from the origin) or the file is broken (nodes in a
//! cycle with no `scene`), one clear error or warning instead of a black image.

mod common;

use std::f32::consts::FRAC_1_PI;
use std::path::Path;

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::scene::{
    Camera, DirectionalLight, Framebuffer, Material, Projection, Transform,
};
use foley::pipelines::PipelineName;
use serde_json::{Value, json};

const SIDE: u32 = 33;
const OD: Vec3 = Vec3::new(0.8, 0.6, 0.4);
const E: Vec3 = Vec3::new(1.0, 1.0, 1.0);

/// A 2 m quad facing +Z at `centre`, lit head-on by a directional light of irradiance `E`, seen
/// along -Z from `distance` by a perspective camera whose field of view makes the quad fill the
/// middle half of the image.
fn quad_world(distance: f32, znear: f32, scale: Vec3) -> World {
    let centre = Vec3::ZERO;
    let mut world = world_with_ambient(Vec3::ZERO);
    spawn_mesh(
        &mut world,
        quad_z(2.0, true),
        Transform {
            translation: centre,
            scale,
            ..Transform::IDENTITY
        },
        Material::lambertian(OD),
    );
    world.spawn((
        Transform::looking_at(Vec3::ZERO, Vec3::NEG_Z, Vec3::Y),
        DirectionalLight {
            irradiance: E,
            shadows: false,
        },
    ));
    let yfov = 2.0 * (2.0 / distance).atan();
    let camera = perspective_camera(
        &mut world,
        centre + Vec3::new(0.0, 0.0, distance),
        centre,
        Vec3::Y,
        yfov,
        znear,
        SIDE,
        SIDE,
    );
    if let Projection::Perspective { zfar, .. } =
        &mut world.get_mut::<Camera>(camera).unwrap().projection
    {
        *zfar = Some(2.0 * distance);
    }
    world
}

fn render_quad(world: World, pipeline: PipelineName) -> Framebuffer {
    let opts = RenderOptions {
        width: Some(SIDE),
        height: Some(SIDE),
        ..RenderOptions::new("extremes", pipeline)
    };
    render_with(world, &opts).framebuffer().clone()
}

/// Checks that pixels whose centre is well inside the quad (the middle half, less 1.5 pixels)
/// hold `k_d O_d E` (`k_d = 1/pi`) within 1e-3, and pixels well outside it are black.
fn assert_closed_form(fb: &Framebuffer, what: &str) {
    let (mut bad_in, mut bad_out, mut inside) = (0, 0, 0);
    for y in 0..SIDE {
        for x in 0..SIDE {
            let ndc = |i: u32| ((i as f32 + 0.5) / SIDE as f32) * 2.0 - 1.0;
            let r = ndc(x).abs().max(ndc(y).abs());
            let c = fb.color[(y * SIDE + x) as usize];
            let band = 2.0 / SIDE as f32 * 1.5;
            if r < 0.5 - band {
                inside += 1;
                if rel_diff(c, OD * E * FRAC_1_PI, 1e-3) > 1e-3 {
                    bad_in += 1;
                }
            } else if r > 0.5 + band && c.max_element() != 0.0 {
                bad_out += 1;
            }
        }
    }
    assert!(inside > 100, "{what}: {inside} pixels inside");
    assert_eq!(
        (bad_in, bad_out),
        (0, 0),
        "{what}: wrong pixels (inside, outside)"
    );
}

#[test]
fn tiny_near_planes_and_distant_cameras_see_the_closed_form_in_every_pipeline() {
    // The ray tracer's primary rays were black at znear 1e-7 and 100 km, and 4 % off at 1 km.
    for (what, distance, znear) in [
        ("4 m, znear 1e-2", 4.0, 1e-2),
        ("4 m, znear 1e-7", 4.0, 1e-7),
        ("1 km, znear 1e-3", 1e3, 1e-3),
        ("100 km, znear 1e-3", 1e5, 1e-3),
    ] {
        for pipeline in PipelineName::ALL {
            let fb = render_quad(quad_world(distance, znear, Vec3::ONE), pipeline);
            assert_finite_non_negative(&fb, &format!("{what} {pipeline}"));
            assert_closed_form(&fb, &format!("{what} {pipeline}"));
        }
    }
}

#[test]
fn a_node_scaled_to_zero_across_its_plane_renders_as_unscaled() {
    // Scale 0 along the quad's normal leaves the quad where it is; its normals come from the
    // cofactor matrix, not the (singular) inverse transpose: Gouraud was black.
    for pipeline in PipelineName::ALL {
        let fb = render_quad(quad_world(4.0, 1e-2, Vec3::new(1.0, 1.0, 0.0)), pipeline);
        assert_finite_non_negative(&fb, &format!("{pipeline}"));
        assert_closed_form(&fb, &format!("scale (1, 1, 0) {pipeline}"));
    }
}

const CORNELL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/engine/assets/cornell.gltf");

fn cornell_json() -> Value {
    serde_json::from_slice(&std::fs::read(CORNELL).unwrap()).unwrap()
}

/// Writes `root` as `scene.gltf` in `dir` and renders it in `pipeline` at 16 pixels.
fn render_file(dir: &Path, root: &Value, pipeline: &str) -> std::process::Output {
    let scene = dir.join("scene.gltf");
    std::fs::write(&scene, serde_json::to_vec(root).unwrap()).unwrap();
    let out = dir.join("out.exr");
    run(&[
        "render",
        s(&scene),
        "-o",
        s(&out),
        "--width",
        "16",
        "--pipeline",
        pipeline,
    ])
}

#[test]
fn a_camera_scaled_to_zero_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let mut root = cornell_json();
    root["nodes"][8]["scale"] = json!([1.0, 0.0, 1.0]);
    for pipeline in PipelineName::ALL {
        let out = render_file(dir.path(), &root, &pipeline.to_string());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{pipeline}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(
            stderr.starts_with("error: ")
                && stderr.contains("camera \"camera\"")
                && stderr.contains("singular"),
            "{pipeline}: {stderr}"
        );
        assert!(!dir.path().join("out.exr").exists());
    }
}

#[test]
fn a_scene_1e10_m_from_the_origin_is_warned_about() {
    // Every node under one root at 1e10 m: the camera's 3.9 m offset is below f32's 1,024 m
    // spacing there, so it lands inside the box. Silent black before; now a warning with the
    // figures. The same file at 1e3 m renders without it.
    let dir = tempfile::tempdir().unwrap();
    for (offset, warned) in [(1e10, true), (1e3, false)] {
        let mut root = cornell_json();
        let nodes = root["nodes"].as_array_mut().unwrap();
        nodes.push(
            json!({"name": "far", "translation": [offset, offset, offset],
            "children": [0, 1, 2, 3, 4, 5, 6, 7, 8]}),
        );
        root["scenes"][0]["nodes"] = json!([9]);
        let out = render_file(dir.path(), &root, "zbuffer-phong");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{stderr}");
        assert_eq!(
            stderr.contains("f32 spaces positions 1.024e3 m apart"),
            warned,
            "offset {offset}: {stderr}"
        );
    }
}

#[test]
fn a_scene_1e10_m_across_is_warned_about_and_1e9_m_renders_as_at_1_m() {
    // Scaled by 1e10, cross products of edges (1e20) have squared lengths past f32's range.
    // Up to 1e9 every normal is found (flat and the ray tracer lost their face normals at
    // 1e10 before `unit_normal`), and the image is the 1 m box's.
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference.exr");
    let out = run(&[
        "render",
        CORNELL,
        "-o",
        s(&reference),
        "--width",
        "16",
        "--pipeline",
        "zbuffer-flat",
    ]);
    assert!(out.status.success());
    for (scale, warned) in [(1e10, true), (1e9, false)] {
        let mut root = cornell_json();
        let nodes = root["nodes"].as_array_mut().unwrap();
        nodes.push(json!({"name": "big", "scale": [scale, scale, scale],
            "children": [0, 1, 2, 3, 4, 5, 6, 7, 8]}));
        root["scenes"][0]["nodes"] = json!([9]);
        let scene = dir.path().join("scene.gltf");
        std::fs::write(&scene, serde_json::to_vec(&root).unwrap()).unwrap();
        let report = dir.path().join("report.json");
        let image = dir.path().join("out.exr");
        let out = run(&[
            "render",
            s(&scene),
            "-o",
            s(&image),
            "--width",
            "16",
            "--pipeline",
            "zbuffer-flat",
            "--reference",
            s(&reference),
            "--report",
            s(&report),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{stderr}");
        assert_eq!(
            stderr.contains("m across"),
            warned,
            "scale {scale}: {stderr}"
        );
        if !warned {
            let report: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
            let rel_l2 = report["error"]["rel_l2"].as_f64().unwrap();
            assert!(
                rel_l2 < 1e-3,
                "scale {scale}: rel L2 {rel_l2} against the 1 m box"
            );
        }
    }
}

#[test]
fn nodes_in_a_cycle_without_a_scene_are_an_error() {
    let dir = tempfile::tempdir().unwrap();
    for cycle in [
        json!([{"name": "self", "children": [9]}]),
        json!([{"name": "a", "children": [10]}, {"name": "b", "children": [9]}]),
    ] {
        let mut root = cornell_json();
        let obj = root.as_object_mut().unwrap();
        obj.remove("scene");
        obj.remove("scenes");
        let nodes = root["nodes"].as_array_mut().unwrap();
        nodes.extend(cycle.as_array().unwrap().iter().cloned());
        let out = render_file(dir.path(), &root, "zbuffer-flat");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains("is in a cycle of the node hierarchy") && stderr.contains("nodes["),
            "{stderr}"
        );
    }
}
