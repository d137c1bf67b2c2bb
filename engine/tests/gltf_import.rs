//! glTF import: the test scenes, `.glb`, external buffers, `extras.foley`, and bad input (every
//! malformed file is an error naming the element, never a panic).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use bevy_ecs::system::RunSystemOnce;
use foley_engine::error::SceneError;
use foley_engine::io::LoadedScene;
use foley_engine::io::gltf_import::{load_gltf_file, load_gltf_slice};
use foley_engine::scene::{
    Ambient, AreaLight, Attenuation, Camera, DepthCue, DirectionalLight, Flaps, GlobalTransform,
    Material, Mesh, Overflow, OverflowMode, PointLight, Projection, SpecularModel, Transform,
    TransparencyMode, WarnLight, propagate_transforms,
};
use glam::{Quat, Vec3};
use serde_json::{Value, json};

// ---------------------------------------------------------------------------------------------
// Helpers

/// The Cornell box that always ships with the engine.
fn cornell_asset() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/cornell.gltf"))
}

/// A file of the repository's test scenes (`tests/fixtures/`, with their licences in its README).
fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures")).join(name)
}

fn load(path: &Path) -> (World, LoadedScene) {
    let mut world = World::new();
    let loaded = load_gltf_file(&mut world, path).unwrap_or_else(|e| panic!("{e}"));
    (world, loaded)
}

fn load_bytes(bytes: &[u8], name: &str) -> Result<(World, LoadedScene), SceneError> {
    let mut world = World::new();
    let loaded = load_gltf_slice(&mut world, bytes, name, None)?;
    Ok((world, loaded))
}

fn propagate(world: &mut World) {
    world.run_system_once(propagate_transforms).unwrap();
}

/// Entity named `name`.
fn named(world: &mut World, name: &str) -> Entity {
    let mut query = world.query::<(Entity, &Name)>();
    let found: Vec<Entity> = query
        .iter(world)
        .filter(|(_, n)| n.as_str() == name)
        .map(|(e, _)| e)
        .collect();
    assert_eq!(found.len(), 1, "one entity named {name:?}");
    found[0]
}

/// (node name, mesh, material) for every mesh entity.
fn meshes(world: &mut World) -> Vec<(String, Arc<foley_engine::scene::MeshData>, Material)> {
    let mut query = world.query::<(&Mesh, &Material, &ChildOf, &Transform)>();
    let rows: Vec<_> = query
        .iter(world)
        .map(|(mesh, material, parent, transform)| {
            assert_eq!(*transform, Transform::IDENTITY);
            (parent.parent(), mesh.0.clone(), material.clone())
        })
        .collect();
    rows.into_iter()
        .map(|(parent, mesh, material)| {
            let name = world
                .get::<Name>(parent)
                .expect("node has a Name")
                .as_str()
                .to_owned();
            (name, mesh, material)
        })
        .collect()
}

fn entity_count(world: &World) -> u32 {
    world.entities().count_spawned()
}

fn close(a: Vec3, b: Vec3, tolerance: f32) -> bool {
    (a - b).abs().max_element() <= tolerance
}

const BASE64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

fn base64_encode(bytes: &[u8]) -> String {
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(BASE64[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn base64_decode(text: &str) -> Vec<u8> {
    let mut out = Vec::new();
    let mut acc = 0u32;
    let mut bits = 0;
    for c in text.bytes().filter(|&c| c != b'=') {
        let v = BASE64.iter().position(|&b| b == c).expect("base64 digit") as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    out
}

/// A GLB container around `json` and `bin`.
fn glb(json: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json_bytes = serde_json::to_vec(json).unwrap();
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Builds a glTF's binary buffer with one view and accessor per array.
#[derive(Default)]
struct Bin {
    data: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    fn push(&mut self, bytes: &[u8], accessor: Value) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        self.views
            .push(json!({"buffer": 0, "byteOffset": self.data.len(), "byteLength": bytes.len()}));
        self.data.extend_from_slice(bytes);
        let mut accessor = accessor;
        accessor["bufferView"] = json!(self.views.len() - 1);
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    fn vec3(&mut self, values: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = values
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        self.push(
            &bytes,
            json!({"componentType": 5126, "count": values.len(), "type": "VEC3"}),
        )
    }

    fn vec2(&mut self, values: &[[f32; 2]]) -> usize {
        let bytes: Vec<u8> = values
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        self.push(
            &bytes,
            json!({"componentType": 5126, "count": values.len(), "type": "VEC2"}),
        )
    }

    fn indices(&mut self, values: &[u16]) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push(
            &bytes,
            json!({"componentType": 5123, "count": values.len(), "type": "SCALAR"}),
        )
    }

    /// `root` with this buffer: as a GLB BIN chunk (`embed = false`) or a base64 data URI.
    fn document(&self, mut root: Value, embed: bool) -> Value {
        root["asset"] = json!({"version": "2.0"});
        root["bufferViews"] = json!(self.views);
        root["accessors"] = json!(self.accessors);
        root["buffers"] = if embed {
            json!([{
                "byteLength": self.data.len(),
                "uri": format!("data:application/octet-stream;base64,{}", base64_encode(&self.data)),
            }])
        } else {
            json!([{"byteLength": self.data.len()}])
        };
        root
    }

    fn gltf(&self, root: Value) -> Vec<u8> {
        serde_json::to_vec(&self.document(root, true)).unwrap()
    }

    fn glb(&self, root: Value) -> Vec<u8> {
        glb(&self.document(root, false), &self.data)
    }
}

const QUAD: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];

/// One node, one quad primitive (indexed, no normals), plus whatever `root` adds.
fn quad_scene(root: Value) -> Vec<u8> {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let indices = bin.indices(&[0, 1, 2, 0, 2, 3]);
    let mut root = root;
    if root.get("meshes").is_none() {
        root["meshes"] = json!([{"name": "Quad", "primitives": [
            {"attributes": {"POSITION": position}, "indices": indices}
        ]}]);
    }
    if root.get("nodes").is_none() {
        root["nodes"] = json!([{"name": "quad", "mesh": 0}]);
    }
    if root.get("scenes").is_none() {
        root["scenes"] = json!([{"nodes": [0]}]);
    }
    bin.gltf(root)
}

/// The error of a load that must fail, with its message; the world must stay empty.
fn load_error(bytes: &[u8]) -> (SceneError, String) {
    let mut world = World::new();
    let before = entity_count(&world);
    let error = match load_gltf_slice(&mut world, bytes, "bad.gltf", None) {
        Ok(_) => panic!("loaded a bad file"),
        Err(e) => e,
    };
    assert_eq!(entity_count(&world), before, "a failed load spawns nothing");
    let message = error.to_string();
    assert!(
        message.starts_with("bad.gltf: "),
        "names the file: {message}"
    );
    (error, message)
}

fn invalid_element(bytes: &[u8]) -> (String, String) {
    match load_error(bytes) {
        (SceneError::Invalid { element, .. }, message) => (element, message),
        (other, _) => panic!("expected Invalid, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// The test scenes

fn check_cornell(world: &mut World, loaded: &LoadedScene) {
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
    let rows = meshes(world);
    assert_eq!(rows.len(), 8);
    let mut triangles: Vec<(String, usize)> = rows
        .iter()
        .map(|(n, m, _)| (n.clone(), m.triangle_count()))
        .collect();
    triangles.sort();
    let expected = [
        ("back", 2),
        ("ceiling", 2),
        ("floor", 2),
        ("green-wall", 2),
        ("large-box", 12),
        ("light", 2),
        ("red-wall", 2),
        ("small-box", 12),
    ];
    let expected: Vec<(String, usize)> =
        expected.iter().map(|(n, t)| (n.to_string(), *t)).collect();
    assert_eq!(triangles, expected);

    for (name, mesh, material) in &rows {
        assert_eq!(mesh.normals.len(), mesh.positions.len());
        assert!(!material.double_sided, "{name} is one-sided");
        assert!((material.kd - std::f32::consts::FRAC_1_PI).abs() < 1e-7);
        let expected_material = match name.as_str() {
            "green-wall" => "green",
            "red-wall" => "red",
            "light" => "light",
            _ => "white",
        };
        assert_eq!(material.name, expected_material);
    }
    let (_, _, white) = rows.iter().find(|(n, _, _)| n == "floor").unwrap();
    assert!(close(
        white.od,
        Vec3::new(0.885809, 0.698859, 0.666422),
        1e-6
    ));
    assert_eq!(
        (white.ka, white.ks, white.n, white.kr, white.kt),
        (1.0, 0.0, 1.0, 0.0, 0.0)
    );
    assert_eq!(white.os, Vec3::ONE);
    assert_eq!(white.ot, Vec3::ONE);
    assert_eq!(white.eta, 1.5);
    assert_eq!(white.specular, SpecularModel::Phong);
    assert_eq!(white.transparency, TransparencyMode::Filtered);
    assert_eq!(white.emission, Vec3::ZERO);

    let (_, _, light) = rows.iter().find(|(n, _, _)| n == "light").unwrap();
    assert!(
        close(light.emission, Vec3::new(18.387, 13.9873, 6.75357), 1e-3),
        "{}",
        light.emission
    );
    let mut area = world.query::<(&AreaLight, &Material)>();
    let areas: Vec<_> = area
        .iter(world)
        .map(|(a, m)| (*a, m.name.clone()))
        .collect();
    assert_eq!(
        areas,
        vec![(
            AreaLight {
                samples: 16,
                shadows: true
            },
            "light".to_owned()
        )]
    );

    // The floor is flat: its normals are +y.
    let (_, floor, _) = rows.iter().find(|(n, _, _)| n == "floor").unwrap();
    assert!(floor.normals.iter().all(|n| close(*n, Vec3::Y, 1e-6)));

    propagate(world);
    let camera = named(world, "camera");
    let cam = *world.get::<Camera>(camera).expect("camera on the node");
    match cam.projection {
        Projection::Perspective { yfov, znear, zfar } => {
            assert!((yfov - 0.6860488).abs() < 1e-6);
            assert!((znear - 0.001).abs() < 1e-9);
            assert_eq!(zfar, Some(100.0));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!((cam.width, cam.height, cam.order), (512, 512, 0));
    let global = world.get::<GlobalTransform>(camera).unwrap();
    assert!(close(global.translation(), Vec3::new(0.0, 0.0, 3.9), 1e-6));
    assert!(close(global.forward(), Vec3::NEG_Z, 1e-6));

    assert_eq!(world.resource::<Ambient>().0, Vec3::ZERO);
    assert_eq!(*world.resource::<Overflow>(), Overflow::default());
    assert!(!world.contains_resource::<DepthCue>());
}

#[test]
fn cornell_box_asset() {
    let (mut world, loaded) = load(&cornell_asset());
    assert_eq!(loaded.name, "cornell");
    check_cornell(&mut world, &loaded);
}

#[test]
fn box_with_zero_byte_stride() {
    let path = fixture("Box.gltf");
    let (mut world, loaded) = load(&path);
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
    let rows = meshes(&mut world);
    assert_eq!(rows.len(), 1);
    let (_, mesh, material) = &rows[0];
    assert_eq!((mesh.positions.len(), mesh.triangle_count()), (24, 12));
    assert!(mesh.uvs.is_empty());
    assert!(close(material.od, Vec3::new(0.8, 0.0, 0.0), 1e-6));
    // Positions are the +-0.5 cube, normals unit and axis-aligned.
    assert!(
        mesh.positions
            .iter()
            .all(|p| close(p.abs(), Vec3::splat(0.5), 1e-6))
    );
    assert!(
        mesh.normals
            .iter()
            .all(|n| (n.abs().max_element() - 1.0).abs() < 1e-6)
    );
    // Front faces face outwards.
    for t in 0..mesh.triangle_count() {
        let [a, b, c] = mesh.triangle(t);
        assert!((b - a).cross(c - a).dot(a + b + c) > 0.0, "triangle {t}");
    }
    // The root's matrix is a -90 degree rotation about x (Y-up from Z-up).
    let mut roots = world.query_filtered::<&Transform, (With<Name>, Without<ChildOf>)>();
    let root: Vec<Transform> = roots.iter(&world).copied().collect();
    assert_eq!(root.len(), 1);
    let expected = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
        assert!(
            close(root[0].rotation * axis, expected * axis, 1e-6),
            "{:?}",
            root[0]
        );
    }
}

#[test]
fn box_textured_loads_its_texture() {
    let path = fixture("BoxTextured.gltf");
    let (mut world, loaded) = load(&path);
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
    let rows = meshes(&mut world);
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].1.uvs.len(), 24);
    // No baseColorFactor: glTF's white, times the 211 x 211 texture and its mip chain.
    assert_eq!(rows[0].2.od, Vec3::ONE);
    let map = rows[0]
        .2
        .textures
        .base_color
        .as_ref()
        .expect("baseColorTexture");
    assert_eq!(map.texture.size(), (211, 211));
    let sides: Vec<u32> = map.texture.levels.iter().map(|l| l.width).collect();
    assert_eq!(sides, [211, 105, 52, 26, 13, 6, 3, 1]);
    assert_eq!(map.tex_coord, 0);
}

#[test]
fn duck_scale_and_camera() {
    let path = fixture("Duck.gltf");
    let (mut world, loaded) = load(&path);
    assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
    assert!(
        meshes(&mut world)
            .iter()
            .all(|(.., m)| m.textures.base_color.is_some())
    );
    let mut roots = world.query_filtered::<&Transform, (With<Name>, Without<ChildOf>)>();
    let root: Vec<Transform> = roots.iter(&world).copied().collect();
    assert_eq!(root.len(), 1);
    assert!(close(root[0].scale, Vec3::splat(0.01), 1e-7));
    let mut cameras = world.query::<&Camera>();
    let cams: Vec<Camera> = cameras.iter(&world).copied().collect();
    assert_eq!(cams.len(), 1);
    assert_eq!((cams[0].width, cams[0].height), (512, 341));
    match cams[0].projection {
        Projection::Perspective { yfov, znear, zfar } => {
            assert!((yfov - 0.6605926).abs() < 1e-6);
            assert_eq!((znear, zfar), (1.0, Some(10000.0)));
        }
        other => panic!("{other:?}"),
    }
    let rows = meshes(&mut world);
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].1.triangle_count(), 12636 / 3);
    assert_eq!(rows[0].2.name, "blinn3-fx");
}

// ---------------------------------------------------------------------------------------------
// Containers and buffers

/// The Cornell box JSON with its buffer taken out of the data URI.
fn cornell_split() -> (Value, Vec<u8>) {
    let text = std::fs::read_to_string(cornell_asset()).unwrap();
    let mut root: Value = serde_json::from_str(&text).unwrap();
    let uri = root["buffers"][0]["uri"].as_str().unwrap().to_owned();
    let bin = base64_decode(uri.split_once(',').unwrap().1);
    assert_eq!(
        bin.len(),
        root["buffers"][0]["byteLength"].as_u64().unwrap() as usize
    );
    root["buffers"][0].as_object_mut().unwrap().remove("uri");
    (root, bin)
}

#[test]
fn glb_round_trip() {
    let (root, bin) = cornell_split();
    let bytes = glb(&root, &bin);
    let (mut world, loaded) = load_bytes(&bytes, "cornell.glb").unwrap();
    assert_eq!(loaded.name, "cornell");
    check_cornell(&mut world, &loaded);

    // The same file from disk.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gltf_import_glb");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cornell.glb");
    std::fs::write(&path, &bytes).unwrap();
    let (mut world, loaded) = load(&path);
    check_cornell(&mut world, &loaded);
}

#[test]
fn external_buffer_relative_to_the_file() {
    let (mut root, bin) = cornell_split();
    root["buffers"][0]["uri"] = json!("cornell%20data.bin");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gltf_import_external");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cornell.gltf");
    std::fs::write(&path, serde_json::to_vec(&root).unwrap()).unwrap();
    std::fs::write(dir.join("cornell data.bin"), &bin).unwrap();
    let (mut world, loaded) = load(&path);
    check_cornell(&mut world, &loaded);

    // From bytes, the same file resolves with a base directory and fails without one.
    let bytes = std::fs::read(&path).unwrap();
    let mut world = World::new();
    load_gltf_slice(&mut world, &bytes, "cornell.gltf", Some(&dir)).unwrap();
    assert_eq!(meshes(&mut world).len(), 8);
    let (error, message) = load_error(&bytes);
    assert!(matches!(error, SceneError::Malformed { .. }), "{message}");
    assert!(
        message.contains("buffers[0]") && message.contains("cornell%20data.bin"),
        "{message}"
    );

    // A missing external buffer is an error naming the scene, the buffer and its file.
    let missing = dir.join("missing.gltf");
    root["buffers"][0]["uri"] = json!("nowhere.bin");
    std::fs::write(&missing, serde_json::to_vec(&root).unwrap()).unwrap();
    let mut world = World::new();
    let before = entity_count(&world);
    let error = load_gltf_file(&mut world, &missing)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("missing.gltf")
            && error.contains("buffers[0]")
            && error.contains("nowhere.bin"),
        "{error}"
    );
    assert_eq!(entity_count(&world), before);
}

#[test]
fn instanced_mesh_is_shared() {
    let bytes = quad_scene(json!({
        "nodes": [
            {"name": "a", "mesh": 0},
            {"name": "b", "mesh": 0, "translation": [2, 0, 0]},
            {"name": "group", "children": [0, 1], "scale": [2, 2, 2]},
        ],
        "scenes": [{"nodes": [2]}],
    }));
    let (mut world, _) = load_bytes(&bytes, "instanced.gltf").unwrap();
    let rows = meshes(&mut world);
    assert_eq!(rows.len(), 2);
    assert!(
        Arc::ptr_eq(&rows[0].1, &rows[1].1),
        "one MeshData for both instances"
    );
    propagate(&mut world);
    let b = named(&mut world, "b");
    assert!(close(
        world.get::<GlobalTransform>(b).unwrap().translation(),
        Vec3::new(4.0, 0.0, 0.0),
        1e-6
    ));
    let group = named(&mut world, "group");
    assert_eq!(world.get::<ChildOf>(b).unwrap().parent(), group);
    // Computed normals of a CCW quad in the xy plane face +z.
    assert!(rows[0].1.normals.iter().all(|n| close(*n, Vec3::Z, 1e-6)));
}

#[test]
fn strips_fans_and_non_indexed() {
    let mut bin = Bin::default();
    // A strip zig-zagging up: (0,0) (1,0) (0,1) (1,1).
    let strip = bin.vec3(&[
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ]);
    let fan = bin.vec3(&QUAD);
    let list = bin.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let line = bin.vec3(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]);
    let bytes = bin.gltf(json!({
        "meshes": [{"name": "m", "primitives": [
            {"attributes": {"POSITION": strip}, "mode": 5},
            {"attributes": {"POSITION": fan}, "mode": 6},
            {"attributes": {"POSITION": list}},
            {"attributes": {"POSITION": line}, "mode": 1},
            {"attributes": {"POSITION": line}, "mode": 0},
        ]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }));
    let (mut world, loaded) = load_bytes(&bytes, "modes.gltf").unwrap();
    assert_eq!(loaded.warnings.len(), 1, "{:?}", loaded.warnings);
    assert!(loaded.warnings[0].contains("line"), "{:?}", loaded.warnings);
    let mut rows: Vec<_> = meshes(&mut world).into_iter().map(|(_, m, _)| m).collect();
    rows.sort_by_key(|m| m.triangle_count());
    assert_eq!(
        rows.iter().map(|m| m.triangle_count()).collect::<Vec<_>>(),
        vec![1, 2, 2]
    );
    assert_eq!(rows[0].indices, vec![0, 1, 2]);
    for mesh in &rows {
        for t in 0..mesh.triangle_count() {
            let [a, b, c] = mesh.triangle(t);
            assert!(
                (b - a).cross(c - a).z > 0.0,
                "counter-clockwise seen from +z"
            );
        }
        assert!(mesh.normals.iter().all(|n| close(*n, Vec3::Z, 1e-6)));
    }
    // Node without a name gets its glTF path.
    named(&mut world, "nodes[0]");
}

#[test]
fn zero_normals_are_recomputed_and_uvs_read() {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let normal = bin.vec3(&[
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 3.0],
        [0.0, 0.0, 0.0],
    ]);
    let uv = bin.vec2(&[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    let indices = bin.indices(&[0, 1, 2, 0, 2, 3]);
    let bytes = bin.glb(json!({
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": position, "NORMAL": normal, "TEXCOORD_0": uv}, "indices": indices}
        ]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }));
    let (mut world, _) = load_bytes(&bytes, "normals.glb").unwrap();
    let rows = meshes(&mut world);
    let mesh = &rows[0].1;
    assert_eq!(mesh.normals, vec![Vec3::Z; 4]);
    assert_eq!(mesh.uvs.len(), 4);
    assert_eq!(mesh.uvs[2], glam::Vec2::ONE);
}

#[test]
fn default_material_and_no_scene() {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let bytes = bin.gltf(json!({
        "meshes": [{"primitives": [{"attributes": {"POSITION": position}, "mode": 6}]}],
        "nodes": [{"name": "only", "mesh": 0}],
    }));
    let (mut world, _) = load_bytes(&bytes, "noscene.gltf").unwrap();
    let rows = meshes(&mut world);
    assert_eq!(rows.len(), 1);
    let material = &rows[0].2;
    assert_eq!(*material, Material::default());
    assert!(world.contains_resource::<Ambient>() && world.contains_resource::<Overflow>());
}

// ---------------------------------------------------------------------------------------------
// extras.foley

fn extras_scene() -> Vec<u8> {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let indices = bin.indices(&[0, 1, 2, 0, 2, 3]);
    let primitive = |material: usize| json!({"attributes": {"POSITION": position}, "indices": indices, "material": material});
    bin.glb(json!({
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_transmission", "KHR_materials_ior",
                           "KHR_materials_volume", "KHR_materials_emissive_strength"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"name": "bulb", "type": "point", "color": [1, 0.5, 0.25], "intensity": 4,
             "extras": {"foley": {"attenuation": [1, 0.1, 0.01], "shadows": false}}},
            {"name": "sun", "type": "directional", "intensity": 3},
            {"name": "spot", "type": "spot", "intensity": 2, "range": 10,
             "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}},
            {"name": "warn", "type": "spot", "color": [0, 1, 0], "intensity": 5,
             "spot": {"outerConeAngle": 0.7},
             "extras": {"foley": {"warn": {"p": 10, "cone_deg": 30,
                                            "flaps": {"x": [-1, 1], "y": [-2, 0.5], "z": [0.1, 8]}}}}},
        ]}},
        "materials": [
            {"name": "chapter", "doubleSided": true,
             "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.2, 0.3, 1]},
             "emissiveFactor": [1, 1, 0.5],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2}},
             "extras": {"other": 1, "foley": {
                 "od": [0.9, 0.8, 0.7], "kd": 0.6, "ka": 0.3, "ks": 0.5, "n": 40, "os": [1, 0.9, 0.8],
                 "specular": "halfway", "kr": 0.25, "kt": 0.1, "ot": [0.5, 0.6, 0.7], "eta": 1.2,
                 "transparency": "interpolated"}}},
            {"name": "glass",
             "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1]},
             "extensions": {
                 "KHR_materials_transmission": {"transmissionFactor": 0.9},
                 "KHR_materials_ior": {"ior": 1.33},
                 "KHR_materials_volume": {"thicknessFactor": 0.5},
             },
             "extras": {"foley": {"ks": 0.4, "shininess": 3}}},
            {"name": "thin",
             "extensions": {"KHR_materials_transmission": {"transmissionFactor": 0.5},
                            "KHR_materials_clearcoat": {"clearcoatFactor": 1}}},
        ],
        "meshes": [{"name": "Quad", "primitives": [primitive(0), primitive(1), primitive(2)]}],
        "cameras": [
            {"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1}},
            {"name": "ortho", "type": "orthographic",
             "orthographic": {"xmag": 2, "ymag": 1, "znear": 0, "zfar": 50}},
        ],
        "nodes": [
            {"name": "quad", "mesh": 0},
            {"name": "bulb", "extensions": {"KHR_lights_punctual": {"light": 0}}, "translation": [0, 3, 0]},
            {"name": "sun", "extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"name": "spot", "extensions": {"KHR_lights_punctual": {"light": 2}}},
            {"name": "warn", "extensions": {"KHR_lights_punctual": {"light": 3}}},
            {"name": "persp", "camera": 0},
            {"name": "ortho", "camera": 1,
             "rotation": [0, 0.6, 0, 0.8]},
        ],
        "scene": 0,
        "scenes": [{"name": "lab", "nodes": [0, 1, 2, 3, 4, 5, 6], "extras": {"foley": {
            "ambient": [0.1, 0.2, 0.3], "overflow": "tonemap", "exposure": 1.5,
            "depth_cue": {"zf": 1, "zb": 20, "sf": 0.95, "sb": 0.2, "color": [0.1, 0.1, 0.2]}}}}],
    }))
}

#[test]
fn foley_extras_map_every_key() {
    let (mut world, loaded) = load_bytes(&extras_scene(), "extras.glb").unwrap();

    // Materials.
    let rows = meshes(&mut world);
    let material = |name: &str| {
        rows.iter()
            .find(|(_, _, m)| m.name == name)
            .unwrap()
            .2
            .clone()
    };
    let chapter = material("chapter");
    assert_eq!(
        chapter.od,
        Vec3::new(0.9, 0.8, 0.7),
        "od replaces baseColorFactor"
    );
    assert_eq!(
        (chapter.kd, chapter.ka, chapter.ks, chapter.n),
        (0.6, 0.3, 0.5, 40.0)
    );
    assert_eq!(chapter.os, Vec3::new(1.0, 0.9, 0.8));
    assert_eq!(chapter.specular, SpecularModel::Halfway);
    assert_eq!((chapter.kr, chapter.kt, chapter.eta), (0.25, 0.1, 1.2));
    assert_eq!(chapter.ot, Vec3::new(0.5, 0.6, 0.7));
    assert_eq!(chapter.transparency, TransparencyMode::Interpolated);
    assert_eq!(chapter.emission, Vec3::new(2.0, 2.0, 1.0));
    assert!(chapter.double_sided);

    let glass = material("glass");
    assert_eq!(glass.od, Vec3::splat(0.5));
    assert_eq!(glass.kd, std::f32::consts::FRAC_1_PI);
    assert_eq!((glass.ka, glass.ks, glass.n), (1.0, 0.4, 1.0));
    assert_eq!(glass.kr, 0.4, "kr defaults to ks");
    assert_eq!((glass.kt, glass.eta), (0.9, 1.33));
    assert_eq!(glass.ot, Vec3::ONE);
    assert_eq!(glass.specular, SpecularModel::Phong);
    assert_eq!(
        glass.transparency,
        TransparencyMode::Refractive,
        "volume thickness > 0"
    );
    assert_eq!(glass.emission, Vec3::ZERO);
    assert!(!glass.double_sided);

    let thin = material("thin");
    assert_eq!(thin.od, Vec3::ONE);
    assert_eq!((thin.kt, thin.eta), (0.5, 1.5));
    assert_eq!(thin.transparency, TransparencyMode::Filtered);

    // Only the emissive primitive is an area light.
    let mut areas = world.query::<(&AreaLight, &Material)>();
    let names: Vec<String> = areas.iter(&world).map(|(_, m)| m.name.clone()).collect();
    assert_eq!(names, vec!["chapter".to_owned()]);

    // Lights.
    let bulb = named(&mut world, "bulb");
    assert_eq!(
        *world.get::<PointLight>(bulb).unwrap(),
        PointLight {
            intensity: Vec3::new(4.0, 2.0, 1.0),
            attenuation: Attenuation::Chapter {
                c1: 1.0,
                c2: 0.1,
                c3: 0.01
            },
            shadows: false,
        }
    );
    let sun = named(&mut world, "sun");
    assert_eq!(
        *world.get::<DirectionalLight>(sun).unwrap(),
        DirectionalLight {
            irradiance: Vec3::splat(3.0),
            shadows: true
        }
    );
    let spot = named(&mut world, "spot");
    assert_eq!(
        *world.get::<WarnLight>(spot).unwrap(),
        WarnLight {
            intensity: Vec3::splat(2.0),
            p: 0.0,
            cone: None,
            smooth_cone: Some((0.2, 0.5)),
            flaps: Flaps::default(),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
            one_sided: false,
        }
    );
    let warn = named(&mut world, "warn");
    let warn = *world.get::<WarnLight>(warn).unwrap();
    assert_eq!(warn.intensity, Vec3::new(0.0, 5.0, 0.0));
    assert_eq!(warn.p, 10.0);
    assert!((warn.cone.unwrap() - 30f32.to_radians()).abs() < 1e-7);
    assert_eq!(warn.smooth_cone, None);
    assert_eq!(
        warn.flaps,
        Flaps {
            x: Some([-1.0, 1.0]),
            y: Some([-2.0, 0.5]),
            z: Some([0.1, 8.0])
        }
    );
    assert_eq!(warn.attenuation, Attenuation::InverseSquare);
    assert!(warn.shadows && !warn.one_sided);

    // Cameras.
    let persp = named(&mut world, "persp");
    assert_eq!(
        *world.get::<Camera>(persp).unwrap(),
        Camera {
            projection: Projection::Perspective {
                yfov: 1.0,
                znear: 0.1,
                zfar: None
            },
            width: 512,
            height: 512,
            order: 0,
        }
    );
    let ortho = named(&mut world, "ortho");
    assert_eq!(
        *world.get::<Camera>(ortho).unwrap(),
        Camera {
            projection: Projection::Orthographic {
                xmag: 2.0,
                ymag: 1.0,
                znear: 0.0,
                zfar: 50.0
            },
            width: 512,
            height: 256,
            order: 1,
        }
    );

    // Scene resources.
    assert_eq!(world.resource::<Ambient>().0, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(
        *world.resource::<Overflow>(),
        Overflow {
            mode: OverflowMode::Tonemap,
            exposure: 1.5
        }
    );
    assert_eq!(
        *world.resource::<DepthCue>(),
        DepthCue {
            zf: 1.0,
            zb: 20.0,
            sf: 0.95,
            sb: 0.2,
            color: Vec3::new(0.1, 0.1, 0.2)
        }
    );

    // Warnings: the unknown key, the light range, the unsupported extension; each once.
    let w = &loaded.warnings;
    assert_eq!(w.len(), 3, "{w:?}");
    assert!(
        w.iter()
            .any(|w| w.contains("\"shininess\"") && w.contains("materials[1] \"glass\"")),
        "{w:?}"
    );
    assert!(w.iter().any(|w| w.contains("range")), "{w:?}");
    assert!(
        w.iter().any(|w| w.contains("KHR_materials_clearcoat")),
        "{w:?}"
    );
}

#[test]
fn scene_without_depth_cue_removes_an_old_one() {
    let mut world = World::new();
    world.insert_resource(DepthCue {
        zf: 1.0,
        zb: 2.0,
        sf: 1.0,
        sb: 0.0,
        color: Vec3::ZERO,
    });
    load_gltf_slice(&mut world, &quad_scene(json!({})), "quad.gltf", None).unwrap();
    assert!(!world.contains_resource::<DepthCue>());
    assert_eq!(world.resource::<Ambient>().0, Vec3::ZERO);
}

// ---------------------------------------------------------------------------------------------
// Bad input

#[test]
fn missing_file_is_io() {
    let mut world = World::new();
    let path = Path::new("/definitely/not/here.gltf");
    let error = load_gltf_file(&mut world, path).unwrap_err();
    assert!(matches!(error, SceneError::Io { .. }), "{error:?}");
    assert!(
        error.to_string().contains("/definitely/not/here.gltf"),
        "{error}"
    );
}

#[test]
fn truncated_and_garbage_json_are_malformed() {
    let text = std::fs::read(cornell_asset()).unwrap();
    for bytes in [
        &text[..text.len() / 2],
        &text[..1],
        b"",
        b"not json at all",
        b"[1, 2, 3]",
    ] {
        let (error, message) = load_error(bytes);
        assert!(matches!(error, SceneError::Malformed { .. }), "{message}");
    }
    let (_, message) = load_error(&text[..text.len() / 2]);
    assert!(message.contains("JSON"), "{message}");
}

#[test]
fn buffer_shorter_than_the_accessor() {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let mut root = json!({
        "meshes": [{"name": "Short", "primitives": [{"attributes": {"POSITION": position}, "mode": 6}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    });
    // The accessor claims 5 vertices where the view holds 4.
    bin.accessors[position]["count"] = json!(5);
    root = bin.document(root, true);
    let (element, message) = invalid_element(&serde_json::to_vec(&root).unwrap());
    assert!(
        element.contains("meshes[0] \"Short\" primitives[0] POSITION"),
        "{message}"
    );
    assert!(message.contains("bufferViews[0]"), "{message}");

    // A view past the end of its buffer.
    root["bufferViews"][0]["byteLength"] = json!(4000);
    root["accessors"][0]["count"] = json!(4);
    let (element, message) = invalid_element(&serde_json::to_vec(&root).unwrap());
    assert_eq!(element, "bufferViews[0]", "{message}");

    // Buffer data shorter than byteLength.
    root["bufferViews"][0]["byteLength"] = json!(48);
    root["buffers"][0]["byteLength"] = json!(4800);
    let (element, message) = invalid_element(&serde_json::to_vec(&root).unwrap());
    assert_eq!(element, "buffers[0]", "{message}");
    assert!(message.contains("4800"), "{message}");
}

#[test]
fn index_out_of_range() {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let indices = bin.indices(&[0, 1, 2, 0, 2, 7]);
    let bytes = bin.gltf(json!({
        "meshes": [{"name": "Cube", "primitives": [{"attributes": {"POSITION": position}, "indices": indices}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }));
    let (element, message) = invalid_element(&bytes);
    assert_eq!(
        element, "meshes[0] \"Cube\" primitives[0] indices[5]",
        "{message}"
    );
    assert!(message.contains('7') && message.contains('4'), "{message}");
}

#[test]
fn nan_position() {
    let mut bin = Bin::default();
    let mut quad = QUAD;
    quad[2][1] = f32::NAN;
    let position = bin.vec3(&quad);
    let bytes = bin.glb(json!({
        "meshes": [{"name": "Cube", "primitives": [{"attributes": {"POSITION": position}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }));
    let (element, message) = invalid_element(&bytes);
    assert_eq!(
        element, "meshes[0] \"Cube\" primitives[0] POSITION[2]",
        "{message}"
    );
    assert!(message.contains("NaN"), "{message}");
}

#[test]
fn bad_normals_and_uvs() {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let short_normals = bin.vec3(&[[0.0, 0.0, 1.0]; 3]);
    let inf_normals = bin.vec3(&[
        [0.0, 0.0, 1.0],
        [0.0, f32::INFINITY, 1.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 1.0],
    ]);
    let nan_uv = bin.vec2(&[[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [f32::NAN, 0.0]]);
    let scene = |attributes: Value| {
        bin.gltf(json!({
            "meshes": [{"name": "M", "primitives": [{"attributes": attributes, "mode": 6}]}],
            "nodes": [{"mesh": 0}],
            "scenes": [{"nodes": [0]}],
        }))
    };
    let (element, message) = invalid_element(&scene(
        json!({"POSITION": position, "NORMAL": short_normals}),
    ));
    assert_eq!(element, "meshes[0] \"M\" primitives[0] NORMAL", "{message}");
    assert!(message.contains('3') && message.contains('4'), "{message}");
    let (element, _) =
        invalid_element(&scene(json!({"POSITION": position, "NORMAL": inf_normals})));
    assert_eq!(element, "meshes[0] \"M\" primitives[0] NORMAL[1]");
    let (element, _) = invalid_element(&scene(json!({"POSITION": position, "TEXCOORD_0": nan_uv})));
    assert_eq!(element, "meshes[0] \"M\" primitives[0] TEXCOORD_0[3]");
    // A VEC2 position.
    let (element, message) = invalid_element(&scene(json!({"POSITION": nan_uv})));
    assert!(
        element.contains("POSITION") && message.contains("must be VEC3, got VEC2"),
        "{message}"
    );
    // Float indices.
    let bytes = bin.gltf(json!({
        "meshes": [{"name": "M", "primitives": [
            {"attributes": {"POSITION": position}, "indices": position}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }));
    let (element, message) = invalid_element(&bytes);
    assert!(
        element.starts_with("meshes[0] \"M\" primitives[0] indices")
            && message.contains("VEC3 FLOAT"),
        "{element}: {message}"
    );
}

#[test]
fn invalid_extras_value() {
    let bytes = quad_scene(json!({
        "materials": [{"name": "glass", "extras": {"foley": {"eta": -1}}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
    }));
    let (element, message) = invalid_element(&bytes);
    assert_eq!(element, "materials[0] \"glass\" extras.foley.eta");
    assert_eq!(
        message,
        "bad.gltf: materials[0] \"glass\" extras.foley.eta: must be > 0, got -1"
    );

    let bytes = quad_scene(json!({
        "scenes": [{"nodes": [0], "extras": {"foley": {"ambient": "grey"}}}],
    }));
    let (element, message) = invalid_element(&bytes);
    assert_eq!(element, "scenes[0] extras.foley.ambient", "{message}");
    assert!(message.contains("\"grey\""), "{message}");

    let bytes = quad_scene(json!({
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"name": "l", "type": "point", "extras": {"foley": {"shadows": "yes"}}}]}},
        "nodes": [{"mesh": 0}, {"extensions": {"KHR_lights_punctual": {"light": 0}}}],
        "scenes": [{"nodes": [0, 1]}],
    }));
    let (element, _) = invalid_element(&bytes);
    assert_eq!(
        element,
        "extensions.KHR_lights_punctual.lights[0] \"l\" extras.foley.shadows"
    );
}

#[test]
fn bad_cameras_lights_and_transforms() {
    let cases = [
        (
            json!({"cameras": [{"type": "perspective", "perspective": {"yfov": 4.0, "znear": 0.1}}],
                   "nodes": [{"mesh": 0, "camera": 0}]}),
            "cameras[0] perspective.yfov",
        ),
        (
            json!({"cameras": [{"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1, "aspectRatio": 0}}],
                   "nodes": [{"mesh": 0, "camera": 0}]}),
            "cameras[0] perspective.aspectRatio",
        ),
        (
            json!({"cameras": [{"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 5, "zfar": 1}}],
                   "nodes": [{"mesh": 0, "camera": 0}]}),
            "cameras[0] orthographic.zfar",
        ),
        (
            json!({"extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": -1}]}},
                   "nodes": [{"mesh": 0, "extensions": {"KHR_lights_punctual": {"light": 0}}}]}),
            "extensions.KHR_lights_punctual.lights[0] intensity",
        ),
        (
            json!({"extensions": {"KHR_lights_punctual": {"lights": [
                      {"type": "spot", "spot": {"innerConeAngle": 0.9, "outerConeAngle": 0.5}}]}},
                   "nodes": [{"mesh": 0, "extensions": {"KHR_lights_punctual": {"light": 0}}}]}),
            "extensions.KHR_lights_punctual.lights[0] spot",
        ),
        (
            json!({"nodes": [{"name": "n", "mesh": 0, "rotation": [0, 0, 0, 0]}]}),
            "nodes[0] \"n\" rotation",
        ),
        (
            json!({"nodes": [{"mesh": 0, "matrix": [0,0,0,0, 0,0,0,0, 0,0,0,0, 0,0,0,1]}]}),
            "nodes[0] matrix",
        ),
    ];
    for (root, expected) in cases {
        let (element, message) = invalid_element(&quad_scene(root));
        assert_eq!(element, expected, "{message}");
    }
}

#[test]
fn structural_errors_are_malformed_not_panics() {
    let cases = [
        // A POSITION accessor that does not exist (gltf-json would index it unchecked).
        json!({"meshes": [{"primitives": [{"attributes": {"POSITION": 99}}]}]}),
        // A node cycle.
        json!({"nodes": [{"mesh": 0, "children": [1]}, {"children": [0]}], "scenes": [{"nodes": [0]}]}),
        // A light index with no lights.
        json!({"nodes": [{"mesh": 0, "extensions": {"KHR_lights_punctual": {"light": 3}}}]}),
        // A camera index out of range, an unknown mode, a required extension.
        json!({"nodes": [{"mesh": 0, "camera": 2}]}),
        json!({"meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 9}]}]}),
        json!({"extensionsRequired": ["KHR_draco_mesh_compression"]}),
        // A camera whose type names a member it does not have (the gltf crate would unwrap it).
        json!({"cameras": [{"type": "orthographic", "perspective": {"yfov": 1, "znear": 0.1}}],
               "nodes": [{"mesh": 0, "camera": 0}]}),
    ];
    for root in cases {
        let (error, message) = load_error(&quad_scene(root.clone()));
        assert!(
            matches!(error, SceneError::Malformed { .. }),
            "{root}: {message}"
        );
    }
}

#[test]
fn sparse_accessors_are_checked_and_applied() {
    let mut bin = Bin::default();
    let position = bin.vec3(&QUAD);
    let sparse_indices = bin.push(
        &[2u8, 0, 0, 0],
        json!({"componentType": 5121, "count": 1, "type": "SCALAR"}),
    );
    let values: Vec<u8> = [0.0f32, 2.0, 0.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let sparse_values = bin.push(
        &values,
        json!({"componentType": 5126, "count": 1, "type": "VEC3"}),
    );
    let index_view = bin.accessors[sparse_indices]["bufferView"].clone();
    let value_view = bin.accessors[sparse_values]["bufferView"].clone();
    bin.accessors[position]["sparse"] = json!({
        "count": 1,
        "indices": {"bufferView": index_view, "componentType": 5121},
        "values": {"bufferView": value_view},
    });
    let scene = |bin: &Bin| {
        bin.gltf(json!({
            "meshes": [{"name": "S", "primitives": [{"attributes": {"POSITION": position}, "mode": 6}]}],
            "nodes": [{"mesh": 0}],
            "scenes": [{"nodes": [0]}],
        }))
    };
    let (mut world, _) = load_bytes(&scene(&bin), "sparse.gltf").unwrap();
    let rows = meshes(&mut world);
    assert_eq!(rows[0].1.positions[2], Vec3::new(0.0, 2.0, 0.0));

    // A sparse index past the accessor's count.
    bin.data[bin.views[index_view.as_u64().unwrap() as usize]["byteOffset"]
        .as_u64()
        .unwrap() as usize] = 9;
    let (element, message) = invalid_element(&scene(&bin));
    assert!(
        element.ends_with("sparse.indices[0]"),
        "{element}: {message}"
    );
}

#[test]
fn cut_and_corrupted_files_never_panic() {
    let text = std::fs::read(cornell_asset()).unwrap();
    for cut in (0..text.len()).step_by(97) {
        let mut world = World::new();
        let result = load_gltf_slice(&mut world, &text[..cut], "cut.gltf", None);
        assert!(result.is_err(), "cut at {cut} loaded");
    }
    let (root, bin) = cornell_split();
    let bytes = glb(&root, &bin);
    for cut in (0..bytes.len()).step_by(13) {
        let mut world = World::new();
        let _ = load_gltf_slice(&mut world, &bytes[..cut], "cut.glb", None);
    }
    // GLB header and chunk lengths that lie.
    let json_length = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let n = bytes.len() as u32;
    for field in [8, 12, 20 + json_length] {
        for value in [
            0,
            1,
            4,
            11,
            12,
            13,
            19,
            20,
            21,
            n - 9,
            n - 1,
            n,
            n + 1,
            u32::MAX,
        ] {
            let mut lying = bytes.clone();
            lying[field..field + 4].copy_from_slice(&value.to_le_bytes());
            let mut world = World::new();
            let _ = load_gltf_slice(&mut world, &lying, "lying.glb", None);
        }
    }
    // Numbers in the JSON changed at random (offsets, counts, indices, factors).
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let digits: Vec<usize> = (0..text.len())
        .filter(|&i| text[i].is_ascii_digit())
        .collect();
    for _ in 0..400 {
        let mut mutated = text.clone();
        for _ in 0..3 {
            let at = digits[(next() % digits.len() as u64) as usize];
            mutated[at] = b"0123456789"[(next() % 10) as usize];
        }
        let mut world = World::new();
        let _ = load_gltf_slice(&mut world, &mutated, "mutated.gltf", None);
    }
    // Corrupt the binary chunk: NaNs and huge indices must be errors or loads, never panics.
    let bin_start = bytes.len() - bin.len().next_multiple_of(4);
    for (k, at) in (bin_start..bytes.len()).step_by(7).enumerate() {
        let mut corrupt = bytes.clone();
        corrupt[at] = [0xff, 0x7f, 0x00, 0x80][k % 4];
        let mut world = World::new();
        let _ = load_gltf_slice(&mut world, &corrupt, "corrupt.glb", None);
    }
}
