//! A one-quad glTF with one texture and a directional light, written by the tests that read a
//! material's maps from a file (bump, normal and displacement maps).

use std::f32::consts::PI;

use foley::engine::glam::{Quat, Vec3};
use serde_json::{Value, json};

use super::data_uri::{buffer_uri, png, png_uri};
use super::{Scratch, run, s};

/// A 1 x 1 PNG of `rgba`, as a data URI.
pub fn texel_uri(rgba: [u8; 4]) -> String {
    png_uri(&png(1, 1, &[rgba]))
}

/// A quad facing +Z, uv (0, 0) at its top-left (u along +x, v down the image, along -y), with
/// NORMAL and no TANGENT (so MikkTSpace makes them), Lambertian white, lit by a directional
/// light E = pi from `light`, seen from +Z. `material` is merged into the material (say a
/// `normalTexture`); the file's one texture is a 1 x 1 PNG of `texel`.
pub fn quad_gltf(texel: [u8; 4], material: Value, light: Vec3) -> Value {
    let positions: [[f32; 3]; 4] = [[-1., -1., 0.], [1., -1., 0.], [1., 1., 0.], [-1., 1., 0.]];
    let normals = [[0f32, 0., 1.]; 4];
    let uv: [[f32; 2]; 4] = [[0., 1.], [1., 1.], [1., 0.], [0., 0.]];
    let indices: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bytes: Vec<u8> = Vec::new();
    bytes.extend(positions.iter().flatten().flat_map(|f| f.to_le_bytes()));
    bytes.extend(normals.iter().flatten().flat_map(|f| f.to_le_bytes()));
    bytes.extend(uv.iter().flatten().flat_map(|f| f.to_le_bytes()));
    bytes.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    // The light node's -Z points along its travel: from `light` towards the origin.
    let rotation = Quat::from_rotation_arc(Vec3::Z, light.normalize());
    let mut m = json!({"name": "quad", "extras": {"foley": {"kd": 1.0 / PI}}});
    if let (Value::Object(m), Value::Object(extra)) = (&mut m, material) {
        m.extend(extra);
    }
    json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "directional", "intensity": PI}]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [
            {"mesh": 0},
            {"camera": 0, "translation": [0, 0, 5]},
            {"extensions": {"KHR_lights_punctual": {"light": 0}},
             "rotation": rotation.to_array()}
        ],
        "cameras": [{"type": "orthographic",
                     "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
            "indices": 3, "material": 0}]}],
        "materials": [m],
        "textures": [{"source": 0}],
        "images": [{"uri": texel_uri(texel)}],
        "buffers": [{"byteLength": bytes.len(),
                     "uri": buffer_uri(&bytes)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 48},
            {"buffer": 0, "byteOffset": 96, "byteLength": 32},
            {"buffer": 0, "byteOffset": 128, "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1, -1, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ]
    })
}

/// `foley render` of [`quad_gltf`] with `texel` and `material` (lit along +Z), which must fail:
/// exit code 1 and exactly one `error` line on stderr, returned.
pub fn quad_render_error(texel: [u8; 4], material: Value) -> String {
    let scratch = Scratch::new();
    let path = scratch.scene(&quad_gltf(texel, material, Vec3::Z));
    let out = run(&[
        "render",
        s(&path),
        "--pipeline",
        "zbuffer-phong",
        "-o",
        s(&scratch.0.path().join("out.png")),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    errors[0].to_owned()
}
