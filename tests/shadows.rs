//! Shadows in the local pipelines (issue 12): shadow maps (Williams 1978) against the ray
//! tracer's shadow rays, the reference for S_i. Hard shadows from a point, a directional and
//! a Warn light over a plane with a box occluder; stiff cases (grazing light, a tiny occluder
//! resting on the floor, tiny and huge scenes); the Cornell box's area light; the schedule
//! (left out without shadows, maps reused when only the camera moves).

mod common;

use bevy_ecs::prelude::*;
use common::{ortho_camera, render_with, scheduled_builtin, spawn_mesh};
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::io::primitives::{cuboid, grid_plane};
use foley::engine::metrics::compare_masked;
use foley::engine::scene::{
    Attenuation, Camera, DirectionalLight, Flaps, Framebuffer, Material, PointLight, Projection,
    Transform, WarnLight,
};
use foley::pipelines::PipelineName;

const PHONG: PipelineName = PipelineName::ZBufferPhong;
const RT: PipelineName = PipelineName::RayTrace;

/// Which light shines on the test scene.
#[derive(Clone, Copy, Debug)]
enum Light {
    Point,
    Directional,
    Warn,
}

/// A floor 8 x 8 (times `scale`) with a box held over it (or resting on it), lit by `light`,
/// seen from straight above by an orthographic camera `half` metres (times `scale`) across
/// half the image, `size` pixels square.
fn box_over_plane(light: Light, scale: f32, size: u32) -> World {
    let mut world = World::new();
    spawn_mesh(
        &mut world,
        grid_plane(8.0 * scale, 8.0 * scale, 4, 4),
        Transform::default(),
        Material::lambertian(Vec3::splat(0.8)),
    );
    // The box: its shadow is about a quarter of the image.
    spawn_mesh(
        &mut world,
        cuboid(Vec3::new(1.0, 0.25, 1.0) * scale),
        Transform::from_translation(Vec3::new(-0.3, 1.5, -0.2) * scale),
        Material::lambertian(Vec3::splat(0.5)),
    );
    let at = |p: Vec3| p * scale;
    match light {
        Light::Point => {
            world.spawn((
                Transform::from_translation(at(Vec3::new(0.4, 4.0, 0.3))),
                PointLight {
                    intensity: Vec3::splat(16.0 * scale * scale),
                    attenuation: Attenuation::InverseSquare,
                    shadows: true,
                },
            ));
        }
        Light::Directional => {
            world.spawn((
                Transform::looking_at(at(Vec3::new(3.0, 4.0, 1.0)), Vec3::ZERO, Vec3::Z),
                DirectionalLight {
                    irradiance: Vec3::splat(2.0),
                    shadows: true,
                },
            ));
        }
        Light::Warn => {
            world.spawn((
                Transform::looking_at(
                    at(Vec3::new(0.5, 5.0, 0.2)),
                    at(Vec3::new(0.0, 0.0, 0.3)),
                    Vec3::Z,
                ),
                WarnLight {
                    intensity: Vec3::splat(25.0 * scale * scale),
                    p: 2.0,
                    cone: Some(40f32.to_radians()),
                    smooth_cone: None,
                    flaps: Flaps::default(),
                    attenuation: Attenuation::InverseSquare,
                    shadows: true,
                    one_sided: false,
                },
            ));
        }
    }
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 10.0, 0.0) * scale, Vec3::ZERO, Vec3::NEG_Z),
        Camera {
            projection: Projection::Orthographic {
                xmag: 3.0 * scale,
                ymag: 3.0 * scale,
                znear: 0.1 * scale,
                zfar: 20.0 * scale,
            },
            width: size,
            height: size,
            order: 0,
        },
    ));
    world
}

/// The built-in Cornell box at `size`^2 and `spp` through `pipeline` with `set`.
fn cornell_frame(pipeline: PipelineName, size: u32, spp: u32, set: &[(&str, &str)]) -> Framebuffer {
    let mut o = RenderOptions::new("cornell-box", pipeline);
    o.width = Some(size);
    o.height = Some(size);
    o.spp = spp;
    for (k, v) in set {
        o.settings.insert((*k).into(), (*v).into());
    }
    foley::render(&o)
        .expect("cornell box renders")
        .framebuffer()
        .clone()
}

/// Renders `world` with `pipeline` and extra `--set` pairs.
fn render(world: World, pipeline: PipelineName, spp: u32, set: &[(&str, &str)]) -> Framebuffer {
    let mut o = RenderOptions::new("shadow test", pipeline);
    o.spp = spp;
    for (k, v) in set {
        o.settings.insert((*k).into(), (*v).into());
    }
    render_with(world, &o).framebuffer().clone()
}

/// Pixels within one pixel of a shadow edge of `reference`: a 3x3 neighbourhood whose values
/// differ by more than `contrast` of the image's maximum (edges of the box too).
fn edge_band(reference: &Framebuffer, contrast: f32) -> Vec<bool> {
    let (w, h) = (reference.width as i32, reference.height as i32);
    let max = reference
        .color
        .iter()
        .fold(0.0f32, |m, c| m.max(c.max_element()));
    let at = |x: i32, y: i32| reference.color[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
    let mut jump = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let c = at(x, y);
            jump[(y * w + x) as usize] = [(1, 0), (0, 1), (1, 1), (1, -1)]
                .iter()
                .any(|(dx, dy)| (at(x + dx, y + dy) - c).abs().max_element() > contrast * max);
        }
    }
    // Dilated by one pixel.
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    xx >= 0 && yy >= 0 && xx < w && yy < h && jump[(yy * w + xx) as usize]
                })
            })
        })
        .collect()
}

/// The fraction of pixels outside `band` where `image` agrees with `reference` to 2% of the
/// reference's maximum, and the fraction the reference has in shadow (below a tenth of its
/// maximum) there.
fn agreement(image: &Framebuffer, reference: &Framebuffer, band: &[bool]) -> (f64, f64) {
    let max = reference
        .color
        .iter()
        .fold(0.0f32, |m, c| m.max(c.max_element()));
    let (mut kept, mut agree, mut dark) = (0usize, 0usize, 0usize);
    for ((a, b), edge) in image.color.iter().zip(&reference.color).zip(band) {
        if *edge {
            continue;
        }
        kept += 1;
        agree += usize::from((*a - *b).abs().max_element() <= 0.02 * max);
        dark += usize::from(b.max_element() < 0.1 * max);
    }
    (agree as f64 / kept as f64, dark as f64 / kept as f64)
}

/// Hard shadows from a point, a directional and a Warn light: the maps agree with the ray
/// tracer's shadow rays on at least 99.5% of the pixels outside a 1-pixel band around edges,
/// at the default map size and filter, for a shadow of about a quarter of a 256^2 image.
#[test]
fn hard_shadows_agree_with_the_ray_tracer() {
    for light in [Light::Point, Light::Directional, Light::Warn] {
        let traced = render(box_over_plane(light, 1.0, 256), RT, 1, &[]);
        let mapped = render(box_over_plane(light, 1.0, 256), PHONG, 1, &[]);
        let band = edge_band(&traced, 0.05);
        let (agree, dark) = agreement(&mapped, &traced, &band);
        eprintln!(
            "{light:?}: {:.3}% agree, {:.1}% in shadow",
            agree * 100.0,
            dark * 100.0
        );
        assert!(
            dark > 0.05,
            "{light:?}: the shadow covers {dark} of the image"
        );
        assert!(agree >= 0.995, "{light:?}: {agree} of the pixels agree");
        // Without shadows the same pixels do not agree (the test can fail).
        let unshadowed = render(
            box_over_plane(light, 1.0, 256),
            PHONG,
            1,
            &[("shadows", "off")],
        );
        let (off, _) = agreement(&unshadowed, &traced, &band);
        assert!(off < 0.95, "{light:?}: {off} agree with shadows off");
    }
}

/// The same at 1e-4 m and 1e6 m across: the bias is in texels and in the scene's own units.
#[test]
fn hard_shadows_hold_at_any_scale() {
    for scale in [1.25e-5f32, 1.25e5] {
        for light in [Light::Point, Light::Directional] {
            let traced = render(box_over_plane(light, scale, 128), RT, 1, &[]);
            let mapped = render(box_over_plane(light, scale, 128), PHONG, 1, &[]);
            let band = edge_band(&traced, 0.05);
            let (agree, dark) = agreement(&mapped, &traced, &band);
            eprintln!("{scale} {light:?}: {:.3}% agree", agree * 100.0);
            assert!(dark > 0.05, "{scale} {light:?}: shadow {dark}");
            assert!(agree >= 0.995, "{scale} {light:?}: {agree} agree");
        }
    }
}

/// A directional light grazing the floor at 89.9 degrees from its normal: no acne, the floor
/// as lit as the ray tracer says everywhere, with maps and with shadow-volume BSP trees.
#[test]
fn grazing_light_leaves_no_acne() {
    let grazing = |pipeline| {
        let mut world = World::new();
        spawn_mesh(
            &mut world,
            grid_plane(8.0, 8.0, 8, 8),
            Transform::default(),
            Material::lambertian(Vec3::splat(0.8)),
        );
        let theta = 89.9f32.to_radians();
        let towards_light = Vec3::new(theta.sin(), theta.cos(), 0.3 * theta.sin()).normalize();
        world.spawn((
            Transform::looking_at(towards_light * 10.0, Vec3::ZERO, Vec3::Y),
            DirectionalLight {
                irradiance: Vec3::splat(1000.0),
                shadows: true,
            },
        ));
        ortho_camera(
            &mut world,
            Vec3::new(0.0, 10.0, 0.0),
            Vec3::ZERO,
            Vec3::NEG_Z,
            3.0,
            128,
            128,
        );
        render(world, pipeline, 1, &[])
    };
    let traced = grazing(RT);
    let max = traced
        .color
        .iter()
        .fold(0.0f32, |m, c| m.max(c.max_element()));
    assert!(max > 0.1, "the grazing light lights the floor: {max}");
    // zbuffer-phong's default is the map, bsp-phong's the shadow-volume BSP tree.
    for (method, pipeline) in [("map", PHONG), ("svbsp", BSP)] {
        let shadowed = grazing(pipeline);
        let acne = shadowed
            .color
            .iter()
            .zip(&traced.color)
            .filter(|(a, b)| (**a - **b).abs().max_element() > 0.01 * max)
            .count();
        assert_eq!(
            acne, 0,
            "{method}: {acne} pixels differ from the ray tracer"
        );
    }
}

/// A cube 1e-3 of the floor's size resting on it, under a directional light at 45 degrees,
/// seen from above at four times the magnification (its shadow a few pixels long).
fn resting_occluder_world() -> World {
    let mut world = World::new();
    spawn_mesh(
        &mut world,
        grid_plane(8.0, 8.0, 1, 1),
        Transform::default(),
        Material::lambertian(Vec3::splat(0.8)),
    );
    let side = 8e-3;
    spawn_mesh(
        &mut world,
        cuboid(Vec3::splat(0.5 * side)),
        Transform::from_translation(Vec3::new(0.0, 0.5 * side, 0.0)),
        Material::lambertian(Vec3::splat(0.5)),
    );
    world.spawn((
        Transform::looking_at(Vec3::new(1.0, 1.0, 0.3), Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(2.0),
            shadows: true,
        },
    ));
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 10.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        0.05,
        128,
        128,
    );
    world
}

/// [`resting_occluder_world`]: the map agrees with the tracer outside a 1-pixel band (no light
/// leaking under the cube wider than that).
#[test]
fn tiny_occluder_resting_on_the_floor_does_not_leak() {
    let scene = |pipeline| render(resting_occluder_world(), pipeline, 1, &[]);
    let traced = scene(RT);
    let mapped = scene(PHONG);
    let band = edge_band(&traced, 0.05);
    let (agree, dark) = agreement(&mapped, &traced, &band);
    eprintln!(
        "tiny occluder: {:.3}% agree, {:.2}% dark",
        agree * 100.0,
        dark * 100.0
    );
    assert!(agree >= 0.995, "{agree} agree");
}

/// Pixels of the Cornell box at least one pixel away from any showing the emitter (a radiance
/// above any lit surface's) in `fb`.
fn outside_emitter(fb: &Framebuffer) -> Vec<bool> {
    let (w, h) = (fb.width as i32, fb.height as i32);
    let bright = |x: i32, y: i32| {
        x >= 0 && y >= 0 && x < w && y < h && fb.color[(y * w + x) as usize].max_element() >= 1.0
    };
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| !(-1..=1).any(|dy| (-1..=1).any(|dx| bright(x + dx, y + dy))))
        .collect()
}

/// The Cornell box's area light (16 Warn samples, a hemicube of maps each): `zbuffer-phong`
/// against `raytrace`, relative L2 outside the emitter (and a pixel around it). Measured at
/// 64^2, phong 4 spp against raytrace 16 spp: 6.1% with maps, 29.7% with `shadows=off`.
#[test]
fn cornell_box_area_shadows_are_close_to_the_ray_tracer() {
    let size = 64u32;
    let cornell = |pipeline, spp| {
        let mut o = RenderOptions::new("cornell-box", pipeline);
        o.width = Some(size);
        o.height = Some(size);
        o.spp = spp;
        foley::render(&o)
            .expect("cornell box renders")
            .framebuffer()
            .clone()
    };
    let traced = cornell(RT, 16);
    let mask = outside_emitter(&traced);
    let mapped = cornell(PHONG, 4);
    let e = compare_masked(&mapped.color, &traced.color, &mask);
    let mut o = RenderOptions::new("cornell-box", PHONG);
    o.width = Some(size);
    o.height = Some(size);
    o.spp = 4;
    o.settings.insert("shadows".into(), "off".into());
    let off = foley::render(&o).expect("renders").framebuffer().clone();
    let e_off = compare_masked(&off.color, &traced.color, &mask);
    eprintln!(
        "cornell: rel L2 {:.4} with maps, {:.4} without",
        e.rel_l2, e_off.rel_l2
    );
    assert!(e.rel_l2 < 0.10, "rel L2 {}", e.rel_l2);
    assert!(
        e_off.rel_l2 > 2.0 * e.rel_l2,
        "shadows off {}",
        e_off.rel_l2
    );
}

/// The area samples decided once per image tile and triangle (`shadow::region`, and per
/// quarter and cell of the tile) give the bits the per-span decisions and depth tests give:
/// the Cornell box in `zbuffer-phong` (1 and 4 spp) and `bsp-phong` with maps, rendered with
/// the tile decisions and without. The counts add up: every (span, sample) pair asked for is
/// decided by a quad, by the span's tiles or tested lane by lane (at least once: a span
/// across cube faces counts per face), the quads take only pairs that the spans would
/// otherwise decide or test (no more lane lookups with them), and none without them.
#[test]
fn tile_decisions_give_the_same_bits_as_per_span_ones() {
    use std::sync::atomic::Ordering;

    use foley::engine::report::RenderCounts;
    use foley::engine::shadow::region::TILE_REGIONS;
    let cornell = |pipeline, size, spp, set: &[(&str, &str)]| {
        let mut o = RenderOptions::new("cornell-box", pipeline);
        o.width = Some(size);
        o.height = Some(size);
        o.spp = spp;
        for (k, v) in set {
            o.settings.insert((*k).into(), (*v).into());
        }
        let out = foley::render(&o).expect("cornell box renders");
        let counts = out.world.resource::<RenderCounts>().clone();
        (out.framebuffer().clone(), counts)
    };
    for (pipeline, size, spp, set) in [
        (PHONG, 256, 1, &[][..]),
        (PHONG, 128, 4, &[][..]),
        (BSP, 128, 1, &[("shadows", "map")][..]),
    ] {
        TILE_REGIONS.store(false, Ordering::Relaxed);
        let (per_span, off) = cornell(pipeline, size, spp, set);
        TILE_REGIONS.store(true, Ordering::Relaxed);
        let (per_tile, on) = cornell(pipeline, size, spp, set);
        for c in [&off, &on] {
            let asked = c.get("shadow_span_samples");
            let decided = ["by_quad", "lit", "dark", "looked_up"]
                .map(|k| c.get(&format!("shadow_span_samples_{k}")));
            assert!(asked > 1000, "{pipeline}: {asked} pairs");
            assert!(
                decided.iter().sum::<u64>() >= asked,
                "{decided:?} of {asked}"
            );
            assert!(c.get("shadow_lane_lookups") <= 8 * decided[3]);
            assert!(c.get("shadow_lane_lookups") >= decided[3]);
        }
        assert_eq!(off.get("shadow_quads"), 0);
        assert_eq!(off.get("shadow_span_samples_by_quad"), 0);
        assert!(on.get("shadow_quads") > 0);
        assert!(on.get("shadow_span_samples_by_quad") > 0);
        assert_eq!(
            on.get("shadow_span_samples"),
            off.get("shadow_span_samples")
        );
        let lookups = [&off, &on].map(|c| c.get("shadow_lane_lookups"));
        assert!(
            lookups[1] <= lookups[0],
            "lane lookups without, with quads: {lookups:?}"
        );
        let bits = |f: &foley::engine::scene::Framebuffer| -> Vec<u32> {
            f.color
                .iter()
                .flat_map(|c| c.to_array().map(f32::to_bits))
                .collect()
        };
        let differing = bits(&per_span)
            .iter()
            .zip(&bits(&per_tile))
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "{pipeline} {size}^2 {spp} spp");
        // Lit, not black.
        let mean: f32 = per_tile.color.iter().map(|c| c.element_sum()).sum::<f32>()
            / per_tile.color.len() as f32;
        assert!(mean > 0.05, "{pipeline}: mean {mean}");
    }
}

/// The schedule: `build_shadow_maps` runs in the Lighting stage when a light asks for shadows,
/// is left out with a reason otherwise, and a camera move reuses the maps.
#[test]
fn maps_are_reused_when_only_the_camera_moves() {
    let (mut world, mut recipe) = scheduled_builtin("cornell-box", PHONG, 32);
    assert!(
        recipe
            .system_names()
            .contains(&"build_shadow_maps".to_owned())
    );
    recipe.run(&mut world);
    let built = world
        .resource::<foley::engine::report::RenderCounts>()
        .get("shadow_maps_built");
    assert!(built >= 16, "one map per area sample: {built}");
    for mut t in world
        .query_filtered::<&mut Transform, With<Camera>>()
        .iter_mut(&mut world)
    {
        t.translation.x += 0.1;
    }
    recipe.run(&mut world);
    let counts = world.resource::<foley::engine::report::RenderCounts>();
    assert_eq!(counts.get("shadow_maps_built"), 0);
    assert_eq!(counts.get("shadow_maps_reused"), built);

    // Without shadows the system is left out, with the reason.
    let mut o = RenderOptions::new("cornell-box", PHONG);
    o.width = Some(16);
    o.settings.insert("shadows".into(), "off".into());
    let out = foley::render(&o).expect("renders");
    assert!(!out.report.systems.iter().any(|s| s == "build_shadow_maps"));
    assert!(
        out.report
            .left_out
            .iter()
            .any(|l| l.system == "build_shadow_maps")
    );
}

// Shadow volumes (Crow 1977), counted per pixel: `--set shadows=volume`.

const VOLUME: &[(&str, &str)] = &[("shadows", "volume")];

/// The pixels outside `band` where `image` and `reference` differ by more than 2% of the
/// reference's maximum.
fn disagreeing(image: &Framebuffer, reference: &Framebuffer, band: &[bool]) -> usize {
    let (agree, _) = agreement(image, reference, band);
    let kept = band.iter().filter(|b| !**b).count();
    ((1.0 - agree) * kept as f64).round() as usize
}

/// `counted` against `traced` outside `band`: prints the agreement, and asserts that more than
/// `min_dark` of the kept pixels are in shadow and that none of them differs.
fn assert_counters_agree(
    counted: &Framebuffer,
    traced: &Framebuffer,
    band: &[bool],
    min_dark: f64,
    what: &str,
) {
    let (agree, dark) = agreement(counted, traced, band);
    let wrong = disagreeing(counted, traced, band);
    eprintln!(
        "{what}: {:.3}% agree ({wrong} differ), {:.1}% in shadow",
        agree * 100.0,
        dark * 100.0
    );
    assert!(dark > min_dark, "{what}: the shadow covers {dark}");
    assert_eq!(wrong, 0, "{what}: {agree} agree");
}

/// Hard shadows from a point, a directional and a Warn light at the default settings: the
/// volumes' counters agree with the ray tracer's shadow rays on every pixel outside a 1-pixel
/// band around edges, in `zbuffer-phong` and in `bsp-phong`.
#[test]
fn volumes_agree_with_the_ray_tracer_on_every_pixel() {
    for light in [Light::Point, Light::Directional, Light::Warn] {
        let traced = render(box_over_plane(light, 1.0, 128), RT, 1, &[]);
        let band = edge_band(&traced, 0.05);
        for pipeline in [PHONG, PipelineName::BspPhong] {
            let counted = render(box_over_plane(light, 1.0, 128), pipeline, 1, VOLUME);
            assert_counters_agree(
                &counted,
                &traced,
                &band,
                0.05,
                &format!("{light:?} {pipeline}"),
            );
        }
    }
    // Several samples per pixel: one counter per sample.
    let traced = render(box_over_plane(Light::Point, 1.0, 64), RT, 4, &[]);
    let counted = render(box_over_plane(Light::Point, 1.0, 64), PHONG, 4, VOLUME);
    let band = edge_band(&traced, 0.05);
    assert_eq!(disagreeing(&counted, &traced, &band), 0, "4 spp");
}

/// A perspective scene: the floor and the box of [`box_over_plane`] under a point light at
/// `light`, seen from `eye` looking at `target`.
fn perspective_box_scene(light: Vec3, eye: Vec3, target: Vec3) -> World {
    let mut world = box_over_plane(Light::Point, 1.0, 128);
    let cameras: Vec<Entity> = world
        .query_filtered::<Entity, With<Camera>>()
        .iter(&world)
        .collect();
    for c in cameras {
        world.despawn(c);
    }
    for mut t in world
        .query_filtered::<&mut Transform, With<PointLight>>()
        .iter_mut(&mut world)
    {
        t.translation = light;
    }
    common::perspective_camera(&mut world, eye, target, Vec3::Y, 1.2, 0.01, 128, 128);
    world
}

/// (what, light, eye, target): the camera under the box, in its shadow, looking across the
/// floor out of it; and a light behind the camera.
const CAMERA_IN_SHADOW: [(&str, Vec3, Vec3, Vec3); 2] = [
    (
        "camera in the box's shadow",
        Vec3::new(0.4, 4.0, 0.3),
        Vec3::new(-0.3, 0.6, -0.2),
        Vec3::new(2.5, 0.0, 2.0),
    ),
    (
        "light behind the camera",
        Vec3::new(-4.0, 4.0, 7.0),
        Vec3::new(0.0, 3.5, 4.5),
        Vec3::new(-0.3, 0.0, -0.5),
    ),
];

/// The camera inside a shadow volume (under the box, in its shadow, looking across the floor
/// out of it) and a light behind the camera: z-fail counting is exact wherever the eye is.
#[test]
fn volumes_hold_with_the_camera_inside_one_and_the_light_behind_it() {
    for (what, light, eye, target) in CAMERA_IN_SHADOW {
        let traced = render(perspective_box_scene(light, eye, target), RT, 1, &[]);
        let counted = render(perspective_box_scene(light, eye, target), PHONG, 1, VOLUME);
        let band = edge_band(&traced, 0.05);
        assert_counters_agree(&counted, &traced, &band, 0.02, what);
        let off = render(
            perspective_box_scene(light, eye, target),
            PHONG,
            1,
            &[("shadows", "off")],
        );
        assert!(
            disagreeing(&off, &traced, &band) > 50,
            "{what}: the test can fail"
        );
    }
}

/// An occluder resting on the floor (1e-3 of the floor's size): no light leaks under it, the
/// counters agree with the tracer on every pixel outside a 1-pixel band.
#[test]
fn volumes_do_not_leak_under_an_occluder_resting_on_the_floor() {
    let scene = |pipeline, set: &[(&str, &str)]| render(resting_occluder_world(), pipeline, 1, set);
    let traced = scene(RT, &[]);
    let counted = scene(PHONG, VOLUME);
    let band = edge_band(&traced, 0.05);
    assert_counters_agree(&counted, &traced, &band, 0.002, "resting occluder");
    let off = scene(PHONG, &[("shadows", "off")]);
    assert!(disagreeing(&off, &traced, &band) > 20, "the test can fail");
}

/// The schedule: `build_shadow_volumes` runs before `build_shadow_maps` in `zbuffer-phong` with
/// `shadows=volume`, a camera move reuses the volumes, and the maps are drawn only for the
/// lights the volumes do not take; flat shading leaves the volumes out with its reason.
#[test]
fn volumes_are_scheduled_and_reused_when_only_the_camera_moves() {
    let mut world = box_over_plane(Light::Point, 1.0, 32);
    let mut settings = foley::engine::scene::RenderSettings::default();
    settings.extra.insert("shadows".into(), "volume".into());
    world.insert_resource(settings);
    let features = foley::render::features_of(&mut world);
    let mut recipe = foley::pipelines::build_recipe(PHONG, &features).expect("a recipe");
    foley::pipelines::prepare_world(&mut world);
    recipe.schedule.initialize(&mut world).expect("builds");
    let names = recipe.system_names();
    let at = |n: &str| names.iter().position(|s| s == n).expect(n);
    assert!(at("build_shadow_volumes") < at("build_shadow_maps"));
    recipe.run(&mut world);
    let counts = world.resource::<foley::engine::report::RenderCounts>();
    assert_eq!(counts.get("shadow_volumes_built"), 1);
    assert_eq!(
        counts.get("shadow_maps_built"),
        0,
        "the volume takes the light"
    );
    assert!(counts.get("shadow_volume_faces_drawn") > 0);
    for mut t in world
        .query_filtered::<&mut Transform, With<Camera>>()
        .iter_mut(&mut world)
    {
        t.translation.x += 0.1;
    }
    recipe.run(&mut world);
    let counts = world.resource::<foley::engine::report::RenderCounts>();
    assert_eq!(counts.get("shadow_volumes_built"), 0);
    assert_eq!(counts.get("shadow_volumes_reused"), 1);

    let flat = foley::pipelines::build_recipe(PipelineName::ZBufferFlat, &features).unwrap();
    assert!(
        flat.system_names()
            .contains(&"build_shadow_maps".to_owned())
    );
    let left = flat
        .left_out
        .iter()
        .find(|l| l.system == "build_shadow_volumes")
        .expect("left out");
    assert!(
        left.reason.contains("before rasterization"),
        "{}",
        left.reason
    );
}

/// An open occluder (a single quad held over the floor, wound away from the light: turned to
/// face it) casts one volume per triangle: hard shadows from a point and a directional light
/// agree with the ray tracer on every pixel outside a 1-pixel band.
#[test]
fn an_open_occluder_casts_a_volume_per_triangle() {
    for light in [Light::Point, Light::Directional] {
        let scene = |pipeline, set: &[(&str, &str)]| {
            let mut world = box_over_plane(light, 1.0, 128);
            let boxes: Vec<Entity> = world
                .query_filtered::<Entity, With<foley::engine::scene::Mesh>>()
                .iter(&world)
                .collect();
            // The second mesh spawned is the box: replace it with a quad, upside down.
            world.despawn(boxes[1]);
            spawn_mesh(
                &mut world,
                grid_plane(2.0, 1.5, 3, 2),
                Transform {
                    rotation: foley::engine::glam::Quat::from_rotation_x(3.0),
                    ..Transform::from_translation(Vec3::new(-0.3, 1.5, -0.2))
                },
                Material::lambertian(Vec3::splat(0.5)),
            );
            render(world, pipeline, 1, set)
        };
        let traced = scene(RT, &[]);
        let counted = scene(PHONG, VOLUME);
        let band = edge_band(&traced, 0.05);
        assert_counters_agree(
            &counted,
            &traced,
            &band,
            0.03,
            &format!("open occluder, {light:?}"),
        );
    }
}

/// The counters are integers summed per tile: the image is the same bytes for any thread
/// count (the Cornell box: 16 area samples, one counter each).
#[test]
fn volumes_give_the_same_bytes_for_any_thread_count() {
    let render_with_threads = |threads| {
        let mut o = RenderOptions::new("cornell-box", PHONG);
        o.width = Some(48);
        o.height = Some(48);
        o.threads = Some(threads);
        o.settings.insert("shadows".into(), "volume".into());
        let out = foley::render(&o).expect("renders");
        assert!(
            out.report
                .systems
                .contains(&"build_shadow_volumes".to_owned())
        );
        let bits: Vec<[u32; 3]> = out
            .framebuffer()
            .color
            .iter()
            .map(|c| c.to_array().map(f32::to_bits))
            .collect();
        bits
    };
    assert_eq!(render_with_threads(1), render_with_threads(2));
}

// Chin and Feiner's shadow-volume BSP trees in `bsp-phong` (its default, `--set shadows=svbsp`).

const BSP: PipelineName = PipelineName::BspPhong;
const SVBSP: &[(&str, &str)] = &[("shadows", "svbsp")];

/// Hard shadows from a point, a directional and a Warn light: `bsp-phong`'s lit and shadowed
/// fragments (by default, and by name) agree with the ray tracer's shadow rays on every pixel
/// outside a 1-pixel band around edges; with shadows off they do not.
#[test]
fn svbsp_agrees_with_the_ray_tracer_on_every_pixel() {
    for light in [Light::Point, Light::Directional, Light::Warn] {
        let traced = render(box_over_plane(light, 1.0, 128), RT, 1, &[]);
        let band = edge_band(&traced, 0.05);
        let split = render(box_over_plane(light, 1.0, 128), BSP, 1, &[]);
        assert_counters_agree(&split, &traced, &band, 0.05, &format!("svbsp {light:?}"));
        let named = render(box_over_plane(light, 1.0, 128), BSP, 1, SVBSP);
        assert_eq!(named.color, split.color, "svbsp is bsp-phong's default");
        let off = render(
            box_over_plane(light, 1.0, 128),
            BSP,
            1,
            &[("shadows", "off")],
        );
        assert!(
            disagreeing(&off, &traced, &band) > 100,
            "{light:?}: the test can fail"
        );
    }
}

/// Scenes 1e-4 m and 1e6 m across, and a point light 1e6 m away from a 1 m scene: the
/// tolerance is relative to the scene's size, the planes are f64.
#[test]
fn svbsp_holds_at_any_scale_and_with_a_light_far_away() {
    for scale in [1.25e-5f32, 1.25e5] {
        for light in [Light::Point, Light::Directional] {
            let traced = render(box_over_plane(light, scale, 128), RT, 1, &[]);
            let split = render(box_over_plane(light, scale, 128), BSP, 1, &[]);
            let band = edge_band(&traced, 0.05);
            assert_counters_agree(&split, &traced, &band, 0.05, &format!("{scale} {light:?}"));
        }
    }
    let far = || {
        let mut world = box_over_plane(Light::Point, 1.0, 128);
        for (mut t, mut l) in world
            .query::<(&mut Transform, &mut PointLight)>()
            .iter_mut(&mut world)
        {
            // Slanted, so the box does not hide its shadow from the camera above.
            t.translation = Vec3::new(3.0, 4.0, 1.0) * 2e5;
            l.intensity = Vec3::splat(2.0 * t.translation.length_squared());
        }
        world
    };
    let traced = render(far(), RT, 1, &[]);
    let split = render(far(), BSP, 1, &[]);
    let band = edge_band(&traced, 0.05);
    assert_counters_agree(&split, &traced, &band, 0.05, "light 1e6 m away");
}

/// The camera in the box's shadow (under it, looking out across the floor) and a light behind
/// the camera: the fragments are view independent, so exact wherever the eye is.
#[test]
fn svbsp_holds_with_the_camera_inside_a_shadow() {
    for (what, light, eye, target) in CAMERA_IN_SHADOW {
        let traced = render(perspective_box_scene(light, eye, target), RT, 1, &[]);
        let split = render(perspective_box_scene(light, eye, target), BSP, 1, &[]);
        let band = edge_band(&traced, 0.05);
        assert_counters_agree(&split, &traced, &band, 0.02, what);
    }
    // Resting on the floor: no light leaks under the occluder.
    let traced = render(resting_occluder_world(), RT, 1, &[]);
    let split = render(resting_occluder_world(), BSP, 1, &[]);
    let band = edge_band(&traced, 0.05);
    assert_counters_agree(&split, &traced, &band, 0.002, "resting occluder");
}

/// A transparent quad (k_t = 0.5, O_t = (1, 0.5, 0.25)) held over the floor under a slanted
/// directional light (from +x: the shadow falls 2 m towards -x, clear of the quad's footprint): inside the shadow, `bsp-phong`
/// and the ray tracer are k_t O_t = (0.5, 0.25, 0.125) times the unshadowed image, per
/// channel, and they agree on every pixel outside a 1-pixel band.
#[test]
fn a_transparent_occluder_lets_kt_ot_through() {
    let kt_ot = Vec3::new(0.5, 0.25, 0.125);
    let scene = |pipeline, set: &[(&str, &str)]| {
        let mut world = box_over_plane(Light::Directional, 1.0, 128);
        let meshes: Vec<Entity> = world
            .query_filtered::<Entity, With<foley::engine::scene::Mesh>>()
            .iter(&world)
            .collect();
        world.despawn(meshes[1]);
        let mut glass = Material::lambertian(Vec3::splat(0.5));
        glass.kt = 0.5;
        glass.ot = Vec3::new(1.0, 0.5, 0.25);
        spawn_mesh(
            &mut world,
            grid_plane(0.8, 0.8, 1, 1),
            Transform::from_translation(Vec3::new(1.2, 1.0, 0.0)),
            glass,
        );
        for mut t in world
            .query_filtered::<&mut Transform, With<DirectionalLight>>()
            .iter_mut(&mut world)
        {
            *t = Transform::looking_at(Vec3::new(4.0, 2.0, 0.3), Vec3::ZERO, Vec3::Z);
        }
        render(world, pipeline, 1, set)
    };
    let traced = scene(RT, &[]);
    let unlit = scene(BSP, &[("shadows", "off")]);
    let split = scene(BSP, &[]);
    let band = edge_band(&traced, 0.02);
    for (image, what) in [(&split, "svbsp"), (&traced, "raytrace")] {
        let mut inside = 0;
        for ((a, b), edge) in image.color.iter().zip(&unlit.color).zip(&band) {
            if *edge || (*a - *b).abs().max_element() <= 0.02 * b.max_element() {
                continue;
            }
            inside += 1;
            let expected = *b * kt_ot;
            assert!(
                (*a - expected).abs().max_element() <= 0.02 * b.max_element(),
                "{what}: {a} where k_t O_t times {b} is {expected}"
            );
        }
        eprintln!("{what}: {inside} pixels in the transparent shadow");
        // The shadow: 0.8 m square on a 6 m view of 128 pixels, less its band.
        assert!(inside > 100, "{what}: {inside} pixels in the shadow");
    }
    assert_eq!(
        disagreeing(&split, &traced, &band),
        0,
        "svbsp against raytrace"
    );
}

/// A shadow method under test: its name, the pipeline, the `--set` pairs that choose it.
type Method = (
    &'static str,
    PipelineName,
    &'static [(&'static str, &'static str)],
);

/// A pane 0.8 m square (`kt`, O_t = (1, 0.5, 0.25)) 1 m over the floor of [`box_over_plane`]
/// (the box taken away), under a point light low at +x: the shadow falls around the origin,
/// 0.3 m clear of the pane's footprint in the view from above. Rendered by `pipeline`.
fn pane_under_point_light(pipeline: PipelineName, kt: f32, set: &[(&str, &str)]) -> Framebuffer {
    let mut world = box_over_plane(Light::Point, 1.0, 128);
    let meshes: Vec<Entity> = world
        .query_filtered::<Entity, With<foley::engine::scene::Mesh>>()
        .iter(&world)
        .collect();
    world.despawn(meshes[1]);
    let mut pane = Material::lambertian(Vec3::splat(0.5));
    pane.kt = kt;
    pane.ot = Vec3::new(1.0, 0.5, 0.25);
    spawn_mesh(
        &mut world,
        grid_plane(0.8, 0.8, 1, 1),
        Transform::from_translation(Vec3::new(1.5, 1.0, 0.3)),
        pane,
    );
    for mut t in world
        .query_filtered::<&mut Transform, With<PointLight>>()
        .iter_mut(&mut world)
    {
        t.translation = Vec3::new(3.0, 2.0, 0.3);
    }
    render(world, pipeline, 1, set)
}

/// The pane of [`pane_under_point_light`] at k_t = 0.5, O_t = (1, 0.5, 0.25): the floor in its
/// shadow (where the ray tracer differs from the unshadowed image, outside a 1-pixel band)
/// equals the ray tracer's per channel within 1% with maps (`zbuffer-phong`, and `bsp-phong`
/// with `shadows=map`) and with shadow trees (`bsp-phong`'s default), and is k_t O_t =
/// (0.5, 0.25, 0.125) of the unshadowed floor; the same pane opaque leaves exactly 0 there.
#[test]
fn a_transparent_pane_dims_a_point_light_per_channel_in_maps_and_svbsp() {
    let kt_ot = Vec3::new(0.5, 0.25, 0.125);
    let methods: [Method; 3] = [
        ("map", PHONG, &[]),
        ("bsp map", BSP, &[("shadows", "map")]),
        ("svbsp", BSP, &[]),
    ];
    let unlit = pane_under_point_light(PHONG, 0.5, &[("shadows", "off")]);
    for (kt, expected_share) in [(0.5, kt_ot), (0.0, Vec3::ZERO)] {
        let traced = pane_under_point_light(RT, kt, &[]);
        let band = edge_band(&traced, 0.02);
        // The shadow: where the tracer's shadow rays dimmed the floor.
        let shadow: Vec<bool> = traced
            .color
            .iter()
            .zip(&unlit.color)
            .zip(&band)
            .map(|((t, u), edge)| !edge && (*t - *u).abs().max_element() > 0.02 * u.max_element())
            .collect();
        let count = shadow.iter().filter(|s| **s).count();
        // About a 1.6 m square of a 6 m view at 128 pixels, less its band.
        assert!(count > 500, "kt {kt}: {count} pixels in the shadow");
        for ((t, u), _) in traced
            .color
            .iter()
            .zip(&unlit.color)
            .zip(&shadow)
            .filter(|x| *x.1)
        {
            let e = *u * expected_share;
            assert!(
                (*t - e).abs().max_element() <= 1e-3 * u.max_element(),
                "raytrace at kt {kt}: {t}, k_t O_t times {u} is {e}"
            );
        }
        for (what, pipeline, set) in methods {
            let image = pane_under_point_light(pipeline, kt, set);
            let mut worst = 0.0f32;
            for ((a, t), _) in image
                .color
                .iter()
                .zip(&traced.color)
                .zip(&shadow)
                .filter(|x| *x.1)
            {
                if kt == 0.0 {
                    assert_eq!(*a, Vec3::ZERO, "{what}: an opaque pane's shadow");
                    continue;
                }
                let off = ((*a - *t).abs() / *t).max_element();
                worst = worst.max(off);
                assert!(off <= 0.01, "{what}: {a} where the ray tracer has {t}");
            }
            eprintln!(
                "{what} kt {kt}: {count} shadowed pixels, worst per-channel error {worst:.2e}"
            );
        }
    }
}

/// The schedule: `build_svbsp` runs in the Lighting stage before `build_shadow_maps`, takes
/// every light (no map drawn), and a camera move reuses every tree; with `shadows=map` it is
/// left out with the reason, and `zbuffer-phong` refuses `svbsp` with one clear error.
#[test]
fn svbsp_is_scheduled_and_reused_when_only_the_camera_moves() {
    let (mut world, mut recipe) = scheduled_builtin("cornell-box", BSP, 16);
    let names = recipe.system_names();
    let at = |n: &str| names.iter().position(|s| s == n).expect(n);
    assert!(at("build_bsp_tree") < at("build_svbsp"));
    assert!(at("build_svbsp") < at("build_shadow_maps"));
    recipe.run(&mut world);
    let counts = world.resource::<foley::engine::report::RenderCounts>();
    let built = counts.get("svbsp_built");
    assert!(built >= 16, "one tree per area sample: {built}");
    assert_eq!(
        counts.get("shadow_maps_built"),
        0,
        "the trees take every light"
    );
    assert!(counts.get("svbsp_fragments_shadowed") > 0);
    for mut t in world
        .query_filtered::<&mut Transform, With<Camera>>()
        .iter_mut(&mut world)
    {
        t.translation.x += 0.1;
    }
    recipe.run(&mut world);
    let counts = world.resource::<foley::engine::report::RenderCounts>();
    assert_eq!(counts.get("svbsp_built"), 0);
    assert_eq!(counts.get("svbsp_reused"), built);

    let mut o = RenderOptions::new("cornell-box", BSP);
    o.width = Some(16);
    o.settings.insert("shadows".into(), "map".into());
    let out = foley::render(&o).expect("renders");
    let left = out
        .report
        .left_out
        .iter()
        .find(|l| l.system == "build_svbsp");
    assert_eq!(left.map(|l| l.reason.as_str()), Some("--set shadows=map"));

    let mut o = RenderOptions::new("cornell-box", PHONG);
    o.width = Some(16);
    o.settings.insert("shadows".into(), "svbsp".into());
    let e = foley::render(&o)
        .err()
        .expect("zbuffer-phong has no BSP tree")
        .to_string();
    assert!(e.contains("shadows") && e.contains("svbsp"), "{e}");
}

/// The Cornell box (16 area samples, a shadow tree each): `bsp-phong` at 16 spp against
/// `raytrace` at 256 spp, relative L2 outside the emitter within 5%, and far from it with
/// shadows off. At 32^2 to keep the test fast.
#[test]
fn cornell_box_svbsp_is_within_five_percent_of_the_ray_tracer() {
    let size = 32u32;
    let cornell = |pipeline, spp, set: &[(&str, &str)]| cornell_frame(pipeline, size, spp, set);
    let traced = cornell(RT, 256, &[]);
    let mask = outside_emitter(&traced);
    let split = cornell(BSP, 16, &[]);
    let e = compare_masked(&split.color, &traced.color, &mask);
    let off = cornell(BSP, 16, &[("shadows", "off")]);
    let e_off = compare_masked(&off.color, &traced.color, &mask);
    eprintln!(
        "cornell {size}^2: rel L2 {:.4} with svbsp, {:.4} without shadows",
        e.rel_l2, e_off.rel_l2
    );
    assert!(e.rel_l2 < 0.05, "rel L2 {}", e.rel_l2);
    assert!(
        e_off.rel_l2 > 2.0 * e.rel_l2,
        "shadows off {}",
        e_off.rel_l2
    );
}

/// 10^5 small occluders: one mesh of 100,000 horizontal triangles (about 3 cm across, each in
/// its own cell of a jittered 50 x 50 x 40 lattice filling a slab 2 m square, 1 to 1.5 m over
/// the floor of [`box_over_plane`], the box taken away), under its point light. Their shadow
/// is solid (40 layers each half covering the slab), its edge ragged at the triangles' scale.
fn many_occluders_world() -> World {
    let mut world = box_over_plane(Light::Point, 1.0, 256);
    let meshes: Vec<Entity> = world
        .query_filtered::<Entity, With<foley::engine::scene::Mesh>>()
        .iter(&world)
        .collect();
    world.despawn(meshes[1]);
    let mut state = 0x2545_f491u32;
    let mut next = || {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (state >> 8) as f32 / (1u32 << 24) as f32
    };
    let (n, layers, cell) = (50u32, 40u32, 0.04f32);
    let mut mesh = grid_plane(1.0, 1.0, 1, 1);
    (mesh.positions, mesh.normals, mesh.uvs, mesh.indices) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for layer in 0..layers {
        for i in 0..n {
            for k in 0..n {
                let centre = Vec3::new(
                    -1.0 + (i as f32 + 0.3 + 0.4 * next()) * cell,
                    1.0 + (layer as f32 + next()) * 0.5 / layers as f32,
                    -1.0 + (k as f32 + 0.3 + 0.4 * next()) * cell,
                );
                let angle = std::f32::consts::TAU * next();
                let first = mesh.positions.len() as u32;
                for c in 0..3 {
                    let a = angle + c as f32 * std::f32::consts::TAU / 3.0;
                    // Wound counter-clockwise seen from above (its normal up).
                    mesh.positions
                        .push(centre + 0.4 * cell * Vec3::new(a.cos(), 0.0, -a.sin()));
                    mesh.normals.push(Vec3::Y);
                    mesh.uvs.push(foley::engine::glam::Vec2::ZERO);
                }
                mesh.indices.extend([first, first + 1, first + 2]);
            }
        }
    }
    assert_eq!(mesh.triangle_count(), 100_000);
    spawn_mesh(
        &mut world,
        mesh,
        Transform::default(),
        Material::lambertian(Vec3::splat(0.5)),
    );
    world
}

/// [`many_occluders_world`] with every method: each renders its 256^2 frame within 120 s (the
/// test build; the figures are printed), and agrees with the ray tracer as the hard shadows
/// do: maps on at least 99.5% of the pixels outside a 1-pixel band around edges, volumes (a
/// volume per light-facing triangle) and svbsp on every one of them outside the bands of both
/// images (and on all but 4 outside the reference's alone); none falls back.
#[test]
fn a_hundred_thousand_occluders() {
    let run = |pipeline: PipelineName, set: &[(&str, &str)]| {
        let mut o = RenderOptions::new("many occluders", pipeline);
        for (k, v) in set {
            o.settings.insert((*k).into(), (*v).into());
        }
        let started = std::time::Instant::now();
        let out = render_with(many_occluders_world(), &o);
        let seconds = started.elapsed().as_secs_f64();
        (out, seconds)
    };
    let (traced, seconds) = run(RT, &[]);
    eprintln!("raytrace: {seconds:.2} s");
    let traced = traced.framebuffer().clone();
    let band = edge_band(&traced, 0.02);
    let methods: [Method; 3] = [
        ("map", PHONG, &[]),
        ("volume", PHONG, &[("shadows", "volume")]),
        ("svbsp", BSP, &[]),
    ];
    for (what, pipeline, set) in methods {
        let (out, seconds) = run(pipeline, set);
        let (agree, dark) = agreement(out.framebuffer(), &traced, &band);
        let kept = band.iter().filter(|b| !**b).count();
        eprintln!(
            "{what}: {seconds:.2} s, {:.3}% of {kept} pixels agree, {:.1}% in shadow; counts {:?}",
            agree * 100.0,
            dark * 100.0,
            out.report
                .counts
                .iter()
                .filter(|(k, _)| k.starts_with("svbsp") || k.starts_with("shadow"))
                .collect::<Vec<_>>()
        );
        assert!(seconds < 120.0, "{what}: {seconds} s");
        assert!(kept > 20_000, "{what}: {kept} pixels outside the band");
        assert!(dark > 0.05, "{what}: the shadow covers {dark}");
        for key in ["svbsp_fallbacks", "shadow_volume_fallbacks"] {
            assert_eq!(
                out.report.counts.get(key).copied().unwrap_or(0),
                0,
                "{what}: {key}"
            );
        }
        if what == "map" {
            assert!(agree >= 0.995, "{what}: {agree}");
        } else {
            // Exact methods: also outside the band of their own image's edges, since the
            // shadows of 10^5 occluders leave gaps thinner than a pixel that the reference's
            // neighbourhoods cannot show (a pixel centre within 1e-5 m of such a gap's edge).
            let own = edge_band(out.framebuffer(), 0.02);
            let both: Vec<bool> = band.iter().zip(&own).map(|(a, b)| *a || *b).collect();
            let (on_reference, on_both) = (
                disagreeing(out.framebuffer(), &traced, &band),
                disagreeing(out.framebuffer(), &traced, &both),
            );
            eprintln!(
                "{what}: {on_reference} pixels differ outside the reference's band, {on_both} outside both"
            );
            assert_eq!(on_both, 0, "{what}");
            assert!(on_reference <= 4, "{what}: {on_reference}");
        }
    }
}
