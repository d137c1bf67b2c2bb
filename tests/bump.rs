//! Bump mapping end to end (FvDFH 16.3.3; Blinn 1978): a linear height ramp on a plane shades
//! as the plane with its normal tilted by the closed form, in every pipeline that bump maps; a
//! zero bump and a flat normal map change nothing; a tilted normal map turns the normal the way
//! glTF's tangent frame says; MikkTSpace tangents match a file's `TANGENT`; a bump texture index
//! out of range is one clear error.

mod common;

use std::f32::consts::{FRAC_PI_2, PI};
use std::sync::Arc;

use bevy_ecs::prelude::*;
use common::data_uri::buffer_uri;
use common::quad_gltf::{quad_gltf, quad_render_error, texel_uri};
use common::{Scratch, ortho_camera, render, s, spawn_mesh, world_with_ambient};
use foley::engine::glam::{Vec2, Vec3, Vec4};
use foley::engine::io::load_scene;
use foley::engine::io::primitives::grid_plane;
use foley::engine::scene::{DirectionalLight, Framebuffer, Material, Mesh, Transform};
use foley::engine::texture::{BumpMap, SurfaceTextures, TexelEncoding, Texture, TextureMap, Wrap};
use foley::pipelines::PipelineName;
use foley::{RenderOptions, render as render_options};
use serde_json::{Value, json};

/// Every pipeline that shades bump maps (radiosity has no bump mapping).
const BUMPED: [PipelineName; 5] = [
    PipelineName::ZBufferPhong,
    PipelineName::ZBufferGouraud,
    PipelineName::ZBufferFlat,
    PipelineName::BspPhong,
    PipelineName::RayTrace,
];

// ---------------------------------------------------------------------------------------------
// A height ramp on a plane

/// Side of the plane, metres.
const SIDE: f32 = 2.0;

/// Metres of height per unit texel value.
const SCALE: f32 = 2.0;

/// A 256 x 1 linear ramp along u: texel x has code x, B = SCALE x / 255.
fn ramp() -> TextureMap {
    let texels = (0..256u32).map(|x| [x as u8, 0, 0, 255]).collect();
    let texture = Texture::from_rgba8("ramp", 256, 1, texels, TexelEncoding::Linear);
    let mut map = TextureMap::new(Arc::new(texture));
    map.sampler.wrap_s = Wrap::ClampToEdge;
    map
}

/// dB/dx on the plane: the uvs run over [0.25, 0.75] across it (vertices and their lookups
/// stay inside the ramp), the ramp rises 256/255 per unit u.
fn ramp_slope() -> f32 {
    SCALE * (256.0 / 255.0) * (0.5 / SIDE)
}

/// The unit direction towards the light.
fn to_light() -> Vec3 {
    Vec3::new(-0.6, 1.0, 0.3).normalize()
}

/// A 16 x 16 grid plane facing +Y (uvs over [0.25, 0.75], u along +x), Lambertian white
/// (k_d = 1/pi), lit by E = pi from `to_light()`, no ambient: a pixel's radiance is N.L.
/// `bump` is the material's height map, if any; seen from above by an orthographic camera.
fn ramp_world(bump: Option<BumpMap>) -> World {
    let mut world = world_with_ambient(Vec3::ZERO);
    let mut mesh = grid_plane(SIDE, SIDE, 16, 16);
    mesh.uvs = mesh
        .positions
        .iter()
        .map(|p| Vec2::new(0.25, 0.25) + 0.5 * (Vec2::new(p.x, p.z) / SIDE + 0.5))
        .collect();
    let material = Material {
        textures: SurfaceTextures {
            bump,
            ..SurfaceTextures::default()
        },
        ..Material::lambertian(Vec3::ONE)
    };
    spawn_mesh(&mut world, mesh, Transform::IDENTITY, material);
    world.spawn((
        Transform::looking_at(to_light(), Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(PI),
            shadows: false,
        },
    ));
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 5.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        0.5,
        32,
        32,
    );
    world
}

fn centre(fb: &Framebuffer) -> Vec3 {
    fb.color[(fb.height / 2 * fb.width + fb.width / 2) as usize]
}

#[test]
fn a_linear_ramp_tilts_the_normal_by_the_closed_form() {
    // The displaced surface y = B(x) has the normal (-dB/dx, 1, 0) / |..|: bumps stand out of
    // the surface, the normal leans away from rising height.
    let tilted = Vec3::new(-ramp_slope(), 1.0, 0.0).normalize();
    let want = tilted.dot(to_light());
    let flat = Vec3::Y.dot(to_light());
    assert!((want - flat).abs() > 0.1, "the test tilts too little");
    for pipeline in BUMPED {
        let bump = BumpMap {
            map: ramp(),
            scale: SCALE,
        };
        let out = render(ramp_world(Some(bump)), pipeline);
        let got = centre(out.framebuffer());
        assert!(
            (got - Vec3::splat(want)).abs().max_element() < 0.01 * want,
            "{pipeline}: {got}, want {want} (untilted {flat})"
        );
        assert!(
            out.report
                .systems
                .iter()
                .any(|s| s == "build_tangent_frames")
        );
    }
}

#[test]
fn a_zero_bump_changes_nothing() {
    for pipeline in BUMPED {
        let plain = render(ramp_world(None), pipeline);
        assert!(
            plain
                .report
                .left_out
                .iter()
                .any(|l| l.system == "build_tangent_frames"),
            "{pipeline}: an unbumped scene schedules build_tangent_frames"
        );
        let zero = BumpMap {
            map: ramp(),
            scale: 0.0,
        };
        let bumped = render(ramp_world(Some(zero)), pipeline);
        let (a, b) = (plain.framebuffer(), bumped.framebuffer());
        for (p, q) in a.color.iter().zip(&b.color) {
            assert!(
                (*p - *q).abs().max_element() < 1e-5,
                "{pipeline}: {p} vs {q}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// glTF normal maps

/// The texel of a tangent-space normal (glTF: `c = (n + 1) / 2`).
fn normal_texel(n: Vec3) -> [u8; 4] {
    let c = (n.normalize() + Vec3::ONE) * 127.5;
    [c.x.round() as u8, c.y.round() as u8, c.z.round() as u8, 255]
}

/// The centre pixel of `gltf` rendered with `pipeline` at 16 x 16.
fn render_centre(gltf: &Value, pipeline: PipelineName) -> Vec3 {
    let scratch = Scratch::new();
    let path = scratch.scene(gltf);
    let mut opts = RenderOptions::new(s(&path), pipeline);
    (opts.width, opts.height) = (Some(16), Some(16));
    let out = render_options(&opts).unwrap_or_else(|e| panic!("{pipeline}: {e}"));
    centre(out.framebuffer())
}

#[test]
fn a_flat_normal_map_changes_nothing() {
    let light = Vec3::new(0.5, -0.4, 1.0).normalize();
    let flat = normal_texel(Vec3::Z);
    assert_eq!(flat, [128, 128, 255, 255]);
    let mapped = json!({"normalTexture": {"index": 0}});
    for pipeline in BUMPED {
        let plain = render_centre(&quad_gltf(flat, json!({}), light), pipeline);
        let got = render_centre(&quad_gltf(flat, mapped.clone(), light), pipeline);
        // Lambert with the unperturbed normal: N.L.
        assert!(
            (plain - Vec3::splat(light.z)).abs().max_element() < 1e-3,
            "{plain}"
        );
        // Code 128 is 1/255 off 0.5 in x and y: within 2/255 of the unmapped value.
        assert!(
            (got - plain).abs().max_element() < 2.0 / 255.0,
            "{pipeline}: {got} vs {plain}"
        );
    }
}

#[test]
fn a_tilted_normal_map_turns_the_normal_along_the_tangent_frame() {
    let light = Vec3::new(0.6, 0.5, 1.0).normalize();
    // Tangent space +x is +u (world +x), +y is up the image (world +y, v runs down).
    for (tangent_space, world) in [
        (Vec3::new(0.5, 0.0, 1.0), Vec3::new(0.5, 0.0, 1.0)),
        (Vec3::new(0.0, 0.5, 1.0), Vec3::new(0.0, 0.5, 1.0)),
        (Vec3::new(-0.4, -0.3, 1.0), Vec3::new(-0.4, -0.3, 1.0)),
    ] {
        let texel = normal_texel(tangent_space);
        // What the 8-bit texel decodes to, in the world frame.
        let decoded =
            Vec3::new(texel[0] as f32, texel[1] as f32, texel[2] as f32) / 127.5 - Vec3::ONE;
        let want = decoded.normalize().dot(light);
        assert!(
            (world.normalize().dot(light) - want).abs() < 0.01,
            "texel rounding"
        );
        let gltf = quad_gltf(texel, json!({"normalTexture": {"index": 0}}), light);
        for pipeline in BUMPED {
            let got = render_centre(&gltf, pipeline);
            assert!(
                (got - Vec3::splat(want)).abs().max_element() < 0.01,
                "{pipeline} {tangent_space}: {got}, want {want} (unmapped {})",
                light.z
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// MikkTSpace against TANGENT

/// Positions, normals, uvs, tangents and indices of a mesh.
type Cylinder = (
    Vec<[f32; 3]>,
    Vec<[f32; 3]>,
    Vec<[f32; 2]>,
    Vec<[f32; 4]>,
    Vec<u16>,
);

/// A quarter cylinder of radius 1 about +Y, 6 x 3 vertices, normals outwards, u along the arc
/// (reversed when `mirrored`), v down the image (y up); `TANGENT` analytic: along +u, w the
/// sign that points `w (N x T)` up (+y). MikkTSpace's tangents at the vertices are these
/// (each face's dP/du projected on the vertex's tangent plane is along the arc).
fn cylinder(mirrored: bool) -> Cylinder {
    let (nu, nv) = (6u16, 3u16);
    let (mut p, mut n, mut uv, mut t) = (vec![], vec![], vec![], vec![]);
    for j in 0..nv {
        for i in 0..nu {
            let s = f32::from(i) / f32::from(nu - 1);
            let theta = FRAC_PI_2 * s;
            let y = f32::from(j) / f32::from(nv - 1) * 2.0 - 1.0;
            p.push([theta.sin(), y, theta.cos()]);
            n.push([theta.sin(), 0.0, theta.cos()]);
            let u = if mirrored { 1.0 - s } else { s };
            uv.push([u, 1.0 - (y + 1.0) / 2.0]);
            let along =
                Vec3::new(theta.cos(), 0.0, -theta.sin()) * if mirrored { -1.0 } else { 1.0 };
            let w = if Vec3::new(theta.sin(), 0.0, theta.cos()).cross(along).y > 0.0 {
                1.0
            } else {
                -1.0
            };
            t.push([along.x, along.y, along.z, w]);
        }
    }
    let mut indices = vec![];
    for j in 0..nv - 1 {
        for i in 0..nu - 1 {
            let (a, b, c, d) = (
                j * nu + i,
                j * nu + i + 1,
                (j + 1) * nu + i + 1,
                (j + 1) * nu + i,
            );
            indices.extend_from_slice(&[a, b, c, a, c, d]);
        }
    }
    (p, n, uv, t, indices)
}

/// Both cylinders (plain and mirrored uvs) as one glTF file with a normal-mapped material,
/// with or without their `TANGENT`s.
fn cylinders_gltf(with_tangents: bool) -> Value {
    let mut bytes: Vec<u8> = Vec::new();
    let mut views = vec![];
    let mut accessors = vec![];
    let mut primitives = vec![];
    for mirrored in [false, true] {
        let (p, n, uv, t, indices) = cylinder(mirrored);
        let mut push = |data: Vec<u8>, count: usize, kind: &str, component: u32| {
            views.push(json!({"buffer": 0, "byteOffset": bytes.len(), "byteLength": data.len()}));
            let mut a = json!({"bufferView": views.len() - 1, "componentType": component,
                               "count": count, "type": kind});
            if kind == "VEC3" && accessors.len().is_multiple_of(5) {
                a["min"] = json!([0, -1, 0]);
                a["max"] = json!([1, 1, 1]);
            }
            accessors.push(a);
            bytes.extend(data);
            while !bytes.len().is_multiple_of(4) {
                bytes.push(0);
            }
            accessors.len() - 1
        };
        let f = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let count = p.len();
        let ip = push(f(p.as_flattened()), count, "VEC3", 5126);
        let in_ = push(f(n.as_flattened()), count, "VEC3", 5126);
        let iuv = push(f(uv.as_flattened()), count, "VEC2", 5126);
        let it = push(f(t.as_flattened()), count, "VEC4", 5126);
        let ii = push(
            indices.iter().flat_map(|i| i.to_le_bytes()).collect(),
            indices.len(),
            "SCALAR",
            5123,
        );
        let mut attributes = json!({"POSITION": ip, "NORMAL": in_, "TEXCOORD_0": iuv});
        if with_tangents {
            attributes["TANGENT"] = json!(it);
        }
        primitives.push(json!({"attributes": attributes, "indices": ii, "material": 0}));
    }
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": primitives}],
        "materials": [{"normalTexture": {"index": 0}}],
        "textures": [{"source": 0}],
        "images": [{"uri": texel_uri([128, 128, 255, 255])}],
        "buffers": [{"byteLength": bytes.len(),
                     "uri": buffer_uri(&bytes)}],
        "bufferViews": views,
        "accessors": accessors
    })
}

/// The tangents of the two cylinders of `gltf` once loaded: the plain one (u = 0 at its first
/// vertex) first, then the mirrored one.
fn loaded_tangents(gltf: &Value) -> Vec<Vec<Vec4>> {
    let scratch = Scratch::new();
    let path = scratch.scene(gltf);
    let mut world = World::new();
    load_scene(&mut world, s(&path)).unwrap_or_else(|e| panic!("{e}"));
    let mut meshes: Vec<(bool, Vec<Vec4>)> = world
        .query::<&Mesh>()
        .iter(&world)
        .map(|m| (m.0.uvs[0].x > 0.5, m.0.tangents.clone()))
        .collect();
    meshes.sort_by_key(|(mirrored, _)| *mirrored);
    meshes.into_iter().map(|(_, t)| t).collect()
}

#[test]
fn mikktspace_tangents_match_the_files_tangent() {
    let file = loaded_tangents(&cylinders_gltf(true));
    let made = loaded_tangents(&cylinders_gltf(false));
    assert_eq!(file.len(), 2);
    assert_eq!(made.len(), 2);
    for (k, (file, made)) in file.iter().zip(&made).enumerate() {
        let (_, _, _, analytic, _) = cylinder(k == 1);
        assert_eq!(file.len(), analytic.len());
        for (v, ((f, m), a)) in file.iter().zip(made).zip(&analytic).enumerate() {
            assert_eq!(
                *f,
                Vec4::from_array(*a),
                "the file's TANGENT is read as written"
            );
            assert!(
                m.abs_diff_eq(*f, 1e-4),
                "mesh {k} vertex {v}: MikkTSpace {m}, TANGENT {f}"
            );
        }
        // The mirrored uvs flip the bitangent's sign.
        assert!(made.iter().all(|t| t.w == if k == 1 { -1.0 } else { 1.0 }));
    }
}

// ---------------------------------------------------------------------------------------------
// Bad input

#[test]
fn a_bump_texture_index_out_of_range_is_one_clear_error() {
    let e = quad_render_error(
        [128, 128, 128, 255],
        json!({"extras": {"foley": {"kd": 0.3, "bump": {"texture": 4, "scale": 0.01}}}}),
    );
    assert!(
        e.contains("scene.gltf")
            && e.contains("materials[0] \"quad\" extras.foley.bump.texture")
            && e.contains("4")
            && e.contains("out of range"),
        "{e}"
    );
    // A bump map that is there loads, with its texCoord checked.
    let e = quad_render_error(
        [128, 128, 128, 255],
        json!({"extras": {"foley": {"bump": {"texture": 0, "texCoord": 2}}}}),
    );
    assert!(e.contains("TEXCOORD_2"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// The chapter's point: bump mapping needs per-pixel normals

/// `bump-sphere` with `pipeline` at 96 x 96, with its bumps or with their height scaled to 0.
fn bump_sphere(pipeline: PipelineName, bumps: bool) -> Framebuffer {
    let mut world = World::new();
    foley::engine::io::builtin::spawn_bump_sphere(&mut world);
    if !bumps {
        for mut m in world.query::<&mut Material>().iter_mut(&mut world) {
            if let Some(b) = &mut m.textures.bump {
                b.scale = 0.0;
            }
        }
    }
    let mut opts = RenderOptions::new("bump-sphere", pipeline);
    (opts.width, opts.height) = (Some(96), Some(96));
    common::render_with(world, &opts).framebuffer().clone()
}

#[test]
fn only_per_pixel_shading_shows_bumps_smaller_than_the_polygons() {
    let rmse =
        |a: &Framebuffer, b: &Framebuffer| foley::engine::metrics::compare(&a.color, &b.color).rmse;
    let difference = |pipeline| rmse(&bump_sphere(pipeline, true), &bump_sphere(pipeline, false));
    let phong = difference(PipelineName::ZBufferPhong);
    let traced = difference(PipelineName::RayTrace);
    let gouraud = difference(PipelineName::ZBufferGouraud);
    let flat = difference(PipelineName::ZBufferFlat);
    eprintln!(
        "rmse bumps vs none: phong {phong:.4}, raytrace {traced:.4}, gouraud {gouraud:.4}, flat {flat:.4}"
    );
    // The bumps change the per-pixel images a lot, the vertex and polygon images little.
    assert!(phong > 0.03 && traced > 0.03, "{phong} {traced}");
    assert!(
        gouraud < phong / 4.0 && flat < phong / 4.0,
        "{gouraud} {flat} vs {phong}"
    );
}
