//! Detail polygons (FvDFH 16.3.1; issue 11 item 6): a detail quad lying exactly on a base
//! quad shows its own colour at every pixel it covers, in all six pipelines, with the camera
//! 1e-3 m and 1e4 m away and at a grazing angle; anything in front still hides it; the glTF
//! key's errors name the node.

mod common;

use bevy_ecs::prelude::*;
use foley::RenderOptions;
use foley::engine::glam::{Quat, Vec3};
use foley::engine::io::gltf_import::load_gltf_file;
use foley::engine::scene::{
    Ambient, Camera, DetailOf, DirectionalLight, Material, Mesh, MeshData, Projection, Transform,
};
use foley::pipelines::PipelineName;

const ALL: [PipelineName; 6] = [
    PipelineName::ZBufferFlat,
    PipelineName::ZBufferGouraud,
    PipelineName::ZBufferPhong,
    PipelineName::BspPhong,
    PipelineName::RayTrace,
    PipelineName::Radiosity,
];

/// The base's and the detail's diffuse colours, and an occluder's.
const BASE: Vec3 = Vec3::new(0.2, 0.6, 0.2);
const DETAIL: Vec3 = Vec3::new(0.8, 0.1, 0.1);
const OCCLUDER: Vec3 = Vec3::new(0.1, 0.2, 0.9);
/// Base side (times the scale); the detail is the centred square of half that side.
const SIDE: f32 = 1.0;
const DETAIL_HALF: f32 = 0.25;

/// A square `[x0, x1] x [y0, y1]` in the plane `z`, facing +z.
fn rect(x0: f32, y0: f32, x1: f32, y1: f32, z: f32) -> MeshData {
    MeshData {
        positions: vec![
            Vec3::new(x0, y0, z),
            Vec3::new(x1, y0, z),
            Vec3::new(x1, y1, z),
            Vec3::new(x0, y1, z),
        ],
        normals: vec![Vec3::Z; 4],
        indices: vec![0, 1, 2, 0, 2, 3],
        ..MeshData::default()
    }
}

/// How a view is set up: the camera's distance from the quad's centre (metres) and its angle
/// from the quad's normal (degrees); the scene is scaled with the distance.
#[derive(Clone, Copy, Debug)]
struct ViewCase {
    distance: f32,
    angle_deg: f32,
    occluder: bool,
    /// The detail is spawned (so batched, drawn and built) before its base.
    detail_first: bool,
}

impl ViewCase {
    fn scale(&self) -> f32 {
        self.distance / 2.0
    }

    fn eye(&self) -> Vec3 {
        let a = self.angle_deg.to_radians();
        self.distance * Vec3::new(0.0, -a.sin(), a.cos())
    }

    /// Fields of view that fit the base: (yfov, width, height).
    fn frame(&self) -> (f32, u32, u32) {
        let a = self.angle_deg.to_radians();
        // Half angles of the base's extent seen from the eye (2 scales away, so 0.25 rad wide).
        let h_half = (0.6 * SIDE / 2.0f32).atan();
        let v_half = (0.6 * SIDE * a.cos() / (2.0 - 0.6 * SIDE * a.sin()))
            .atan()
            .max(1e-3);
        let width = 192;
        let height = ((width as f32 * v_half.tan() / h_half.tan()).round() as u32).clamp(24, 192);
        (2.0 * v_half, width, height)
    }

    fn world(&self) -> World {
        let k = self.scale();
        let mut world = World::new();
        let h = 0.5 * SIDE * k;
        // Entity order is batch order: the first spawned is drawn first.
        let first = world.spawn_empty().id();
        let second = world.spawn_empty().id();
        let (detail, base) = if self.detail_first {
            (first, second)
        } else {
            (second, first)
        };
        world.entity_mut(base).insert((
            Transform::IDENTITY,
            Mesh::new(rect(-h, -h, h, h, 0.0)),
            Material::lambertian(BASE),
        ));
        let d = DETAIL_HALF * k;
        world.entity_mut(detail).insert((
            Transform::IDENTITY,
            Mesh::new(rect(-d, -d, d, d, 0.0)),
            Material::lambertian(DETAIL),
            DetailOf(base),
        ));
        if self.occluder {
            // Over the detail's right half, a tenth of the side in front.
            world.spawn((
                Transform::IDENTITY,
                Mesh::new(rect(0.0, -h, h, h, 0.1 * SIDE * k)),
                Material::lambertian(OCCLUDER),
            ));
        }
        // E = pi along -z: with k_d = 1/pi every lit point's radiance is its O_d.
        world.spawn((
            Transform::looking_at(Vec3::Z, Vec3::ZERO, Vec3::Y),
            DirectionalLight {
                irradiance: Vec3::splat(std::f32::consts::PI),
                shadows: false,
            },
        ));
        let (yfov, width, height) = self.frame();
        world.spawn((
            Transform::looking_at(self.eye(), Vec3::ZERO, Vec3::Y),
            Camera {
                projection: Projection::Perspective {
                    yfov,
                    znear: 0.01 * k,
                    zfar: None,
                },
                width,
                height,
                order: 0,
            },
        ));
        world.insert_resource(Ambient(Vec3::ZERO));
        world
    }

    /// What the ray through `(px, py)` (pixel units from the top left) sees first, `None`
    /// within `m` metres of an edge or off the base.
    fn label_at(&self, px: f32, py: f32, m: f32) -> Option<Vec3> {
        let (yfov, width, height) = self.frame();
        let k = self.scale();
        let t = (0.5 * yfov).tan();
        let aspect = width as f32 / height as f32;
        let x = (2.0 * px / width as f32 - 1.0) * t * aspect;
        let y = (1.0 - 2.0 * py / height as f32) * t;
        let rot: Quat = Transform::looking_at(self.eye(), Vec3::ZERO, Vec3::Y).rotation;
        let dir = rot * Vec3::new(x, y, -1.0);
        let eye = self.eye();
        let hit = |z: f32| {
            let s = (z - eye.z) / dir.z;
            (s > 0.0).then(|| (s, eye + s * dir))
        };
        let h = 0.5 * SIDE * k;
        if self.occluder
            && let Some((_, p)) = hit(0.1 * SIDE * k)
            && (-m..=h + m).contains(&p.x)
            && p.y.abs() <= h + m
        {
            let inside = (m..=h - m).contains(&p.x) && p.y.abs() <= h - m;
            return inside.then_some(OCCLUDER);
        }
        let (_, p) = hit(0.0)?;
        let d = DETAIL_HALF * k;
        let within = |r: f32| p.x.abs() <= r && p.y.abs() <= r;
        if within(d - m) {
            Some(DETAIL)
        } else if within(h - m) && !within(d + m) {
            Some(BASE)
        } else {
            None
        }
    }

    /// The colour pixel `(x, y)` must show: what every ray through the pixel and its
    /// neighbours (`margin` pixels away) sees, or `None` near an edge.
    fn expected(&self, x: u32, y: u32, margin: f32, m: f32) -> Option<Vec3> {
        let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
        let mut label = None;
        for dy in [-margin, 0.0, margin] {
            for dx in [-margin, 0.0, margin] {
                let l = self.label_at(cx + dx, cy + dy, m)?;
                if label.is_some_and(|m| m != l) {
                    return None;
                }
                label = Some(l);
            }
        }
        label
    }
}

fn options(case: &ViewCase, pipeline: PipelineName) -> RenderOptions {
    let mut opts = RenderOptions::new("detail", pipeline);
    if pipeline == PipelineName::Radiosity {
        // Elements of 1/32 of the side: the detail's edges fall on element edges.
        let k = case.scale();
        let set = |key: &str, v: f32| (key.to_owned(), format!("{v:e}"));
        opts.settings.extend([
            set("patch_size", 0.25 * SIDE * k),
            set("element_size", SIDE * k / 32.0),
        ]);
    }
    opts
}

/// Renders `case` with `pipeline` and checks every pixel with a definite label against its
/// closed-form colour; returns (pixels checked inside the detail, pixels checked in all).
fn check(case: ViewCase, pipeline: PipelineName) -> (usize, usize) {
    let out = common::render_with(case.world(), &options(&case, pipeline));
    let fb = out.framebuffer();
    // Radiosity's Gouraud display blends the vertex radiosities over one element (1/32 of
    // the side) at each edge: a margin of 1.5 elements there.
    let m = if pipeline == PipelineName::Radiosity {
        1.5 * SIDE * case.scale() / 32.0
    } else {
        0.0
    };
    let (mut inside, mut checked, mut wrong) = (0, 0, Vec::new());
    for y in 0..fb.height {
        for x in 0..fb.width {
            let Some(expected) = case.expected(x, y, 1.0, m) else {
                continue;
            };
            let got = fb.color[(y * fb.width + x) as usize];
            checked += 1;
            inside += usize::from(expected == DETAIL);
            if (got - expected).abs().max_element() > 2e-3 {
                wrong.push((x, y, got, expected));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "{pipeline} {case:?}: {} of {checked} pixels wrong, first {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(4)]
    );
    (inside, checked)
}

fn check_all(case: ViewCase, min_inside: usize) {
    for (pipeline, detail_first) in ALL.into_iter().flat_map(|p| [(p, false), (p, true)]) {
        let case = ViewCase {
            detail_first,
            ..case
        };
        let (inside, checked) = check(case, pipeline);
        eprintln!("{pipeline} {case:?}: {inside} detail pixels of {checked} checked");
        assert!(
            inside >= min_inside,
            "{pipeline} {case:?}: only {inside} detail pixels checked"
        );
    }
}

#[test]
fn the_detail_shows_everywhere_it_lies_a_millimetre_from_the_camera() {
    for angle_deg in [30.0, 87.0] {
        let case = ViewCase {
            distance: 1e-3,
            angle_deg,
            occluder: false,
            detail_first: false,
        };
        check_all(case, 40);
    }
}

#[test]
fn the_detail_shows_everywhere_it_lies_ten_kilometres_from_the_camera() {
    for angle_deg in [0.0, 88.0] {
        let case = ViewCase {
            distance: 1e4,
            angle_deg,
            occluder: false,
            detail_first: false,
        };
        check_all(case, 40);
    }
}

#[test]
fn a_detail_behind_an_occluder_stays_hidden() {
    for angle_deg in [0.0, 60.0] {
        let case = ViewCase {
            distance: 3.0,
            angle_deg,
            occluder: true,
            detail_first: false,
        };
        check_all(case, 40);
    }
}

// ---------------------------------------------------------------------------------------------
// Radiosity: the covered elements' rho

#[test]
fn radiosity_elements_take_the_area_weighted_rho_of_the_detail() {
    // Elements of a third of the side: the centre one wholly covered by the detail (half the
    // side), the edge ones a quarter, the corner ones a sixteenth.
    let case = ViewCase {
        distance: 4.0,
        angle_deg: 0.0,
        occluder: false,
        detail_first: true,
    };
    let k = case.scale();
    let mut opts = RenderOptions::new("detail", PipelineName::Radiosity);
    let third = format!("{:e}", SIDE * k / 3.0);
    opts.settings.extend([
        ("patch_size".to_owned(), third.clone()),
        ("element_size".to_owned(), third),
    ]);
    let out = common::render_with(case.world(), &opts);
    let s = out
        .world
        .get_resource::<foley::pipelines::radiosity::RadiositySolution>()
        .expect("the radiosity solution");
    assert_eq!(
        s.mesh.element_count(),
        9,
        "one base quad of 3 x 3 elements, no detail patch"
    );
    let rho = |od: Vec3| od; // pi k_d O_d with k_d = 1/pi
    for e in 0..9 {
        let c = s.mesh.element_centre[e] / k;
        let f = match (c.x.abs() < 0.1, c.y.abs() < 0.1) {
            (true, true) => 1.0,
            (true, false) | (false, true) => 0.25,
            (false, false) => 1.0 / 16.0,
        };
        let mix = rho(BASE) * (1.0 - f) + rho(DETAIL) * f;
        // A lone plane sees nothing: B = rho E with E = pi.
        let expected = mix * std::f32::consts::PI;
        let got = s.element_radiosity[e];
        assert!(
            (got - expected).abs().max_element() < 1e-4,
            "element {e} at {c}: B {got} vs {expected} (f = {f})"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// glTF: extras.foley.detail_of

/// A glTF with `nodes` (name, z of its quad, half side, detail_of) over one quad mesh each.
fn gltf_scene(nodes: &[(&str, f32, f32, Option<&str>)]) -> serde_json::Value {
    let mut bytes = Vec::new();
    let mut meshes = Vec::new();
    let mut accessors = Vec::new();
    let mut views = Vec::new();
    for (i, (_, z, h, _)) in nodes.iter().enumerate() {
        let offset = bytes.len();
        for p in [[-h, -h, *z], [*h, -h, *z], [*h, *h, *z], [-h, *h, *z]] {
            for c in p {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        for index in [0u16, 1, 2, 0, 2, 3] {
            bytes.extend_from_slice(&index.to_le_bytes());
        }
        views.push(serde_json::json!({"buffer": 0, "byteOffset": offset, "byteLength": 48}));
        views.push(serde_json::json!({"buffer": 0, "byteOffset": offset + 48, "byteLength": 12}));
        accessors.push(
            serde_json::json!({"bufferView": 2 * i, "componentType": 5126, "count": 4,
            "type": "VEC3", "min": [-h, -h, z], "max": [h, h, z]}),
        );
        accessors.push(
            serde_json::json!({"bufferView": 2 * i + 1, "componentType": 5123,
            "count": 6, "type": "SCALAR"}),
        );
        meshes.push(
            serde_json::json!({"primitives": [{"attributes": {"POSITION": 2 * i},
            "indices": 2 * i + 1}]}),
        );
    }
    let nodes_json: Vec<_> = nodes
        .iter()
        .enumerate()
        .map(|(i, (name, _, _, of))| {
            let mut n = serde_json::json!({"name": name, "mesh": i});
            if let Some(of) = of {
                n["extras"] = serde_json::json!({"foley": {"detail_of": of}});
            }
            n
        })
        .collect();
    serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes_json,
        "meshes": meshes,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bytes.len(), "uri": common::data_uri::buffer_uri(&bytes)}],
    })
}

fn load_error(nodes: &[(&str, f32, f32, Option<&str>)]) -> String {
    let scratch = common::Scratch::new();
    let path = scratch.scene(&gltf_scene(nodes));
    let mut world = World::new();
    match load_gltf_file(&mut world, &path) {
        Ok(_) => panic!("{nodes:?} loaded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn gltf_detail_of_becomes_a_detail_of_component_on_the_node() {
    let scratch = common::Scratch::new();
    let path = scratch.scene(&gltf_scene(&[
        ("door", 0.0, 0.2, Some("wall")),
        ("wall", 0.0, 1.0, None),
    ]));
    let mut world = World::new();
    load_gltf_file(&mut world, &path).expect("loads");
    let mut q = world.query::<(Entity, &bevy_ecs::name::Name)>();
    let mut by_name = |world: &mut World, name: &str| {
        q.iter(world)
            .find(|(_, n)| n.as_str() == name)
            .map(|(e, _)| e)
            .expect("node")
    };
    let door = by_name(&mut world, "door");
    let wall = by_name(&mut world, "wall");
    assert_eq!(world.get::<DetailOf>(door), Some(&DetailOf(wall)));
    assert_eq!(world.get::<DetailOf>(wall), None);
}

#[test]
fn gltf_detail_of_errors_name_the_node() {
    let unknown = load_error(&[("wall", 0.0, 1.0, None), ("door", 0.0, 0.2, Some("wal"))]);
    assert!(
        unknown.contains(r#"nodes[1] "door" extras.foley.detail_of"#)
            && unknown.contains(r#""wal""#)
            && unknown.contains("does not have"),
        "{unknown}"
    );
    // 1 cm in front of a 2 m wall: beyond the tolerance (1e-4 of the diagonal).
    let off = load_error(&[("wall", 0.0, 1.0, None), ("door", 0.01, 0.2, Some("wall"))]);
    assert!(
        off.contains(r#""door" extras.foley.detail_of"#) && off.contains("not coplanar"),
        "{off}"
    );
    let cycle = load_error(&[("a", 0.0, 1.0, Some("b")), ("b", 0.0, 0.5, Some("a"))]);
    assert!(
        cycle.contains("extras.foley.detail_of") && cycle.contains("cycle"),
        "{cycle}"
    );
    let own = load_error(&[("a", 0.0, 1.0, Some("a"))]);
    assert!(
        own.contains(r#""a" extras.foley.detail_of"#) && own.contains("cycle"),
        "{own}"
    );
}
