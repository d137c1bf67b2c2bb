//! The ray-tracing pipeline against closed forms (issue 3): mirrors, Snell's lateral shift,
//! nested media, the emitting mirror sphere's geometric series, agreement with `zbuffer-phong`,
//! watertightness and self-intersection at every scale, reuse, determinism, progressive
//! refinement and adaptive supersampling.

mod common;

use std::f32::consts::PI;

use bevy_ecs::prelude::*;
use common::*;
use foley::engine::accel::{Ray, SceneBvh, offset_ray_origin, point_error};
use foley::engine::batch::WorldBatch;
use foley::engine::glam::{Quat, Vec3};
use foley::engine::io::load_scene;
use foley::engine::io::primitives::{cuboid, uv_sphere};
use foley::engine::metrics::{compare, compare_masked};
use foley::engine::raster::sampling::hash64;
use foley::engine::report::RenderCounts;
use foley::engine::scene::{
    Camera, DirectionalLight, Framebuffer, Material, Transform, TransparencyMode, View,
};
use foley::pipelines::PipelineName;
use foley::{RenderOptions, render};

const RT: PipelineName = PipelineName::RayTrace;

fn opts(settings: &[(&str, &str)]) -> RenderOptions {
    let mut o = RenderOptions::new("test", RT);
    for (k, v) in settings {
        o.settings.insert((*k).to_owned(), (*v).to_owned());
    }
    o
}

fn emitter(emission: Vec3) -> Material {
    Material {
        name: "emitter".into(),
        od: Vec3::ZERO,
        kd: 0.0,
        emission,
        ..Material::default()
    }
}

fn mirror(kr: f32) -> Material {
    Material {
        name: "mirror".into(),
        od: Vec3::ONE,
        kd: 0.0,
        ks: 0.0,
        kr,
        ..Material::default()
    }
}

fn glass(eta: f32) -> Material {
    Material {
        name: "glass".into(),
        od: Vec3::ONE,
        kd: 0.0,
        ks: 0.0,
        kr: 0.0,
        kt: 1.0,
        ot: Vec3::ONE,
        eta,
        transparency: TransparencyMode::Refractive,
        ..Material::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Mirror

/// An orthographic camera looks down -Z at a mirror (k_r = 1, k_d = k_s = 0) filling the view;
/// behind the camera, four emitting quadrants of different colours face the mirror. Each ray
/// comes straight back, so pixel (x, y) shows exactly the quadrant behind it: L_e, per pixel.
#[test]
fn a_perfect_mirror_shows_the_reflected_scene_exactly() {
    let colours = [
        (Vec3::new(-0.5, 0.5, 4.0), Vec3::new(1.0, 0.0, 0.0)),
        (Vec3::new(0.5, 0.5, 4.0), Vec3::new(0.0, 1.0, 0.0)),
        (Vec3::new(-0.5, -0.5, 4.0), Vec3::new(0.0, 0.0, 1.0)),
        (Vec3::new(0.5, -0.5, 4.0), Vec3::new(0.5, 0.25, 2.0)),
    ];
    let build = || {
        let mut world = World::new();
        spawn_mesh(
            &mut world,
            quad_z(4.0, true),
            Transform::IDENTITY,
            mirror(1.0),
        );
        for (centre, e) in colours {
            spawn_mesh(
                &mut world,
                quad_z(1.0, false),
                Transform::from_translation(centre),
                emitter(e),
            );
        }
        ortho_camera(
            &mut world,
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::ZERO,
            Vec3::Y,
            1.0,
            32,
            32,
        );
        world
    };
    let scaled = render_with(build(), &opts(&[("distance_scaling", "true")]));
    let out = render_with(build(), &opts(&[]));
    let fb = out.framebuffer();
    assert_finite_non_negative(fb, "mirror");
    // The seed's option: I_r times 1/distance (the emitters are 4 m from the mirror).
    for (a, b) in scaled.framebuffer().color.iter().zip(&fb.color) {
        assert!(
            (*a - *b * 0.25).abs().max_element() < 1e-6,
            "{a} vs {b} / 4"
        );
    }
    for y in 0..32u32 {
        for x in 0..32u32 {
            let wx = (x as f32 + 0.5) / 16.0 - 1.0;
            let wy = 1.0 - (y as f32 + 0.5) / 16.0;
            let expected = colours
                .iter()
                .find(|(c, _)| (wx - c.x).abs() < 0.5 && (wy - c.y).abs() < 0.5)
                .map_or(Vec3::ZERO, |(_, e)| *e);
            assert_eq!(fb.pixel(x, y), expected, "pixel ({x}, {y})");
        }
    }
    assert_eq!(out.report.counts["reflected_rays"], 32 * 32);
}

// ---------------------------------------------------------------------------------------------
// Snell's law: the lateral shift of a slab

/// The x where an emitting half-plane (x < 0 at z = -3) ends, seen through `slabs` (each a
/// thickness and a material, all rotated by `theta` about +Y, nested about the origin) by an
/// orthographic camera along -Z: measured from the covered fraction of one row.
fn edge_through_slabs(theta: f32, slabs: &[(f32, Material)]) -> f32 {
    let mut world = World::new();
    spawn_mesh(
        &mut world,
        quad_z(4.0, true),
        Transform::from_translation(Vec3::new(-2.0, 0.0, -3.0)),
        emitter(Vec3::ONE),
    );
    for (thickness, material) in slabs {
        spawn_mesh(
            &mut world,
            cuboid(Vec3::new(2.5, 2.5, 0.5 * thickness)),
            Transform {
                rotation: Quat::from_rotation_y(theta),
                ..Transform::IDENTITY
            },
            material.clone(),
        );
    }
    let (w, h) = (400u32, 4u32);
    let half = 0.5 * h as f32 / w as f32;
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 0.0, 5.0),
        Vec3::ZERO,
        Vec3::Y,
        half,
        w,
        h,
    );
    let mut o = opts(&[]);
    o.spp = 16;
    let out = render_with(world, &o);
    let fb = out.framebuffer();
    assert_finite_non_negative(fb, "slab");
    let covered: f32 = (0..w).map(|x| fb.pixel(x, 1).x).sum();
    // The view spans x in [-0.5, 0.5]: the edge sits `covered` pixels from the left.
    -0.5 + covered / w as f32
}

/// `t sin(theta - theta_t) / cos theta_t`, `sin theta_t = sin theta / eta`.
fn lateral_shift(thickness: f32, theta: f32, eta: f32) -> f32 {
    let theta_t = (theta.sin() / eta).asin();
    thickness * (theta - theta_t).sin() / theta_t.cos()
}

#[test]
fn a_glass_slab_displaces_a_line_by_snells_lateral_shift() {
    let theta = 40f32.to_radians();
    let px = 1.0 / 400.0;
    for eta in [1.0f32, 1.5, 3.34] {
        let expected = lateral_shift(0.5, theta, eta);
        let plus = edge_through_slabs(theta, &[(0.5, glass(eta))]);
        let minus = edge_through_slabs(-theta, &[(0.5, glass(eta))]);
        // Symmetric about the unbent edge at x = 0, in opposite directions.
        assert!(
            (plus.abs() - expected).abs() < px && (minus.abs() - expected).abs() < px,
            "eta {eta}: shifts {plus}, {minus}, expected +-{expected}"
        );
        assert!(eta == 1.0 || plus * minus < 0.0, "eta {eta}: same side");
    }
}

/// A water slab (eta 1.33, 0.2 thick) inside a glass slab (eta 1.5, 0.5 thick): leaving the
/// water the ray enters glass again, not air. The shift is the sum over the layers.
#[test]
fn nested_dielectrics_bend_by_the_medium_around_them() {
    let theta = 35f32.to_radians();
    let expected = lateral_shift(0.3, theta, 1.5) + lateral_shift(0.2, theta, 1.33);
    let measured = edge_through_slabs(theta, &[(0.5, glass(1.5)), (0.2, glass(1.33))]);
    assert!(
        (measured.abs() - expected).abs() < 1.0 / 400.0,
        "nested: {measured} vs {expected}"
    );
}

// ---------------------------------------------------------------------------------------------
// Recursion depth

/// Inside an emitting mirror sphere (L_e, k_r, k_d = 0), every ray bounces forever: at depth
/// D the pixel is `L_e (1 - k_r^(D+1)) / (1 - k_r)`.
#[test]
fn an_emitting_mirror_sphere_seen_from_inside_sums_the_geometric_series() {
    for kr in [0.5f32, 0.9] {
        for depth in [0u32, 1, 2, 5, 12] {
            let mut world = World::new();
            let le = Vec3::new(1.0, 0.5, 0.25);
            spawn_mesh(
                &mut world,
                uv_sphere(1.0, 24, 32),
                Transform::IDENTITY,
                Material {
                    emission: le,
                    double_sided: true,
                    ..mirror(kr)
                },
            );
            perspective_camera(
                &mut world,
                Vec3::ZERO,
                Vec3::NEG_Z,
                Vec3::Y,
                1.0,
                0.01,
                8,
                8,
            );
            let d = depth.to_string();
            let out = render_with(world, &opts(&[("max_depth", &d), ("min_weight", "0")]));
            let expected = le * (1.0 - kr.powi(depth as i32 + 1)) / (1.0 - kr);
            for c in &out.framebuffer().color {
                assert!(
                    rel_diff(*c, expected, 1e-6) < 1e-5,
                    "k_r {kr}, D {depth}: {c} vs {expected}"
                );
            }
            let limited = out.report.counts["depth_limited_rays"];
            assert_eq!(
                limited, 64,
                "k_r {kr}, D {depth}: every ray stopped at the limit"
            );
        }
    }
}

/// The weight cut-off ends the tree early: k_r = 0.5 and min_weight 0.1 stop after 3 bounces
/// (0.5^4 < 0.1), whatever the depth limit.
#[test]
fn the_weight_cut_off_bounds_the_tree() {
    let mut world = World::new();
    spawn_mesh(
        &mut world,
        uv_sphere(1.0, 12, 16),
        Transform::IDENTITY,
        Material {
            emission: Vec3::ONE,
            double_sided: true,
            ..mirror(0.5)
        },
    );
    perspective_camera(
        &mut world,
        Vec3::ZERO,
        Vec3::NEG_Z,
        Vec3::Y,
        1.0,
        0.01,
        4,
        4,
    );
    let out = render_with(world, &opts(&[("max_depth", "64"), ("min_weight", "0.1")]));
    assert_eq!(out.report.counts["reflected_rays"], 16 * 3);
    let expected = (1.0 - 0.5f32.powi(4)) / 0.5;
    assert!((out.framebuffer().color[0].x - expected).abs() < 1e-5);
}

// ---------------------------------------------------------------------------------------------
// Agreement with the raster pipelines

/// Pixels whose 3x3 neighbourhood in `fb` is all covered or all background (not silhouettes).
fn interior_mask(fb: &Framebuffer) -> Vec<bool> {
    let (w, h) = (fb.width as i32, fb.height as i32);
    let covered = |x: i32, y: i32| fb.color[(y * w + x) as usize].max_element() > 0.0;
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                return false;
            }
            let c = covered(x, y);
            (-1..=1).all(|dy| (-1..=1).all(|dx| covered(x + dx, y + dy) == c))
        })
        .collect()
}

/// With no secondary rays, no shadows and 1 spp, the tracer evaluates the same equation at the
/// same points as `zbuffer-phong`: away from silhouettes the images agree to float precision.
/// Measured: phong-spheres rel L2 9.0e-6, warn-lights 5.2e-5 (the masks keep 76 % and 93 % of
/// the pixels).
#[test]
fn primary_rays_only_agree_with_zbuffer_phong_away_from_silhouettes() {
    for (scene, bound) in [("phong-spheres", 1e-4), ("warn-lights", 1e-4)] {
        let render_scene = |pipeline| {
            let mut world = World::new();
            load_scene(&mut world, scene).expect("built-in");
            for mut l in world.query::<&mut DirectionalLight>().iter_mut(&mut world) {
                l.shadows = false;
            }
            let mut o = RenderOptions::new(scene, pipeline);
            o.width = Some(160);
            o.settings.insert("max_depth".into(), "0".into());
            if pipeline != RT {
                o.settings.clear();
            }
            render_with(world, &o).framebuffer().clone()
        };
        let raster = render_scene(PipelineName::ZBufferPhong);
        let traced = render_scene(RT);
        let mask = interior_mask(&raster);
        let kept = mask.iter().filter(|m| **m).count() as f64 / mask.len() as f64;
        let e = compare_masked(&traced.color, &raster.color, &mask);
        eprintln!(
            "{scene}: rel L2 {:.2e} over {:.0}% of the pixels",
            e.rel_l2,
            kept * 100.0
        );
        assert!(kept > 0.5, "{scene}: mask keeps {kept}");
        assert!(
            e.rel_l2 < bound,
            "{scene}: rel L2 {} over the interior",
            e.rel_l2
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Watertightness and self-intersection

fn batch_of(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> WorldBatch {
    WorldBatch {
        normals: vec![Vec3::Z; positions.len()],
        positions,
        triangles,
        ..WorldBatch::default()
    }
}

fn unit(h: u64) -> f32 {
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// A UV sphere of radius `r` about `centre`, each vertex pushed radially by up to 5 % (by a
/// hash of its position, so the seam's and poles' coincident vertices move together and the
/// mesh stays closed).
fn perturbed_sphere(r: f32, centre: Vec3, amplitude: f32) -> WorldBatch {
    let m = uv_sphere(1.0, 48, 64);
    let positions = m
        .positions
        .iter()
        .map(|p| {
            let q = (*p * 1e4).round();
            let key = hash64(q.x as i64 as u64)
                ^ hash64(q.y as i64 as u64 ^ 0x55)
                ^ hash64(q.z as i64 as u64 ^ 0xaa);
            centre + *p * r * (1.0 + amplitude * (unit(key) - 0.5))
        })
        .collect();
    let triangles = m
        .indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    batch_of(positions, triangles)
}

/// 10^5 rays from inside a closed, perturbed sphere, aimed at its vertices exactly, at its
/// edges' midpoints and in random directions: none escapes.
#[test]
fn rays_from_inside_a_closed_mesh_never_miss() {
    let batch = perturbed_sphere(1.0, Vec3::ZERO, 0.05);
    let bvh = SceneBvh::build(&batch);
    let origin = Vec3::new(0.013, -0.021, 0.007);
    let mut targets: Vec<Vec3> = batch.positions.clone();
    for t in &batch.triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            targets.push(0.5 * (batch.positions[a as usize] + batch.positions[b as usize]));
        }
    }
    let mut k = 0u64;
    while targets.len() < 100_000 {
        k += 1;
        let (u, v) = (unit(hash64(k)), unit(hash64(k ^ 0xabcdef)));
        let z = 2.0 * u - 1.0;
        let phi = 2.0 * PI * v;
        let s = (1.0 - z * z).sqrt();
        targets.push(origin + Vec3::new(s * phi.cos(), s * phi.sin(), z));
    }
    let missed = targets
        .iter()
        .filter(|t| {
            let ray = Ray::new(origin, **t - origin, 0.0, f32::INFINITY).expect("a valid ray");
            bvh.closest_hit(&ray, None).is_none()
        })
        .count();
    assert_eq!(missed, 0, "{missed} of {} rays escaped", targets.len());
}

/// From a point on every triangle (offset by its error bound), rays into a convex sphere hit
/// another triangle and rays out of it hit nothing, their own triangle included (no skip), for a sphere
/// of radius 1e-4 at the origin up to one of radius 1 a million metres away.
#[test]
fn rays_leaving_a_surface_never_re_hit_it_at_any_scale() {
    for (r, centre) in [
        (1e-4f32, Vec3::ZERO),
        (1e-4, Vec3::splat(1e-3)),
        (1.0, Vec3::ZERO),
        (1.0, Vec3::new(1e3, -2e3, 5e2)),
        (1.0, Vec3::splat(1e6)),
        (100.0, Vec3::new(1e6, 0.0, -1e6)),
    ] {
        // Convex (unperturbed), so no outward ray may hit anything.
        let batch = perturbed_sphere(r, centre, 0.0);
        let bvh = SceneBvh::build(&batch);
        let mut bad = 0;
        for (i, t) in batch.triangles.iter().enumerate() {
            let p = t.map(|v| batch.positions[v as usize]);
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            let Some(n) = n.try_normalize() else { continue };
            let b0 = 0.2 + 0.6 * unit(hash64(i as u64));
            let b1 = (1.0 - b0) * unit(hash64(i as u64 + 7));
            let b = [b0, b1, 1.0 - b0 - b1];
            let hit = p[0] * b[0] + p[1] * b[1] + p[2] * b[2];
            let error = point_error(p, b);
            // Out (along the outward normal, tilted) and in (towards the centre).
            let out_dir = (n + 0.5 * (p[1] - p[0]).normalize()).normalize();
            let in_dir = (centre - hit).normalize();
            for (d, expect_hit) in [(out_dir, false), (in_dir, true)] {
                let o = offset_ray_origin(hit, error, n, d);
                let ray = Ray::new(o, d, 0.0, f32::INFINITY).expect("valid");
                match bvh.closest_hit(&ray, None) {
                    Some(h) if h.triangle as usize == i => bad += 1,
                    Some(_) if !expect_hit => bad += 1,
                    None if expect_hit => bad += 1,
                    _ => {}
                }
            }
        }
        assert_eq!(bad, 0, "radius {r} at {centre}: {bad} self hits or leaks");
    }
}

// ---------------------------------------------------------------------------------------------
// Stiff and extreme

/// A point light inside a closed glass sphere (k_t 0.8): shadow rays are not refracted, they
/// cross the sphere once and carry k_t O_t. The floor below is lit `0.8 I cos / d^2 k_d O_d`.
#[test]
fn a_light_inside_a_glass_sphere_lights_the_room_through_it() {
    let build = |kt: f32| {
        let mut world = World::new();
        spawn_mesh(
            &mut world,
            quad_z(20.0, true),
            Transform {
                rotation: Quat::from_rotation_x(-PI / 2.0),
                ..Transform::IDENTITY
            },
            Material::lambertian(Vec3::splat(0.5)),
        );
        spawn_mesh(
            &mut world,
            uv_sphere(0.5, 24, 32),
            Transform::from_translation(Vec3::new(0.0, 2.0, 0.0)),
            Material {
                kt,
                ot: Vec3::ONE,
                ..glass(1.5)
            },
        );
        world.spawn((
            Transform::from_translation(Vec3::new(0.0, 2.0, 0.0)),
            foley::engine::scene::PointLight {
                intensity: Vec3::splat(4.0),
                attenuation: foley::engine::scene::Attenuation::InverseSquare,
                shadows: true,
            },
        ));
        // One pixel, its centre on the axis: the floor at (3, 0, 0).
        ortho_camera(
            &mut world,
            Vec3::new(3.0, 5.0, 0.0),
            Vec3::new(3.0, 0.0, 0.0),
            Vec3::NEG_Z,
            0.5,
            1,
            1,
        );
        render_with(world, &opts(&[]))
    };
    let out = build(0.8);
    let fb = out.framebuffer();
    assert_finite_non_negative(fb, "light in glass");
    // The floor at the image centre, (3, 0, 0): d^2 = 13, cos = 2 / sqrt(13).
    let cos = 2.0 / 13f32.sqrt();
    let expected = 0.8 * 4.0 * cos / 13.0 * (0.5 / PI);
    let c = fb.pixel(0, 0);
    assert!(
        rel_diff(c, Vec3::splat(expected), 1e-6) < 1e-4,
        "{c} vs {expected}"
    );
}

/// Degenerate triangles (repeated vertices, collinear ones) and grazing views: finite images,
/// no panic.
#[test]
fn degenerate_triangles_and_grazing_rays_stay_finite() {
    let mut world = World::new();
    let mut m = quad_z(2.0, true);
    let base = m.positions.len() as u32;
    m.positions
        .extend([Vec3::ZERO, Vec3::X, Vec3::new(2.0, 0.0, 0.0)]);
    m.normals.extend([Vec3::Z; 3]);
    m.indices
        .extend([base, base, base + 1, base, base + 1, base + 2]);
    spawn_mesh(
        &mut world,
        m,
        Transform::IDENTITY,
        Material::lambertian(Vec3::splat(0.7)),
    );
    spawn_mesh(
        &mut world,
        uv_sphere(0.3, 8, 12),
        Transform::from_translation(Vec3::new(0.0, 0.0, 0.3)),
        Material {
            kt: 0.5,
            kr: 0.5,
            ..glass(1.5)
        },
    );
    world.spawn((
        Transform::looking_at(Vec3::new(0.3, 0.2, 1.0), Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::ONE,
            shadows: true,
        },
    ));
    // The camera's axis lies in the quad's plane: every ray into the quad is grazing.
    perspective_camera(
        &mut world,
        Vec3::new(0.0, -3.0, 0.0),
        Vec3::ZERO,
        Vec3::Z,
        0.8,
        0.01,
        48,
        48,
    );
    let out = render_with(world, &opts(&[]));
    assert_finite_non_negative(out.framebuffer(), "degenerate and grazing");
}

// ---------------------------------------------------------------------------------------------
// Reuse, leave-out, determinism

#[test]
fn a_camera_move_keeps_the_bvh_a_mesh_move_refits_it_and_a_new_mesh_rebuilds_it() {
    let (mut world, mut recipe) = scheduled_builtin("glass-and-mirror", RT, 24);
    let mut run = |world: &mut World| {
        recipe.run(world);
        let camera = world.resource::<View>().camera.expect("a camera");
        let fb = world.get::<Framebuffer>(camera).expect("fb").color.clone();
        (fb, world.resource::<RenderCounts>().get("bvh_rebuilt"))
    };
    let (first, rebuilt) = run(&mut world);
    assert_eq!(rebuilt, 1);
    let built = world.resource::<SceneBvh>().build_phases;
    assert!(built.ploc > 0.0 && built.collapse > 0.0, "{built:?}");
    let (second, rebuilt) = run(&mut world);
    assert_eq!((rebuilt, &second), (0, &first));
    let camera = world
        .query_filtered::<Entity, With<Camera>>()
        .iter(&world)
        .next()
        .expect("camera");
    world.get_mut::<Transform>(camera).expect("t").translation.x += 0.1;
    let (moved, rebuilt) = run(&mut world);
    assert_eq!(rebuilt, 0, "a camera move rebuilt the BVH");
    assert_ne!(moved, second);
    let mesh = world
        .query_filtered::<Entity, With<foley::engine::scene::Mesh>>()
        .iter(&world)
        .next()
        .expect("mesh");
    world.get_mut::<Transform>(mesh).expect("t").translation.y += 0.01;
    let (refitted, rebuilt) = run(&mut world);
    let counts = world.resource::<RenderCounts>();
    assert_eq!(
        (rebuilt, counts.get("bvh_refit")),
        (0, 1),
        "a small move refits"
    );
    // The refit's phases are its own: no PLOC nor collapse ran, the nodes were requantised.
    let phases = world.resource::<SceneBvh>().build_phases;
    assert_eq!(
        (
            phases.boxes,
            phases.ploc,
            phases.reinsertion,
            phases.collapse
        ),
        (0.0, 0.0, 0.0, 0.0),
        "{phases:?}"
    );
    assert!(phases.requantise > 0.0, "{phases:?}");
    // The refitted tree finds what a fresh one does.
    let fresh = world.resource::<WorldBatch>().clone();
    let rebuilt_bvh = SceneBvh::build(&fresh);
    let view = *world.resource::<View>();
    let rays = foley::pipelines::ray_trace::primary::PrimaryRays::new(&view);
    let refit_bvh = world.resource::<SceneBvh>();
    for i in 0..24 * 24 {
        let r = rays
            .ray((i % 24) as f32 + 0.5, (i / 24) as f32 + 0.5)
            .expect("ray");
        let (a, b) = (
            refit_bvh.closest_hit(&r, None),
            rebuilt_bvh.closest_hit(&r, None),
        );
        assert_eq!(a.map(|h| h.t), b.map(|h| h.t), "ray {i}");
    }
    assert_ne!(refitted, second);
    // A new mesh changes the topology: rebuilt.
    let sphere = foley::engine::scene::Mesh::new(uv_sphere(0.2, 6, 8));
    world.spawn((
        Transform::from_translation(Vec3::new(0.0, 0.5, 2.0)),
        sphere,
        Material::lambertian(Vec3::splat(0.5)),
    ));
    assert_eq!(run(&mut world).1, 1, "a new mesh kept a stale BVH");
    // A mesh thrown far away stretches the boxes past the refit limit: rebuilt.
    world.get_mut::<Transform>(mesh).expect("t").translation.x += 500.0;
    assert_eq!(run(&mut world).1, 1, "a worn-out refit was kept");
}

#[test]
fn the_schedule_leaves_out_the_rays_a_scene_does_not_need() {
    let out = render(&RenderOptions {
        width: Some(16),
        ..RenderOptions::new("cornell-box", RT)
    })
    .expect("renders");
    let skipped: Vec<&str> = out
        .report
        .left_out_parts
        .iter()
        .map(|p| p.part.as_str())
        .collect();
    assert!(skipped.contains(&"reflected_rays") && skipped.contains(&"refracted_rays"));
    assert_eq!(out.report.counts["reflected_rays"], 0);
    let out = render(&RenderOptions {
        width: Some(16),
        ..RenderOptions::new("glass-and-mirror", RT)
    })
    .expect("renders");
    assert!(out.report.left_out_parts.is_empty());
    assert!(out.report.counts["refracted_rays"] > 0 && out.report.counts["shadow_rays"] > 0);
    let names: Vec<&str> = out.report.stages.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "build_schedule",
            "traverse_database",
            "modeling_transform",
            "ray_trace",
            "display"
        ]
    );
}

#[test]
fn the_same_bytes_for_any_thread_count() {
    let at = |threads, adaptive: bool| {
        let mut o = RenderOptions::new("glass-and-mirror", RT);
        o.width = Some(64);
        o.spp = 4;
        o.threads = Some(threads);
        if adaptive {
            o.settings.insert("adaptive".into(), "true".into());
        }
        render(&o).expect("renders").framebuffer().color.clone()
    };
    assert_eq!(at(1, false), at(2, false));
    assert_eq!(at(1, true), at(3, true));
}

// ---------------------------------------------------------------------------------------------
// Sampling and progressive refinement

/// Progressive refinement records one step per block size (16, 8, 4, 2, 1) with its error
/// against the reference; the error falls, and the last step is the plain image.
#[test]
fn progressive_refinement_converges_to_the_plain_image() {
    let mut o = RenderOptions::new("glass-and-mirror", RT);
    o.width = Some(96);
    let plain = render(&o).expect("renders");
    let dir = tempfile::tempdir().expect("tmp");
    let reference = dir.path().join("ref.exr");
    foley::engine::io::image_io::write_image(&reference, plain.framebuffer()).expect("exr");
    o.progressive = true;
    o.reference = Some(reference);
    let prog = render(&o).expect("renders");
    let steps = &prog.report.convergence;
    assert_eq!(steps.len(), 5, "{steps:?}");
    let errors: Vec<f64> = steps.iter().map(|s| s.error.expect("an error")).collect();
    // Measured 0.63, 0.64, 0.49, 0.31, 0: 16- and 8-pixel blocks are about as far off.
    assert!(errors.windows(2).all(|w| w[1] <= 1.05 * w[0]), "{errors:?}");
    assert!(
        errors[3] < 0.7 * errors[0] && errors[4] == 0.0,
        "{errors:?}"
    );
    assert!(steps.windows(2).all(|w| w[1].seconds >= w[0].seconds));
    assert_eq!(prog.framebuffer().color, plain.framebuffer().color);
    // Every pixel is traced once in all.
    assert_eq!(prog.report.counts["primary_rays"], 96 * 96);
}

#[test]
fn a_tiny_time_budget_still_gives_a_whole_image() {
    let mut o = RenderOptions::new("glass-and-mirror", RT);
    o.width = Some(64);
    o.progressive = true;
    o.time_budget = Some(1e-9);
    let out = render(&o).expect("renders");
    assert!(out.report.convergence.len() < 5);
    assert_finite_non_negative(out.framebuffer(), "budget");
}

/// Whitted's adaptive supersampling spends rays where the image changes and lands far nearer a
/// 64-spp image than one ray per pixel does, with a fraction of its rays. Measured on
/// glass-and-mirror (a checkerboard seen through glass: edges everywhere) at 64x64: rel L2
/// 0.168 at 1 spp, 0.027 adaptive with 18.6 rays per pixel.
#[test]
fn adaptive_supersampling_refines_edges_towards_the_converged_image() {
    let run = |spp: u32, adaptive: bool| {
        let mut o = RenderOptions::new("glass-and-mirror", RT);
        o.width = Some(64);
        o.spp = spp;
        if adaptive {
            o.settings.insert("adaptive".into(), "true".into());
        }
        render(&o).expect("renders")
    };
    let reference = run(64, false);
    let one = run(1, false);
    let adaptive = run(1, true);
    let r = &reference.framebuffer().color;
    let e1 = compare(&one.framebuffer().color, r).rel_l2;
    let ea = compare(&adaptive.framebuffer().color, r).rel_l2;
    let rays = adaptive.report.counts["primary_rays"];
    eprintln!("1 spp {e1:.4}, adaptive {ea:.4} with {rays} primary rays");
    assert!(ea < 0.3 * e1, "adaptive {ea} vs 1 spp {e1}");
    assert!(rays < 64 * 64 * 64 / 3, "adaptive cast {rays} primary rays");
}

#[test]
fn bad_trace_settings_are_refused_by_name() {
    for (k, v) in [
        ("max_depth", "-1"),
        ("max_depth", "100"),
        ("min_weight", "2"),
        ("adaptive", "maybe"),
    ] {
        let mut o = RenderOptions::new("cornell-box", RT);
        o.settings.insert(k.into(), v.into());
        let e = render(&o).err().expect("refused").to_string();
        assert!(e.contains(k) && e.contains(v), "{e}");
    }
}

/// Area lights are sampled afresh at every shading point (the stratified pattern rotated per
/// ray), so the soft shadows of the Cornell box converge as rays per pixel grow, rather than
/// settling on the stepped penumbra of a fixed set of point lights. Measured at 48x48 against
/// 256 spp: rel L2 0.046 at 1 spp, 0.012 at 16.
#[test]
fn soft_shadows_converge_with_samples_per_pixel() {
    let run = |spp: u32| {
        let mut o = RenderOptions::new("cornell-box", RT);
        o.width = Some(48);
        o.spp = spp;
        render(&o).expect("renders").framebuffer().color.clone()
    };
    let reference = run(256);
    let e1 = compare(&run(1), &reference).rel_l2;
    let e16 = compare(&run(16), &reference).rel_l2;
    eprintln!("rel L2 against 256 spp: 1 spp {e1:.4}, 16 spp {e16:.4}");
    // Monte Carlo: about 1/sqrt(16) = 0.25 of the error; allow 0.5.
    assert!(e16 < 0.5 * e1, "1 spp {e1}, 16 spp {e16}");
}

fn trace_cornell(world: World) -> Framebuffer {
    let mut o = RenderOptions::new("cornell-box", RT);
    o.width = Some(64);
    o.spp = 4;
    render_with(world, &o).framebuffer().clone()
}

/// A million metres from the origin the box is rebased on the world origin without rounding,
/// and every offset scales with the (rebased) coordinates: the image is the box's at the
/// origin seen from the camera position f32 can hold there (1e6 + 3.875), bit for bit.
#[test]
fn the_cornell_box_a_million_metres_away_traces_the_same_image() {
    let near = trace_cornell(cornell_world(None, Some(3.875)));
    let far = trace_cornell(cornell_world(
        Some(Transform::from_translation(Vec3::splat(1e6))),
        None,
    ));
    assert_finite_non_negative(&far, "far");
    assert_eq!(far.color, near.color);
}

/// Scaled by 1e-4 (camera included) the radiance does not change (area-light radiometry is
/// scale-free) and no shadow acne or leak appears (either would darken or brighten whole
/// surfaces, not a few samples).
#[test]
fn the_cornell_box_scaled_by_1e_minus_4_traces_the_same_image() {
    let big = trace_cornell(cornell_world(None, None));
    let tiny = trace_cornell(cornell_world(
        Some(Transform {
            scale: Vec3::splat(1e-4),
            ..Transform::IDENTITY
        }),
        None,
    ));
    assert_finite_non_negative(&tiny, "tiny");
    let mut d: Vec<f32> = tiny
        .color
        .iter()
        .zip(&big.color)
        .map(|(a, b)| rel_diff(*a, *b, 1e-3))
        .collect();
    d.sort_by(f32::total_cmp);
    let e = compare(&tiny.color, &big.color);
    let mean = big.color.iter().map(|c| c.element_sum()).sum::<f32>() / (3.0 * d.len() as f32);
    // Measured: median 3.9e-4, 90th percentile 2.0e-3, mean abs difference 0.8 % of the mean
    // (the last percent are penumbra samples and one light-edge sample that fall the other way).
    assert!(
        d[d.len() / 2] < 1e-3 && d[d.len() * 9 / 10] < 1e-2,
        "{:?}",
        &d[d.len() / 2..][..4]
    );
    assert!(
        e.mae < 0.02 * f64::from(mean),
        "mae {} of mean {mean}",
        e.mae
    );
}
