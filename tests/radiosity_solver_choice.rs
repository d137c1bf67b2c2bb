//! The default solver is picked, and an asked-for one refused, on the mesh's own counts, not
//! only on `configure`'s estimate from the surface area: a connected triangle mesh is cut to
//! its longest edge's count, so the estimate can be many times too low (the Khronos Duck:
//! 2,106 estimated, 15,727 meshed, 1.8 GiB of dense matrices).

mod common;

use bevy_ecs::prelude::*;
use common::polygons::{material, world_of};
use common::radiosity_recipe;
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::memory::MemoryLimit;
use foley::engine::report::RenderCounts;
use foley::engine::scene::RenderSettings;
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::{RadiositySettings, SolverKind};

/// A disc of radius 1 m as a fan of 40 triangles: the radii are 1 m, the rim edges 0.16 m,
/// and the edge classes are joined through the fan, so the short edges are cut as often as
/// the long ones (9,499 elements at patch_size 0.1, against pi / 0.01 = 314 by area).
fn disc() -> World {
    let corners: Vec<Vec3> = (0..40)
        .map(|k| {
            let a = std::f32::consts::TAU * k as f32 / 40.0;
            Vec3::new(0.5 + a.cos(), 0.5 + a.sin(), 0.0)
        })
        .collect();
    world_of(&[(corners, material(0.5, 0.1))])
}

const PATCH_SIZE: &str = "0.1";
/// Between the dense matrix of the area's estimate (314 elements: 0.8 MB) and of the mesh
/// (9,499 elements: 720 MB), above hierarchical radiosity's 9,499 x 5 KB.
const LIMIT: u64 = 64 << 20;

#[test]
fn the_mesh_not_the_estimate_picks_the_default_solver_and_a_frame_later_nothing_reruns() {
    let mut world = disc();
    world.insert_resource(RenderSettings {
        extra: [("patch_size".to_owned(), PATCH_SIZE.to_owned())].into(),
        ..RenderSettings::default()
    });
    world.insert_resource(MemoryLimit { bytes: LIMIT });
    let mut recipe = radiosity_recipe(&mut world);
    // The estimate alone keeps the dense default.
    assert_eq!(
        world.resource::<RadiositySettings>().solver,
        SolverKind::GaussSeidel
    );
    let mut run = |world: &mut World| {
        recipe.run(world);
        let c = world.resource::<RenderCounts>();
        (
            c.get("radiosity_first_pass"),
            c.get("radiosity_first_pass_runs"),
            c.get("elements"),
            world.resource::<RadiositySettings>().solver,
        )
    };
    let (ran, runs, elements, solver) = run(&mut world);
    eprintln!(
        "{elements} elements meshed, solver {solver:?}, refused {:?}",
        world
            .resource::<foley::pipelines::radiosity::RadiositySolution>()
            .refused
    );
    assert_eq!((ran, runs), (1, 1));
    // 30x the estimate: over the dense entry cap (16 x 10^6), and 8 n^2 bytes over the limit.
    assert!(8 * elements * elements > LIMIT, "{elements}");
    assert_eq!(solver, SolverKind::Hierarchical);
    // The switch is in the first pass's key: the next frame is not stale for it.
    let (ran, runs, _, solver) = run(&mut world);
    assert_eq!((ran, runs, solver), (0, 1, SolverKind::Hierarchical));
}

#[test]
fn an_asked_for_dense_solver_is_refused_on_the_mesh_counts_naming_the_size() {
    let mut o = RenderOptions::new("disc", PipelineName::Radiosity);
    o.settings = [
        ("patch_size".to_owned(), PATCH_SIZE.to_owned()),
        ("solver".to_owned(), "gauss-seidel".to_owned()),
    ]
    .into();
    o.max_memory = Some(LIMIT);
    let loaded = foley::engine::io::LoadedScene {
        name: "disc".into(),
        warnings: Vec::new(),
    };
    let err = foley::render_world(disc(), &loaded, &o)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("--set patch_size=0.1")
            && err.contains("the mesh of")
            && err.contains("dense form factors")
            && err.contains("use a larger size"),
        "{err}"
    );
}
