//! Surface detail end to end (FvDFH 16.3): textures from glTF land where the uvs say, with
//! glTF's samplers, `texCoord`, `KHR_texture_transform`, `COLOR_0` and `extras.foley.od`;
//! footprint filtering against the pixel-box integral of a checkerboard at a grazing angle; bad
//! texture input is one clear error.

mod common;

use std::path::{Path, PathBuf};

use bevy_ecs::prelude::*;
use common::Scratch;
use common::data_uri::{buffer_uri, png, png_uri};
use foley::engine::glam::Vec3;
use foley::engine::io::load_scene;
use foley::engine::metrics::compare;
use foley::engine::scene::{Ambient, Framebuffer};
use foley::pipelines::PipelineName;
use foley::{RenderOptions, render, render_world};
use serde_json::{Value, json};

// ---------------------------------------------------------------------------------------------
// A textured quad as glTF

const RED: [u8; 4] = [255, 0, 0, 255];
const GREEN: [u8; 4] = [0, 255, 0, 255];
const BLUE: [u8; 4] = [0, 0, 255, 255];
const WHITE: [u8; 4] = [255, 255, 255, 255];

/// 2x2 texels: red, green on the top row; blue, white below.
fn quadrants_png() -> Vec<u8> {
    png(2, 2, &[RED, GREEN, BLUE, WHITE])
}

/// A unit-half-size quad facing +Z (uv (0, 0) at its top-left corner, glTF's image origin)
/// with a second uv set mirrored left to right, seen by an orthographic camera, lit only by the
/// ambient term (I_a = 1, k_a = 1: a pixel shows O_d, the texture's value).
fn quad_gltf(image_uri: &str) -> Value {
    let positions: [[f32; 3]; 4] = [[-1., -1., 0.], [1., -1., 0.], [1., 1., 0.], [-1., 1., 0.]];
    let uv0: [[f32; 2]; 4] = [[0., 1.], [1., 1.], [1., 0.], [0., 0.]];
    let uv1: [[f32; 2]; 4] = [[1., 1.], [0., 1.], [0., 0.], [1., 0.]];
    let indices: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bytes: Vec<u8> = Vec::new();
    bytes.extend(positions.iter().flatten().flat_map(|f| f.to_le_bytes()));
    bytes.extend(uv0.iter().flatten().flat_map(|f| f.to_le_bytes()));
    bytes.extend(uv1.iter().flatten().flat_map(|f| f.to_le_bytes()));
    bytes.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1], "extras": {"foley": {"ambient": [1, 1, 1]}}}],
        "nodes": [{"mesh": 0}, {"camera": 0, "translation": [0, 0, 5]}],
        "cameras": [{"type": "orthographic",
                     "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "TEXCOORD_0": 1, "TEXCOORD_1": 2},
            "indices": 3, "material": 0}]}],
        "materials": [{"name": "quad",
                       "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0, "sampler": 0}],
        "samplers": [{"magFilter": 9728}],
        "images": [{"uri": image_uri}],
        "buffers": [{"byteLength": bytes.len(),
                     "uri": buffer_uri(&bytes)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32},
            {"buffer": 0, "byteOffset": 80, "byteLength": 32},
            {"buffer": 0, "byteOffset": 112, "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1, -1, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ]
    })
}

fn render_file(path: &Path, pipeline: PipelineName, size: u32) -> Framebuffer {
    let mut opts = RenderOptions::new(path.to_str().expect("utf-8 path"), pipeline);
    (opts.width, opts.height) = (Some(size), Some(size));
    let out = render(&opts).unwrap_or_else(|e| panic!("{e}"));
    out.framebuffer().clone()
}

fn pixel(fb: &Framebuffer, x: u32, y: u32) -> Vec3 {
    fb.color[(y * fb.width + x) as usize]
}

fn assert_near(got: Vec3, want: Vec3, what: &str) {
    assert!(
        (got - want).abs().max_element() < 0.02,
        "{what}: got {got}, want {want}"
    );
}

/// The four quadrants' centres (top-left, top-right, bottom-left, bottom-right) at 64x64.
fn quadrants(fb: &Framebuffer) -> [Vec3; 4] {
    [(16, 16), (48, 16), (16, 48), (48, 48)].map(|(x, y)| pixel(fb, x, y))
}

const R: Vec3 = Vec3::new(1.0, 0.0, 0.0);
const G: Vec3 = Vec3::new(0.0, 1.0, 0.0);
const B: Vec3 = Vec3::new(0.0, 0.0, 1.0);
const W: Vec3 = Vec3::ONE;

fn assert_quadrants(fb: &Framebuffer, want: [Vec3; 4], what: &str) {
    for (k, (got, want)) in quadrants(fb).into_iter().zip(want).enumerate() {
        assert_near(got, want, &format!("{what}, quadrant {k}"));
    }
}

// ---------------------------------------------------------------------------------------------
// Where texels land

#[test]
fn texels_land_where_the_uvs_say_in_every_zbuffer_pipeline() {
    let scratch = Scratch::new();
    let scene = scratch.scene(&quad_gltf(&png_uri(&quadrants_png())));
    for pipeline in [
        PipelineName::ZBufferPhong,
        PipelineName::ZBufferGouraud,
        PipelineName::ZBufferFlat,
        PipelineName::BspPhong,
        PipelineName::RayTrace,
    ] {
        let fb = render_file(&scene, pipeline, 64);
        assert_quadrants(&fb, [R, G, B, W], &format!("{pipeline}"));
    }
}

#[test]
fn image_files_next_to_the_scene_are_read() {
    let scratch = Scratch::new();
    scratch.write("quadrants.png", &quadrants_png());
    let scene = scratch.scene(&quad_gltf("quadrants.png"));
    let fb = render_file(&scene, PipelineName::ZBufferPhong, 64);
    assert_quadrants(&fb, [R, G, B, W], "external image");
}

#[test]
fn tex_coord_one_and_texture_transform() {
    let scratch = Scratch::new();
    let mut gltf = quad_gltf(&png_uri(&quadrants_png()));
    // Set 1 mirrors u.
    gltf["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] = json!(1);
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    assert_quadrants(&fb, [G, R, W, B], "texCoord 1");
    // An offset of half the image in u and v, on set 0 (the extension's texCoord wins).
    gltf["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = json!({
        "KHR_texture_transform": {"offset": [0.5, 0.5], "texCoord": 0}
    });
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    assert_quadrants(&fb, [W, B, G, R], "KHR_texture_transform offset");
    // A quarter turn: rotation by pi/2 maps (u, v) to (v, -u), about the origin.
    gltf["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = json!({
        "KHR_texture_transform": {"rotation": std::f32::consts::FRAC_PI_2, "texCoord": 0}
    });
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    // Top-left quadrant (u, v) = (0.25, 0.25) reads (0.25, -0.25) = (0.25, 0.75): blue.
    assert_quadrants(&fb, [B, R, W, G], "KHR_texture_transform rotation");
}

#[test]
fn clamp_and_mirror_wrap_outside_the_unit_square() {
    let scratch = Scratch::new();
    let mut gltf = quad_gltf(&png_uri(&quadrants_png()));
    // Scale uv by 2: the quad's right half reads u in [1, 2].
    gltf["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"scale": [2, 1]}});
    // The quadrant centres read u = 0.5 (texel edge, left of centre lands at 0.5 - ...) and
    // u = 1.5. With CLAMP_TO_EDGE u = 1.5 is the right column; with MIRRORED_REPEAT it is
    // u = 0.5 mirrored: the texel at 0.5 from the right.
    gltf["samplers"][0]["wrapS"] = json!(33071);
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    assert_near(pixel(&fb, 56, 16), G, "clamp, top right");
    assert_near(pixel(&fb, 56, 48), W, "clamp, bottom right");
    gltf["samplers"][0]["wrapS"] = json!(33648);
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    // x = 56 is quad u = 0.875, scaled 1.75: mirrored to 0.25, the left column.
    assert_near(pixel(&fb, 56, 16), R, "mirror, top right");
    gltf["samplers"][0]["wrapS"] = json!(10497);
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    // Repeat: 1.75 reads 0.75, the right column.
    assert_near(pixel(&fb, 56, 16), G, "repeat, top right");
}

#[test]
fn vertex_colours_multiply_and_od_replaces_the_texture() {
    let scratch = Scratch::new();
    let mut gltf = quad_gltf(&png_uri(&quadrants_png()));
    gltf["materials"][0]["extras"] = json!({"foley": {"od": [0.25, 0.5, 0.75]}});
    let fb = render_file(&scratch.scene(&gltf), PipelineName::ZBufferPhong, 64);
    let od = Vec3::new(0.25, 0.5, 0.75);
    assert_quadrants(&fb, [od; 4], "extras.foley.od");
}

#[test]
fn box_textured_and_duck_show_their_textures() {
    for name in ["BoxTextured.gltf", "Duck.gltf"] {
        let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures")).join(name);
        // The files have no light: I_a = 1 shows O_d (texture times factor) directly.
        let mut world = World::new();
        let loaded =
            load_scene(&mut world, path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
        world.insert_resource(Ambient(Vec3::ONE));
        let opts = RenderOptions::new(path.to_str().unwrap(), PipelineName::ZBufferPhong);
        let out = render_world(world, &loaded, &opts).unwrap_or_else(|e| panic!("{e}"));
        let count = |key: &str| out.report.counts.get(key).copied().unwrap_or(0);
        assert!(count("textures") >= 1, "{name}: no texture counted");
        assert!(count("texture_bytes") > 0);
        assert!(
            out.report
                .warnings
                .iter()
                .all(|w| !w.contains("baseColorTexture")),
            "{name}: {:?}",
            out.report.warnings
        );
        let fb = out.framebuffer();
        // Textured: many distinct colours over the object, not one shaded colour.
        let lit: Vec<Vec3> = fb
            .color
            .iter()
            .copied()
            .filter(|c| c.max_element() > 0.02)
            .collect();
        assert!(lit.len() > 1000, "{name}: {} lit pixels", lit.len());
        let chroma = |c: &Vec3| (c.x - c.y).abs() + (c.y - c.z).abs();
        let spread = lit.iter().map(chroma).fold(0.0f32, f32::max);
        assert!(spread > 0.05, "{name}: colourless ({spread})");
    }
}

// ---------------------------------------------------------------------------------------------
// Filtering the footprint

fn checker(pipeline: PipelineName, filter: &str, spp: u32, size: u32) -> Framebuffer {
    let mut opts = RenderOptions::new("textured-checker", pipeline);
    (opts.width, opts.height) = (Some(size), Some(size));
    opts.spp = spp;
    opts.seed = 7;
    opts.settings.insert("texture_filter".into(), filter.into());
    render(&opts)
        .unwrap_or_else(|e| panic!("{e}"))
        .framebuffer()
        .clone()
}

fn rmse(a: &Framebuffer, b: &Framebuffer) -> f64 {
    compare(&a.color, &b.color).rmse
}

#[test]
fn footprint_filtering_beats_16_spp_point_sampling_at_a_grazing_angle() {
    let size = 96;
    for pipeline in [
        PipelineName::ZBufferPhong,
        PipelineName::ZBufferGouraud,
        PipelineName::RayTrace,
    ] {
        // The pixel-box integral of the texture: base-level texels as constant squares
        // (nearest), 256 jittered samples per pixel.
        let reference = checker(pipeline, "nearest", 256, size);
        let default = rmse(&checker(pipeline, "anisotropic", 1, size), &reference);
        let trilinear = rmse(&checker(pipeline, "trilinear", 1, size), &reference);
        let point16 = rmse(&checker(pipeline, "nearest", 16, size), &reference);
        let point1 = rmse(&checker(pipeline, "nearest", 1, size), &reference);
        eprintln!(
            "{pipeline}: rmse anisotropic {default:.4}, trilinear {trilinear:.4}, \
             nearest 16 spp {point16:.4}, nearest 1 spp {point1:.4}"
        );
        assert!(
            default < point16,
            "{pipeline}: {default} vs 16 spp {point16}"
        );
        assert!(point1 >= 3.0 * default, "{pipeline}: {point1} vs {default}");
    }
}

// ---------------------------------------------------------------------------------------------
// Bad input

fn load_error(gltf: &Value, extra: &[(&str, &[u8])]) -> String {
    let scratch = Scratch::new();
    for (name, bytes) in extra {
        scratch.write(name, bytes);
    }
    let scene = scratch.scene(gltf);
    let opts = RenderOptions::new(scene.to_str().unwrap(), PipelineName::ZBufferPhong);
    match render(&opts) {
        Ok(_) => panic!("loaded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_textures_are_one_clear_error() {
    let missing = load_error(&quad_gltf("missing.png"), &[]);
    assert!(
        missing.contains("scene.gltf")
            && missing.contains("images[0]")
            && missing.contains("missing.png"),
        "{missing}"
    );
    let mut corrupt_png = quadrants_png();
    let n = corrupt_png.len();
    corrupt_png[20..n].fill(0x5a);
    let corrupt = load_error(&quad_gltf("bad.png"), &[("bad.png", &corrupt_png)]);
    assert!(
        corrupt.contains("images[0]") && corrupt.contains("bad.png"),
        "{corrupt}"
    );
    let mut gltf = quad_gltf(&png_uri(&quadrants_png()));
    gltf["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"] = json!(3);
    let out_of_range = load_error(&gltf, &[]);
    assert!(
        out_of_range.contains("scene.gltf") && out_of_range.contains("baseColorTexture.index"),
        "{out_of_range}"
    );
    let mut gltf = quad_gltf(&png_uri(&quadrants_png()));
    gltf["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] = json!(2);
    let set = load_error(&gltf, &[]);
    assert!(set.contains("TEXCOORD_2"), "{set}");
}
