//! The final pass's two accuracy settings (issue 14): `vertex_gather` (the display vertices'
//! indirect light gathered at the vertex, not extrapolated from the elements) and
//! `shadow_samples` (shadow rays per pixel per emitter). A closed furnace still gives
//! L_e / (1 - rho) at every vertex that gathers (nothing counted twice, nothing lost), the
//! Cornell box keeps its light and reports the stage, and bad values are refused naming them.

mod common;

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::io::load_scene;
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::RadiositySolution;

fn options(extra: &[(&str, &str)]) -> RenderOptions {
    let mut o = RenderOptions::new("test", PipelineName::Radiosity);
    o.settings.insert("final_gather".into(), "on".into());
    for (k, v) in extra {
        o.settings.insert((*k).into(), (*v).into());
    }
    o
}

#[test]
fn a_closed_furnace_shows_le_over_one_minus_rho_at_every_gathering_vertex() {
    // Every wall emits L_e and reflects rho: B = L_e / (1 - rho) everywhere. The display's
    // vertices carry the emitters' own radiance and the light after the first bounce,
    // L_e + rho^2 L_e / (1 - rho); the direct rho L_e is the pixels'.
    let (rho, le) = (0.5f32, 0.7f32);
    let want = le + rho * rho * le / (1.0 - rho);
    for mode in ["boundary", "all"] {
        let out = render_with(
            common::furnace::furnace(rho, le, 16),
            &options(&[
                ("patch_size", "0.5"),
                ("tolerance", "1e-5"),
                ("vertex_gather", mode),
            ]),
        );
        let s = out.world.resource::<RadiositySolution>();
        // D is a sampled estimate per element (as without the gather): a few per cent.
        for (v, l) in s.vertex_radiance.iter().enumerate() {
            assert!(
                (l.x / want - 1.0).abs() < 0.03,
                "{mode}: vertex {v} at {}: {} against {want}",
                s.mesh.positions[v],
                l.x
            );
        }
        let points = out.report.counts["vertex_gather_points"];
        assert!(points > 0, "{mode}: {points} gather points");
    }
}

fn cornell(extra: &[(&str, &str)]) -> foley::RenderOutput {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let mut o = options(extra);
    o.width = Some(48);
    o.height = Some(48);
    o.spp = 4;
    render_with(world, &o)
}

#[test]
fn the_cornell_box_keeps_its_light_with_either_setting() {
    let total = |out: &foley::RenderOutput| {
        image(out)
            .color
            .iter()
            .map(|c| f64::from(c.element_sum()))
            .sum::<f64>()
    };
    let base = cornell(&[]);
    assert!(!base.report.counts.contains_key("vertex_gather_points"));
    let t = total(&base);
    for extra in [
        &[("vertex_gather", "boundary")][..],
        &[("vertex_gather", "all")],
        &[("shadow_samples", "64")],
        &[("shadow_samples", "64"), ("sight_classes", "on")],
    ] {
        let out = cornell(extra);
        let ratio = total(&out) / t;
        // The gather darkens the creases and the contact shadows the extrapolation lit (a few
        // per cent of the indirect light); more shadow rays only lower the noise.
        assert!(
            (ratio - 1.0).abs() < 0.03,
            "{extra:?}: total / base {ratio}"
        );
        assert!(
            image(&out)
                .color
                .iter()
                .all(|c| c.is_finite() && c.min_element() >= 0.0),
            "{extra:?}"
        );
        let gathers = extra.iter().any(|(k, _)| *k == "vertex_gather");
        assert_eq!(
            out.report.counts.contains_key("vertex_gather_microseconds"),
            gathers,
            "{extra:?}"
        );
    }
}

#[test]
fn bad_values_are_refused_naming_the_key_and_value() {
    for (key, value) in [
        ("vertex_gather", "sometimes"),
        ("vertex_gather_inset", "0"),
        ("vertex_gather_inset", "1.5"),
        ("shadow_samples", "0"),
        ("shadow_samples", "5000"),
    ] {
        let mut world = World::new();
        load_scene(&mut world, "cornell-box").expect("built-in");
        let loaded = foley::engine::io::LoadedScene::default();
        let msg = foley::render_world(world, &loaded, &options(&[(key, value)]))
            .err()
            .expect("refused")
            .to_string();
        assert!(
            msg.contains(key) && msg.contains(value),
            "{key}={value}: {msg}"
        );
    }
}
