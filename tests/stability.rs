//! Numerical stability (DESIGN 9): lights at d -> 0 and very far, huge specular exponents,
//! grazing and back-facing angles, degenerate and sliver triangles, scenes far from the origin
//! or tiny, overflow past the displayable maximum, polygons crossing the eye plane. The answer
//! is a correct image, never NaN, never a panic; every z-buffer pipeline where it applies.

mod common;

use std::f32::consts::{FRAC_1_PI, FRAC_PI_4, PI};

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::glam::{Quat, Vec3};
use foley::engine::io::load_scene;
use foley::engine::io::primitives::{grid_plane, uv_sphere};
use foley::engine::scene::{
    Ambient, Attenuation, DirectionalLight, Framebuffer, Material, MeshData, Overflow,
    OverflowMode, PointLight, Transform,
};
use foley::pipelines::PipelineName;

// ---------------------------------------------------------------------------------------------
// A lit plane seen from straight above

/// Side of the test images: odd, so the centre pixel's centre is on the camera axis.
const SIDE: u32 = 65;
const CENTRE: u32 = SIDE / 2;

/// k_d O_d of the plane in [`plane_world`].
const PLANE_OD: Vec3 = Vec3::new(0.8, 0.6, 0.4);

/// A 2 m x 2 m Lambertian plane at y = 0 (8 x 8 cells, so a vertex sits at the origin), one-sided
/// facing +Y, I_a = 0, seen by an orthographic camera from above that frames it exactly.
fn plane_world() -> (World, MeshData) {
    let mut world = world_with_ambient(Vec3::ZERO);
    let plane = grid_plane(2.0, 2.0, 8, 8);
    spawn_mesh(
        &mut world,
        plane.clone(),
        Transform::IDENTITY,
        Material::lambertian(PLANE_OD),
    );
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 3.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        1.0,
        SIDE,
        SIDE,
    );
    (world, plane)
}

fn point_light(world: &mut World, position: Vec3, intensity: Vec3, attenuation: Attenuation) {
    world.spawn((
        Transform::from_translation(position),
        PointLight {
            intensity,
            attenuation,
            shadows: false,
        },
    ));
}

/// A directional light travelling along `direction`.
fn directional_light(world: &mut World, direction: Vec3, irradiance: Vec3) {
    let direction = direction.normalize();
    let up = if direction.cross(Vec3::Z).length() > 1e-3 {
        Vec3::Z
    } else {
        Vec3::Y
    };
    world.spawn((
        Transform::looking_at(Vec3::ZERO, direction, up),
        DirectionalLight {
            irradiance,
            shadows: false,
        },
    ));
}

/// Flat shading lights a triangle at its centroid: the values the triangles around the vertex
/// at the origin of `plane` would have under a point light at `light`.
fn flat_values_at_origin(
    plane: &MeshData,
    light: Vec3,
    intensity: Vec3,
    attenuation: Attenuation,
) -> Vec<Vec3> {
    // The plane is one polygon (its triangles are coplanar and edge-connected): flat shading
    // lights it once, at its area-weighted centroid.
    let (mut weighted, mut area) = (Vec3::ZERO, 0.0f32);
    for t in plane.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| plane.positions[t[k] as usize]);
        let w = 0.5 * (b - a).cross(c - a).length();
        weighted += w * (a + b + c) / 3.0;
        area += w;
    }
    let centroid = weighted / area;
    let to_light = light - centroid;
    let d = to_light.length();
    let cos = (to_light.y / d).max(0.0);
    vec![FRAC_1_PI * PLANE_OD * intensity * cos * attenuation.factor(d)]
}

/// Checks the pixel under a light at height `h` above the origin for every pipeline.
fn check_light_at_the_origin(
    h: f32,
    intensity: Vec3,
    attenuation: Attenuation,
    expected_gouraud_phong: Vec3,
    tolerance: f32,
) {
    for pipeline in ZBUFFER {
        let (mut world, plane) = plane_world();
        let light = Vec3::new(0.0, h, 0.0);
        point_light(&mut world, light, intensity, attenuation);
        let out = render(world, pipeline);
        let fb = out.framebuffer();
        let what = format!("{pipeline}, {attenuation:?}, h = {h}");
        assert_finite_non_negative(fb, &what);
        let centre = fb.pixel(CENTRE, CENTRE);
        let most = expected_gouraud_phong.max_element() * (1.0 + tolerance);
        for c in &fb.color {
            assert!(c.max_element() <= most, "{what}: {c} above {most}");
        }
        match pipeline {
            PipelineName::ZBufferFlat => {
                let candidates = flat_values_at_origin(&plane, light, intensity, attenuation);
                assert!(
                    candidates
                        .iter()
                        .any(|v| rel_diff(centre, *v, 1e-30) < tolerance),
                    "{what}: centre {centre} is none of the adjacent polygons' {candidates:?}"
                );
            }
            _ => assert!(
                rel_diff(centre, expected_gouraud_phong, 1e-30) < tolerance,
                "{what}: centre {centre}, expected {expected_gouraud_phong}"
            ),
        }
    }
}

#[test]
fn light_at_d_to_zero_with_chapter_attenuation_is_clamped_at_one() {
    // min(1 / (c1 + c2 d + c3 d^2), 1) = 1 for every d < 0.5: I = k_d O_d I_p cos(theta).
    let attenuation = Attenuation::Chapter {
        c1: 0.25,
        c2: 0.5,
        c3: 1.0,
    };
    let intensity = Vec3::new(2.0, 3.0, 4.0);
    for h in [1e-2, 1e-4, 1e-6, 1e-9] {
        check_light_at_the_origin(
            h,
            intensity,
            attenuation,
            FRAC_1_PI * PLANE_OD * intensity,
            1e-5,
        );
    }
}

#[test]
fn light_at_d_to_zero_with_inverse_square_is_bounded_by_min_distance() {
    let intensity = Vec3::new(2.0, 3.0, 4.0);
    for h in [1e-3, 1e-5, Attenuation::MIN_DISTANCE, 1e-8, 1e-12] {
        let d = h.max(Attenuation::MIN_DISTANCE);
        check_light_at_the_origin(
            h,
            intensity,
            Attenuation::InverseSquare,
            FRAC_1_PI * PLANE_OD * intensity / (d * d),
            1e-4,
        );
    }
}

#[test]
fn light_exactly_in_the_plane_adds_nothing_and_no_nan() {
    for attenuation in [
        Attenuation::InverseSquare,
        Attenuation::Chapter {
            c1: 0.0,
            c2: 0.0,
            c3: 0.0,
        },
    ] {
        for pipeline in ZBUFFER {
            let (mut world, _) = plane_world();
            // At a vertex, at a polygon's centroid's height: N.L = 0 everywhere, no direction at
            // the light itself.
            point_light(&mut world, Vec3::ZERO, Vec3::splat(5.0), attenuation);
            let out = render(world, pipeline);
            let fb = out.framebuffer();
            assert_finite_non_negative(fb, &format!("{pipeline}"));
            assert!(
                fb.color.iter().all(|c| *c == Vec3::ZERO),
                "{pipeline} {attenuation:?}: a light in the plane lit it"
            );
        }
    }
}

#[test]
fn very_far_light_gives_tiny_finite_non_negative_values() {
    let far = 1e6f32;
    let intensity = Vec3::new(1.0, 2.0, 3.0);
    for attenuation in [
        Attenuation::InverseSquare,
        Attenuation::Chapter {
            c1: 1.0,
            c2: 0.0,
            c3: 1.0,
        },
    ] {
        let expected = FRAC_1_PI * PLANE_OD * intensity * attenuation.factor(far);
        for pipeline in ZBUFFER {
            let (mut world, _) = plane_world();
            point_light(&mut world, Vec3::new(0.0, far, 0.0), intensity, attenuation);
            let out = render(world, pipeline);
            let fb = out.framebuffer();
            let what = format!("{pipeline} {attenuation:?}");
            assert_finite_non_negative(fb, &what);
            // Every pixel sees the plane, lit from (nearly) straight above.
            for c in &fb.color {
                assert!(c.min_element() > 0.0, "{what}: {c}");
                assert!(
                    rel_diff(*c, expected, 1e-38) < 1e-3,
                    "{what}: {c} vs {expected}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Specular exponent in the thousands

#[test]
fn specular_exponent_1e4_on_a_sphere_is_finite_and_bounded() {
    let (od, kd, ks, n) = (Vec3::splat(0.5), 0.4f32, 0.6f32, 1e4f32);
    let half = 1.2f32;
    for pipeline in ZBUFFER {
        let mut world = world_with_ambient(Vec3::ZERO);
        spawn_mesh(
            &mut world,
            uv_sphere(1.0, 48, 64),
            Transform::IDENTITY,
            Material {
                od,
                kd,
                ks,
                n,
                ..Material::default()
            },
        );
        // Light from the eye: the highlight is at the centre, where N = L = V.
        directional_light(&mut world, Vec3::NEG_Z, Vec3::ONE);
        ortho_camera(
            &mut world,
            Vec3::new(0.0, 0.0, 5.0),
            Vec3::ZERO,
            Vec3::Y,
            half,
            SIDE,
            SIDE,
        );
        let out = render(world, pipeline);
        let fb = out.framebuffer();
        assert_finite_non_negative(fb, &format!("{pipeline}"));
        let bound = ks + kd * od.x;
        let max = fb.color.iter().map(|c| c.max_element()).fold(0.0, f32::max);
        assert!(
            max <= bound * (1.0 + 1e-5),
            "{pipeline}: highlight {max} > {bound}"
        );
        if pipeline != PipelineName::ZBufferFlat {
            // A vertex sits on the axis: Gouraud lights it, Phong interpolates its normal.
            let centre = fb.pixel(CENTRE, CENTRE).x;
            assert!(
                (centre - bound).abs() < 1e-3 * bound,
                "{pipeline}: centre {centre}, expected {bound}"
            );
        }
        if pipeline == PipelineName::ZBufferPhong {
            // Off the highlight (R.V = cos 2 alpha, ^1e4 underflows to 0): diffuse only.
            for x in [CENTRE + 4, CENTRE + 10, CENTRE + 20] {
                let ndc = 2.0 * (x as f32 + 0.5) / SIDE as f32 - 1.0;
                let px = ndc * half;
                let cos = (1.0 - px * px).sqrt();
                let expected = kd * od.x * cos;
                let got = fb.pixel(x, CENTRE).x;
                assert!(
                    (got - expected).abs() < 2e-3,
                    "{pipeline}: pixel {x}: {got}, diffuse {expected}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// N.L and R.V at and past 0

const GRAZING_OD: Vec3 = Vec3::new(0.2, 0.4, 0.6);
const GRAZING_EMISSION: Vec3 = Vec3::new(0.01, 0.02, 0.03);
const GRAZING_AMBIENT: f32 = 0.3;

/// A plane with ambient, emission, diffuse and a fractional-exponent specular term, seen by an
/// orthographic camera from direction `view` (unit, towards the eye), lit by a directional light
/// travelling along `light`.
fn grazing_world(light: Vec3, view: Vec3, n: f32) -> World {
    let mut world = world_with_ambient(Vec3::splat(GRAZING_AMBIENT));
    spawn_mesh(
        &mut world,
        grid_plane(6.0, 6.0, 4, 4),
        Transform::IDENTITY,
        Material {
            od: GRAZING_OD,
            ka: 0.5,
            kd: 0.3,
            ks: 1.0,
            n,
            emission: GRAZING_EMISSION,
            ..Material::default()
        },
    );
    directional_light(&mut world, light, Vec3::ONE);
    let up = if view.cross(Vec3::Y).length() > 1e-3 {
        Vec3::Y
    } else {
        Vec3::NEG_Z
    };
    ortho_camera(&mut world, 5.0 * view, Vec3::ZERO, up, 1.0, SIDE, SIDE);
    world
}

/// Every pixel that sees the plane equals `expected` (within `tolerance`); returns how many do.
fn assert_covered_equal(fb: &Framebuffer, expected: Vec3, tolerance: f32, what: &str) -> usize {
    assert_finite_non_negative(fb, what);
    let mut covered = 0;
    for c in &fb.color {
        if *c != Vec3::ZERO {
            covered += 1;
            assert!(
                rel_diff(*c, expected, 1e-6) < tolerance,
                "{what}: {c}, expected {expected}"
            );
        }
    }
    covered
}

#[test]
fn grazing_light_in_or_below_the_plane_gives_exactly_ambient_plus_emission() {
    let ambient_and_emission = GRAZING_EMISSION + GRAZING_AMBIENT * (0.5 * GRAZING_OD);
    // Exactly in the plane (N.L = 0), and just below it (N.L = -sin 1e-3).
    for light in [
        Vec3::X,
        Vec3::new(1.0, 1e-3, 0.0),
        Vec3::new(0.0, 1e-7, -1.0),
    ] {
        for n in [1.0, 0.5, 1e4] {
            for pipeline in ZBUFFER {
                let out = render(grazing_world(light, Vec3::Y, n), pipeline);
                let what = format!("{pipeline}, light {light}, n {n}");
                let covered =
                    assert_covered_equal(out.framebuffer(), ambient_and_emission, 1e-6, &what);
                assert_eq!(covered, (SIDE * SIDE) as usize, "{what}");
            }
        }
    }
}

#[test]
fn grazing_light_just_above_the_plane_adds_its_cosine() {
    let sin = 1e-3f32;
    let light = Vec3::new(1.0, -sin, 0.0).normalize();
    let cos_theta = -light.y;
    for pipeline in ZBUFFER {
        let out = render(grazing_world(light, Vec3::Y, 1.0), pipeline);
        // V = N: R.V = N.L, so the specular term is cos(theta) too.
        let expected = GRAZING_EMISSION
            + GRAZING_AMBIENT * (0.5 * GRAZING_OD)
            + 0.3 * GRAZING_OD * cos_theta
            + Vec3::splat(cos_theta);
        assert_covered_equal(out.framebuffer(), expected, 1e-4, &format!("{pipeline}"));
    }
}

#[test]
fn reflection_at_and_past_ninety_degrees_from_the_eye_adds_no_specular() {
    // L at theta from N, V at alpha on the same side: R = (-sin theta, cos theta, 0) and
    // R.V = cos(theta + alpha).
    let theta = 60f32.to_radians();
    let to_light = Vec3::new(theta.sin(), theta.cos(), 0.0);
    let diffuse = 0.3 * GRAZING_OD * theta.cos();
    let base = GRAZING_EMISSION + GRAZING_AMBIENT * (0.5 * GRAZING_OD) + diffuse;
    // alpha = 30 deg: R.V = 0 (to rounding) with n = 1; 45 and 80 deg: R.V < 0, where a
    // fractional n would make powf NaN.
    for (alpha_deg, n, tolerance) in [(30f32, 1.0, 1e-5), (45.0, 0.5, 1e-6), (80.0, 0.5, 1e-6)] {
        let alpha = alpha_deg.to_radians();
        let view = Vec3::new(alpha.sin(), alpha.cos(), 0.0);
        for pipeline in ZBUFFER {
            let out = render(grazing_world(-to_light, view, n), pipeline);
            let what = format!("{pipeline}, alpha {alpha_deg}, n {n}");
            let covered = assert_covered_equal(out.framebuffer(), base, tolerance, &what);
            assert!(covered > 1000, "{what}: {covered} pixels");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Sides

/// A lit wall (facing +Z, at z = -1) with a 1 m blocker quad at z = 0 in front of it, seen
/// from +Z by a perspective camera; ambient, emission, diffuse and specular all on.
fn sides_world(blocker: MeshData, double_sided: bool) -> World {
    let mut world = world_with_ambient(Vec3::splat(0.1));
    spawn_mesh(
        &mut world,
        quad_z(4.0, true),
        Transform::from_translation(Vec3::new(0.0, 0.0, -1.0)),
        Material::lambertian(Vec3::splat(0.8)),
    );
    spawn_mesh(
        &mut world,
        blocker,
        Transform::IDENTITY,
        Material {
            od: Vec3::new(0.9, 0.5, 0.3),
            ka: 1.0,
            ks: 0.5,
            n: 20.0,
            emission: Vec3::new(0.05, 0.0, 0.0),
            double_sided,
            ..Material::default()
        },
    );
    point_light(
        &mut world,
        Vec3::new(0.3, 0.4, 2.0),
        Vec3::splat(2.0),
        Attenuation::InverseSquare,
    );
    perspective_camera(
        &mut world,
        Vec3::new(0.0, 0.0, 3.0),
        Vec3::ZERO,
        Vec3::Y,
        0.8,
        0.1,
        SIDE,
        SIDE,
    );
    world
}

#[test]
fn one_sided_quad_seen_from_the_back_is_black_and_occludes() {
    for pipeline in ZBUFFER {
        let open = render(
            sides_world(
                MeshData {
                    indices: Vec::new(),
                    ..quad_z(1.0, false)
                },
                false,
            ),
            pipeline,
        );
        let back = render(sides_world(quad_z(1.0, false), false), pipeline);
        let (open, back) = (open.framebuffer(), back.framebuffer());
        assert_finite_non_negative(back, &format!("{pipeline}"));
        // Without the blocker the wall is lit everywhere.
        assert!(
            open.color.iter().all(|c| c.min_element() > 0.0),
            "{pipeline}"
        );
        let centre = back.pixel(CENTRE, CENTRE);
        assert_eq!(
            centre,
            Vec3::ZERO,
            "{pipeline}: the back of a one-sided quad"
        );
        let black = back.color.iter().filter(|c| **c == Vec3::ZERO).count();
        // The blocker covers about (1 / (2 * 3 tan 0.4))^2 of the image.
        let expected = (1.0 / (6.0 * 0.4f32.tan())).powi(2) * (SIDE * SIDE) as f32;
        assert!(
            (black as f32 - expected).abs() < 0.1 * expected,
            "{pipeline}: {black} black pixels, about {expected} expected"
        );
        // Outside the blocker nothing changed.
        for (a, b) in open.color.iter().zip(&back.color) {
            assert!(*b == Vec3::ZERO || a == b, "{pipeline}: {a} vs {b}");
        }
    }
}

#[test]
fn double_sided_quad_seen_from_the_back_equals_the_mirrored_front_view() {
    for pipeline in ZBUFFER {
        let back = render(sides_world(quad_z(1.0, false), true), pipeline);
        let front = render(sides_world(quad_z(1.0, true), true), pipeline);
        let front_one_sided = render(sides_world(quad_z(1.0, true), false), pipeline);
        let (back, front) = (back.framebuffer(), front.framebuffer());
        assert_finite_non_negative(back, &format!("{pipeline}"));
        let centre = back.pixel(CENTRE, CENTRE);
        assert!(
            centre.x > 0.1,
            "{pipeline}: back of a double-sided quad is {centre}"
        );
        for (i, (b, f)) in back.color.iter().zip(&front.color).enumerate() {
            assert!(
                rel_diff(*b, *f, 1e-6) < 1e-5,
                "{pipeline}: pixel {i}: back view {b}, front view {f}"
            );
        }
        assert_eq!(
            front.color,
            front_one_sided.framebuffer().color,
            "{pipeline}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Degenerate and sliver triangles

/// The plane of [`plane_world`] under a point light, plus `extra` triangles (indices into the
/// plane's vertices followed by `extra_positions`, normals +Y), optionally with normals
/// recomputed from the faces.
fn degenerate_world(extra_positions: &[Vec3], extra: &[u32], recompute_normals: bool) -> World {
    let mut world = world_with_ambient(Vec3::splat(0.05));
    let mut mesh = grid_plane(2.0, 2.0, 8, 8);
    mesh.positions.extend_from_slice(extra_positions);
    mesh.normals
        .extend(std::iter::repeat_n(Vec3::Y, extra_positions.len()));
    mesh.uvs.clear();
    mesh.indices.extend_from_slice(extra);
    if recompute_normals {
        mesh.normals.clear();
        mesh.compute_normals(FRAC_PI_4);
    }
    spawn_mesh(
        &mut world,
        mesh,
        Transform::IDENTITY,
        Material {
            ks: 0.3,
            n: 10.0,
            ..Material::lambertian(PLANE_OD)
        },
    );
    point_light(
        &mut world,
        Vec3::new(0.3, 1.0, 0.2),
        Vec3::splat(1.5),
        Attenuation::InverseSquare,
    );
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 3.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        1.0,
        SIDE,
        SIDE,
    );
    world
}

#[test]
fn degenerate_and_sliver_triangles_do_not_break_the_mesh() {
    let v = grid_plane(2.0, 2.0, 8, 8).positions.len() as u32;
    // New vertices 5 cm above the plane (they would occlude it if they covered anything).
    let lift = Vec3::new(0.0, 0.05, 0.0);
    let extra_positions = [
        Vec3::new(0.1, 0.0, 0.1) + lift, // v: zero area (three times the same)
        Vec3::new(-0.5, 0.0, 0.3) + lift, // v + 1
        Vec3::new(0.5, 0.0, -0.3) + lift, // v + 2
        Vec3::new(0.0, 0.0, 0.0) + lift, // v + 3: midpoint of v+1, v+2 (collinear)
        Vec3::new(-0.9, 0.0, -0.8) + lift, // v + 4: sliver 1e-6 wide, 1.7 m long
        Vec3::new(0.9, 0.0, 0.8) + lift, // v + 5
        Vec3::new(-0.9, 0.0, -0.8) + lift + Vec3::new(1e-6, 0.0, -1e-6), // v + 6
    ];
    #[rustfmt::skip]
    let extra = [
        v, v, v,             // zero area, one position
        v + 1, v + 1, v + 2, // a repeated vertex
        v + 1, v + 2, v + 3, // collinear
        v + 4, v + 5, v + 6, // sliver
        0, 0, 0,             // zero area on a plane vertex
        0, 0, 1,             // repeated plane vertex
        0, 1, 2,             // collinear plane vertices (one row of the grid)
        2, 1, 0,             // the same, reversed
    ];
    for recompute in [false, true] {
        for pipeline in ZBUFFER {
            let clean = render(degenerate_world(&[], &[], recompute), pipeline);
            let dirty = render(
                degenerate_world(&extra_positions, &extra, recompute),
                pipeline,
            );
            let what = format!("{pipeline}, normals recomputed: {recompute}");
            let (clean, dirty) = (clean.framebuffer(), dirty.framebuffer());
            assert_finite_non_negative(dirty, &what);
            assert!(
                dirty.color.iter().all(|c| c.min_element() > 0.0),
                "{what}: a hole"
            );
            let differing = clean
                .color
                .iter()
                .zip(&dirty.color)
                .filter(|(a, b)| rel_diff(**b, **a, 1e-6) > 1e-5)
                .count();
            // Only the sliver may cover a few samples (its corners snap to the sub-pixel grid).
            assert!(
                differing <= 2 * SIDE as usize,
                "{what}: {differing} pixels changed"
            );
        }
    }
}

#[test]
fn mesh_of_only_degenerate_triangles_renders_nothing() {
    let p = Vec3::new(0.2, 0.1, 0.0);
    let mesh = MeshData {
        positions: vec![p, p, p + Vec3::X, p + 2.0 * Vec3::X],
        normals: vec![Vec3::ZERO; 4],
        uvs: Vec::new(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: vec![0, 1, 2, 0, 2, 3, 1, 1, 1],
    };
    for pipeline in ZBUFFER {
        let (mut world, _) = plane_world();
        spawn_mesh(
            &mut world,
            mesh.clone(),
            Transform::IDENTITY,
            Material::default(),
        );
        point_light(
            &mut world,
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::ONE,
            Attenuation::InverseSquare,
        );
        let with = render(world, pipeline);
        let (mut world, _) = plane_world();
        point_light(
            &mut world,
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::ONE,
            Attenuation::InverseSquare,
        );
        let without = render(world, pipeline);
        assert_finite_non_negative(with.framebuffer(), &format!("{pipeline}"));
        assert_eq!(
            with.framebuffer().color,
            without.framebuffer().color,
            "{pipeline}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Far from the origin, and tiny

fn render_cornell(world: World, pipeline: PipelineName) -> Framebuffer {
    let opts = RenderOptions {
        width: Some(64),
        height: Some(64),
        ..RenderOptions::new("cornell-box", pipeline)
    };
    render_with(world, &opts).framebuffer().clone()
}

/// (mean |a - b| / mean |b|, fraction of pixels with every channel within `rel` relative).
fn image_agreement(a: &Framebuffer, b: &Framebuffer, rel: f32) -> (f64, f64) {
    let mut diff = 0.0f64;
    let mut total = 0.0f64;
    let mut close = 0usize;
    for (x, y) in a.color.iter().zip(&b.color) {
        diff += f64::from((*x - *y).abs().element_sum());
        total += f64::from(y.abs().element_sum());
        if rel_diff(*x, *y, 1e-3) <= rel {
            close += 1;
        }
    }
    (diff / total.max(1e-30), close as f64 / a.color.len() as f64)
}

/// The camera's world position 1e6 + 3.9 is not an f32: it rounds to 1e6 + 3.875 (the spacing
/// is 1/16 there). Moving the untranslated camera to 3.875 gives the same camera.
const ROUNDED_CAMERA_Z: f32 = 3.875;

#[test]
fn cornell_box_a_million_metres_away_is_the_same_image_as_at_the_origin() {
    // Every position is rebased on the world origin without rounding: the image is bit for bit
    // that of the untranslated box seen from the camera position f32 can hold.
    let offset = Transform::from_translation(Vec3::splat(1e6));
    assert_eq!(1e6f32 + 3.9, 1e6 + ROUNDED_CAMERA_Z);
    for pipeline in ZBUFFER {
        let near = render_cornell(cornell_world(None, Some(ROUNDED_CAMERA_Z)), pipeline);
        let far = render_cornell(cornell_world(Some(offset), None), pipeline);
        assert_finite_non_negative(&far, &format!("{pipeline}"));
        let (mean, close) = image_agreement(&far, &near, 1e-3);
        assert!(
            mean < 1e-3,
            "{pipeline}: mean abs difference {mean} of the mean"
        );
        assert!(
            close > 0.99,
            "{pipeline}: only {close} of the pixels within 1e-3"
        );
        assert_eq!(far.color, near.color, "{pipeline}: not bit for bit");
    }
}

#[test]
fn cornell_box_a_million_metres_away_is_close_to_the_original() {
    // Against the original camera at 3.9 (2.5 cm, 0.6 % further than f32 can place it at 1e6):
    // a slightly zoomed image. Tolerance: mean abs difference < 1 % of the mean (measured
    // 0.35 % flat, 0.4 % Gouraud, 0.76 % Phong), and more than half the pixels within 1e-2
    // relative (per-pixel lighting follows the zoom, so not 1e-3: Phong has 34 % there).
    let offset = Transform::from_translation(Vec3::splat(1e6));
    for pipeline in ZBUFFER {
        let near = render_cornell(cornell_world(None, None), pipeline);
        let far = render_cornell(cornell_world(Some(offset), None), pipeline);
        assert_finite_non_negative(&far, &format!("{pipeline}"));
        let (mean, close) = image_agreement(&far, &near, 1e-2);
        assert!(
            mean < 0.01,
            "{pipeline}: mean abs difference {mean} of the mean"
        );
        assert!(
            close > 0.5,
            "{pipeline}: only {close} of the pixels within 1e-2"
        );
    }
}

/// The Cornell box scaled by 1e-4 about the origin, camera included (the camera's clip
/// planes scale with its node).
fn tiny_cornell() -> World {
    let s = 1e-4;
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in scene");
    wrap_roots(
        &mut world,
        Transform {
            scale: Vec3::splat(s),
            ..Transform::IDENTITY
        },
    );
    world
}

/// An area light's samples are Warn lights with I_p = L_e A_k and f_att = 1/d^2: A_k scales by
/// s^2 and 1/d^2 by 1/s^2, so the radiance of a Lambertian scene does not change with s.
/// Tolerance: mean abs difference < 1e-4 of the mean, 99 % of the pixels within 1e-3 relative
/// (measured: 1e-7 and 100 %).
#[test]
fn cornell_box_scaled_by_1e_minus_4_looks_the_same() {
    for pipeline in ZBUFFER {
        let big = render_cornell(cornell_world(None, None), pipeline);
        let tiny = render_cornell(tiny_cornell(), pipeline);
        assert_finite_non_negative(&tiny, &format!("{pipeline}"));
        let (mean, close) = image_agreement(&tiny, &big, 1e-3);
        assert!(
            mean < 1e-4,
            "{pipeline}: mean abs difference {mean} of the mean"
        );
        assert!(
            close > 0.99,
            "{pipeline}: only {close} of the pixels within 1e-3"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Overflow

/// Ten point lights above a grey plane, summing far past 1.
fn overflow_world(mode: OverflowMode) -> World {
    let (mut world, _) = plane_world();
    world.insert_resource(Overflow {
        mode,
        exposure: 0.0,
    });
    // Grey plane: tone mapping on luminance cannot saturate a grey.
    for mut m in world.query::<&mut Material>().iter_mut(&mut world) {
        m.od = Vec3::splat(0.8);
    }
    for k in 0..10 {
        let a = k as f32 * 0.1 * 2.0 * PI;
        point_light(
            &mut world,
            Vec3::new(0.5 * a.cos(), 1.0, 0.5 * a.sin()),
            Vec3::splat(5.0),
            Attenuation::InverseSquare,
        );
    }
    world
}

#[test]
fn ten_lights_past_one_in_every_overflow_mode_display_within_zero_one() {
    for pipeline in ZBUFFER {
        for mode in [
            OverflowMode::Clamp,
            OverflowMode::Scale,
            OverflowMode::Tonemap,
        ] {
            let out = render(overflow_world(mode), pipeline);
            let fb = out.framebuffer();
            let what = format!("{pipeline} {mode:?}");
            assert_finite_non_negative(fb, &what);
            assert_eq!(fb.display.len(), fb.color.len(), "{what}");
            let max_color = fb.color.iter().map(|c| c.max_element()).fold(0.0, f32::max);
            assert!(
                max_color > 5.0,
                "{what}: the lights sum to only {max_color}"
            );
            let max_display = fb
                .display
                .iter()
                .map(|c| c.max_element())
                .fold(0.0, f32::max);
            match mode {
                OverflowMode::Clamp => {
                    assert!(fb.display.contains(&Vec3::ONE), "{what}");
                    for (c, d) in fb.color.iter().zip(&fb.display) {
                        assert_eq!(*d, c.clamp(Vec3::ZERO, Vec3::ONE), "{what}");
                    }
                }
                OverflowMode::Scale => {
                    assert_eq!(max_display, 1.0, "{what}");
                    for (c, d) in fb.color.iter().zip(&fb.display) {
                        let expected = *c / max_color;
                        assert!(
                            (*d - expected).abs().max_element() <= 1e-6,
                            "{what}: {c} -> {d}, expected {expected}"
                        );
                    }
                }
                OverflowMode::Tonemap => {
                    assert!(max_display < 1.0, "{what}: {max_display}");
                    // Monotonic: a brighter pixel stays brighter.
                    let mut pairs: Vec<(f32, f32)> = fb
                        .color
                        .iter()
                        .zip(&fb.display)
                        .map(|(c, d)| (c.x, d.x))
                        .collect();
                    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
                    for w in pairs.windows(2) {
                        // (to rounding: pixels differing in the last bit of a channel)
                        assert!(w[1].1 >= w[0].1 - 1e-6, "{what}: {w:?}");
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Polygons crossing the eye plane

const FLOOR_OD: Vec3 = Vec3::new(0.7, 0.6, 0.5);
const EYE: Vec3 = Vec3::new(0.0, 1.0, 0.0);
const YFOV: f32 = 1.0;

/// A 200 m floor of 10 m cells under and behind a perspective camera 1 m above it, looking
/// slightly down, lit by a directional light (and optionally a point light).
fn eye_plane_world(point: Option<(Vec3, Vec3)>) -> (World, Quat) {
    let mut world = world_with_ambient(Vec3::ZERO);
    spawn_mesh(
        &mut world,
        grid_plane(200.0, 200.0, 20, 20),
        Transform::IDENTITY,
        Material::lambertian(FLOOR_OD),
    );
    directional_light(
        &mut world,
        Vec3::new(0.3, -0.8, -0.5),
        Vec3::new(1.0, 0.9, 0.8),
    );
    if let Some((position, intensity)) = point {
        point_light(&mut world, position, intensity, Attenuation::InverseSquare);
    }
    let camera = perspective_camera(
        &mut world,
        EYE,
        EYE + Vec3::new(0.0, -0.3, -1.0),
        Vec3::Y,
        YFOV,
        0.05,
        SIDE,
        SIDE,
    );
    let rotation = world.get::<Transform>(camera).unwrap().rotation;
    (world, rotation)
}

/// Where the ray through the centre of pixel (x, y) meets the floor, if it does within 90 m.
fn floor_hit(rotation: Quat, x: u32, y: u32) -> Option<Vec3> {
    let t = (0.5 * YFOV).tan();
    let ndc_x = 2.0 * (x as f32 + 0.5) / SIDE as f32 - 1.0;
    let ndc_y = 1.0 - 2.0 * (y as f32 + 0.5) / SIDE as f32;
    let dir = rotation * Vec3::new(ndc_x * t, ndc_y * t, -1.0);
    if dir.y >= 0.0 {
        return None;
    }
    let hit = EYE + dir * (-EYE.y / dir.y);
    (hit.x.abs() < 90.0 && hit.z.abs() < 90.0).then_some(hit)
}

#[test]
fn floor_crossing_the_eye_plane_is_clipped_covered_and_correct() {
    let light = Vec3::new(0.3, -0.8, -0.5).normalize();
    let expected = FRAC_1_PI * FLOOR_OD * Vec3::new(1.0, 0.9, 0.8) * -light.y;
    for pipeline in ZBUFFER {
        let (world, rotation) = eye_plane_world(None);
        let out = render(world, pipeline);
        let fb = out.framebuffer();
        assert_finite_non_negative(fb, &format!("{pipeline}"));
        let clipped = out.report.counts.get("triangles_clipped").copied();
        assert!(clipped.unwrap_or(0) > 0, "{pipeline}: nothing was clipped");
        let mut hits = 0;
        for y in 0..SIDE {
            for x in 0..SIDE {
                let c = fb.pixel(x, y);
                if floor_hit(rotation, x, y).is_some() {
                    hits += 1;
                    assert!(
                        rel_diff(c, expected, 1e-6) < 1e-3,
                        "{pipeline}: pixel ({x}, {y}) is {c}, expected {expected}"
                    );
                }
            }
        }
        assert!(
            hits > (SIDE * SIDE / 2) as usize,
            "{pipeline}: {hits} floor pixels"
        );
    }
}

#[test]
fn floor_crossing_the_eye_plane_has_the_closed_form_point_light_value_phong() {
    let (position, intensity) = (Vec3::new(0.5, 2.0, -3.0), Vec3::splat(5.0));
    let light = Vec3::new(0.3, -0.8, -0.5).normalize();
    let directional = FRAC_1_PI * FLOOR_OD * Vec3::new(1.0, 0.9, 0.8) * -light.y;
    let (world, rotation) = eye_plane_world(Some((position, intensity)));
    let out = render(world, PipelineName::ZBufferPhong);
    let fb = out.framebuffer();
    assert_finite_non_negative(fb, "phong");
    let mut checked = 0;
    for y in 0..SIDE {
        for x in 0..SIDE {
            let Some(hit) = floor_hit(rotation, x, y) else {
                continue;
            };
            let to_light = position - hit;
            let d = to_light.length();
            let expected =
                directional + FRAC_1_PI * FLOOR_OD * intensity * (to_light.y / d) / (d * d);
            let c = fb.pixel(x, y);
            assert!(
                rel_diff(c, expected, 1e-6) < 1e-3,
                "pixel ({x}, {y}) at {hit}: {c}, expected {expected}"
            );
            checked += 1;
        }
    }
    assert!(checked > (SIDE * SIDE / 2) as usize, "{checked} pixels");
}

#[test]
fn ambient_alone_lights_the_plane() {
    // Guard for the helpers above: I_a k_a O_d alone on a plane with no light.
    for pipeline in ZBUFFER {
        let (mut world, _) = plane_world();
        world.insert_resource(Ambient(Vec3::splat(0.5)));
        let out = render(world, pipeline);
        let covered = assert_covered_equal(
            out.framebuffer(),
            0.5 * PLANE_OD,
            1e-6,
            &format!("{pipeline}"),
        );
        assert_eq!(covered, (SIDE * SIDE) as usize, "{pipeline}");
    }
}
