//! glTF 2.0 import: `.gltf` (embedded `data:` or external buffers) and `.glb` into the world
//! (DESIGN 3 and 6).
//!
//! One entity per node of the default scene with `Transform`, `Name` and `ChildOf`; one child
//! entity per triangle primitive with `Mesh` (shared through `Arc` by every node instancing the
//! same glTF primitive), `Material` and, when it emits, `AreaLight`. Cameras and
//! `KHR_lights_punctual` lights sit on their node's entity. The chapter's parameters come from
//! `extras.foley` ([`super::extras`]).
//!
//! Bad input is an error naming the file and the element, never a panic: the whole file is read
//! and checked before the first entity is spawned, so a failed load leaves the world untouched.
//! Buffers, views and accessors are bounds-checked here rather than trusting the `gltf` crate's
//! readers.

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;

use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use glam::{Mat4, Quat, Vec2, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::json;
use gltf::mesh::Mode;

use super::LoadedScene;
use super::detail_check::{DetailNode, resolve_detail_of};
use super::extras::{self, BumpExtras, MaterialExtras};
use super::file_access::FileAccess;
use super::normals::{self, DEFAULT_CREASE_ANGLE};
use super::tangents;
use super::texture_decode::{MAX_IMAGE_BYTES, decode_texture};
use crate::bezier::BezierSurface;
use crate::displacement::Displacement;
use crate::error::SceneError;
use crate::scene::{
    Ambient, AreaLight, Attenuation, Camera, DepthCue, DetailOf, DirectionalLight, Flaps, Material,
    Mesh, MeshData, Overflow, PointLight, Projection, Transform, TransparencyMode, WarnLight,
};
use crate::texture::{
    BumpMap, NormalMap, Sampler, SurfaceTextures, TexelEncoding, Texture, TextureMap, UvTransform,
    Wrap,
};

/// Render-target width given to an imported camera, pixels; the height follows its aspect.
pub const CAMERA_WIDTH: u32 = 512;

/// Warn samples per emissive primitive ([`AreaLight::samples`]).
pub const AREA_LIGHT_SAMPLES: u32 = 16;

/// Largest render-target side an imported camera may ask for (through its aspect ratio).
const MAX_CAMERA_SIDE: u32 = 16384;

/// Largest element count of an accessor with no buffer view (all zeros plus sparse values):
/// its size is not bounded by any buffer, so it is bounded here.
const MAX_VIEWLESS_COUNT: usize = 1 << 24;

/// `extensionsRequired` entries the `gltf` crate does not know but this importer can honour:
/// quantized attributes are decoded like any normalised integers, texture transforms are read
/// from the texture references, and volumes give the refractive mode.
const TOLERATED_REQUIRED_EXTENSIONS: &[&str] = &[
    "KHR_mesh_quantization",
    "KHR_texture_transform",
    "KHR_materials_volume",
];

/// Loads a `.gltf`/`.glb` file into `world`. External buffers resolve relative to the file's
/// folder. Inserts `Ambient` and `Overflow` (and `DepthCue` when the scene asks for it, removing
/// any older one otherwise). The scene name is the file stem.
pub fn load_gltf_file(world: &mut World, path: &Path) -> Result<LoadedScene, SceneError> {
    load_gltf_file_with(world, path, false)
}

/// [`load_gltf_file`], with `allow_outside_paths` deciding whether the file's URIs may name
/// files outside its folder ([`FileAccess::allow_outside`]).
pub fn load_gltf_file_with(
    world: &mut World,
    path: &Path,
    allow_outside_paths: bool,
) -> Result<LoadedScene, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_owned(),
        source,
    })?;
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let access = FileAccess::confined_to(folder).allow_outside(allow_outside_paths);
    import(world, &bytes, path, &access)
}

/// Loads glTF bytes (JSON or GLB) into `world`; `name` names the source in errors and gives the
/// scene name (its stem), `base_dir` resolves external URIs (without it, only embedded `data:`
/// buffers and the GLB `BIN` chunk can be read).
pub fn load_gltf_slice(
    world: &mut World,
    bytes: &[u8],
    name: &str,
    base_dir: Option<&Path>,
) -> Result<LoadedScene, SceneError> {
    let access = base_dir.map_or_else(FileAccess::embedded_only, FileAccess::confined_to);
    import(world, bytes, Path::new(name), &access)
}

fn import(
    world: &mut World,
    bytes: &[u8],
    source: &Path,
    access: &FileAccess,
) -> Result<LoadedScene, SceneError> {
    let name = source
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| source.display().to_string());
    let (document, bin) = parse_document(bytes, source)?;
    let buffers = load_buffers(&document, bin, source, access)?;
    let mut importer = Importer {
        source,
        document: &document,
        buffers,
        warnings: Warnings::default(),
        meshes: HashMap::new(),
        materials: HashMap::new(),
        displacements: HashMap::new(),
        lights: HashMap::new(),
        access,
        textures: HashMap::new(),
    };
    let plan = importer.plan()?;
    plan.spawn(world);
    Ok(LoadedScene {
        name,
        warnings: importer.warnings.list,
    })
}

// ---------------------------------------------------------------------------------------------
// Container and JSON

fn malformed(source: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Malformed {
        path: source.to_owned(),
        message: message.into(),
    }
}

fn invalid(source: &Path, element: impl Into<String>, message: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        path: source.to_owned(),
        element: element.into(),
        message: message.into(),
    }
}

/// `kind[index] "name"`, or `kind[index]` for an unnamed element.
fn named(kind: &str, index: usize, name: Option<&str>) -> String {
    match name {
        Some(name) => format!("{kind}[{index}] {name:?}"),
        None => format!("{kind}[{index}]"),
    }
}

/// Splits a GLB container into its JSON and optional BIN chunks, checking every length.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    fn word(bytes: &[u8], at: usize) -> Option<u32> {
        let b = bytes.get(at..at.checked_add(4)?)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    let (Some(version), Some(length)) = (word(bytes, 4), word(bytes, 8)) else {
        return Err(format!("GLB header truncated ({} bytes)", bytes.len()));
    };
    if version != 2 {
        return Err(format!("GLB version {version} is not supported (only 2)"));
    }
    let length = length as usize;
    if length > bytes.len() {
        return Err(format!(
            "GLB truncated: header says {length} bytes, file has {}",
            bytes.len()
        ));
    }
    let bytes = &bytes[..length];
    let mut json = None;
    let mut bin = None;
    let mut at = 12;
    while at < length {
        let (Some(chunk_length), Some(kind)) = (word(bytes, at), word(bytes, at + 4)) else {
            return Err(format!("GLB chunk header at byte {at} truncated"));
        };
        let start = at + 8;
        let end = start
            .checked_add(chunk_length as usize)
            .filter(|&end| end <= length)
            .ok_or_else(|| {
                format!(
                    "GLB chunk at byte {at} says {chunk_length} bytes, only {} remain",
                    length.saturating_sub(start)
                )
            })?;
        let data = &bytes[start..end];
        match &kind.to_le_bytes() {
            b"JSON" if json.is_none() && at == 12 => json = Some(data),
            b"BIN\0" if json.is_some() && bin.is_none() => bin = Some(data),
            b"JSON" | b"BIN\0" => return Err(format!("GLB chunk at byte {at} is out of order")),
            // Unknown chunks are skipped (glTF 2.0, 4.4.3).
            _ => {}
        }
        at = end;
    }
    let json = json.ok_or("GLB has no JSON chunk")?;
    Ok((json, bin))
}

/// Whether `bytes` can start a JSON text: a `{` after optional whitespace and a UTF-8 BOM (a
/// binary file is then reported as "not glTF", not as a JSON syntax error).
fn looks_like_json(bytes: &[u8]) -> bool {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    bytes
        .iter()
        .find(|b| !b.is_ascii_whitespace())
        .is_none_or(|&b| b == b'{')
}

/// Parses and validates the JSON (or GLB), tolerating the quirks a lenient loader accepts.
fn parse_document<'b>(
    bytes: &'b [u8],
    source: &Path,
) -> Result<(gltf::Document, Option<&'b [u8]>), SceneError> {
    let named_glb = source
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        split_glb(bytes).map_err(|m| malformed(source, m))?
    } else if named_glb || !looks_like_json(bytes) {
        let magic: Vec<String> = bytes.iter().take(4).map(|b| format!("{b:02x}")).collect();
        return Err(malformed(
            source,
            format!(
                "neither a GLB (its first bytes are [{}], a GLB starts with \"glTF\") nor glTF \
                 JSON",
                magic.join(" ")
            ),
        ));
    } else {
        (bytes, None)
    };
    let mut root: json::Root = json::deserialize::from_slice(json_bytes)
        .map_err(|e| malformed(source, format!("JSON: {e}")))?;

    // `byteStride: 0` (old exporters) means tightly packed, as no stride does.
    for view in &mut root.buffer_views {
        if view.byte_stride.is_some_and(|s| s.0 == 0) {
            view.byte_stride = None;
        }
    }
    // gltf-json's validation indexes the POSITION accessor without checking it exists.
    let positions = json::validation::Checked::Valid(json::mesh::Semantic::Positions);
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            if let Some(index) = primitive.attributes.get(&positions)
                && index.value() >= root.accessors.len()
            {
                return Err(malformed(
                    source,
                    format!(
                        "meshes[{m}].primitives[{p}].attributes[\"POSITION\"]: accessor {} does \
                         not exist ({} accessors)",
                        index.value(),
                        root.accessors.len()
                    ),
                ));
            }
        }
    }

    // The gltf crate unwraps the projection named by a camera's `type`.
    for (c, camera) in root.cameras.iter().enumerate() {
        let present = match camera.type_ {
            json::validation::Checked::Valid(json::camera::Type::Perspective) => {
                camera.perspective.is_some()
            }
            json::validation::Checked::Valid(json::camera::Type::Orthographic) => {
                camera.orthographic.is_some()
            }
            json::validation::Checked::Invalid => true, // reported by validation
        };
        if !present {
            return Err(malformed(
                source,
                format!(
                    "cameras[{c}]: has no member for its type {:?}",
                    camera.type_
                ),
            ));
        }
    }

    let mut errors = Vec::new();
    {
        use json::validation::Validate;
        root.validate(&root, json::Path::new, &mut |path, error| {
            errors.push((path().0, error));
        });
    }
    errors.retain(|(path, error)| !tolerated(path, *error));
    if !errors.is_empty() {
        let listed: Vec<String> = errors
            .iter()
            .take(8)
            .map(|(path, error)| format!("{path}: {error}"))
            .collect();
        let more = if errors.len() > 8 {
            format!(" (and {} more)", errors.len() - 8)
        } else {
            String::new()
        };
        return Err(malformed(source, format!("{}{more}", listed.join("; "))));
    }
    Ok((gltf::Document::from_json_without_validation(root), bin))
}

/// Validation findings that do not stop this importer.
fn tolerated(path: &str, error: json::validation::Error) -> bool {
    // POSITION min/max are required by the spec but never read here.
    if path.ends_with("[\"POSITION\"].min") || path.ends_with("[\"POSITION\"].max") {
        return true;
    }
    error == json::validation::Error::Unsupported
        && path.starts_with("extensionsRequired")
        && TOLERATED_REQUIRED_EXTENSIONS
            .iter()
            .any(|ext| path.ends_with(&format!("\"{ext}\"")))
}

// ---------------------------------------------------------------------------------------------
// Buffers

/// Reads every buffer and checks every buffer view lies inside its buffer.
fn load_buffers(
    document: &gltf::Document,
    bin: Option<&[u8]>,
    source: &Path,
    access: &FileAccess,
) -> Result<Vec<Vec<u8>>, SceneError> {
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        let element = named("buffers", buffer.index(), buffer.name());
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => match (buffer.index(), bin) {
                (0, Some(bin)) => bin.to_vec(),
                _ => {
                    return Err(malformed(
                        source,
                        format!("{element}: has no uri and there is no GLB BIN chunk for it"),
                    ));
                }
            },
            gltf::buffer::Source::Uri(uri) => {
                // At most byteLength bytes: a longer file is not read past what is used.
                access.read(uri, buffer.length() as u64, &element, source)?
            }
        };
        if data.len() < buffer.length() {
            return Err(invalid(
                source,
                element,
                format!(
                    "holds {} bytes, byteLength says {}",
                    data.len(),
                    buffer.length()
                ),
            ));
        }
        buffers.push(data);
    }
    for view in document.views() {
        let buffer = view.buffer();
        let end = view.offset().checked_add(view.length());
        if end.is_none_or(|end| end > buffer.length()) {
            return Err(invalid(
                source,
                named("bufferViews", view.index(), view.name()),
                format!(
                    "bytes {}..{} lie outside buffers[{}] ({} bytes)",
                    view.offset(),
                    end.map_or_else(|| "overflow".to_owned(), |e| e.to_string()),
                    buffer.index(),
                    buffer.length()
                ),
            ));
        }
    }
    Ok(buffers)
}

// ---------------------------------------------------------------------------------------------
// The plan: everything read and validated before the world is touched

/// What a node entity gets.
struct NodePlan {
    parent: Option<usize>,
    transform: Transform,
    name: String,
    camera: Option<Camera>,
    light: Option<LightPlan>,
    primitives: Vec<(Arc<MeshData>, Material, Option<Displacement>)>,
    /// glTF's own name (`None` when unnamed), which `detail_of` refers to.
    gltf_name: Option<String>,
    /// `nodes[i] "name"`, for messages.
    element: String,
    /// `extras.foley.detail_of`, as written.
    detail_of: Option<String>,
    /// The planned node it names, once resolved.
    detail_base: Option<usize>,
    bezier: Option<(BezierSurface, Material, Option<Displacement>)>,
}

#[derive(Clone, Copy)]
enum LightPlan {
    Point(PointLight),
    Directional(DirectionalLight),
    Warn(WarnLight),
}

struct ScenePlan {
    nodes: Vec<NodePlan>,
    ambient: Ambient,
    depth_cue: Option<DepthCue>,
    overflow: Overflow,
}

impl ScenePlan {
    fn spawn(self, world: &mut World) {
        let mut entities: Vec<Entity> = Vec::with_capacity(self.nodes.len());
        let details: Vec<(usize, usize)> = self
            .nodes
            .iter()
            .enumerate()
            .filter_map(|(i, n)| n.detail_base.map(|b| (i, b)))
            .collect();
        for node in self.nodes {
            let mut entity = world.spawn((node.transform, Name::new(node.name)));
            if let Some(parent) = node.parent {
                entity.insert(ChildOf(entities[parent]));
            }
            if let Some(camera) = node.camera {
                entity.insert(camera);
            }
            match node.light {
                Some(LightPlan::Point(light)) => {
                    entity.insert(light);
                }
                Some(LightPlan::Directional(light)) => {
                    entity.insert(light);
                }
                Some(LightPlan::Warn(light)) => {
                    entity.insert(light);
                }
                None => {}
            }
            let id = entity.id();
            entities.push(id);
            if let Some((surface, material, displacement)) = node.bezier {
                let mut child =
                    world.spawn((Transform::IDENTITY, ChildOf(id), material, surface.bundle()));
                if let Some(displacement) = displacement {
                    child.insert(displacement);
                }
            }
            for (mesh, material, displacement) in node.primitives {
                let emissive = material.is_emissive();
                let mut child =
                    world.spawn((Transform::IDENTITY, ChildOf(id), Mesh(mesh), material));
                if let Some(displacement) = displacement {
                    child.insert(displacement);
                }
                if emissive {
                    child.insert(AreaLight {
                        samples: AREA_LIGHT_SAMPLES,
                        shadows: true,
                    });
                }
            }
        }
        // After every node is spawned: a detail may come before its base.
        for (detail, base) in details {
            world
                .entity_mut(entities[detail])
                .insert(DetailOf(entities[base]));
        }
        world.insert_resource(self.ambient);
        world.insert_resource(self.overflow);
        match self.depth_cue {
            Some(cue) => world.insert_resource(cue),
            None => {
                world.remove_resource::<DepthCue>();
            }
        }
    }
}

/// Resolves every node's `extras.foley.detail_of` into `detail_base` ([`detail_check`]).
fn resolve_details(source: &Path, nodes: &mut [NodePlan]) -> Result<(), SceneError> {
    if nodes.iter().all(|n| n.detail_of.is_none()) {
        return Ok(());
    }
    // Parents are planned before their children.
    let mut world_from_local = Vec::with_capacity(nodes.len());
    for n in nodes.iter() {
        let local = n.transform.to_affine();
        let m = n
            .parent
            .map_or(local, |p: usize| world_from_local[p] * local);
        world_from_local.push(m);
    }
    let views: Vec<DetailNode<'_>> = nodes
        .iter()
        .zip(&world_from_local)
        .map(|(n, m)| DetailNode {
            element: &n.element,
            name: n.gltf_name.as_deref(),
            detail_of: n.detail_of.as_deref(),
            world_from_local: *m,
            meshes: n.primitives.iter().map(|(mesh, _, _)| &**mesh).collect(),
        })
        .collect();
    let bases = resolve_detail_of(source, &views)?;
    for (n, b) in nodes.iter_mut().zip(bases) {
        n.detail_base = b;
    }
    Ok(())
}

/// Warnings, one per kind of unsupported feature.
#[derive(Default)]
struct Warnings {
    kinds: HashSet<String>,
    list: Vec<String>,
}

impl Warnings {
    fn once(&mut self, kind: &str, message: impl FnOnce() -> String) {
        if self.kinds.insert(kind.to_owned()) {
            let message = message();
            if !self.list.contains(&message) {
                self.list.push(message);
            }
        }
    }

    /// One warning per extension name found in `extensions` (those the importer does not read).
    fn extensions(
        &mut self,
        extensions: Option<&serde_json::Map<String, serde_json::Value>>,
        element: &str,
    ) {
        for name in extensions.into_iter().flat_map(|e| e.keys()) {
            self.once(&format!("extension {name}"), || {
                format!("extension {name} is not supported: ignored (first in {element})")
            });
        }
    }
}

struct Importer<'d> {
    source: &'d Path,
    document: &'d gltf::Document,
    buffers: Vec<Vec<u8>>,
    warnings: Warnings,
    /// Built primitives by (mesh, primitive) index; `None` for skipped ones.
    meshes: HashMap<(usize, usize), Option<Arc<MeshData>>>,
    /// Built materials by index (`None` is glTF's default material).
    materials: HashMap<Option<usize>, Material>,
    /// Displacement maps by material index (`extras.foley.displacement`), filled with them.
    displacements: HashMap<Option<usize>, Displacement>,
    lights: HashMap<usize, LightPlan>,
    /// Reads image files next to the scene (the buffers' confinement).
    access: &'d FileAccess,
    /// Decoded textures by (image index, encoding), shared by every material using them.
    textures: HashMap<(usize, TexelEncoding), Arc<Texture>>,
}

impl<'d> Importer<'d> {
    fn invalid(&self, element: impl Into<String>, message: impl Into<String>) -> SceneError {
        invalid(self.source, element, message)
    }

    /// A node on the cycle above node `start`, which no root reaches: following any parent
    /// upward from there never ends at a root, so it repeats a node, and that node is on a cycle.
    fn cycle_above(&self, start: usize) -> usize {
        let mut parent = vec![None; self.document.nodes().len()];
        for node in self.document.nodes() {
            for child in node.children() {
                parent[child.index()].get_or_insert(node.index());
            }
        }
        let mut seen = vec![false; parent.len()];
        let mut at = start;
        while !std::mem::replace(&mut seen[at], true) {
            match parent[at] {
                Some(p) => at = p,
                None => break, // a root: not reached when called as documented
            }
        }
        at
    }

    fn plan(&mut self) -> Result<ScenePlan, SceneError> {
        let document = self.document;
        let scene = document
            .default_scene()
            .or_else(|| document.scenes().next());
        let scene_count = document.scenes().len();
        if scene_count > 1 {
            let chosen = scene.as_ref().map_or(0, |s| s.index());
            self.warnings.once("scenes", || {
                format!("the file has {scene_count} scenes: only scenes[{chosen}] is loaded")
            });
        }
        if document.animations().len() > 0 {
            self.warnings.once("animations", || {
                "animations are not supported: ignored".to_owned()
            });
        }

        // Roots: the scene's nodes, or (no scene at all) every node that is nobody's child.
        let roots: Vec<gltf::Node<'d>> = match &scene {
            Some(scene) => scene.nodes().collect(),
            None => {
                let children: HashSet<usize> = document
                    .nodes()
                    .flat_map(|n| n.children().map(|c| c.index()).collect::<Vec<_>>())
                    .collect();
                document
                    .nodes()
                    .filter(|n| !children.contains(&n.index()))
                    .collect()
            }
        };

        // Depth-first, parents before children, in document order.
        let mut nodes = Vec::new();
        let mut visited = vec![false; document.nodes().len()];
        let mut stack: Vec<(gltf::Node<'d>, Option<usize>)> =
            roots.into_iter().rev().map(|n| (n, None)).collect();
        while let Some((node, parent)) = stack.pop() {
            if std::mem::replace(&mut visited[node.index()], true) {
                return Err(malformed(
                    self.source,
                    format!(
                        "{} is reached twice in the node hierarchy (a cycle, or two parents)",
                        named("nodes", node.index(), node.name())
                    ),
                ));
            }
            let plan = self.node(&node, parent)?;
            let index = nodes.len();
            nodes.push(plan);
            let children: Vec<_> = node.children().collect();
            stack.extend(children.into_iter().rev().map(|c| (c, Some(index))));
        }
        if scene.is_none() {
            // Every node is somebody's child or a root, so a node no root reaches hangs below a
            // cycle (a node listing itself, or a ring): say so instead of dropping it.
            if let Some(start) = visited.iter().position(|v| !v) {
                let cycle = self.cycle_above(start);
                return Err(malformed(
                    self.source,
                    format!(
                        "{} is in a cycle of the node hierarchy (the file has no scene, so the \
                         roots are the nodes that are nobody's child, and no root reaches it)",
                        named(
                            "nodes",
                            cycle,
                            document.nodes().nth(cycle).and_then(|n| n.name())
                        )
                    ),
                ));
            }
        }

        resolve_details(self.source, &mut nodes)?;
        let (ambient, depth_cue, overflow) = match &scene {
            Some(scene) => {
                let element = named("scenes", scene.index(), scene.name());
                let parsed = extras::parse_scene_extras(
                    raw(scene.extras()),
                    self.source,
                    &element,
                    &mut self.warnings.list,
                )?;
                (
                    Ambient(parsed.ambient.unwrap_or(Vec3::ZERO)),
                    parsed.depth_cue,
                    Overflow {
                        mode: parsed.overflow.unwrap_or_default(),
                        exposure: parsed.exposure.unwrap_or(0.0),
                    },
                )
            }
            None => (Ambient::default(), None, Overflow::default()),
        };
        Ok(ScenePlan {
            nodes,
            ambient,
            depth_cue,
            overflow,
        })
    }

    fn node(
        &mut self,
        node: &gltf::Node<'d>,
        parent: Option<usize>,
    ) -> Result<NodePlan, SceneError> {
        let element = named("nodes", node.index(), node.name());
        let transform = self.transform(node, &element)?;
        if node.skin().is_some() {
            self.warnings.once("skins", || {
                format!("skins are not supported: meshes are drawn in their bind pose (first in {element})")
            });
        }
        self.warnings.extensions(node.extensions(), &element);
        let camera = match node.camera() {
            Some(camera) => Some(self.camera(&camera)?),
            None => None,
        };
        let light = match node.light() {
            Some(light) => Some(self.light(&light)?),
            None => None,
        };
        let foley = extras::parse_node_extras(
            raw(node.extras()),
            self.source,
            &element,
            &mut self.warnings.list,
        )?;
        let mut primitives = Vec::new();
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                if let Some(data) = self.primitive(&mesh, &primitive)? {
                    let material = self.material(&primitive.material())?;
                    let displacement = self.displacement_of(&primitive, &data)?;
                    primitives.push((data, material, displacement));
                }
            }
        }
        let bezier = match foley.bezier {
            None => None,
            Some((surface, None)) => Some((surface, Material::default(), None)),
            Some((surface, Some(index))) => {
                let Some(material) = self.document.materials().nth(index) else {
                    return Err(self.invalid(
                        format!("{element} extras.foley.bezier.material"),
                        format!(
                            "index {index} is out of range ({} materials)",
                            self.document.materials().len()
                        ),
                    ));
                };
                let built = self.material(&material)?;
                let displacement = self.displacements.get(&Some(index)).cloned();
                if displacement.as_ref().is_some_and(|d| d.map.tex_coord != 0) {
                    return Err(self.invalid(
                        format!(
                            "{} extras.foley.displacement.texCoord",
                            named("materials", index, material.name())
                        ),
                        "a Bezier surface has only TEXCOORD_0 (its patches' u, v)".to_owned(),
                    ));
                }
                Some((surface, built, displacement))
            }
        };
        Ok(NodePlan {
            parent,
            transform,
            bezier,
            name: node
                .name()
                .map_or_else(|| format!("nodes[{}]", node.index()), str::to_owned),
            camera,
            light,
            primitives,
            gltf_name: node.name().map(str::to_owned),
            element,
            detail_of: foley.detail_of,
            detail_base: None,
        })
    }

    fn transform(&mut self, node: &gltf::Node<'d>, element: &str) -> Result<Transform, SceneError> {
        match node.transform() {
            gltf::scene::Transform::Matrix { matrix } => {
                let m = Mat4::from_cols_array_2d(&matrix);
                if !m.is_finite() {
                    return Err(self.invalid(
                        format!("{element} matrix"),
                        format!("not finite: {matrix:?}"),
                    ));
                }
                let det = m.determinant();
                if det == 0.0 || !det.is_finite() {
                    return Err(self.invalid(
                        format!("{element} matrix"),
                        format!("singular (determinant {det}): not a TRS transform"),
                    ));
                }
                let transform = Transform::from_matrix(m);
                if !(transform.translation.is_finite()
                    && transform.rotation.is_finite()
                    && transform.scale.is_finite())
                {
                    return Err(self.invalid(
                        format!("{element} matrix"),
                        "cannot be decomposed into translation, rotation and scale",
                    ));
                }
                let back = Mat4::from_scale_rotation_translation(
                    transform.scale,
                    transform.rotation,
                    transform.translation,
                );
                let tolerance = 1e-4
                    * m.abs()
                        .to_cols_array()
                        .iter()
                        .fold(1.0f32, |a, &b| a.max(b));
                if !back.abs_diff_eq(m, tolerance) {
                    self.warnings.once("sheared matrix", || {
                        format!(
                            "node matrices with shear or projection are not supported: replaced by \
                             their nearest translation-rotation-scale (first in {element})"
                        )
                    });
                }
                Ok(transform)
            }
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => {
                let translation = Vec3::from_array(translation);
                let scale = Vec3::from_array(scale);
                let rotation = Quat::from_array(rotation);
                if !translation.is_finite() {
                    return Err(self.invalid(
                        format!("{element} translation"),
                        format!("not finite: {translation}"),
                    ));
                }
                if !scale.is_finite() {
                    return Err(
                        self.invalid(format!("{element} scale"), format!("not finite: {scale}"))
                    );
                }
                let length = rotation.length();
                if !length.is_finite() || length < 1e-6 {
                    return Err(self.invalid(
                        format!("{element} rotation"),
                        format!("not a rotation quaternion: {rotation}"),
                    ));
                }
                Ok(Transform {
                    translation,
                    rotation: rotation / length,
                    scale,
                })
            }
        }
    }

    fn camera(&mut self, camera: &gltf::Camera<'d>) -> Result<Camera, SceneError> {
        let element = named("cameras", camera.index(), camera.name());
        let check = |ok: bool, key: &str, message: String| -> Result<(), SceneError> {
            if ok {
                Ok(())
            } else {
                Err(invalid(self.source, format!("{element} {key}"), message))
            }
        };
        let (projection, width, height) = match camera.projection() {
            gltf::camera::Projection::Perspective(p) => {
                let (yfov, znear, zfar) = (p.yfov(), p.znear(), p.zfar());
                check(
                    yfov > 0.0 && yfov < std::f32::consts::PI,
                    "perspective.yfov",
                    format!("must be in (0, pi) radians, got {yfov}"),
                )?;
                check(
                    znear > 0.0 && znear.is_finite(),
                    "perspective.znear",
                    format!("must be > 0, got {znear}"),
                )?;
                if let Some(zfar) = zfar {
                    check(
                        zfar > znear && zfar.is_finite(),
                        "perspective.zfar",
                        format!("must be > znear = {znear}, got {zfar}"),
                    )?;
                }
                let height = match p.aspect_ratio() {
                    None => Some(CAMERA_WIDTH),
                    Some(aspect) => {
                        check(
                            aspect > 0.0 && aspect.is_finite(),
                            "perspective.aspectRatio",
                            format!("must be > 0, got {aspect}"),
                        )?;
                        side(CAMERA_WIDTH as f32 / aspect)
                    }
                };
                let height = height.ok_or_else(|| {
                    self.invalid(
                        format!("{element} perspective.aspectRatio"),
                        format!(
                            "{} gives an image {CAMERA_WIDTH} pixels wide and more than \
                             {MAX_CAMERA_SIDE} high",
                            p.aspect_ratio().unwrap_or(1.0)
                        ),
                    )
                })?;
                (
                    Projection::Perspective { yfov, znear, zfar },
                    CAMERA_WIDTH,
                    height,
                )
            }
            gltf::camera::Projection::Orthographic(o) => {
                let (xmag, ymag, znear, zfar) = (o.xmag(), o.ymag(), o.znear(), o.zfar());
                check(
                    xmag > 0.0 && xmag.is_finite(),
                    "orthographic.xmag",
                    format!("must be > 0, got {xmag}"),
                )?;
                check(
                    ymag > 0.0 && ymag.is_finite(),
                    "orthographic.ymag",
                    format!("must be > 0, got {ymag}"),
                )?;
                check(
                    znear >= 0.0 && znear.is_finite(),
                    "orthographic.znear",
                    format!("must be >= 0, got {znear}"),
                )?;
                check(
                    zfar > znear && zfar.is_finite(),
                    "orthographic.zfar",
                    format!("must be > znear = {znear}, got {zfar}"),
                )?;
                // The image keeps the view volume's aspect xmag / ymag.
                let height = side(CAMERA_WIDTH as f32 * ymag / xmag).ok_or_else(|| {
                    self.invalid(
                        format!("{element} orthographic.ymag"),
                        format!("xmag {xmag} / ymag {ymag} gives an absurd image size"),
                    )
                })?;
                (
                    Projection::Orthographic {
                        xmag,
                        ymag,
                        znear,
                        zfar,
                    },
                    CAMERA_WIDTH,
                    height,
                )
            }
        };
        Ok(Camera {
            projection,
            width,
            height,
            order: i32::try_from(camera.index()).unwrap_or(i32::MAX),
        })
    }

    fn light(
        &mut self,
        light: &gltf::khr_lights_punctual::Light<'d>,
    ) -> Result<LightPlan, SceneError> {
        if let Some(plan) = self.lights.get(&light.index()) {
            return Ok(*plan);
        }
        let element = named(
            "extensions.KHR_lights_punctual.lights",
            light.index(),
            light.name(),
        );
        let color = Vec3::from_array(light.color());
        if !(color.is_finite() && color.min_element() >= 0.0) {
            return Err(self.invalid(
                format!("{element} color"),
                format!("must be finite and >= 0, got {color}"),
            ));
        }
        let strength = light.intensity();
        if !(strength.is_finite() && strength >= 0.0) {
            return Err(self.invalid(
                format!("{element} intensity"),
                format!("must be finite and >= 0, got {strength}"),
            ));
        }
        if light.range().is_some() {
            self.warnings.once("light range", || {
                format!(
                    "light range is not supported: ignored, lights fall off as 1/d^2 or by \
                     extras.foley.attenuation (first in {element})"
                )
            });
        }
        let foley = extras::parse_light_extras(
            raw(light.extras()),
            self.source,
            &element,
            &mut self.warnings.list,
        )?;
        let intensity = color * strength;
        let attenuation = foley.attenuation.unwrap_or(Attenuation::InverseSquare);
        let shadows = foley.shadows.unwrap_or(true);
        let warn_light = |p, cone, smooth_cone, flaps| {
            LightPlan::Warn(WarnLight {
                intensity,
                p,
                cone,
                smooth_cone,
                flaps,
                attenuation,
                shadows,
                one_sided: false,
            })
        };
        let plan = match (light.kind(), foley.warn) {
            (gltf::khr_lights_punctual::Kind::Directional, warn) => {
                if warn.is_some() {
                    self.warnings
                        .once(&format!("warn on directional {element}"), || {
                            format!("{element} extras.foley.warn: ignored on a directional light")
                        });
                }
                LightPlan::Directional(DirectionalLight {
                    irradiance: intensity,
                    shadows,
                })
            }
            (gltf::khr_lights_punctual::Kind::Point, None) => LightPlan::Point(PointLight {
                intensity,
                attenuation,
                shadows,
            }),
            (
                gltf::khr_lights_punctual::Kind::Spot {
                    inner_cone_angle,
                    outer_cone_angle,
                },
                None,
            ) => {
                let (inner, outer) = (inner_cone_angle, outer_cone_angle);
                if !(inner >= 0.0 && inner <= outer && outer <= std::f32::consts::FRAC_PI_2) {
                    return Err(self.invalid(
                        format!("{element} spot"),
                        format!(
                            "cone angles must satisfy 0 <= innerConeAngle <= outerConeAngle <= \
                             pi/2, got {inner} and {outer}"
                        ),
                    ));
                }
                warn_light(0.0, None, Some((inner, outer)), Flaps::default())
            }
            // Warn's controls replace glTF's cone (and make a point light a Warn light); a
            // spot without `cone_deg` keeps its outer cone as Warn's cone.
            (kind, Some(warn)) => {
                let spot_cone = match kind {
                    gltf::khr_lights_punctual::Kind::Spot {
                        outer_cone_angle, ..
                    } => Some(outer_cone_angle),
                    _ => None,
                };
                warn_light(
                    warn.p.unwrap_or(0.0),
                    warn.cone_deg.map(f32::to_radians).or(spot_cone),
                    None,
                    warn.flaps,
                )
            }
        };
        self.lights.insert(light.index(), plan);
        Ok(plan)
    }

    fn material(&mut self, material: &gltf::Material<'d>) -> Result<Material, SceneError> {
        if let Some(m) = self.materials.get(&material.index()) {
            return Ok(m.clone());
        }
        let element = match material.index() {
            Some(i) => named("materials", i, material.name()),
            None => "the default material".to_owned(),
        };
        let pbr = material.pbr_metallic_roughness();
        let color = |this: &Self, value: Vec3, key: &str| -> Result<Vec3, SceneError> {
            if value.is_finite() && value.min_element() >= 0.0 {
                Ok(value)
            } else {
                Err(this.invalid(
                    format!("{element} {key}"),
                    format!("must be finite and >= 0, got {value}"),
                ))
            }
        };
        let base_color = color(
            self,
            Vec3::from_slice(&pbr.base_color_factor()),
            "pbrMetallicRoughness.baseColorFactor",
        )?;
        let emissive = color(
            self,
            Vec3::from_array(material.emissive_factor()),
            "emissiveFactor",
        )?;
        let strength = material.emissive_strength().unwrap_or(1.0);
        if !(strength.is_finite() && strength >= 0.0) {
            return Err(self.invalid(
                format!("{element} extensions.KHR_materials_emissive_strength.emissiveStrength"),
                format!("must be finite and >= 0, got {strength}"),
            ));
        }
        let transmission = material.transmission();
        let kt_gltf = transmission
            .as_ref()
            .map_or(0.0, |t| t.transmission_factor());
        if !(0.0..=1.0).contains(&kt_gltf) {
            return Err(self.invalid(
                format!("{element} extensions.KHR_materials_transmission.transmissionFactor"),
                format!("must be in [0, 1], got {kt_gltf}"),
            ));
        }
        let ior = material.ior();
        if let Some(ior) = ior
            && !(ior.is_finite() && ior > 0.0)
        {
            return Err(self.invalid(
                format!("{element} extensions.KHR_materials_ior.ior"),
                format!("must be > 0, got {ior}"),
            ));
        }
        let volume = material.volume();
        let thick = volume.as_ref().is_some_and(|v| v.thickness_factor() > 0.0);

        // Texture maps the chapter's model uses; the others are named once in a warning.
        let mut textures = SurfaceTextures::default();
        if let Some(info) = pbr.base_color_texture() {
            textures.base_color = Some(self.texture_map(
                &info.texture(),
                info.tex_coord(),
                info.extensions(),
                &format!("{element} pbrMetallicRoughness.baseColorTexture"),
                TexelEncoding::Srgb,
            )?);
        }
        if let Some(info) = material.emissive_texture() {
            textures.emissive = Some(self.texture_map(
                &info.texture(),
                info.tex_coord(),
                info.extensions(),
                &format!("{element} emissiveTexture"),
                TexelEncoding::Srgb,
            )?);
        }
        if let Some(info) = material.occlusion_texture() {
            textures.occlusion = Some(self.texture_map(
                &info.texture(),
                info.tex_coord(),
                info.extensions(),
                &format!("{element} occlusionTexture"),
                TexelEncoding::Linear,
            )?);
            textures.occlusion_strength = info.strength().clamp(0.0, 1.0);
        }
        if let Some(info) = material.normal_texture() {
            let scale = info.scale();
            if !scale.is_finite() {
                return Err(self.invalid(
                    format!("{element} normalTexture.scale"),
                    format!("must be finite, got {scale}"),
                ));
            }
            textures.normal = Some(NormalMap {
                map: self.texture_map(
                    &info.texture(),
                    info.tex_coord(),
                    info.extensions(),
                    &format!("{element} normalTexture"),
                    TexelEncoding::Linear,
                )?,
                scale,
            });
        }
        let unused = [
            (
                "metallicRoughnessTexture",
                "not part of the chapter's model",
                pbr.metallic_roughness_texture().is_some(),
            ),
            (
                "transmissionTexture",
                "not supported yet",
                transmission
                    .as_ref()
                    .is_some_and(|t| t.transmission_texture().is_some()),
            ),
            (
                "thicknessTexture",
                "not supported yet",
                volume
                    .as_ref()
                    .is_some_and(|v| v.thickness_texture().is_some()),
            ),
        ];
        for (kind, why, present) in unused {
            if present {
                self.warnings.once(kind, || {
                    format!("{kind} is {why}: ignored (first in {element})")
                });
            }
        }
        if material.alpha_mode() != gltf::material::AlphaMode::Opaque {
            self.warnings.once("alphaMode", || {
                format!(
                    "alphaMode {:?} is not supported: surfaces are opaque unless extras.foley \
                     sets kt (first in {element})",
                    material.alpha_mode()
                )
            });
        }
        self.warnings.extensions(material.extensions(), &element);

        let foley: MaterialExtras = extras::parse_material_extras(
            raw(material.extras()),
            self.source,
            &element,
            &mut self.warnings.list,
        )?;
        if let Some(bump) = foley.bump {
            let key = format!("{element} extras.foley.bump");
            textures.bump = Some(BumpMap {
                map: self.height_map(&bump, &key)?,
                scale: bump.scale,
            });
        }
        if let Some(displacement) = foley.displacement {
            let key = format!("{element} extras.foley.displacement");
            let map = self.height_map(&displacement.height, &key)?;
            self.displacements.insert(
                material.index(),
                Displacement {
                    map,
                    scale: displacement.height.scale,
                    subdivide: displacement.subdivide,
                },
            );
        }
        let ks = foley.ks.unwrap_or(0.0);
        let built = Material {
            name: material.name().unwrap_or_default().to_owned(),
            od: foley.od.unwrap_or(base_color),
            kd: foley.kd.unwrap_or(std::f32::consts::FRAC_1_PI),
            ka: foley.ka.unwrap_or(1.0),
            ks,
            n: foley.n.unwrap_or(1.0),
            os: foley.os.unwrap_or(Vec3::ONE),
            specular: foley.specular.unwrap_or_default(),
            kr: foley.kr.unwrap_or(ks),
            kt: foley.kt.unwrap_or(kt_gltf),
            ot: foley.ot.unwrap_or(Vec3::ONE),
            eta: foley.eta.or(ior).unwrap_or(1.5),
            transparency: foley.transparency.unwrap_or(if thick {
                TransparencyMode::Refractive
            } else {
                TransparencyMode::Filtered
            }),
            emission: emissive * strength,
            double_sided: material.double_sided(),
            textures: SurfaceTextures {
                // extras.foley.od replaces both the factor and its texture (DESIGN 6).
                base_color: textures.base_color.filter(|_| foley.od.is_none()),
                solid: foley.solid,
                ..textures
            },
        };
        if !built.emission.is_finite() {
            return Err(self.invalid(
                format!("{element} emissiveFactor"),
                format!("emission {} overflows", built.emission),
            ));
        }
        self.materials.insert(material.index(), built.clone());
        Ok(built)
    }

    /// The linear texture of a height map (`bump`, `displacement`), its index checked.
    fn height_map(&mut self, height: &BumpExtras, key: &str) -> Result<TextureMap, SceneError> {
        let count = self.document.textures().len();
        let Some(texture) = self.document.textures().nth(height.texture) else {
            return Err(self.invalid(
                format!("{key}.texture"),
                format!(
                    "texture index {} is out of range: the file has {count} textures",
                    height.texture
                ),
            ));
        };
        self.texture_map(&texture, height.tex_coord, None, key, TexelEncoding::Linear)
    }

    /// A material's texture reference: the (shared) decoded image, its sampler, `texCoord` and
    /// `KHR_texture_transform`. `element` names the reference (`materials[0] "wood"
    /// pbrMetallicRoughness.baseColorTexture`).
    fn texture_map(
        &mut self,
        texture: &gltf::Texture<'d>,
        tex_coord: u32,
        extensions: Option<&serde_json::Map<String, serde_json::Value>>,
        element: &str,
        encoding: TexelEncoding,
    ) -> Result<TextureMap, SceneError> {
        let mut tex_coord = tex_coord;
        let mut transform = UvTransform::default();
        if let Some(t) = extensions.and_then(|e| e.get("KHR_texture_transform")) {
            let key = format!("{element} extensions.KHR_texture_transform");
            let pair = |name: &str, default: [f32; 2]| -> Result<Vec2, SceneError> {
                match t.get(name) {
                    None => Ok(Vec2::from_array(default)),
                    Some(v) => v
                        .as_array()
                        .filter(|a| a.len() == 2)
                        .and_then(|a| Some([a[0].as_f64()? as f32, a[1].as_f64()? as f32]))
                        .map(Vec2::from_array)
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| {
                            self.invalid(
                                format!("{key}.{name}"),
                                format!("must be two finite numbers, got {v}"),
                            )
                        }),
                }
            };
            let offset = pair("offset", [0.0, 0.0])?;
            let scale = pair("scale", [1.0, 1.0])?;
            let rotation = match t.get("rotation") {
                None => 0.0,
                Some(v) => v
                    .as_f64()
                    .map(|r| r as f32)
                    .filter(|r| r.is_finite())
                    .ok_or_else(|| {
                        self.invalid(
                            format!("{key}.rotation"),
                            format!("must be a finite number, got {v}"),
                        )
                    })?,
            };
            if let Some(v) = t.get("texCoord") {
                tex_coord = v
                    .as_u64()
                    .map_or(u32::MAX, |c| c.min(u64::from(u32::MAX)) as u32);
            }
            transform = UvTransform::new(offset, rotation, scale);
        }
        if tex_coord > 1 {
            return Err(self.invalid(
                format!("{element}.texCoord"),
                format!("TEXCOORD_{tex_coord} is not supported (0 and 1 are)"),
            ));
        }
        let s = texture.sampler();
        let wrap = |mode: json::texture::WrappingMode| match mode {
            json::texture::WrappingMode::Repeat => Wrap::Repeat,
            json::texture::WrappingMode::ClampToEdge => Wrap::ClampToEdge,
            json::texture::WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
        };
        let sampler = Sampler {
            wrap_s: wrap(s.wrap_s()),
            wrap_t: wrap(s.wrap_t()),
            mag_nearest: s.mag_filter() == Some(json::texture::MagFilter::Nearest),
        };
        let image = texture.source();
        let key = (image.index(), encoding);
        let shared = match self.textures.get(&key) {
            Some(t) => t.clone(),
            None => {
                let t = Arc::new(self.decode_image(&image, texture.index(), element, encoding)?);
                self.textures.insert(key, t.clone());
                t
            }
        };
        Ok(TextureMap {
            texture: shared,
            sampler,
            tex_coord: tex_coord as u8,
            transform,
        })
    }

    /// Reads and decodes one glTF image (a buffer view, a `data:` URI or a file next to the
    /// scene, through the confined reader).
    fn decode_image(
        &self,
        image: &gltf::Image<'d>,
        texture: usize,
        element: &str,
        encoding: TexelEncoding,
    ) -> Result<Texture, SceneError> {
        let image_element = format!(
            "{element} (textures[{texture}] -> {})",
            named("images", image.index(), image.name())
        );
        let (bytes, name) = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let buffer = &self.buffers[view.buffer().index()];
                // Bounds were checked against the buffer when it was loaded.
                let bytes = buffer[view.offset()..view.offset() + view.length()].to_vec();
                (bytes, format!("bufferViews[{}]", view.index()))
            }
            gltf::image::Source::Uri { uri, .. } => {
                let bytes = self
                    .access
                    .read(uri, MAX_IMAGE_BYTES, &image_element, self.source)?;
                let name = if uri.starts_with("data:") {
                    "data URI".to_owned()
                } else {
                    super::file_access::shown(uri)
                };
                (bytes, name)
            }
        };
        let label = image.name().map_or_else(|| name.clone(), str::to_owned);
        decode_texture(&bytes, &label, encoding)
            .map_err(|why| self.invalid(image_element, format!("{name}: {why}")))
    }

    /// The displacement map of `primitive`'s material, checked against the mesh: the map needs
    /// the texture coordinates it names.
    fn displacement_of(
        &mut self,
        primitive: &gltf::Primitive<'d>,
        mesh: &MeshData,
    ) -> Result<Option<Displacement>, SceneError> {
        let Some(displacement) = self.displacements.get(&primitive.material().index()) else {
            return Ok(None);
        };
        let set = displacement.map.tex_coord;
        if mesh.uv_set(set).is_empty() {
            let material = primitive.material();
            let element = match material.index() {
                Some(i) => named("materials", i, material.name()),
                None => "the default material".to_owned(),
            };
            return Err(self.invalid(
                format!("{element} extras.foley.displacement"),
                format!(
                    "a primitive using it has no TEXCOORD_{set}: nothing says where the map lies"
                ),
            ));
        }
        Ok(Some(displacement.clone()))
    }

    /// Builds (or reuses) the triangle mesh of one primitive; `None` if it has no triangles.
    fn primitive(
        &mut self,
        mesh: &gltf::Mesh<'d>,
        primitive: &gltf::Primitive<'d>,
    ) -> Result<Option<Arc<MeshData>>, SceneError> {
        let key = (mesh.index(), primitive.index());
        if let Some(built) = self.meshes.get(&key) {
            return Ok(built.clone());
        }
        let element = format!(
            "{} primitives[{}]",
            named("meshes", mesh.index(), mesh.name()),
            primitive.index()
        );
        let built = self.build_primitive(primitive, &element)?.map(Arc::new);
        self.meshes.insert(key, built.clone());
        Ok(built)
    }

    fn build_primitive(
        &mut self,
        primitive: &gltf::Primitive<'d>,
        element: &str,
    ) -> Result<Option<MeshData>, SceneError> {
        let mode = primitive.mode();
        if matches!(
            mode,
            Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
        ) {
            self.warnings.once("points and lines", || {
                format!("point and line primitives are not supported: skipped (first: {element}, mode {mode:?})")
            });
            return Ok(None);
        }
        if primitive.morph_targets().len() > 0 {
            self.warnings.once("morph targets", || {
                format!(
                    "morph targets are not supported: the base mesh is used (first in {element})"
                )
            });
        }
        self.warnings.extensions(primitive.extensions(), element);

        let Some(position_accessor) = primitive.get(&gltf::Semantic::Positions) else {
            return Err(self.invalid(element, "has no POSITION attribute"));
        };
        let positions: Vec<Vec3> = self
            .read_floats::<3>(&position_accessor, &format!("{element} POSITION"))?
            .into_iter()
            .map(Vec3::from_array)
            .collect();
        self.check_finite(&positions, element, "POSITION", |p| p.is_finite())?;
        let vertex_count = positions.len();
        let Ok(vertex_count_u32) = u32::try_from(vertex_count) else {
            return Err(self.invalid(
                format!("{element} POSITION"),
                format!("{vertex_count} vertices exceed 32-bit indices"),
            ));
        };

        let normals = match primitive.get(&gltf::Semantic::Normals) {
            None => None,
            Some(accessor) => {
                let normals: Vec<Vec3> = self
                    .read_floats::<3>(&accessor, &format!("{element} NORMAL"))?
                    .into_iter()
                    .map(Vec3::from_array)
                    .collect();
                self.check_count(normals.len(), vertex_count, element, "NORMAL")?;
                self.check_finite(&normals, element, "NORMAL", |n| n.is_finite())?;
                Some(normals)
            }
        };
        // glTF 2.0, 3.7.2.1: without NORMAL the normals are computed and TANGENT is ignored.
        let tangents = match (&normals, primitive.get(&gltf::Semantic::Tangents)) {
            (Some(_), Some(accessor)) => {
                let key = format!("{element} TANGENT");
                let tangents: Vec<Vec4> = self
                    .read_floats::<4>(&accessor, &key)?
                    .into_iter()
                    .map(Vec4::from_array)
                    .collect();
                self.check_count(tangents.len(), vertex_count, element, "TANGENT")?;
                self.check_finite(&tangents, element, "TANGENT", |t| t.is_finite())?;
                tangents
            }
            _ => Vec::new(),
        };
        let uvs = self.read_uvs(primitive, 0, vertex_count, element)?;
        let uvs1 = self.read_uvs(primitive, 1, vertex_count, element)?;
        let colors = match primitive.get(&gltf::Semantic::Colors(0)) {
            None => Vec::new(),
            Some(accessor) => {
                let key = format!("{element} COLOR_0");
                let colors: Vec<Vec3> = if accessor.dimensions() == Dimensions::Vec4 {
                    self.read_floats::<4>(&accessor, &key)?
                        .into_iter()
                        .map(|c| Vec3::new(c[0], c[1], c[2]))
                        .collect()
                } else {
                    self.read_floats::<3>(&accessor, &key)?
                        .into_iter()
                        .map(Vec3::from_array)
                        .collect()
                };
                self.check_count(colors.len(), vertex_count, element, "COLOR_0")?;
                self.check_finite(&colors, element, "COLOR_0", |c| {
                    c.is_finite() && c.min_element() >= 0.0
                })?;
                colors
            }
        };

        let corners = match primitive.indices() {
            Some(accessor) => {
                let indices = self.read_indices(&accessor, &format!("{element} indices"))?;
                if let Some((k, &v)) = indices
                    .iter()
                    .enumerate()
                    .find(|&(_, &v)| v >= vertex_count_u32)
                {
                    return Err(self.invalid(
                        format!("{element} indices[{k}]"),
                        format!(
                            "vertex index {v} is out of range: POSITION has {vertex_count} vertices"
                        ),
                    ));
                }
                indices
            }
            None => (0..vertex_count_u32).collect(),
        };
        let indices = match mode {
            Mode::Triangles => {
                if !corners.len().is_multiple_of(3) {
                    return Err(self.invalid(
                        format!("{element} indices"),
                        format!("{} indices do not make whole triangles", corners.len()),
                    ));
                }
                corners
            }
            // glTF 2.0, 3.7.2.1: triangle i of a strip is (i, i+1, i+2) for even i and
            // (i, i+2, i+1) for odd i; of a fan (i+1, i+2, 0). Both keep counter-clockwise fronts.
            Mode::TriangleStrip => (0..corners.len().saturating_sub(2))
                .flat_map(|i| {
                    let (b, c) = if i % 2 == 0 {
                        (i + 1, i + 2)
                    } else {
                        (i + 2, i + 1)
                    };
                    [corners[i], corners[b], corners[c]]
                })
                .collect(),
            Mode::TriangleFan => (0..corners.len().saturating_sub(2))
                .flat_map(|i| [corners[i + 1], corners[i + 2], corners[0]])
                .collect(),
            Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip => Vec::new(),
        };
        if indices.is_empty() {
            self.warnings.once("empty primitive", || {
                format!("primitives without triangles are skipped (first: {element})")
            });
            return Ok(None);
        }

        let mut data = MeshData {
            positions,
            normals: Vec::new(),
            uvs,
            uvs1,
            colors,
            tangents,
            indices,
        };
        match normals {
            Some(normals) => {
                data.normals = normals;
                normals::repair_vertex_normals(&mut data);
            }
            None => normals::compute_vertex_normals(&mut data, DEFAULT_CREASE_ANGLE),
        }
        // A normal map needs tangents: MikkTSpace over the normal map's uv set, as the tools
        // that bake normal maps make them (glTF 2.0, 3.7.2.1).
        if data.tangents.is_empty()
            && let Some(info) = primitive.material().normal_texture()
        {
            let set = info.tex_coord();
            if !tangents::generate_tangents(&mut data, set) {
                self.warnings.once("tangents", || {
                    format!(
                        "{element}: no tangents for its normal map (no TEXCOORD_{set}, or \
                         MikkTSpace failed): tangents follow dP/du per triangle"
                    )
                });
            }
        }
        Ok(Some(data))
    }

    /// `TEXCOORD_{set}`, empty when absent; counted and finite.
    fn read_uvs(
        &self,
        primitive: &gltf::Primitive<'d>,
        set: u32,
        vertex_count: usize,
        element: &str,
    ) -> Result<Vec<Vec2>, SceneError> {
        let Some(accessor) = primitive.get(&gltf::Semantic::TexCoords(set)) else {
            return Ok(Vec::new());
        };
        let key = format!("TEXCOORD_{set}");
        let uvs: Vec<Vec2> = self
            .read_floats::<2>(&accessor, &format!("{element} {key}"))?
            .into_iter()
            .map(Vec2::from_array)
            .collect();
        self.check_count(uvs.len(), vertex_count, element, &key)?;
        self.check_finite(&uvs, element, &key, |uv| uv.is_finite())?;
        Ok(uvs)
    }

    fn check_count(
        &self,
        count: usize,
        vertices: usize,
        element: &str,
        key: &str,
    ) -> Result<(), SceneError> {
        if count == vertices {
            Ok(())
        } else {
            Err(self.invalid(
                format!("{element} {key}"),
                format!("has {count} entries, POSITION has {vertices}"),
            ))
        }
    }

    fn check_finite<T: std::fmt::Display>(
        &self,
        values: &[T],
        element: &str,
        key: &str,
        finite: impl Fn(&T) -> bool,
    ) -> Result<(), SceneError> {
        match values.iter().enumerate().find(|(_, v)| !finite(v)) {
            None => Ok(()),
            Some((i, v)) => {
                Err(self.invalid(format!("{element} {key}[{i}]"), format!("not finite: {v}")))
            }
        }
    }

    // -----------------------------------------------------------------------------------------
    // Accessors

    /// Bytes `offset ..` of `view` holding `count` elements of `size` bytes every `stride`.
    fn view_bytes(
        &self,
        view: &gltf::buffer::View<'d>,
        offset: usize,
        count: usize,
        size: usize,
        stride: usize,
        element: &str,
    ) -> Result<&[u8], SceneError> {
        if count == 0 {
            return Ok(&[]);
        }
        let span = stride
            .checked_mul(count - 1)
            .and_then(|s| s.checked_add(size));
        let end = span.and_then(|s| s.checked_add(offset));
        match (span, end) {
            (Some(span), Some(end)) if end <= view.length() => {
                // `load_buffers` checked the view lies inside its buffer.
                let start = view.offset() + offset;
                Ok(&self.buffers[view.buffer().index()][start..start + span])
            }
            _ => Err(self.invalid(
                element,
                format!(
                    "{count} elements of {size} bytes every {stride} bytes from byte {offset} do \
                     not fit in {} ({} bytes)",
                    named("bufferViews", view.index(), view.name()),
                    view.length()
                ),
            )),
        }
    }

    /// Every element of `accessor`, decoded by `decode` from its `accessor.size()` bytes,
    /// sparse substitutions applied.
    fn read_accessor<T: Copy>(
        &self,
        accessor: &gltf::Accessor<'d>,
        element: &str,
        zero: T,
        decode: impl Fn(&[u8]) -> T,
    ) -> Result<Vec<T>, SceneError> {
        let element = format!("{element} (accessors[{}])", accessor.index());
        let count = accessor.count();
        let size = accessor.size();
        let mut values = match accessor.view() {
            Some(view) => {
                let stride = view.stride().unwrap_or(size);
                if stride < size {
                    return Err(self.invalid(
                        element,
                        format!(
                            "byteStride {stride} of bufferViews[{}] is less than the element size {size}",
                            view.index()
                        ),
                    ));
                }
                let bytes =
                    self.view_bytes(&view, accessor.offset(), count, size, stride, &element)?;
                (0..count)
                    .map(|i| decode(&bytes[i * stride..i * stride + size]))
                    .collect()
            }
            None => {
                if count > MAX_VIEWLESS_COUNT {
                    return Err(self.invalid(
                        element,
                        format!("count {count} without a bufferView is too large"),
                    ));
                }
                vec![zero; count]
            }
        };
        if let Some(sparse) = accessor.sparse() {
            let k = sparse.count();
            let indices = sparse.indices();
            let index_size = match indices.index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let index_bytes = self.view_bytes(
                &indices.view(),
                indices.offset(),
                k,
                index_size,
                index_size,
                &format!("{element} sparse.indices"),
            )?;
            let sparse_values = sparse.values();
            let value_bytes = self.view_bytes(
                &sparse_values.view(),
                sparse_values.offset(),
                k,
                size,
                size,
                &format!("{element} sparse.values"),
            )?;
            for j in 0..k {
                let b = &index_bytes[j * index_size..(j + 1) * index_size];
                let target = match index_size {
                    1 => b[0] as usize,
                    2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                };
                let Some(slot) = values.get_mut(target) else {
                    return Err(self.invalid(
                        format!("{element} sparse.indices[{j}]"),
                        format!("{target} is out of range: count is {count}"),
                    ));
                };
                *slot = decode(&value_bytes[j * size..(j + 1) * size]);
            }
        }
        Ok(values)
    }

    /// A `VEC2`/`VEC3`/`VEC4` attribute as floats (normalised integers mapped per glTF 3.11).
    fn read_floats<const N: usize>(
        &self,
        accessor: &gltf::Accessor<'d>,
        element: &str,
    ) -> Result<Vec<[f32; N]>, SceneError> {
        let dimensions = accessor.dimensions();
        let expected = match N {
            2 => Dimensions::Vec2,
            3 => Dimensions::Vec3,
            4 => Dimensions::Vec4,
            _ => Dimensions::Scalar,
        };
        if dimensions != expected {
            return Err(self.invalid(
                format!("{element} (accessors[{}])", accessor.index()),
                format!(
                    "must be {}, got {}",
                    type_name(expected),
                    type_name(dimensions)
                ),
            ));
        }
        let ty = accessor.data_type();
        let normalized = accessor.normalized();
        let width = ty.size();
        self.read_accessor(accessor, element, [0.0; N], |bytes| {
            let mut out = [0.0; N];
            for (c, o) in out.iter_mut().enumerate() {
                *o = component(&bytes[c * width..(c + 1) * width], ty, normalized);
            }
            out
        })
    }

    /// Index data: `SCALAR` of unsigned bytes, shorts or ints.
    fn read_indices(
        &self,
        accessor: &gltf::Accessor<'d>,
        element: &str,
    ) -> Result<Vec<u32>, SceneError> {
        let ty = accessor.data_type();
        if accessor.dimensions() != Dimensions::Scalar
            || !matches!(ty, DataType::U8 | DataType::U16 | DataType::U32)
        {
            return Err(self.invalid(
                format!("{element} (accessors[{}])", accessor.index()),
                format!(
                    "indices must be SCALAR UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT, got \
                     {} {}",
                    type_name(accessor.dimensions()),
                    component_name(ty)
                ),
            ));
        }
        self.read_accessor(accessor, element, 0, |b| match ty {
            DataType::U8 => u32::from(b[0]),
            DataType::U16 => u32::from(u16::from_le_bytes([b[0], b[1]])),
            _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        })
    }
}

/// One component as a float; normalised integers map to [0, 1] or [-1, 1] (glTF 2.0, 3.11).
fn component(b: &[u8], ty: DataType, normalized: bool) -> f32 {
    match ty {
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        DataType::U8 => {
            let x = f32::from(b[0]);
            if normalized { x / 255.0 } else { x }
        }
        DataType::I8 => {
            let x = f32::from(b[0] as i8);
            if normalized { (x / 127.0).max(-1.0) } else { x }
        }
        DataType::U16 => {
            let x = f32::from(u16::from_le_bytes([b[0], b[1]]));
            if normalized { x / 65535.0 } else { x }
        }
        DataType::I16 => {
            let x = f32::from(i16::from_le_bytes([b[0], b[1]]));
            if normalized {
                (x / 32767.0).max(-1.0)
            } else {
                x
            }
        }
        DataType::U32 => {
            let x = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32;
            if normalized { x / u32::MAX as f32 } else { x }
        }
    }
}

/// glTF's name of an accessor type.
fn type_name(dimensions: Dimensions) -> &'static str {
    match dimensions {
        Dimensions::Scalar => "SCALAR",
        Dimensions::Vec2 => "VEC2",
        Dimensions::Vec3 => "VEC3",
        Dimensions::Vec4 => "VEC4",
        Dimensions::Mat2 => "MAT2",
        Dimensions::Mat3 => "MAT3",
        Dimensions::Mat4 => "MAT4",
    }
}

/// glTF's name of a component type.
fn component_name(ty: DataType) -> &'static str {
    match ty {
        DataType::I8 => "BYTE",
        DataType::U8 => "UNSIGNED_BYTE",
        DataType::I16 => "SHORT",
        DataType::U16 => "UNSIGNED_SHORT",
        DataType::U32 => "UNSIGNED_INT",
        DataType::F32 => "FLOAT",
    }
}

/// A render-target side from a float, `None` if absurd.
fn side(x: f32) -> Option<u32> {
    if !x.is_finite() {
        return None;
    }
    let rounded = x.round().max(1.0);
    (rounded <= MAX_CAMERA_SIDE as f32).then_some(rounded as u32)
}

/// The raw JSON text of an element's `extras`.
fn raw(extras: &json::Extras) -> Option<&str> {
    extras.as_deref().map(|r| r.get())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn glb(length: u32, chunk_length: u32) -> Vec<u8> {
        let mut glb = Vec::new();
        glb.extend_from_slice(b"glTF");
        glb.extend_from_slice(&2u32.to_le_bytes());
        glb.extend_from_slice(&length.to_le_bytes());
        glb.extend_from_slice(&chunk_length.to_le_bytes());
        glb.extend_from_slice(b"JSON");
        glb.extend_from_slice(b"{}  ");
        glb
    }

    #[test]
    fn glb_split_checks_lengths() {
        let full = glb(24, 4);
        let (json, bin) = split_glb(&full).unwrap();
        assert_eq!(json, b"{}  ");
        assert!(bin.is_none());
        assert!(split_glb(&glb(100, 4)).unwrap_err().contains("truncated"));
        assert!(split_glb(&glb(24, 400)).unwrap_err().contains("400"));
        for length in [0, 3, 12, 16] {
            assert!(split_glb(&glb(length, 4)).is_err(), "length {length}");
        }
        assert!(split_glb(b"glTF\x02\0\0").is_err());
        let mut version = glb(24, 4);
        version[4] = 1;
        assert!(split_glb(&version).unwrap_err().contains("version 1"));
    }

    #[test]
    fn normalised_components() {
        assert_eq!(component(&[255], DataType::U8, true), 1.0);
        assert_eq!(component(&[0x80], DataType::I8, true), -1.0);
        assert_eq!(component(&[0xff, 0x7f], DataType::I16, true), 1.0);
        assert_eq!(component(&[7, 0], DataType::U16, false), 7.0);
        assert_eq!(component(&1.5f32.to_le_bytes(), DataType::F32, false), 1.5);
    }

    #[test]
    fn camera_sides() {
        assert_eq!(side(512.0 / 1.5), Some(341));
        assert_eq!(side(0.2), Some(1));
        assert_eq!(side(1e9), None);
        assert_eq!(side(f32::INFINITY), None);
        assert_eq!(side(f32::NAN), None);
    }
}
