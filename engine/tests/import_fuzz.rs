//! Property tests of the glTF/GLB importer (issue 15, item 10): random bytes, valid files with
//! bytes flipped, inserted or cut, and JSON values swapped for extreme ones. Whatever the input,
//! a load returns (never panics, never hangs); a failure is one line naming the file, and a
//! success holds only finite positions.
//!
//! The default is a bounded run for the test suite; a longer one is
//! `PROPTEST_CASES=100000 cargo test --release -p foley_engine --test import_fuzz`.

use bevy_ecs::prelude::*;
use foley_engine::io::gltf_import::load_gltf_slice;
use foley_engine::scene::Mesh;
use proptest::prelude::*;

const CORNELL: &[u8] = include_bytes!("../assets/cornell.gltf");
const BOX: &[u8] = include_bytes!("../../tests/fixtures/Box.gltf");

/// Loads `bytes` as `name` and checks the outcome's contract.
fn load_checked(bytes: &[u8], name: &str) -> Result<(), TestCaseError> {
    let mut world = World::new();
    match load_gltf_slice(&mut world, bytes, name, None) {
        Ok(_) => {
            for mesh in world.query::<&Mesh>().iter(&world) {
                prop_assert!(
                    mesh.0.positions.iter().all(|p| p.is_finite()),
                    "a loaded mesh holds a non-finite position"
                );
                let n = mesh.0.positions.len();
                prop_assert!(
                    mesh.0.indices.iter().all(|&i| (i as usize) < n),
                    "a loaded mesh indexes past its vertices"
                );
            }
        }
        Err(e) => {
            let message = e.to_string();
            prop_assert!(
                message.starts_with(name),
                "does not name the file: {message}"
            );
            prop_assert_eq!(message.lines().count(), 1, "not one line: {}", message);
        }
    }
    Ok(())
}

/// The Cornell box as GLB: the JSON chunk then its one buffer as the BIN chunk.
fn cornell_glb() -> Vec<u8> {
    let mut root: serde_json::Value = serde_json::from_slice(CORNELL).unwrap();
    let uri = root["buffers"][0]["uri"].as_str().unwrap().to_owned();
    let payload = &uri[uri.find(",").unwrap() + 1..];
    let bin = foley_engine::io::file_access::decode_base64(payload).unwrap();
    root["buffers"][0].as_object_mut().unwrap().remove("uri");
    let mut json = serde_json::to_vec(&root).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = bin;
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// One edit of a file: flip, overwrite, insert or delete bytes at a relative position.
#[derive(Clone, Debug)]
enum Edit {
    Set(f64, u8),
    Insert(f64, Vec<u8>),
    Delete(f64, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (0.0..1.0f64, any::<u8>()).prop_map(|(at, b)| Edit::Set(at, b)),
        (0.0..1.0f64, prop::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(at, b)| Edit::Insert(at, b)),
        (0.0..1.0f64, 1..64usize).prop_map(|(at, n)| Edit::Delete(at, n)),
    ]
}

fn apply(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let at = |f: f64| ((f * bytes.len() as f64) as usize).min(bytes.len().saturating_sub(1));
        match e {
            Edit::Set(f, b) if !bytes.is_empty() => {
                let i = at(*f);
                bytes[i] = *b;
            }
            Edit::Insert(f, b) => {
                let i = at(*f);
                bytes.splice(i..i, b.iter().copied());
            }
            Edit::Delete(f, n) if !bytes.is_empty() => {
                let i = at(*f);
                let end = (i + n).min(bytes.len());
                bytes.drain(i..end);
            }
            _ => {}
        }
    }
    bytes
}

/// Every number in a JSON value, as (pointer, value) pairs.
fn numbers(value: &serde_json::Value, path: String, out: &mut Vec<String>) {
    match value {
        serde_json::Value::Number(_) => out.push(path),
        serde_json::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                numbers(v, format!("{path}/{i}"), out);
            }
        }
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                numbers(v, format!("{path}/{k}"), out);
            }
        }
        _ => {}
    }
}

/// Values a hostile file puts where a number belongs.
fn extreme() -> impl Strategy<Value = serde_json::Value> {
    use serde_json::json;
    prop_oneof![
        Just(json!(-1)),
        Just(json!(0)),
        Just(json!(1)),
        Just(json!(3)),
        Just(json!(4_294_967_295u64)),
        Just(json!(18_446_744_073_709_551_615u64)),
        Just(json!(1e38)),
        Just(json!(-1e38)),
        Just(json!(1e-45)),
        Just(json!("NaN")),
        Just(json!(null)),
        any::<i32>().prop_map(|i| json!(i)),
        any::<f32>()
            .prop_filter("finite", |f| f.is_finite())
            .prop_map(|f| json!(f)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 192,
        failure_persistence: None,
        .. ProptestConfig::default()
    })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        load_checked(&bytes, "random.gltf")?;
        load_checked(&bytes, "random.glb")?;
        let mut glb = b"glTF\x02\0\0\0".to_vec();
        glb.extend_from_slice(&bytes);
        load_checked(&glb, "random-header.glb")?;
    }

    #[test]
    fn edited_files_never_panic(edits in prop::collection::vec(edit(), 1..6)) {
        load_checked(&apply(CORNELL.to_vec(), &edits), "edited.gltf")?;
        load_checked(&apply(BOX.to_vec(), &edits), "edited-box.gltf")?;
        load_checked(&apply(cornell_glb(), &edits), "edited.glb")?;
    }

    #[test]
    fn extreme_json_values_never_panic(
        picks in prop::collection::vec((any::<prop::sample::Index>(), extreme()), 1..4)
    ) {
        for (source, name) in [(CORNELL, "extreme.gltf"), (BOX, "extreme-box.gltf")] {
            let mut root: serde_json::Value = serde_json::from_slice(source).unwrap();
            let mut paths = Vec::new();
            numbers(&root, String::new(), &mut paths);
            for (index, value) in &picks {
                let path = &paths[index.index(paths.len())];
                if let Some(slot) = root.pointer_mut(path) {
                    *slot = value.clone();
                }
            }
            load_checked(&serde_json::to_vec(&root).unwrap(), name)?;
        }
    }
}
