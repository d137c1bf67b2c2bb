//! Bicubic Bezier patches and the Utah teapot (issue 11, item 7): exact planes, curves that
//! match their evaluation, a crack-free teapot (rays from inside leave only through its known
//! opening), tessellation that follows the projected size, finite unit normals at the
//! collapsed corners, and bad `extras.foley.bezier` named.

mod common;

use std::collections::{HashMap, HashSet};

use bevy_ecs::prelude::*;
use common::{Scratch, scheduled_builtin};
use foley::engine::accel::{Ray, RayPrecomputed, intersect_triangle};
use foley::engine::bezier::tessellate::{canonical_curve, edge_points};
use foley::engine::bezier::{
    BezierSurface, BicubicPatch, MAX_LEVEL, PatchLevels, flatness_level, patch_levels,
    tessellate_patches,
};
use foley::engine::glam::Vec3;
use foley::engine::io::teapot::utah_teapot;
use foley::engine::report::RenderCounts;
use foley::engine::scene::{Camera, MeshData, Transform};
use foley::pipelines::PipelineName;
use serde_json::json;

/// Levels of every patch to a chord tolerance of `metres`.
fn levels(patches: &[BicubicPatch], metres: f32) -> Vec<PatchLevels> {
    patches
        .iter()
        .map(|p| patch_levels(p, &|b| flatness_level(b, metres)))
        .collect()
}

fn triangles(mesh: &MeshData) -> impl Iterator<Item = [Vec3; 3]> + '_ {
    (0..mesh.triangle_count()).map(|t| mesh.triangle(t))
}

/// A patch whose control net is a bilinear map of four coplanar corners: the surface is that
/// flat quad, so every vertex lies in its plane, every normal is the plane's, the triangles'
/// areas sum to the quad's, and the flatness criterion asks for no subdivision (4 triangles).
#[test]
fn flat_quad_tessellates_to_its_plane_exactly() {
    let (a, b, c) = (
        Vec3::new(0.5, -1.0, 2.0),
        Vec3::new(3.0, 0.5, 1.0),
        Vec3::new(-0.5, 2.0, 2.5),
    );
    let d = b + c - a; // a parallelogram a, b, d, c.
    let corner = |u: f32, v: f32| a.lerp(b, u).lerp(c.lerp(d, u), v);
    let patch = BicubicPatch {
        points: std::array::from_fn(|k| corner((k / 4) as f32 / 3.0, (k % 4) as f32 / 3.0)),
    };
    let normal = (b - a).cross(c - a).normalize();
    let level = levels(&[patch], 1e-4);
    assert_eq!(level[0].edges, [1; 4]);
    let mesh = tessellate_patches(&[patch], &level);
    assert_eq!(mesh.triangle_count(), 4);
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        assert!((*p - a).dot(normal).abs() < 1e-5, "{p} off the plane");
        assert!((*n - normal).length() < 1e-5, "{n} vs {normal}");
    }
    let area: f32 = triangles(&mesh)
        .map(|[p, q, r]| {
            let n = (q - p).cross(r - p);
            assert!(n.dot(normal) > 0.0, "a triangle faces away from P_u x P_v");
            0.5 * n.length()
        })
        .sum();
    let expected = (b - a).cross(c - a).length();
    assert!(
        (area - expected).abs() < 1e-4 * expected,
        "{area} vs {expected}"
    );
}

/// A quarter cylinder of radius r from the standard cubic arc (inner control points at
/// k = 4/3 tan(pi/8) along the tangents): every vertex is the patch's own evaluation at its
/// (u, v), within the arc's known radial error 2.7e-4 r of the cylinder, with the radial normal;
/// every triangle's centroid is within the chord tolerance (plus that error) of it.
#[test]
fn cylinder_patch_matches_its_evaluation() {
    let (r, h, k) = (
        2.0_f32,
        3.0_f32,
        4.0 / 3.0 * (std::f32::consts::PI / 8.0).tan(),
    );
    let arc = [
        Vec3::new(r, 0.0, 0.0),
        Vec3::new(r, r * k, 0.0),
        Vec3::new(r * k, r, 0.0),
        Vec3::new(0.0, r, 0.0),
    ];
    // u around the axis, v along it (z): P_u x P_v = tangent x z points outwards.
    let patch = BicubicPatch {
        points: std::array::from_fn(|m| arc[m / 4] + Vec3::Z * (h * (m % 4) as f32 / 3.0)),
    };
    let tolerance = 1e-3;
    let level = levels(&[patch], tolerance);
    let mesh = tessellate_patches(&[patch], &level);
    assert!(level[0].n_u > 4, "{:?}", level[0]);
    let radial_error = 2.8e-4 * r;
    for ((p, n), uv) in mesh.positions.iter().zip(&mesh.normals).zip(&mesh.uvs) {
        let evaluated = patch.evaluate(uv.x, uv.y);
        assert!(
            (*p - evaluated.position).length() < 1e-6,
            "{p} vs {}",
            evaluated.position
        );
        let radius = p.truncate().length();
        assert!((radius - r).abs() < radial_error, "radius {radius}");
        // Perpendicular to the axis, and radial up to the cubic arc's tangent error (its
        // direction strays from the circle's by up to ~1.3e-3 rad).
        let radial = Vec3::new(p.x, p.y, 0.0).normalize();
        assert!(
            n.z.abs() < 1e-6 && (*n - radial).length() < 2e-3,
            "{n} vs {radial}"
        );
    }
    for [p, q, s] in triangles(&mesh) {
        let centroid = (p + q + s) / 3.0;
        let radius = centroid.truncate().length();
        assert!(
            r - radius <= tolerance + radial_error && radius - r <= radial_error,
            "centroid radius {radius}"
        );
    }
}

/// The teapot's patch edges by position: how many patches run along each (non-degenerate)
/// control curve, in canonical form.
fn patch_edges(patches: &[BicubicPatch]) -> HashMap<[[u32; 3]; 4], usize> {
    let mut uses = HashMap::new();
    for p in patches {
        for b in [p.row(0), p.row(3), p.column(0), p.column(3)] {
            if b.iter().all(|x| *x == b[0]) {
                continue; // collapsed to a point (lid knob, bottom centre)
            }
            let key = canonical_curve(&b)
                .0
                .map(|x| x.to_array().map(f32::to_bits));
            *uses.entry(key).or_insert(0) += 1;
        }
    }
    uses
}

fn bits(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}

/// Every tessellated edge of the teapot is used by at most two triangles, and by one only on
/// the patch edges no other patch shares (the lid's rim, the body's rim, the spout's tip, the
/// ends of the handle and spout inside the body): on a shared patch edge both patches place
/// the same vertices, so there is no crack. Checked at three tolerances.
#[test]
fn teapot_tessellation_has_no_cracks() {
    let teapot = utah_teapot();
    let patches = teapot.local_patches();
    let uses = patch_edges(&patches);
    assert!(
        uses.values().all(|n| *n <= 2),
        "a patch edge shared by three patches"
    );
    let open: Vec<[Vec3; 4]> = patches
        .iter()
        .flat_map(|p| [p.row(0), p.row(3), p.column(0), p.column(3)])
        .filter(|b| {
            let key = canonical_curve(b).0.map(bits);
            uses.get(&key) == Some(&1)
        })
        .collect();
    // Newell's data: 12 shared-by-one curves (lid rim 4, body rim 4, spout tip 2... ) vary by
    // how the spout and handle meet the body; what matters is that they exist and are few.
    assert!(
        !open.is_empty() && open.len() < 40,
        "{} open curves",
        open.len()
    );
    for tolerance in [3e-2, 1e-2, 2e-3] {
        let level = levels(&patches, tolerance);
        let mesh = tessellate_patches(&patches, &level);
        let mut edges: HashMap<([u32; 3], [u32; 3]), usize> = HashMap::new();
        for [a, b, c] in triangles(&mesh) {
            for (p, q) in [(a, b), (b, c), (c, a)] {
                let (p, q) = (bits(p), bits(q));
                *edges
                    .entry(if p < q { (p, q) } else { (q, p) })
                    .or_insert(0) += 1;
            }
        }
        // The vertices the open curves get at their level.
        let boundary: HashSet<[u32; 3]> = open
            .iter()
            .flat_map(|b| edge_points(b, flatness_level(&canonical_curve(b).0, tolerance)))
            .map(bits)
            .collect();
        let mut once = 0;
        for ((p, q), n) in &edges {
            assert!(*n <= 2, "{tolerance}: an edge used {n} times");
            if *n == 1 {
                once += 1;
                assert!(
                    boundary.contains(p) && boundary.contains(q),
                    "{tolerance}: a crack at {p:?}-{q:?}, off every open patch edge"
                );
            }
        }
        let expected: u32 = open
            .iter()
            .map(|b| flatness_level(&canonical_curve(b).0, tolerance))
            .sum();
        assert_eq!(once, expected as usize, "{tolerance}");
    }
}

/// Rays cast from points inside the body, with the ray tracer's watertight triangle test,
/// either hit the teapot or leave through its one real opening: the gap at y = 2.4 between
/// the lid's rim (r = 1.3) and the body's (r = 1.4). A crack anywhere else lets rays out.
#[test]
fn rays_from_inside_leave_only_through_the_lids_gap() {
    let teapot = utah_teapot();
    let patches = teapot.local_patches();
    let mesh = tessellate_patches(&patches, &levels(&patches, 1e-2));
    let tris: Vec<[Vec3; 3]> = triangles(&mesh).collect();
    let directions = 400;
    let (mut escaped, mut through_gap) = (0, 0);
    for origin in [
        Vec3::new(0.0, 1.2, 0.0),
        Vec3::new(0.7, 0.4, -0.5),
        Vec3::new(-1.2, 1.9, 0.3),
    ] {
        for k in 0..directions {
            // Fibonacci sphere.
            let z = 1.0 - 2.0 * (k as f32 + 0.5) / directions as f32;
            let phi = k as f32 * 2.399_963;
            let s = (1.0 - z * z).sqrt();
            let d = Vec3::new(s * phi.cos(), z, s * phi.sin());
            let ray = RayPrecomputed::new(&Ray::new(origin, d, 0.0, f32::INFINITY).unwrap());
            let hit = tris
                .iter()
                .any(|t| intersect_triangle(&ray, *t, f32::INFINITY).is_some());
            if !hit {
                escaped += 1;
                // Where it crosses y = 2.4, it must be in the annulus 1.3 <= r <= 1.4.
                let t = (2.4 - origin.y) / d.y;
                let at = origin + t * d;
                let r = Vec3::new(at.x, 0.0, at.z).length();
                assert!(
                    d.y > 0.0 && (1.29..=1.41).contains(&r),
                    "a ray from {origin} along {d} escaped at radius {r}"
                );
                through_gap += 1;
            }
        }
    }
    assert_eq!(escaped, through_gap);
    assert!(escaped < 3 * directions / 20, "{escaped} escaped");
}

/// Normals are finite and unit everywhere, and at the two collapsed corners (the lid's knob
/// and the bottom's centre, where P_v = 0) they point straight up and down.
#[test]
fn normals_are_unit_at_the_collapsed_corners() {
    let teapot = utah_teapot();
    let patches = teapot.local_patches();
    let (mut knob, mut bottom) = (0, 0);
    for tolerance in [5e-2, 5e-3] {
        let mesh = tessellate_patches(&patches, &levels(&patches, tolerance));
        for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
            assert!(
                n.is_finite() && (n.length() - 1.0).abs() < 1e-4,
                "{n} at {p}"
            );
            if (*p - Vec3::new(0.0, 3.15, 0.0)).length() < 1e-6 {
                assert!((*n - Vec3::Y).length() < 1e-3, "knob {n}");
                knob += 1;
            }
            if p.length() < 1e-6 {
                assert!((*n - Vec3::NEG_Y).length() < 1e-3, "bottom {n}");
                bottom += 1;
            }
        }
    }
    assert!(knob >= 8 && bottom >= 8, "{knob} {bottom}");
}

fn move_camera(world: &mut World, eye: Vec3) {
    for mut t in world
        .query_filtered::<&mut Transform, With<Camera>>()
        .iter_mut(world)
    {
        *t = Transform::looking_at(eye, Vec3::new(0.2, 1.2, 0.0), Vec3::Y);
    }
}

fn counts(world: &World) -> (u64, u64) {
    let c = world.resource::<RenderCounts>();
    (c.get("bezier_triangles"), c.get("bezier_retessellated"))
}

/// zbuffer-phong tessellates by projected size: nearer cameras give more triangles, a bound
/// holds however near (the camera inside the pot), an unchanged or barely moved view keeps the
/// tessellation, and a halved distance makes a new one.
#[test]
fn triangle_count_follows_the_projected_size() {
    let (mut world, mut recipe) = scheduled_builtin("teapot", PipelineName::ZBufferPhong, 128);
    let direction = Vec3::new(4.3, 3.8, 8.0).normalize();
    let target = Vec3::new(0.2, 1.2, 0.0);
    let mut previous = 0;
    for distance in [80.0, 40.0, 20.0, 10.0, 5.0] {
        move_camera(&mut world, target + distance * direction);
        recipe.run(&mut world);
        let (triangles, retessellated) = counts(&world);
        assert_eq!(retessellated, 1, "{distance}");
        assert!(
            triangles > previous,
            "{distance}: {triangles} after {previous}"
        );
        previous = triangles;
    }
    recipe.run(&mut world);
    assert_eq!(counts(&world), (previous, 0), "an unchanged view");
    move_camera(&mut world, target + 5.05 * direction);
    recipe.run(&mut world);
    assert_eq!(counts(&world).1, 0, "a 1 % move");
    move_camera(&mut world, Vec3::new(0.0, 1.0, 0.0));
    recipe.run(&mut world);
    let bound = 32 * 2 * u64::from(MAX_LEVEL * MAX_LEVEL);
    let (inside, _) = counts(&world);
    assert!(inside >= previous && inside <= bound, "{inside} > {bound}");
}

/// raytrace tessellates to a world tolerance: the same triangles from far and near.
#[test]
fn raytrace_tessellation_is_view_independent() {
    let (mut world, mut recipe) = scheduled_builtin("teapot", PipelineName::RayTrace, 16);
    let target = Vec3::new(0.2, 1.2, 0.0);
    move_camera(&mut world, target + Vec3::new(0.0, 0.0, 60.0));
    recipe.run(&mut world);
    let (far, retessellated) = counts(&world);
    assert_eq!(retessellated, 1);
    move_camera(&mut world, target + Vec3::new(0.0, 0.0, 6.0));
    recipe.run(&mut world);
    assert_eq!(counts(&world), (far, 0));
    assert!(
        recipe
            .left_out
            .iter()
            .any(|l| l.system == "tessellate_bezier_for_view")
    );
}

fn bezier_scene(bezier: serde_json::Value) -> serde_json::Value {
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "pot", "extras": {"foley": {"bezier": bezier}}}]
    })
}

fn quad_points() -> serde_json::Value {
    let points: Vec<[f32; 3]> = (0..16)
        .map(|k| [(k / 4) as f32, 0.0, -((k % 4) as f32)])
        .collect();
    json!(points)
}

/// A valid `extras.foley.bezier` loads as a surface with its mesh; bad ones are one error
/// naming the node and the key.
#[test]
fn bezier_extras_load_and_bad_ones_name_the_node() {
    let scratch = Scratch::new();
    let good = scratch.scene(&bezier_scene(json!({
        "control_points": quad_points(),
        "patches": [(0..16).collect::<Vec<u32>>()],
    })));
    let mut world = World::new();
    foley::engine::io::load_scene(&mut world, good.to_str().unwrap()).expect("a valid surface");
    let surfaces: Vec<usize> = world
        .query::<&BezierSurface>()
        .iter(&world)
        .map(|s| s.patches.len())
        .collect();
    assert_eq!(surfaces, [1]);
    let zeros = vec![0u32; 16];
    let cases = [
        (
            json!({"control_points": quad_points(), "patches": [(1..17).collect::<Vec<u32>>()]}),
            "index 16 is out of range",
        ),
        (
            json!({"control_points": quad_points(), "patches": [[0, 1, 2]]}),
            "patches[0]",
        ),
        (
            json!({"control_points": [[0.0, 1.0]], "patches": [zeros]}),
            "control_points[0]",
        ),
        (
            json!({"control_points": [[0.0, 1e39, 0.0]], "patches": [zeros]}),
            "finite",
        ),
        (json!({"patches": [zeros]}), "control_points"),
        (
            json!({"control_points": quad_points(), "patches": [(0..16).collect::<Vec<u32>>()], "material": 3}),
            "material",
        ),
    ];
    for (bezier, expected) in cases {
        let path = scratch.scene(&bezier_scene(bezier.clone()));
        let mut world = World::new();
        let error = foley::engine::io::load_scene(&mut world, path.to_str().unwrap())
            .err()
            .unwrap_or_else(|| panic!("{bezier} loaded"))
            .to_string();
        assert!(
            error.contains(r#"nodes[0] "pot" extras.foley.bezier"#) && error.contains(expected),
            "{bezier}: {error}"
        );
    }
}
