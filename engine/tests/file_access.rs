//! The confined reader (issue 15, item 1): a scene's buffer URIs reach only regular files inside
//! the scene's folder, read at most byteLength bytes, and never echo a file's bytes.

use std::path::{Path, PathBuf};

use bevy_ecs::prelude::*;
use foley_engine::io::gltf_import::{load_gltf_file, load_gltf_file_with};
use foley_engine::scene::Mesh;
use serde_json::json;

/// A unit quad's buffer: 4 positions (f32 x 3) then 6 u16 indices.
fn quad_bin() -> Vec<u8> {
    let mut bin = Vec::new();
    for p in [
        [0.0f32, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    bin
}

/// A scene whose one buffer is `uri`, written as `dir/scene.gltf`.
fn scene_with_buffer(dir: &Path, uri: &str) -> PathBuf {
    let length = quad_bin().len();
    let root = json!({
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": length}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"name": "quad", "mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    });
    let path = dir.join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&root).unwrap()).unwrap();
    path
}

/// `target/tmp/file_access/<case>/{scene/, outside.bin}`: a scene folder and a valid buffer
/// beside it (outside the folder).
fn layout(case: &str) -> (PathBuf, PathBuf) {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("file_access")
        .join(case);
    let _ = std::fs::remove_dir_all(&base);
    let scene = base.join("scene");
    std::fs::create_dir_all(&scene).unwrap();
    std::fs::write(base.join("outside.bin"), quad_bin()).unwrap();
    (base, scene)
}

fn load(path: &Path) -> Result<usize, String> {
    let mut world = World::new();
    load_gltf_file(&mut world, path).map_err(|e| e.to_string())?;
    Ok(world.query::<&Mesh>().iter(&world).count())
}

/// A load that must fail: the message names the scene file and the buffer, and says `why`.
fn refused(path: &Path, why: &str) -> String {
    let message = load(path).expect_err("a confined scene reached outside its folder");
    assert!(
        message.contains("scene.gltf") && message.contains("buffers[0]") && message.contains(why),
        "{message}"
    );
    assert_eq!(message.lines().count(), 1, "{message}");
    message
}

#[test]
fn a_buffer_inside_the_folder_loads() {
    let (_, scene) = layout("inside");
    std::fs::create_dir_all(scene.join("data")).unwrap();
    std::fs::write(scene.join("data/quad.bin"), quad_bin()).unwrap();
    let path = scene_with_buffer(&scene, "data/quad.bin");
    assert_eq!(load(&path), Ok(1));
    // `..` that stays inside is fine.
    let path = scene_with_buffer(&scene, "data/../data/quad.bin");
    assert_eq!(load(&path), Ok(1));
}

#[test]
fn parent_paths_are_refused_plain_and_percent_encoded() {
    let (_, scene) = layout("parent");
    for uri in [
        "../outside.bin",
        "%2e%2e/outside.bin",
        "%2E%2E%2Foutside.bin",
    ] {
        let path = scene_with_buffer(&scene, uri);
        refused(&path, "outside the scene's folder");
    }
}

#[test]
fn absolute_paths_and_file_uris_are_refused_unless_allowed() {
    let (base, scene) = layout("absolute");
    let outside = base.join("outside.bin").canonicalize().unwrap();
    let absolute = outside.to_str().unwrap().to_owned();
    for uri in [absolute.clone(), format!("file://{absolute}")] {
        let path = scene_with_buffer(&scene, &uri);
        refused(&path, "absolute paths are refused");
        let mut world = World::new();
        load_gltf_file_with(&mut world, &path, true).expect("allowed with the flag");
    }
    let path = scene_with_buffer(&scene, "../outside.bin");
    let mut world = World::new();
    load_gltf_file_with(&mut world, &path, true).expect("'..' allowed with the flag");
    let path = scene_with_buffer(&scene, "https://example.com/x.bin");
    refused(&path, "unsupported scheme");
}

#[cfg(unix)]
#[test]
fn a_symlink_leaving_the_folder_is_refused() {
    let (base, scene) = layout("symlink");
    std::os::unix::fs::symlink(base.join("outside.bin"), scene.join("link.bin")).unwrap();
    let path = scene_with_buffer(&scene, "link.bin");
    refused(&path, "outside the scene's folder");
    // A symlink that stays inside is followed.
    std::fs::write(scene.join("real.bin"), quad_bin()).unwrap();
    std::os::unix::fs::symlink(scene.join("real.bin"), scene.join("inner.bin")).unwrap();
    let path = scene_with_buffer(&scene, "inner.bin");
    assert_eq!(load(&path), Ok(1));
}

#[cfg(unix)]
#[test]
fn devices_fifos_and_folders_are_not_read() {
    let (_, scene) = layout("special");
    // Devices and /proc are outside any scene folder; with the flag they are still not regular
    // files (/dev/zero would read forever, a FIFO would block).
    for uri in ["/dev/zero", "/dev/stdin", "/proc/self/environ"] {
        let path = scene_with_buffer(&scene, uri);
        refused(&path, "absolute paths are refused");
        let mut world = World::new();
        let message = load_gltf_file_with(&mut world, &path, true)
            .expect_err("a device or /proc file was read")
            .to_string();
        assert!(
            ["not a regular file", "cannot open", "holds 0 bytes"]
                .iter()
                .any(|why| message.contains(why)),
            "{uri}: {message}"
        );
        assert!(
            !message.contains("PATH="),
            "echoed the environment: {message}"
        );
    }
    let made = std::process::Command::new("mkfifo")
        .arg(scene.join("pipe.bin"))
        .status();
    if made.is_ok_and(|s| s.success()) {
        let path = scene_with_buffer(&scene, "pipe.bin");
        refused(&path, "not a regular file");
    }
    std::fs::create_dir_all(scene.join("folder.bin")).unwrap();
    let path = scene_with_buffer(&scene, "folder.bin");
    refused(&path, "not a regular file");
}

#[test]
fn only_byte_length_is_read_and_file_bytes_are_never_echoed() {
    let (_, scene) = layout("bounded");
    // A longer file: the buffer is its first byteLength bytes.
    let mut long = quad_bin();
    long.extend(std::iter::repeat_n(b'Z', 1 << 20));
    std::fs::write(scene.join("long.bin"), &long).unwrap();
    let path = scene_with_buffer(&scene, "long.bin");
    assert_eq!(load(&path), Ok(1));
    // A short file of text: the error gives the sizes, not the text.
    std::fs::write(scene.join("short.bin"), b"SECRET-TOKEN").unwrap();
    let path = scene_with_buffer(&scene, "short.bin");
    let message = load(&path).unwrap_err();
    assert!(message.contains("holds 12 bytes"), "{message}");
    assert!(!message.contains("SECRET"), "{message}");
}

#[test]
fn control_characters_in_a_uri_are_escaped() {
    let (_, scene) = layout("escape");
    let path = scene_with_buffer(&scene, "%1b%5b31mred%0a.bin");
    let message = load(&path).unwrap_err();
    assert!(
        !message.contains('\u{1b}') && !message.contains('\n'),
        "{message:?}"
    );
}
