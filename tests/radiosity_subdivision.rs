//! Adaptive subdivision of the radiosity elements (issue 14; Cohen et al. 1986): nothing split
//! where B is uniform, a shadow's edge split along it and only there, the area-weighted B kept
//! with every solver and the final pass, the display continuous at every vertex a split leaves
//! in a neighbour's edge, bad settings refused by name.

mod common;

use std::collections::{BTreeMap, BTreeSet};

use bevy_ecs::prelude::*;
use common::polygons::{box_faces, material, world_of};
use common::*;
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::io::load_scene;
use foley::engine::scene::{Attenuation, Material, PointLight, Transform};
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::meshing::NO_CORNER;
use foley::pipelines::radiosity::{RadiositySettings, RadiositySolution};

fn options(settings: &[(&str, &str)], size: u32) -> RenderOptions {
    let mut o = RenderOptions::new("test", PipelineName::Radiosity);
    o.settings = settings
        .iter()
        .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
        .collect::<BTreeMap<_, _>>();
    o.width = Some(size);
    o.height = Some(size);
    o
}

fn solve(world: World, settings: &[(&str, &str)]) -> (RadiositySolution, foley::RenderOutput) {
    let out = render_with(world, &options(settings, 16));
    (out.world.resource::<RadiositySolution>().clone(), out)
}

fn cornell(settings: &[(&str, &str)]) -> (RadiositySolution, foley::RenderOutput) {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in");
    let out = render_with(world, &options(settings, 64));
    (out.world.resource::<RadiositySolution>().clone(), out)
}

fn count(out: &foley::RenderOutput, key: &str) -> u64 {
    out.report.counts.get(key).copied().unwrap_or(0)
}

/// sum A_e B_e (all channels) over the elements.
fn power(s: &RadiositySolution) -> f64 {
    s.element_radiosity
        .iter()
        .zip(&s.mesh.element_area)
        .map(|(b, a)| f64::from(b.element_sum()) * f64::from(*a))
        .sum()
}

#[test]
fn uniform_radiosity_splits_nothing() {
    // The closed furnace: B = E / (1 - rho) on every element, so no element differs from its
    // corners and the image is the one without subdivision, bit for bit.
    let m = material(0.5, 1.0 / std::f32::consts::PI);
    let faces: Vec<(Vec<Vec3>, Material)> = box_faces(Vec3::ZERO, Vec3::ONE)
        .into_iter()
        .map(|f| (f.to_vec(), m.clone()))
        .collect();
    let settings = [("patch_size", "0.25")];
    let (off, out_off) = solve(world_of(&faces), &settings);
    let exact = 1.0 / (1.0 - 0.5);
    assert!(
        off.element_radiosity
            .iter()
            .all(|b| (b.x / exact - 1.0).abs() < 2e-3),
        "the furnace must be uniform for this test"
    );
    let (on, out_on) = solve(
        world_of(&faces),
        &[
            ("patch_size", "0.25"),
            ("subdivision", "on"),
            ("subdivision_tolerance", "0.01"),
        ],
    );
    // The system ran and reported (a missing count reads 0, which the equalities below would
    // pass).
    let before = count(&out_on, "subdivision_elements_before");
    assert!(before > 0, "subdivide_elements did not report");
    assert_eq!(before, off.mesh.element_count() as u64);
    assert_eq!(count(&out_on, "subdivision_elements_split"), 0);
    assert_eq!(count(&out_on, "subdivision_elements_after"), before);
    assert!(on.mesh.refinement.is_empty());
    assert_eq!(on.element_radiosity, off.element_radiosity);
    assert_eq!(image(&out_on).color, image(&out_off).color);
}

#[test]
fn a_shadow_edge_is_split_along_it_and_only_there() {
    // A floor under a point light far overhead, a black card between them: B = rho H on the
    // lit floor (uniform within 1e-3), 0 in the card's shadow, the square x in [0.5, 1],
    // z in [-0.25, 0.25], whose sides lie on the element grid (0.125 m). The elements with a
    // corner on the shadow's outline differ from those corners (the outline's vertices average
    // lit and dark elements): 12 inside and 20 outside; no other element differs at all.
    let floor = vec![
        Vec3::new(-2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, 2.0),
        Vec3::new(2.0, 0.0, -2.0),
        Vec3::new(-2.0, 0.0, -2.0),
    ];
    let card = vec![
        Vec3::new(0.5, 0.5, 0.25),
        Vec3::new(1.0, 0.5, 0.25),
        Vec3::new(1.0, 0.5, -0.25),
        Vec3::new(0.5, 0.5, -0.25),
    ];
    let world = || {
        let mut world = world_of(&[
            (floor.clone(), material(0.5, 0.0)),
            (card.clone(), material(0.0, 0.0)),
        ]);
        world.spawn((
            Transform::from_translation(Vec3::new(0.75, 50.0, 0.0)),
            PointLight {
                intensity: Vec3::splat(2500.0),
                attenuation: Attenuation::InverseSquare,
                shadows: true,
            },
        ));
        world
    };
    // Distance from a floor point to the shadow's outline.
    let to_outline = |p: Vec3| {
        let dx = (p.x - 0.75).abs() - 0.25;
        let dz = p.z.abs() - 0.25;
        if dx <= 0.0 && dz <= 0.0 {
            -dx.max(dz)
        } else {
            Vec3::new(dx.max(0.0), 0.0, dz.max(0.0)).length()
        }
    };
    let (uniform, _) = solve(world(), &[("patch_size", "0.125")]);
    for levels in [1u32, 2] {
        let levels_text = levels.to_string();
        let (s, out) = solve(
            world(),
            &[
                ("patch_size", "0.125"),
                ("subdivision", "on"),
                ("subdivision_levels", &levels_text),
            ],
        );
        let r = &s.mesh.refinement;
        assert_eq!(count(&out, "subdivision_levels"), u64::from(levels));
        // The uniform cut's elements that were split: the roots of the pieces.
        let roots: BTreeSet<u32> = r
            .element_level
            .iter()
            .zip(&r.element_root)
            .filter(|(l, _)| **l > 0)
            .map(|(_, root)| *root)
            .collect();
        assert_eq!(
            roots.len(),
            32,
            "split elements of the uniform cut: {roots:?}"
        );
        for &e in &roots {
            let touches = uniform.mesh.element_corners[e as usize]
                .iter()
                .filter(|&&v| v != NO_CORNER)
                .any(|&v| to_outline(uniform.mesh.positions[v as usize]) < 1e-5);
            assert!(
                touches,
                "element {e} at {} was split",
                uniform.mesh.element_centre[e as usize]
            );
        }
        for e in 0..s.mesh.element_count() {
            let level = r.element_level[e];
            if level == 0 {
                continue;
            }
            let c = s.mesh.element_centre[e];
            assert!(c.y.abs() < 1e-6, "a piece off the floor at {c}");
            // Every piece lies in an element of the uniform cut touching the outline.
            let reach = 0.125 * std::f32::consts::SQRT_2;
            assert!(
                to_outline(c) <= reach,
                "level {level} piece at {c}, {} from the outline",
                to_outline(c)
            );
        }
        let after = count(&out, "subdivision_elements_after");
        let split = count(&out, "subdivision_elements_split");
        assert_eq!(
            after,
            count(&out, "subdivision_elements_before") + 3 * split
        );
        assert_eq!(after as usize, s.mesh.element_count());
        s.mesh.validate().unwrap();
        // Pieces keep their parent's exact B: each lies wholly in the light or the shadow.
        let lit = 0.5 * 2500.0 / (50.0f32 * 50.0);
        for (e, b) in s.element_radiosity.iter().enumerate() {
            let c = s.mesh.element_centre[e];
            if c.y.abs() > 1e-6 || r.element_level[e] == 0 {
                continue;
            }
            let shadowed = (c.x - 0.75).abs() < 0.25 && c.z.abs() < 0.25;
            let want = if shadowed { 0.0 } else { lit };
            assert!(
                (b.x - want).abs() < 2e-3 * lit,
                "piece at {c}: {b} vs {want}"
            );
        }
    }
}

#[test]
fn every_solver_keeps_the_area_weighted_radiosity_and_the_display_continuous() {
    for settings in [
        vec![("solver", "gauss-seidel")],
        vec![("solver", "jacobi")],
        vec![("solver", "progressive")],
        vec![("solver", "hierarchical")],
        vec![("solver", "gauss-seidel"), ("final_gather", "on")],
        vec![("solver", "gauss-seidel"), ("form_factor", "raycast")],
    ] {
        let (off, _) = cornell(&settings);
        let mut on_settings = settings.clone();
        on_settings.extend([("subdivision", "on"), ("subdivision_levels", "2")]);
        let (on, out) = cornell(&on_settings);
        let label = format!("{settings:?}");
        let split = count(&out, "subdivision_elements_split");
        assert!(split > 20, "{label}: {split} split");
        assert_eq!(
            count(&out, "elements"),
            off.mesh.element_count() as u64,
            "{label}"
        );
        assert_eq!(
            count(&out, "subdivision_elements_after") as usize,
            on.mesh.element_count(),
            "{label}"
        );
        on.mesh.validate().unwrap();
        // Energy: the pieces' area-weighted B is their parent's, up to what their own rows
        // see differently.
        let (p_off, p_on) = (power(&off), power(&on));
        assert!(
            (p_on / p_off - 1.0).abs() < 0.01,
            "{label}: sum A B {p_off} -> {p_on}"
        );
        // Continuity: a vertex lying inside another leaf's edge of its polygon (a neighbour
        // left unsplit) shows that edge's interpolation.
        let m = &on.mesh;
        let first = m.refinement.first_new_vertex as usize;
        let radiance = &on.vertex_radiance;
        let scale = radiance.iter().map(|l| l.max_element()).fold(0.0, f32::max);
        let mut t_vertices = 0;
        for (e, corners) in m.element_corners.iter().enumerate() {
            let k = if corners[3] == NO_CORNER { 3 } else { 4 };
            let polygon = m.vertex_polygon[corners[0] as usize];
            for i in 0..k {
                let (a, b) = (corners[i] as usize, corners[(i + 1) % k] as usize);
                let (pa, pb) = (m.positions[a], m.positions[b]);
                let d = pb - pa;
                for v in first..m.positions.len() {
                    if m.vertex_polygon[v] != polygon {
                        continue;
                    }
                    let t = (m.positions[v] - pa).dot(d) / d.length_squared();
                    if !(0.01..=0.99).contains(&t) || (pa + d * t).distance(m.positions[v]) > 1e-6 {
                        continue;
                    }
                    let want = radiance[a] * (1.0 - t) + radiance[b] * t;
                    assert!(
                        (radiance[v] - want).abs().max_element() < 1e-4 * scale,
                        "{label}: vertex {v} inside element {e}'s edge: {} vs {want}",
                        radiance[v]
                    );
                    t_vertices += 1;
                }
            }
        }
        assert!(t_vertices > 0, "{label}: no vertex in a neighbour's edge");
    }
}

#[test]
fn bad_subdivision_settings_are_refused_by_name() {
    for (key, value) in [
        ("subdivision", "yes"),
        ("subdivision_tolerance", "0"),
        ("subdivision_tolerance", "-1"),
        ("subdivision_tolerance", "NaN"),
        ("subdivision_tolerance", "11"),
        ("subdivision_levels", "0"),
        ("subdivision_levels", "7"),
        ("subdivision_levels", "two"),
    ] {
        let settings = BTreeMap::from([(key.to_owned(), value.to_owned())]);
        let e = RadiositySettings::from_settings(&settings, false)
            .expect_err(&format!("{key}={value}"))
            .to_string();
        assert!(e.contains(key) && e.contains(value), "{key}={value}: {e}");
    }
    let ok = BTreeMap::from([
        ("subdivision".to_owned(), "on".to_owned()),
        ("subdivision_tolerance".to_owned(), "0.05".to_owned()),
        ("subdivision_levels".to_owned(), "3".to_owned()),
    ]);
    let s = RadiositySettings::from_settings(&ok, false).unwrap();
    assert!(s.subdivision && s.subdivision_tolerance == 0.05 && s.subdivision_levels == 3);
}
