//! The radiosity pipeline's view-dependent final pass (`--set final_gather=on`, issue 14.5):
//! the direct light per pixel is the closed form under a point light (where element radiosities
//! smear it), a closed furnace still gives L_e / (1 - rho) (nothing counted twice, nothing
//! lost), the Cornell box keeps its energy, and the setting is checked.

mod common;

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::io::load_scene;
use foley::engine::io::primitives::grid_plane;
use foley::engine::scene::{Attenuation, Material, Mesh, PointLight, Transform};
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::RadiositySolution;

fn options(final_gather: &str, extra: &[(&str, &str)]) -> RenderOptions {
    let mut o = RenderOptions::new("test", PipelineName::Radiosity);
    o.settings
        .insert("final_gather".into(), final_gather.into());
    for (k, v) in extra {
        o.settings.insert((*k).into(), (*v).into());
    }
    o
}

/// A Lambert plane (y = 0, 4 m x 4 m, rho 0.8) under a shadow-casting point light, seen from
/// straight above by a 48 x 48 orthographic camera (half-extent 1.5 m).
fn plane_under_a_point_light(light: Vec3, ip: f32) -> World {
    let mut world = World::new();
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(4.0, 4.0, 1, 1)),
        Material::lambertian(Vec3::splat(0.8)),
    ));
    world.spawn((
        Transform::from_translation(light),
        PointLight {
            intensity: Vec3::splat(ip),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 5.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        1.5,
        48,
        48,
    );
    world
}

#[test]
fn direct_light_is_the_closed_form_in_every_pixel() {
    let (light, ip, rho) = (Vec3::new(0.3, 0.7, -0.2), 2.0f32, 0.8f32);
    let size = 48u32;
    let mut worst = [0.0f32; 2];
    for (k, fg) in ["on", "off"].into_iter().enumerate() {
        let out = render_with(
            plane_under_a_point_light(light, ip),
            &options(fg, &[("patch_size", "0.5")]),
        );
        let fb = image(&out);
        for j in 0..size {
            for i in 0..size {
                // Pixel centre on the plane: x right, -z up in the image.
                let x = 1.5 * (2.0 * (i as f32 + 0.5) / size as f32 - 1.0);
                let z = -1.5 * (1.0 - 2.0 * (j as f32 + 0.5) / size as f32);
                let p = Vec3::new(x, 0.0, z);
                let d = (light - p).length();
                let expected = rho / std::f32::consts::PI * ip * light.y / (d * d * d);
                let got = fb.color[(j * size + i) as usize].x;
                worst[k] = worst[k].max((got / expected - 1.0).abs());
            }
        }
    }
    // The final pass evaluates the equation at each pixel's point: exact but for rounding.
    assert!(
        worst[0] < 2e-3,
        "final pass: worst relative error {}",
        worst[0]
    );
    // Without it the light is the elements' mean, interpolated: visibly not the closed form.
    assert!(
        worst[1] > 10.0 * worst[0].max(1e-3),
        "element radiosities: worst {} (final pass {})",
        worst[1],
        worst[0]
    );
}

#[test]
fn a_closed_furnace_still_gives_le_over_one_minus_rho() {
    let (rho, le) = (0.5f32, 0.7f32);
    let out = render_with(
        common::furnace::furnace(rho, le, 32),
        &options("on", &[("patch_size", "0.5"), ("tolerance", "1e-5")]),
    );
    let expected = le / (1.0 - rho);
    // The solution's radiosities are the whole B = E + D + X (pi L per element). D is a
    // sampled estimate (16 points x 16 light samples per element and emitter), and near an
    // edge the neighbouring wall's samples are close (1/d^2): single elements scatter by a few
    // per cent, their area-weighted mean by much less.
    let s = out.world.resource::<RadiositySolution>();
    let (mut sum, mut area) = (0.0f64, 0.0f64);
    for (e, b) in s.element_radiosity.iter().enumerate() {
        let l = b.x / std::f32::consts::PI;
        assert!(
            (l / expected - 1.0).abs() < 0.05,
            "element {e}: B / pi = {l}, expected {expected}"
        );
        sum += f64::from(l * s.mesh.element_area[e]);
        area += f64::from(s.mesh.element_area[e]);
    }
    assert!(
        (sum / area / f64::from(expected) - 1.0).abs() < 0.01,
        "area-weighted mean {} vs {expected}",
        sum / area
    );
    // Every pixel: the emitters' own radiance, the gathered direct light and the indirect
    // light once each (a light counted twice would put the mean 50 % high). The pixels' direct
    // part is 16 Warn samples per emitter, unbiased but noisy beside an edge, where the
    // neighbouring wall's samples are close (1/d^2): the mean and the median are held to 1 %
    // and 2 %, 98 % of the pixels to a fifth, and every pixel to a factor of 3 (the rare
    // outlier is a light sample a hair from the pixel).
    let fb = image(&out);
    let mean = fb.color.iter().map(|c| f64::from(c.x)).sum::<f64>() / fb.color.len() as f64;
    assert!(
        (mean / f64::from(expected) - 1.0).abs() < 0.01,
        "mean {mean}, expected {expected}"
    );
    let mut v: Vec<f32> = fb.color.iter().map(|c| c.x / expected).collect();
    v.sort_by(f32::total_cmp);
    let median = v[v.len() / 2];
    assert!(
        (median - 1.0).abs() < 0.02,
        "median {median} of the expected"
    );
    let near = v.iter().filter(|r| (**r - 1.0).abs() < 0.2).count();
    assert!(
        near * 100 >= 98 * v.len(),
        "{near} of {} pixels within 20 %",
        v.len()
    );
    assert!(
        v[0] > 0.5 && v[v.len() - 1] < 3.0,
        "range {} .. {}",
        v[0],
        v[v.len() - 1]
    );
}

/// The Cornell box at 48 x 48, 4 spp.
fn cornell(final_gather: &str) -> foley::RenderOutput {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let mut o = options(final_gather, &[]);
    o.width = Some(48);
    o.height = Some(48);
    o.spp = 4;
    render_with(world, &o)
}

#[test]
fn the_cornell_box_keeps_its_energy_and_reports_the_final_pass() {
    let (on, off) = (cornell("on"), cornell("off"));
    let (a, b) = (image(&on), image(&off));
    let sum = |fb: &foley::engine::scene::Framebuffer| {
        fb.color
            .iter()
            .map(|c| f64::from(c.element_sum()))
            .sum::<f64>()
    };
    // The same light reaches the eye, only placed more exactly: the image sums agree.
    let ratio = sum(&a) / sum(&b);
    assert!((ratio - 1.0).abs() < 0.03, "image sum on / off = {ratio}");
    assert!(
        a.color
            .iter()
            .all(|c| c.is_finite() && c.min_element() >= 0.0)
    );
    // The final pass is its own stage, and reported; off, it is not run.
    assert!(
        on.report
            .counts
            .contains_key("final_gather_direct_microseconds")
    );
    assert!(
        !off.report
            .counts
            .contains_key("final_gather_direct_microseconds")
    );
}

/// Where the sight classes hold (the Cornell box: the test below), the shortcut moves the
/// image's total light by under 0.5% (pixels between an element's sample points at a
/// penumbra's edge take V = 1 or 0 without rays, and the rays skipped change which samples
/// the others draw: per pixel that is noise, not a shift of the whole). It is off unless asked
/// for; a bad value is refused, naming the key.
#[test]
fn the_sight_classes_keep_the_total_light_and_are_only_on_when_asked() {
    let render = |sight: &str| {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        let mut o = options("on", &[("sight_classes", sight)]);
        o.width = Some(48);
        o.height = Some(48);
        o.spp = 4;
        render_with(world, &o)
    };
    let (on, off) = (image(&render("on")), image(&render("off")));
    let total = |c: &[Vec3]| c.iter().map(|v| f64::from(v.element_sum())).sum::<f64>();
    let (t_on, t_off) = (total(&on.color), total(&off.color));
    let shift = (t_on - t_off).abs() / t_off;
    println!("sight classes on against off: total light shifted by {shift:.2e}");
    assert!(shift < 5e-3, "{shift}");
    let lit = off.color.iter().filter(|v| v.max_element() > 0.01).count();
    assert!(lit > 1000, "{lit} lit pixels");
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let loaded = foley::engine::io::LoadedScene::default();
    let bad = options("on", &[("sight_classes", "sometimes")]);
    let msg = foley::render_world(world, &loaded, &bad)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        msg.contains("sight_classes") && msg.contains("sometimes"),
        "{msg}"
    );
}

#[test]
fn final_gather_takes_on_or_off() {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let loaded = foley::engine::io::LoadedScene::default();
    let err = foley::render_world(world, &loaded, &options("maybe", &[]))
        .err()
        .expect("refused");
    let msg = err.to_string();
    assert!(
        msg.contains("final_gather") && msg.contains("maybe"),
        "{msg}"
    );
}

/// The sight classes that let the display skip shadow rays are conservative: on the Cornell
/// box, every display triangle whose three vertices all say "wholly seen" sees every point of
/// a dense grid on the lamp from every point of a dense grid on itself, and every "hidden" one
/// sees none; all three classes occur, and the partly seen (the only pixels that cast rays)
/// are a minority.
#[test]
fn the_elements_that_cast_no_shadow_rays_see_the_lamp_wholly_or_not_at_all() {
    use foley::engine::accel::SceneBvh;
    use foley::engine::batch::WorldBatch;
    use foley::pipelines::radiosity::final_gather::FinalGather;
    let out = cornell("on");
    let s = out.world.resource::<RadiositySolution>();
    let g = out.world.resource::<FinalGather>();
    let bvh = SceneBvh::build(out.world.resource::<WorldBatch>());
    let m = &s.mesh;
    assert_eq!(g.vertex_sight.len(), m.positions.len());
    // The lamp: its triangles, 8 x 8 barycentric points each (the lamp faces down).
    let lamp: Vec<Vec3> = m
        .triangles
        .iter()
        .zip(&m.triangle_element)
        .filter(|(_, e)| g.element_emission[**e as usize].max_element() > 0.0)
        .flat_map(|(t, _)| points(t.map(|i| m.positions[i as usize]), 8))
        .collect();
    assert!(!lamp.is_empty());
    // The final pass's lift off the surface: 1e-4 of the scene's extent.
    let (lo, hi) = m
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let offset = 1e-4 * (hi - lo).max_element();
    let mut classes = [0usize; 3];
    for (t, &e) in m.triangles.iter().zip(&m.triangle_element) {
        let e = e as usize;
        if g.element_emission[e].max_element() > 0.0 {
            continue;
        }
        // The display skips the rays on a triangle whose three vertices agree.
        let class = |c: f32| t.iter().all(|&v| g.vertex_sight[v as usize] == c);
        let (wholly, hidden) = (class(1.0), class(-1.0));
        classes[if wholly {
            0
        } else if hidden {
            1
        } else {
            2
        }] += 1;
        if !wholly && !hidden {
            continue;
        }
        let n = m.element_normal(e);
        for x in points(t.map(|i| m.positions[i as usize]), 6) {
            let from = x + n * offset;
            for &y in &lamp {
                // Only the lamp's points in front of the element and the element in front
                // of the lamp (facing down) carry light.
                if (y - x).dot(n) <= 0.0 || from.y >= y.y {
                    continue;
                }
                let seen = bvh.visible(from, y);
                assert!(
                    seen == wholly,
                    "element {e} (class {}) at {x}: lamp point {y} seen {seen}",
                    if wholly { "wholly seen" } else { "hidden" }
                );
            }
        }
    }
    let [wholly, hidden, partly] = classes;
    assert!(wholly > 0 && hidden > 0 && partly > 0, "{classes:?}");
    assert!(
        partly < wholly + hidden,
        "partly seen triangles {partly} of {}",
        wholly + hidden + partly
    );
}

/// `k x k` cell centres of triangle `p`, barycentric, inside it.
fn points(p: [Vec3; 3], k: usize) -> Vec<Vec3> {
    let mut out = Vec::new();
    for a in 0..k {
        for b in 0..k - a {
            let (u, v) = (
                (a as f32 + 1.0 / 3.0) / k as f32,
                (b as f32 + 1.0 / 3.0) / k as f32,
            );
            out.push(p[0] + (p[1] - p[0]) * u + (p[2] - p[0]) * v);
        }
    }
    out
}

/// `--reference-noise-image`: measured against its own image with a noise image of 1% of it,
/// the Cornell box's error is 0 (to rounding) and the floor 1% (outside the emitters); a noise image of
/// another size is refused naming the file.
#[test]
fn the_reference_noise_image_gives_the_floor_and_takes_it_out() {
    use foley::engine::io::image_io::write_image;
    let dir = std::env::temp_dir().join(format!("foley-refnoise-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let run = |reference: Option<(&std::path::Path, &std::path::Path)>| {
        let mut o = RenderOptions::new("cornell-box", PipelineName::Radiosity);
        o.width = Some(24);
        o.height = Some(24);
        if let Some((r, n)) = reference {
            o.reference = Some(r.to_path_buf());
            o.reference_noise = Some(n.to_path_buf());
        }
        foley::render(&o)
    };
    let plain = run(None).expect("renders");
    let fb = plain.framebuffer();
    let (reference, noise, small) = (dir.join("r.exr"), dir.join("n.exr"), dir.join("s.exr"));
    write_image(&reference, fb).expect("write");
    let mut n = fb.clone();
    n.color.iter_mut().for_each(|c| *c *= 0.01);
    write_image(&noise, &n).expect("write");
    let out = run(Some((&reference, &noise))).expect("renders");
    let e = out.report.error_less_reference_noise.expect("reported");
    // The same image (up to the solve's rounding): within the noise, so 0 once it is out.
    assert!(e.rel_l2 < 1e-5, "{e:?}");
    assert_eq!(e.rel_l2_less_noise, 0.0, "{e:?}");
    assert!((e.noise_floor - 0.01).abs() < 1e-6, "{e:?}");
    assert_eq!(
        Some(e.pixels),
        out.report.error_outside_emitters.map(|o| o.pixels)
    );
    n.width = 12;
    n.height = 48;
    write_image(&small, &n).expect("write");
    let err = run(Some((&reference, &small))).err().expect("refused");
    assert!(err.to_string().contains("s.exr"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
