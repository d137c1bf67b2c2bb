//! Bad input to the `foley` command line (DESIGN 7): every mistake ends with one clear
//! `error:` line naming the file, the element and the value, a non-zero exit that is not a
//! panic, and no output image. Plus the positive contract: the default scene, the report JSON,
//! linear EXR output and `--reference`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::data_uri::base64;
use common::*;
use foley::RenderOptions;
use foley::engine::display::srgb::encode_srgb8;
use foley::engine::glam::Vec3;
use foley::pipelines::PipelineName;
use serde_json::Value;

const CORNELL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/engine/assets/cornell.gltf");
const BOX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/Box.gltf");

/// Asserts `out` is a clean failure: exit code 1 or 2 (101 is a panic), no "panicked", exactly
/// one line starting with `error:` that contains every string of `names`; returns that line.
fn assert_clean_failure(out: &Output, names: &[&str]) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code();
    assert!(
        matches!(code, Some(1 | 2)),
        "exit code {code:?} (101 is a panic); stderr:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "a panic:\n{stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(errors.len(), 1, "one error line expected:\n{stderr}");
    let line = errors[0];
    for name in names {
        assert!(line.contains(name), "{line:?} does not name {name:?}");
    }
    line.to_owned()
}

/// As [`assert_clean_failure`], and the error line is all of stderr (not a clap usage error).
fn assert_one_line_failure(out: &Output, names: &[&str]) -> String {
    let line = assert_clean_failure(out, names);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines, vec![line.as_str()], "stderr is more than the error");
    assert_eq!(out.status.code(), Some(1));
    line
}

/// A temporary directory with the output path `out.png` in it.
struct Scratch {
    dir: tempfile::TempDir,
}

impl Scratch {
    fn new() -> Self {
        Self {
            dir: tempfile::tempdir().expect("temp dir"),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        at(self.dir.path(), name)
    }

    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, bytes).expect("write scratch file");
        path
    }

    /// Runs `foley render SCENE -o DIR/out.png --report DIR/report.json --width 32 EXTRA...`.
    fn render(&self, scene: Option<&Path>, extra: &[&str]) -> Output {
        let out = self.path("out.png");
        let report = self.path("report.json");
        let mut args = vec!["render"];
        if let Some(scene) = scene {
            args.push(s(scene));
        }
        args.extend(["-o", s(&out), "--report", s(&report), "--width", "32"]);
        args.extend(extra);
        run(&args)
    }

    /// Nothing was written: no image and no report.
    fn assert_no_output(&self) {
        for name in ["out.png", "report.json"] {
            assert!(!self.path(name).exists(), "{name} was written");
        }
    }
}

/// Runs `foley render` with `scene` and `extra` and checks a one-line failure naming `names`
/// and no output.
fn fails(scene: Option<&Path>, extra: &[&str], names: &[&str]) -> String {
    let scratch = Scratch::new();
    let out = scratch.render(scene, extra);
    let line = assert_one_line_failure(&out, names);
    scratch.assert_no_output();
    line
}

// ---------------------------------------------------------------------------------------------
// A hand-written glTF with an embedded buffer

/// One triangle: `positions` (f32 VEC3) then `indices` (u16) in one base64 buffer.
struct TinyGltf {
    positions: Vec<[f32; 3]>,
    indices: Vec<u16>,
    /// The POSITION accessor's `count` (else the number of positions).
    position_count: Option<usize>,
    /// The buffer's `byteLength` (else the bytes it holds).
    buffer_length: Option<usize>,
    /// Bytes cut off the end of the buffer's data after the lengths are computed.
    drop_bytes: usize,
}

impl TinyGltf {
    fn triangle() -> Self {
        Self {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            indices: vec![0, 1, 2],
            position_count: None,
            buffer_length: None,
            drop_bytes: 0,
        }
    }

    fn json(&self) -> String {
        let mut bytes: Vec<u8> = self
            .positions
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let position_bytes = bytes.len();
        bytes.extend(self.indices.iter().flat_map(|i| i.to_le_bytes()));
        let index_bytes = bytes.len() - position_bytes;
        let count = self.position_count.unwrap_or(self.positions.len());
        let full_length = bytes.len();
        bytes.truncate(full_length - self.drop_bytes);
        format!(
            r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": [0]}}],
  "nodes": [{{"mesh": 0, "name": "tri-node"}}],
  "meshes": [{{"name": "tri", "primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}],
  "buffers": [{{"byteLength": {}, "uri": "data:application/octet-stream;base64,{}"}}],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": {position_bytes}}},
    {{"buffer": 0, "byteOffset": {position_bytes}, "byteLength": {index_bytes}}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": {count}, "type": "VEC3"}},
    {{"bufferView": 1, "componentType": 5123, "count": {}, "type": "SCALAR"}}
  ]
}}"#,
            self.buffer_length.unwrap_or(full_length),
            base64(&bytes),
            self.indices.len(),
        )
    }

    fn write(&self, scratch: &Scratch, name: &str) -> PathBuf {
        scratch.write(name, self.json())
    }
}

#[test]
fn the_hand_written_gltf_renders() {
    // The control for the broken variants below.
    let scratch = Scratch::new();
    let scene = TinyGltf::triangle().write(&scratch, "tri.gltf");
    let out = scratch.render(Some(&scene), &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(scratch.path("out.png").exists());
}

// ---------------------------------------------------------------------------------------------
// Scene files

#[test]
fn missing_scene_file() {
    let scratch = Scratch::new();
    let scene = scratch.path("no-such-scene.gltf");
    let out = scratch.render(Some(&scene), &[]);
    assert_one_line_failure(&out, &["no-such-scene.gltf"]);
    scratch.assert_no_output();
}

#[test]
fn unknown_builtin_scene() {
    let scratch = Scratch::new();
    let out = run(&[
        "render",
        "no-such-builtin",
        "-o",
        s(&scratch.path("out.png")),
    ]);
    assert_one_line_failure(&out, &["no-such-builtin", "cornell-box"]);
    scratch.assert_no_output();
}

#[test]
fn truncated_gltf_files() {
    for source in [CORNELL, BOX] {
        let bytes = std::fs::read(source).expect("scene file");
        let scratch = Scratch::new();
        let scene = scratch.write("truncated.gltf", &bytes[..bytes.len() / 2]);
        let out = scratch.render(Some(&scene), &[]);
        assert_one_line_failure(&out, &["truncated.gltf", "JSON"]);
        scratch.assert_no_output();
    }
}

#[test]
fn malformed_json() {
    let scratch = Scratch::new();
    let scene = scratch.write(
        "malformed.gltf",
        r#"{"asset": {"version": "2.0"}, "nodes": [}"#,
    );
    let out = scratch.render(Some(&scene), &[]);
    assert_one_line_failure(&out, &["malformed.gltf", "JSON"]);
    scratch.assert_no_output();
}

#[test]
fn not_a_gltf_at_all() {
    let scratch = Scratch::new();
    let scene = scratch.write("empty.glb", b"");
    fails(Some(&scene), &[], &["empty.glb"]);
    let scene = scratch.write("garbage.glb", b"glTF\x02\x00\x00\x00\xff\xff");
    fails(Some(&scene), &[], &["garbage.glb", "GLB"]);
}

#[test]
fn accessor_longer_than_its_buffer_view() {
    let scratch = Scratch::new();
    let scene = TinyGltf {
        position_count: Some(6),
        ..TinyGltf::triangle()
    }
    .write(&scratch, "short.gltf");
    fails(
        Some(&scene),
        &[],
        &["short.gltf", "POSITION", "accessors[0]", "bufferViews[0]"],
    );
}

#[test]
fn buffer_shorter_than_its_byte_length() {
    let scratch = Scratch::new();
    let scene = TinyGltf {
        buffer_length: Some(200),
        ..TinyGltf::triangle()
    }
    .write(&scratch, "short-buffer.gltf");
    fails(
        Some(&scene),
        &[],
        &["short-buffer.gltf", "buffers[0]", "200"],
    );
}

#[test]
fn buffer_short_by_less_than_its_padding() {
    // Two triangles; the last index (2 bytes) is missing from the data, byteLength and the
    // views still count it: 46 bytes held, 48 declared.
    let scratch = Scratch::new();
    let scene = TinyGltf {
        indices: vec![0, 1, 2, 0, 2, 1],
        drop_bytes: 2,
        ..TinyGltf::triangle()
    }
    .write(&scratch, "short-by-two.gltf");
    fails(
        Some(&scene),
        &[],
        &["short-by-two.gltf", "buffers[0]", "46", "48"],
    );
}

#[test]
fn index_out_of_range() {
    let scratch = Scratch::new();
    let scene = TinyGltf {
        indices: vec![0, 1, 7],
        ..TinyGltf::triangle()
    }
    .write(&scratch, "index.gltf");
    fails(
        Some(&scene),
        &[],
        &["index.gltf", "meshes[0]", "indices[2]", "7"],
    );
}

#[test]
fn nan_and_infinite_positions() {
    for (name, value, shown) in [
        ("nan.gltf", f32::NAN, "NaN"),
        ("inf.gltf", f32::INFINITY, "inf"),
        ("neg-inf.gltf", f32::NEG_INFINITY, "inf"),
    ] {
        let scratch = Scratch::new();
        let mut gltf = TinyGltf::triangle();
        gltf.positions[1][2] = value;
        let scene = gltf.write(&scratch, name);
        fails(
            Some(&scene),
            &[],
            &[name, "meshes[0]", "POSITION[1]", shown],
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Options

#[test]
fn zero_and_absurd_sizes() {
    fails(None, &["--height", "0"], &["--height 0"]);
    let scratch = Scratch::new();
    let out = run(&["render", "-o", s(&scratch.path("out.png")), "--width", "0"]);
    assert_one_line_failure(&out, &["--width 0"]);
    let out = run(&[
        "render",
        "-o",
        s(&scratch.path("out.png")),
        "--width",
        "100000",
    ]);
    assert_one_line_failure(&out, &["--width 100000"]);
    fails(None, &["--height", "100000"], &["--height 100000"]);
    scratch.assert_no_output();
}

#[test]
fn negative_and_non_numeric_sizes_are_usage_errors() {
    for value in ["-3", "abc", "1e9", "99999999999"] {
        let scratch = Scratch::new();
        let out = scratch.render(None, &["--height", value]);
        assert_clean_failure(&out, &[value]);
        scratch.assert_no_output();
    }
}

#[test]
fn zero_and_absurd_samples_and_threads() {
    fails(None, &["--spp", "0"], &["--spp 0"]);
    fails(None, &["--spp", "100000"], &["--spp 100000"]);
    fails(None, &["--threads", "0"], &["--threads 0"]);
}

/// A command-line error is clap's: it names the argument and the value, exit code 2.
fn clap_fails(args: &[&str], names: &[&str]) -> String {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.starts_with("error:"), "{err}");
    for name in names {
        assert!(err.contains(name), "{name} missing from {err}");
    }
    err
}

#[test]
fn unknown_pipeline() {
    // clap's error lists the six names, from PipelineName::ALL.
    let mut names = vec!["--pipeline", "zbuffer-nope"];
    names.extend(PipelineName::ALL.map(PipelineName::name));
    clap_fails(&["render", "--pipeline", "zbuffer-nope"], &names);
}

#[test]
fn unknown_set_key() {
    fails(None, &["--set", "no_such_key=3"], &["no_such_key"]);
}

#[test]
fn bad_set_values() {
    fails(
        None,
        &["--set", "area_samples=abc"],
        &["area_samples", "abc"],
    );
    fails(None, &["--set", "area_samples=-1"], &["area_samples", "-1"]);
    // Without '=': clap's error names the argument and the pair.
    clap_fails(
        &["render", "--set", "area_samples"],
        &["--set", "area_samples", "KEY=VALUE"],
    );
}

#[test]
fn unsupported_output_extension() {
    let scratch = Scratch::new();
    let jpg = scratch.path("out.jpg");
    let out = run(&["render", "--width", "16", "-o", s(&jpg)]);
    assert_one_line_failure(&out, &["out.jpg", ".jpg"]);
    assert!(!jpg.exists(), "out.jpg was written");
    let none = scratch.path("out");
    let out = run(&["render", "--width", "16", "-o", s(&none)]);
    assert_one_line_failure(&out, &["out", "extension"]);
    assert!(!none.exists(), "out was written");
}

#[test]
fn missing_reference() {
    let scratch = Scratch::new();
    let reference = scratch.path("missing-ref.exr");
    fails(None, &["--reference", s(&reference)], &["missing-ref.exr"]);
}

#[test]
fn reference_of_the_wrong_size() {
    let scratch = Scratch::new();
    let reference = scratch.path("ref.exr");
    let out = run(&[
        "render",
        "--width",
        "16",
        "--height",
        "16",
        "-o",
        s(&reference),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = fails(
        None,
        &["--height", "24", "--reference", s(&reference)],
        &["ref.exr", "16x16", "32x24"],
    );
    assert!(line.contains("reference"), "{line}");
}

#[test]
fn reference_that_is_not_an_image() {
    let scratch = Scratch::new();
    let reference = scratch.write("junk.exr", b"not an exr");
    fails(None, &["--reference", s(&reference)], &["junk.exr"]);
    let png = scratch.write("ref.png", b"");
    fails(None, &["--reference", s(&png)], &["ref.png"]);
}

// ---------------------------------------------------------------------------------------------
// What a good run writes

#[test]
fn render_without_a_scene_renders_the_cornell_box_and_reports() {
    let scratch = Scratch::new();
    let (png, report) = (scratch.path("box.png"), scratch.path("r.json"));
    let out = run(&[
        "render",
        "-o",
        s(&png),
        "--width",
        "64",
        "--height",
        "48",
        "--report",
        s(&report),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let image = image::open(&png).expect("a PNG").into_rgb8();
    assert_eq!(image.dimensions(), (64, 48));
    assert!(image.pixels().any(|p| p.0 != [0, 0, 0]), "a black image");

    let json: Value =
        serde_json::from_slice(&std::fs::read(&report).expect("report")).expect("JSON");
    assert_eq!(json["pipeline"], "zbuffer-phong");
    assert_eq!(json["scene"], "cornell-box");
    assert_eq!(json["width"], 64);
    assert_eq!(json["height"], 48);
    let seconds = json["seconds"].as_f64().expect("seconds");
    assert!(seconds > 0.0);
    let stages = json["stages"].as_array().expect("stages");
    let names: Vec<&str> = stages.iter().map(|s| s["name"].as_str().unwrap()).collect();
    // Only the stages holding systems: Phong lights per pixel in rasterize; its lighting stage
    // holds only the shadow maps (the Cornell box's area light casts shadows).
    assert_eq!(
        names,
        [
            "build_schedule",
            "traverse_database",
            "modeling_transform",
            "trivial_accept_reject",
            "lighting",
            "viewing_transform",
            "clip",
            "divide_and_viewport",
            "rasterize",
            "display"
        ]
    );
    // DESIGN 7: the stages sum to `seconds`.
    let sum: f64 = stages.iter().map(|s| s["seconds"].as_f64().unwrap()).sum();
    assert!(
        (sum - seconds).abs() <= 1e-9,
        "stages sum to {sum} s, seconds is {seconds} s"
    );
    let systems: Vec<&str> = json["systems"]
        .as_array()
        .expect("systems")
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    for system in [
        "propagate_transforms",
        "select_view",
        "sample_area_lights",
        "transform_to_world",
        "clip_triangles",
        "rasterize_phong",
        "apply_overflow_control",
    ] {
        assert!(systems.contains(&system), "{system} not in {systems:?}");
    }
    let left_out = json["left_out"].as_array().expect("left_out");
    assert!(!left_out.is_empty());
    for entry in left_out {
        let system = entry["system"].as_str().expect("system");
        assert!(!entry["reason"].as_str().expect("reason").is_empty());
        assert!(!systems.contains(&system), "{system} both in and left out");
    }
    // Not a point light in the Cornell box: collect_lights is left out, with a reason.
    assert!(left_out.iter().any(|e| e["system"] == "collect_lights"));
    let counts = json["counts"].as_object().expect("counts");
    assert_eq!(counts["triangles_in"], 36);
    assert!(counts["triangles_drawn"].as_u64().unwrap() > 0);
    assert!(json["error"].is_null());
}

#[test]
fn default_output_is_out_png_in_the_working_directory() {
    let scratch = Scratch::new();
    let out = foley()
        .current_dir(scratch.dir.path())
        .args(["render", "--width", "16"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(scratch.path("out.png").exists());
}

#[test]
fn exr_output_is_linear_and_png_is_srgb_of_display() {
    let scratch = Scratch::new();
    let (exr, png) = (scratch.path("box.exr"), scratch.path("box.png"));
    let args = ["render", "cornell-box", "--width", "40", "--height", "40"];
    for path in [&exr, &png] {
        let mut all = args.to_vec();
        all.extend(["-o", s(path)]);
        let out = run(&all);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let opts = RenderOptions {
        width: Some(40),
        height: Some(40),
        ..RenderOptions::new("cornell-box", PipelineName::ZBufferPhong)
    };
    let rendered = foley::render(&opts).expect("renders");
    let fb = rendered.framebuffer();

    let read = image::open(&exr).expect("an EXR").into_rgb32f();
    assert_eq!(read.dimensions(), (40, 40));
    let linear: Vec<Vec3> = read.pixels().map(|p| Vec3::from_array(p.0)).collect();
    assert_eq!(linear, fb.color, "the EXR is not the linear framebuffer");
    // Never clamped: the emitter (L_e up to 18.4) is seen directly.
    let max = linear.iter().map(|c| c.max_element()).fold(0.0, f32::max);
    assert!(max > 10.0, "brightest EXR value {max}");

    let read = image::open(&png).expect("a PNG").into_rgb8();
    assert_eq!(
        read.into_raw(),
        encode_srgb8(&fb.display),
        "PNG is not sRGB(display)"
    );
}

#[test]
fn reference_equal_to_the_render_has_zero_error() {
    let scratch = Scratch::new();
    let (exr, report) = (scratch.path("ref.exr"), scratch.path("r.json"));
    let base = [
        "render", "--width", "32", "--height", "32", "--spp", "4", "--seed", "3",
    ];
    let mut first = base.to_vec();
    first.extend(["-o", s(&exr)]);
    let out = run(&first);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again = scratch.path("again.png");
    let mut second = base.to_vec();
    second.extend([
        "-o",
        s(&again),
        "--reference",
        s(&exr),
        "--report",
        s(&report),
    ]);
    let out = run(&second);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value =
        serde_json::from_slice(&std::fs::read(&report).expect("report")).expect("JSON");
    let error = &json["error"];
    assert_eq!(error["rmse"], 0.0, "{error}");
    assert_eq!(error["rel_l2"], 0.0, "{error}");
    assert!(error["psnr"].is_null(), "{error}");
    assert_eq!(error["pixels"], 32 * 32);
}

#[test]
fn reflectance_above_one_is_refused_by_radiosity_naming_the_file() {
    // glTF's default material is white: rho = pi k_d O_d = 1, accepted (an open scene
    // converges with it), and the default light rig lights the unlit file.
    let scratch = Scratch::new();
    let scene = TinyGltf::triangle().write(&scratch, "white.gltf");
    let out = scratch.render(Some(&scene), &["--pipeline", "radiosity"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("default rig"), "{stderr}");
    // k_d = 0.5 makes rho = pi / 2: it would create energy.
    let mut json: Value = serde_json::from_str(&TinyGltf::triangle().json()).unwrap();
    json["materials"] = serde_json::json!([{"name": "hot", "extras": {"foley": {"kd": 0.5}}}]);
    json["meshes"][0]["primitives"][0]["material"] = 0.into();
    let scene = scratch.write("hot.gltf", json.to_string());
    std::fs::remove_file(scratch.path("out.png")).ok();
    std::fs::remove_file(scratch.path("report.json")).ok();
    let out = scratch.render(Some(&scene), &["--pipeline", "radiosity"]);
    assert_one_line_failure(&out, &["hot.gltf", "\"hot\"", "rho", "1.5708"]);
    scratch.assert_no_output();
}
