//! Displacement maps (FvDFH 16.3.3's "other approaches"; Cook 1984): the surface itself moves
//! along its normal by D = scale x texel. A linear ramp raises a plane and tilts its normals by
//! the closed form; a zero height changes nothing; a constant height grows a sphere by exactly
//! that; vertices at one position move together (no cracks at seams, poles or Bezier patch
//! edges); the system re-displaces only what changed and never displaces twice; every pipeline
//! draws the displaced silhouette; bad `extras.foley.displacement` is one clear error.

mod common;

use std::sync::Arc;

use bevy_ecs::prelude::*;
use common::quad_gltf::{quad_gltf, quad_render_error};
use common::{Scratch, render, s, scheduled_builtin};
use foley::engine::displacement::{Displacement, displace_surfaces, displaced_mesh, subdivide};
use foley::engine::glam::Vec3;
use foley::engine::io::builtin::bump_sphere_height_map;
use foley::engine::io::load_scene;
use foley::engine::io::primitives::{grid_plane, uv_sphere};
use foley::engine::report::RenderCounts;
use foley::engine::scene::{Framebuffer, Mesh, MeshData};
use foley::engine::texture::{TexelEncoding, Texture, TextureMap, Wrap};
use foley::pipelines::PipelineName;
use serde_json::json;

/// A 256 x 1 linear ramp along u (texel x has code x), clamped at its ends.
fn ramp() -> TextureMap {
    let texels = (0..256u32).map(|x| [x as u8, 0, 0, 255]).collect();
    let texture = Texture::from_rgba8("ramp", 256, 1, texels, TexelEncoding::Linear);
    let mut map = TextureMap::new(Arc::new(texture));
    map.sampler.wrap_s = Wrap::ClampToEdge;
    map
}

/// The `bump-sphere` egg-crate height map.
fn egg_crate() -> TextureMap {
    TextureMap::new(Arc::new(bump_sphere_height_map()))
}

/// A 1 x 1 map of `code`.
fn constant(code: u8) -> TextureMap {
    let texture = Texture::from_rgba8(
        "constant",
        1,
        1,
        vec![[code, 0, 0, 255]],
        TexelEncoding::Linear,
    );
    TextureMap::new(Arc::new(texture))
}

fn displacement(map: TextureMap, scale: f32, subdivide: u32) -> Displacement {
    Displacement {
        map,
        scale,
        subdivide,
    }
}

#[test]
fn a_linear_ramp_raises_the_plane_and_tilts_its_normals_by_the_closed_form() {
    let (side, scale) = (2.0f32, 0.5f32);
    let plane = grid_plane(side, side, 16, 16);
    let out = displaced_mesh(&plane, &displacement(ramp(), scale, 0));
    // Bilinear between texel centres, and every mip level of a ramp is the same ramp:
    // B(u) = (256 u - 0.5) / 255 away from the clamped ends.
    let height = |u: f32| scale * (256.0 * u - 0.5) / 255.0;
    let slope = scale * (256.0 / 255.0) / side;
    let expected_normal = Vec3::new(-slope, 1.0, 0.0).normalize();
    let mut checked = 0;
    for (v, (p, n)) in out.positions.iter().zip(&out.normals).enumerate() {
        let (p0, uv) = (plane.positions[v], plane.uvs[v]);
        assert!(
            (p.x - p0.x).abs() < 1e-6 && (p.z - p0.z).abs() < 1e-6,
            "moved off the normal"
        );
        // Interior vertices: their lookups and their neighbours' stay off the clamped ends.
        if uv.x > 1.5 / 16.0 && uv.x < 14.5 / 16.0 {
            // Mip levels are stored as 8-bit codes: half a code of rounding.
            assert!(
                (p.y - height(uv.x)).abs() < scale * 0.6 / 255.0,
                "y {} at u {}, want {}",
                p.y,
                uv.x,
                height(uv.x)
            );
            assert!(
                n.dot(expected_normal) > 1.0 - 1e-5,
                "normal {n} at u {}, want {expected_normal}",
                uv.x
            );
            checked += 1;
        }
    }
    assert!(checked > 150, "{checked} vertices checked");
}

#[test]
fn a_zero_displacement_changes_nothing() {
    let sphere = uv_sphere(1.0, 12, 24);
    let out = displaced_mesh(&sphere, &displacement(egg_crate(), 0.0, 0));
    assert_eq!(out.indices, sphere.indices);
    for (a, b) in out.positions.iter().zip(&sphere.positions) {
        assert_eq!(a, b);
    }
    for (a, b) in out.normals.iter().zip(&sphere.normals) {
        assert!(a.dot(*b) > 1.0 - 1e-4, "{a} against {b}");
    }
}

#[test]
fn a_constant_height_grows_a_sphere_by_exactly_that() {
    let sphere = uv_sphere(1.0, 12, 24);
    let d = 0.1;
    let out = displaced_mesh(&sphere, &displacement(constant(255), d, 1));
    let before = subdivide(&sphere, 1);
    assert_eq!(out.triangle_count(), 4 * sphere.triangle_count());
    for ((p, n), p0) in out
        .positions
        .iter()
        .zip(&out.normals)
        .zip(&before.positions)
    {
        assert!(
            (p.length() - (p0.length() + d)).abs() < 1e-5,
            "|p| {} from {}",
            p.length(),
            p0.length()
        );
        assert!(n.dot(p.normalize()) > 0.995, "normal {n} at {p}");
    }
}

/// Every group of vertices that shared a position in `before` shares one in `after`.
fn assert_closed(before: &MeshData, after: &MeshData, what: &str) {
    use std::collections::HashMap;
    let mut at: HashMap<[u32; 3], Vec3> = HashMap::new();
    let mut groups = 0;
    for (p0, p) in before.positions.iter().zip(&after.positions) {
        let key = (*p0 + Vec3::ZERO).to_array().map(f32::to_bits);
        match at.get(&key) {
            Some(q) => {
                assert_eq!(q, p, "{what}: a crack at {p0}");
                groups += 1;
            }
            None => {
                at.insert(key, *p);
            }
        }
    }
    assert!(groups > 0, "{what}: no shared positions to check");
}

#[test]
fn vertices_at_one_position_move_together_at_seams_poles_and_creases() {
    // The sphere's uv seam and poles (many uvs at one point) and a cube's creases.
    let map = egg_crate();
    let sphere = subdivide(&uv_sphere(1.0, 12, 24), 1);
    let out = displaced_mesh(&sphere, &displacement(map.clone(), 0.2, 0));
    assert_closed(&sphere, &out, "uv sphere");
    let cube = subdivide(&foley::engine::io::primitives::cuboid(Vec3::ONE), 2);
    let out = displaced_mesh(&cube, &displacement(map, 0.2, 0));
    assert_closed(&cube, &out, "cube");
}

#[test]
fn the_displaced_teapot_has_no_cracks_between_patches() {
    let (mut world, mut recipe) = scheduled_builtin("teapot", PipelineName::RayTrace, 16);
    let map = egg_crate();
    let surfaces: Vec<Entity> = world
        .query_filtered::<Entity, With<foley::engine::bezier::BezierSurface>>()
        .iter(&world)
        .collect();
    assert!(!surfaces.is_empty());
    // The recipe was built without displacement: run its tessellation, then displace by hand.
    recipe.run(&mut world);
    for e in surfaces {
        let source = world.get::<Mesh>(e).expect("a mesh").0.clone();
        let out = displaced_mesh(&source, &displacement(map.clone(), 0.05, 0));
        assert_closed(&source, &out, "teapot");
    }
}

/// The displaced sphere's mesh and the `displaced_meshes` count after one run of `recipe`.
fn run_and_read(
    world: &mut World,
    recipe: &mut foley::engine::recipe::Recipe,
) -> (Arc<MeshData>, u64) {
    recipe.run(world);
    let mesh = world
        .query_filtered::<&Mesh, With<Displacement>>()
        .single(world)
        .expect("one displaced mesh")
        .0
        .clone();
    (
        mesh,
        world.resource::<RenderCounts>().get("displaced_meshes"),
    )
}

#[test]
fn the_system_displaces_what_changed_once_and_never_twice() {
    let (mut world, mut recipe) =
        scheduled_builtin("displaced-sphere", PipelineName::ZBufferPhong, 32);
    let (first, count) = run_and_read(&mut world, &mut recipe);
    assert_eq!(count, 1);
    // Nothing changed: reused.
    let (again, count) = run_and_read(&mut world, &mut recipe);
    assert_eq!(count, 0);
    assert!(Arc::ptr_eq(&first, &again));
    // A new schedule over the same world (a game switching pipelines) displaces the source
    // again, not the displaced mesh: the same positions.
    let features = foley::render::features_of(&mut world);
    let mut other =
        foley::pipelines::build_recipe(PipelineName::RayTrace, &features).expect("recipe");
    other
        .schedule
        .initialize(&mut world)
        .expect("no ambiguities");
    let (rebuilt, count) = run_and_read(&mut world, &mut other);
    assert_eq!(count, 1);
    assert_eq!(rebuilt.positions, first.positions);
    // A changed map re-displaces; a new mesh written by the game is the new source.
    let e = world
        .query_filtered::<Entity, With<Displacement>>()
        .single(&world)
        .expect("one");
    world.get_mut::<Displacement>(e).expect("there").scale = 0.0;
    let (flat, count) = run_and_read(&mut world, &mut other);
    assert_eq!(count, 1);
    let radius = |m: &MeshData| {
        m.positions
            .iter()
            .map(|p| (*p).length())
            .fold(0.0f32, f32::max)
    };
    assert!(
        (radius(&flat) - 1.0).abs() < 1e-4,
        "scale 0 gives the unit sphere: {}",
        radius(&flat)
    );
    world.get_mut::<Mesh>(e).expect("there").0 = Arc::new(uv_sphere(2.0, 12, 24));
    let (big, count) = run_and_read(&mut world, &mut other);
    assert_eq!(count, 1);
    assert!(
        (radius(&big) - 2.0).abs() < 1e-4,
        "the new source: {}",
        radius(&big)
    );
}

/// Pixels of the black sky (the upper rows) that something covers.
fn sky_covered(fb: &Framebuffer) -> Vec<bool> {
    let rows = fb.height * 2 / 5;
    (0..rows * fb.width)
        .map(|i| fb.color[i as usize].max_element() > 1e-3)
        .collect()
}

#[test]
fn every_pipeline_draws_the_displaced_silhouette() {
    let scene = |scale: f32| {
        let mut world = World::new();
        load_scene(&mut world, "displaced-sphere").expect("built in");
        for mut d in world.query::<&mut Displacement>().iter_mut(&mut world) {
            d.scale = scale;
        }
        for mut c in world
            .query::<&mut foley::engine::scene::Camera>()
            .iter_mut(&mut world)
        {
            (c.width, c.height) = (120, 90);
        }
        world
    };
    let reference = sky_covered(render(scene(0.12), PipelineName::RayTrace).framebuffer());
    let round = sky_covered(render(scene(0.0), PipelineName::RayTrace).framebuffer());
    let count = |m: &[bool]| m.iter().filter(|&&c| c).count();
    // The bumps stand out of the sky.
    assert!(
        count(&reference) > count(&round) + 20,
        "{} against {}",
        count(&reference),
        count(&round)
    );
    for pipeline in [
        PipelineName::ZBufferPhong,
        PipelineName::ZBufferGouraud,
        PipelineName::BspPhong,
    ] {
        let out = render(scene(0.12), pipeline);
        assert_eq!(
            out.report.counts.get("displaced_meshes"),
            Some(&1),
            "{pipeline}"
        );
        let mask = sky_covered(out.framebuffer());
        let differ = mask.iter().zip(&reference).filter(|(a, b)| a != b).count();
        // Only edge pixels may differ (the pipelines sample pixel centres alike).
        assert!(
            differ * 20 < count(&reference),
            "{pipeline}: {differ} of {} sky pixels differ",
            count(&reference)
        );
    }
}

// ---------------------------------------------------------------------------------------------
// From a file

/// Runs `displace_surfaces` alone over `world`.
fn displace(world: &mut World) {
    world.insert_resource(RenderCounts::default());
    let mut schedule = Schedule::default();
    schedule.add_systems(displace_surfaces);
    schedule.run(world);
}

#[test]
fn a_displacement_map_read_from_a_file_moves_the_quad() {
    let scratch = Scratch::new();
    let gltf = quad_gltf(
        [51, 0, 0, 255],
        json!({"extras": {"foley": {"displacement": {"texture": 0, "scale": 0.5, "subdivide": 2}}}}),
        Vec3::Z,
    );
    let path = scratch.scene(&gltf);
    let mut world = World::new();
    load_scene(&mut world, s(&path)).expect("loads");
    displace(&mut world);
    let mesh = world
        .query_filtered::<&Mesh, With<Displacement>>()
        .single(&world)
        .expect("one")
        .0
        .clone();
    assert_eq!(mesh.triangle_count(), 2 * 16);
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        assert!((p.z - 0.5 * 51.0 / 255.0).abs() < 1e-5, "z {}", p.z);
        assert!(n.dot(Vec3::Z) > 1.0 - 1e-5);
    }
}

/// `foley render` of the quad with `displacement`: the single error line on stderr.
fn render_error(displacement: serde_json::Value) -> String {
    quad_render_error(
        [128, 0, 0, 255],
        json!({"extras": {"foley": {"displacement": displacement}}}),
    )
}

#[test]
fn bad_displacement_extras_are_one_clear_error() {
    let e = render_error(json!({"texture": 3, "scale": 0.1}));
    assert!(
        e.contains("scene.gltf")
            && e.contains("materials[0] \"quad\" extras.foley.displacement.texture")
            && e.contains("out of range"),
        "{e}"
    );
    let e = render_error(json!({"texture": 0, "subdivide": 7}));
    assert!(
        e.contains("extras.foley.displacement.subdivide") && e.contains('7'),
        "{e}"
    );
    let e = render_error(json!({"texture": 0, "texCoord": 1}));
    assert!(
        e.contains("extras.foley.displacement") && e.contains("TEXCOORD_1"),
        "{e}"
    );
    let e = render_error(json!({"texture": 0, "scale": "big"}));
    assert!(e.contains("extras.foley.displacement.scale"), "{e}");
}
