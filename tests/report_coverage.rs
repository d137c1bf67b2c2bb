//! The report is true (DESIGN 4 and 7): for every pipeline and every combination of the scene
//! features recipes read, the schedule builds with zero ambiguities, `systems` are exactly the
//! systems in it, and `systems` with `left_out` name the same set of real system functions
//! whatever the scene, never one name in both.

use std::collections::{BTreeMap, BTreeSet};

use bevy_ecs::prelude::*;
use foley::engine::features::SceneFeatures;
use foley::engine::shadow::ShadowMethod;
use foley::pipelines::{PipelineName, build_recipe};

/// Number of feature bits [`features`] reads.
const FEATURE_BITS: u32 = 15;

/// The features of combination `bits`: each count 0 or 1, each flag off or on. The literal names
/// every field, so a new feature does not compile until it is enumerated here.
fn features(bits: u32) -> SceneFeatures {
    let on = |i: u32| bits & (1 << i) != 0;
    let count = |i: u32| usize::from(on(i));
    SceneFeatures {
        point_lights: count(0),
        directional_lights: count(1),
        warn_lights: count(2),
        area_lights: count(3),
        emissive: on(4),
        textured: on(5),
        bump_mapped: on(6),
        transparent: on(7),
        reflective: on(8),
        shadows: on(9),
        depth_cue: on(10),
        bezier_surfaces: count(13),
        displaced: count(14),
        shadow_method: match (on(11), on(12)) {
            (false, false) => None,
            (true, false) => Some(ShadowMethod::Off),
            (false, true) => Some(ShadowMethod::Volume),
            (true, true) => Some(ShadowMethod::Svbsp),
        },
    }
}

/// What one recipe reports, checked against its initialised schedule.
struct Reported {
    systems: BTreeSet<String>,
    left_out: BTreeSet<String>,
}

fn reported(pipeline: PipelineName, f: &SceneFeatures) -> Reported {
    let mut recipe = build_recipe(pipeline, f).expect("a recipe");
    let mut world = World::new();
    recipe
        .schedule
        .initialize(&mut world)
        .unwrap_or_else(|e| panic!("{pipeline} with {f:?} does not build: {e}"));
    recipe
        .validate()
        .unwrap_or_else(|e| panic!("{pipeline} with {f:?}: {e}"));
    let systems: BTreeSet<String> = recipe.system_names().into_iter().collect();
    assert_eq!(
        systems.len(),
        recipe.systems.len(),
        "{pipeline}: a name twice"
    );
    let left_out: BTreeSet<String> = recipe.left_out.iter().map(|l| l.system.clone()).collect();
    assert_eq!(
        left_out.len(),
        recipe.left_out.len(),
        "{pipeline}: left out twice"
    );
    for l in &recipe.left_out {
        assert!(
            !l.reason.is_empty(),
            "{pipeline}: {} without a reason",
            l.system
        );
    }
    for p in &recipe.left_out_parts {
        assert!(
            systems.contains(&p.system),
            "{pipeline}: {} skips {} but is not in the schedule",
            p.system,
            p.part
        );
    }
    Reported { systems, left_out }
}

#[test]
fn every_pipeline_reports_every_system_it_can_have_for_every_scene() {
    // Every system name some schedule holds, checked by `validate` against the schedule itself.
    let mut scheduled = BTreeSet::new();
    let mut left_out_anywhere = BTreeMap::new();
    for pipeline in PipelineName::ALL {
        let mut covered: Option<(BTreeSet<String>, SceneFeatures)> = None;
        for bits in 0..1 << FEATURE_BITS {
            let f = features(bits);
            let r = reported(pipeline, &f);
            let both: Vec<_> = r.systems.intersection(&r.left_out).collect();
            assert!(
                both.is_empty(),
                "{pipeline} with {f:?}: {both:?} in and out"
            );
            let union: BTreeSet<String> = r.systems.union(&r.left_out).cloned().collect();
            match &covered {
                None => covered = Some((union, f)),
                Some((first, first_features)) => assert_eq!(
                    &union, first,
                    "{pipeline}: systems and left_out cover different sets for\n{f:?} and\n{first_features:?}"
                ),
            }
            scheduled.extend(r.systems);
            for name in r.left_out {
                left_out_anywhere.entry(name).or_insert(pipeline);
            }
        }
    }
    // A left-out name is a real system: one some pipeline schedules for some scene.
    for (name, pipeline) in &left_out_anywhere {
        assert!(
            scheduled.contains(name),
            "{pipeline} leaves out {name}, which no schedule ever holds"
        );
    }
}

#[test]
fn the_ray_tracer_reports_the_rays_it_does_not_cast_as_parts_of_trace_rays() {
    let plain = features(0);
    let recipe = build_recipe(PipelineName::RayTrace, &plain).expect("a recipe");
    let parts: Vec<(&str, &str)> = recipe
        .left_out_parts
        .iter()
        .map(|p| (p.system.as_str(), p.part.as_str()))
        .collect();
    assert_eq!(
        parts,
        [
            ("trace_rays", "shadow_rays"),
            ("trace_rays", "reflected_rays"),
            ("trace_rays", "refracted_rays")
        ]
    );
    let all = features((1 << FEATURE_BITS) - 1);
    let recipe = build_recipe(PipelineName::RayTrace, &all).expect("a recipe");
    assert!(recipe.left_out_parts.is_empty());
}
