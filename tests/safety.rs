//! Safe input and honest output at the command line (issue 15, items 2-7): products that
//! overflow, memory a render would need, outputs that would overwrite inputs or land nowhere,
//! and the messages for a GLB with the wrong magic and an absurd patch size. Every case ends in
//! one `error:` line and a non-zero exit that is not a panic, with nothing written.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::{run, s};
use serde_json::{Value, json};

const CORNELL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/engine/assets/cornell.gltf");
const DUCK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/Duck.gltf");

/// The single `error:` line of a clean failure (exit 1, no panic), checked to name `names`.
fn error_line(out: &Output, names: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected:\n{stderr}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    for name in names {
        assert!(
            lines[0].contains(name),
            "{:?} does not name {name:?}",
            lines[0]
        );
    }
    lines[0].to_owned()
}

fn scratch() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

fn write_json(dir: &Path, name: &str, root: &Value) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_vec(root).unwrap()).unwrap();
    path
}

fn cornell_json() -> Value {
    serde_json::from_slice(&std::fs::read(CORNELL).unwrap()).unwrap()
}

/// `foley render SCENE -o DIR/out.exr --width 16 EXTRA...`
fn render(dir: &Path, scene: &Path, extra: &[&str]) -> Output {
    let out = dir.join("out.exr");
    let mut args = vec!["render", s(scene), "-o", s(&out), "--width", "16"];
    args.extend(extra);
    run(&args)
}

/// Cornell with one point light of `intensity` and `color`.
fn with_point_light(intensity: f64, color: [f64; 3]) -> Value {
    let mut root = cornell_json();
    root["extensionsUsed"] = json!(["KHR_lights_punctual", "KHR_materials_emissive_strength"]);
    root["extensions"] = json!({"KHR_lights_punctual": {"lights": [
        {"type": "point", "name": "key", "intensity": intensity, "color": color}
    ]}});
    let nodes = root["nodes"].as_array_mut().unwrap();
    nodes.push(json!({"name": "lamp", "translation": [0, 0.5, 0],
        "extensions": {"KHR_lights_punctual": {"light": 0}}}));
    let index = nodes.len() - 1;
    root["scenes"][0]["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!(index));
    root
}

#[test]
fn overflowing_light_products_are_refused_in_every_pipeline() {
    let dir = scratch();
    // 1e38 and colour 10 are each finite; their product is not.
    let scene = write_json(
        dir.path(),
        "hot.gltf",
        &with_point_light(1e38, [10.0, 1.0, 1.0]),
    );
    for pipeline in [
        "zbuffer-flat",
        "zbuffer-gouraud",
        "zbuffer-phong",
        "raytrace",
    ] {
        let out = render(dir.path(), &scene, &["--pipeline", pipeline]);
        error_line(&out, &["hot.gltf", "point light \"lamp\"", "not finite"]);
        assert!(!dir.path().join("out.exr").exists());
    }
    // Within the bound, the same light renders a finite image.
    let scene = write_json(
        dir.path(),
        "bright.gltf",
        &with_point_light(1e15, [1.0, 1.0, 1.0]),
    );
    let out = render(dir.path(), &scene, &["--pipeline", "zbuffer-phong"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn overflowing_emission_is_refused() {
    let dir = scratch();
    let mut root = cornell_json();
    for material in root["materials"].as_array_mut().unwrap() {
        if material.get("emissiveFactor").is_some() {
            material["extensions"]["KHR_materials_emissive_strength"]["emissiveStrength"] =
                json!(1e38);
        }
    }
    let scene = write_json(dir.path(), "blinding.gltf", &root);
    let out = render(dir.path(), &scene, &["--pipeline", "radiosity"]);
    error_line(&out, &["blinding.gltf", "emission"]);
}

#[test]
fn transmission_above_one_is_refused() {
    let dir = scratch();
    let mut root = cornell_json();
    root["materials"][0]["extras"] = json!({"foley": {"kt": 1.5}});
    let scene = write_json(dir.path(), "kt.gltf", &root);
    let out = render(dir.path(), &scene, &[]);
    error_line(&out, &["kt.gltf", "kt", "[0, 1]", "1.5"]);
}

#[test]
fn an_image_over_the_memory_limit_is_refused_before_allocating() {
    let dir = scratch();
    let out = run(&[
        "render",
        "-o",
        s(&dir.path().join("big.png")),
        "--width",
        "16384",
        "--height",
        "16384",
        "--max-memory",
        "8G",
    ]);
    error_line(&out, &["memory limit", "268435456 pixels", "--max-memory"]);
    let out = run(&[
        "render",
        "-o",
        s(&dir.path().join("x.png")),
        "--max-memory",
        "lots",
    ]);
    error_line(&out, &["--max-memory", "lots"]);
}

#[test]
fn instancing_amplification_is_refused() {
    // 20,000 instances of the duck's 4,212 triangles from a file of a few hundred kB.
    let dir = scratch();
    let mut root: Value = serde_json::from_slice(&std::fs::read(DUCK).unwrap()).unwrap();
    let mesh_node = root["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .position(|n| n.get("mesh").is_some())
        .unwrap();
    let mesh = root["nodes"][mesh_node]["mesh"].clone();
    let nodes = root["nodes"].as_array_mut().unwrap();
    let first = nodes.len();
    for i in 0..20_000 {
        nodes.push(json!({"mesh": mesh, "translation": [i as f64, 0, 0]}));
    }
    let roots: Vec<usize> = (first..first + 20_000).collect();
    root["scenes"][0]["nodes"] = json!(roots);
    let scene = write_json(dir.path(), "flock.gltf", &root);
    let out = render(dir.path(), &scene, &["--max-memory", "4G"]);
    error_line(
        &out,
        &[
            "flock.gltf",
            "triangles over every instance",
            "memory limit",
        ],
    );
}

#[test]
fn radiosity_counts_elements_in_world_units() {
    // The Cornell box under a root node scaled by 30: 900 times the area, so a dense solve at
    // the default patch size would need terabytes, and progressive refinement over its ~590,000
    // elements would run for days.
    let dir = scratch();
    let mut root = cornell_json();
    let children: Vec<Value> = root["scenes"][0]["nodes"].as_array().unwrap().clone();
    let nodes = root["nodes"].as_array_mut().unwrap();
    nodes.push(json!({"name": "huge", "scale": [30, 30, 30], "children": children}));
    let index = nodes.len() - 1;
    root["scenes"][0]["nodes"] = json!([index]);
    let scene = write_json(dir.path(), "scaled.gltf", &root);
    let out = render(dir.path(), &scene, &["--pipeline", "radiosity"]);
    error_line(&out, &["patch_size", "elements", "use a larger size"]);
}

#[test]
fn outputs_are_checked_before_the_render() {
    let dir = scratch();
    let scene = dir.path().join("scene.gltf");
    std::fs::copy(CORNELL, &scene).unwrap();
    let before = std::fs::read(&scene).unwrap();
    // --report pointed at the scene, and -o pointed at the scene.
    let out = run(&[
        "render",
        s(&scene),
        "-o",
        s(&dir.path().join("out.png")),
        "--report",
        s(&scene),
    ]);
    error_line(&out, &["--report", "same file as scene"]);
    let renamed = dir.path().join("scene.exr");
    std::fs::copy(CORNELL, &renamed).unwrap();
    let out = run(&["render", "-o", s(&renamed), "--reference", s(&renamed)]);
    error_line(&out, &["-o", "same file as --reference"]);
    assert_eq!(
        std::fs::read(&scene).unwrap(),
        before,
        "the scene was overwritten"
    );
    // A missing output folder is found first, not after the render.
    let missing = dir.path().join("no/such/folder/out.png");
    let out = run(&["render", "-o", s(&missing), "--width", "16"]);
    error_line(&out, &["does not exist"]);
    let out = run(&[
        "render",
        "-o",
        s(&dir.path().join("out.png")),
        "--report",
        s(&dir.path().join("nowhere/report.json")),
    ]);
    error_line(&out, &["--report", "does not exist"]);
    assert!(!dir.path().join("out.png").exists());
}

#[test]
fn a_failed_write_keeps_the_previous_image() {
    // Rendering to a path whose folder vanishes is covered by the unit test of
    // `write_atomically`; here the good path: the previous file is replaced whole, and no
    // temporary file is left beside it.
    let dir = scratch();
    let out_path = dir.path().join("image.png");
    std::fs::write(&out_path, b"previous").unwrap();
    let out = run(&["render", "-o", s(&out_path), "--width", "16"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&out_path).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"), "replaced by the new image");
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        vec!["image.png".to_owned()],
        "a temporary file was left"
    );
}

#[test]
fn messages_name_the_real_problem() {
    let dir = scratch();
    // A .glb that is not a GLB is not reported as a JSON error.
    let scene = dir.path().join("wrong-magic.glb");
    std::fs::write(&scene, b"GLTF\x02\0\0\0\x10\0\0\0").unwrap();
    let line = error_line(
        &render(dir.path(), &scene, &[]),
        &["wrong-magic.glb", "neither a GLB"],
    );
    assert!(!line.contains("JSON:"), "{line}");
    // An absurd patch size says what the valid range is.
    let out = run(&[
        "render",
        "--pipeline",
        "radiosity",
        "-o",
        s(&dir.path().join("r.png")),
        "--set",
        "patch_size=1e30",
    ]);
    error_line(&out, &["patch_size", "1e30", "(0, 1e6)"]);
}
