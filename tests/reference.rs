//! The physically based reference against closed forms: closed furnaces (every wall emitting
//! L_e and reflecting rho, so every pixel is L_e / (1 - rho)) and a Lambert plane under a point
//! light (`k_d O_d I_p cos / d^2`, as tests/analytic.rs writes it); each within max(0.5 %,
//! 3 sigma of the reference's own noise estimate). A scene it cannot render is an error.

mod common;

use bevy_ecs::prelude::*;
use foley::engine::glam::Vec3;
use foley::engine::io::LoadedScene;
use foley::engine::io::primitives::grid_plane;
use foley::engine::scene::{
    Attenuation, Camera, GlobalTransform, Material, Mesh, PointLight, Projection, Transform,
};
use foley::pipelines::PipelineName;
use foley::pipelines::reference::ReferenceSettings;
use foley::reference::{ReferenceOptions, reference, reference_of_world};
use foley::{RenderOptions, render_world};

/// Runs the hand-built world through the preparing pipeline, then the reference.
fn reference_image(
    world: World,
    settings: &ReferenceSettings,
) -> foley::pipelines::reference::ReferenceImage {
    let mut o = RenderOptions::new("test", PipelineName::ZBufferFlat);
    o.settings.insert("shadows".into(), "off".into());
    let out = render_world(world, &LoadedScene::default(), &o).expect("prepares");
    reference_of_world(&out, settings, Some(2))
        .expect("the reference renders")
        .0
}

fn settings(max_spp: u32) -> ReferenceSettings {
    ReferenceSettings {
        seconds: 600.0,
        target_noise: 0.0,
        first_pass_spp: 4,
        max_spp,
        seed: 1,
    }
}

fn furnace(rho: f32, le: f32) -> World {
    common::furnace::furnace(rho, le, 24)
}

#[test]
fn closed_furnaces_give_le_over_one_minus_rho() {
    let le = 0.7f32;
    for (rho, spp) in [(0.5f32, 64), (0.9, 256)] {
        let image = reference_image(furnace(rho, le), &settings(spp));
        let expected = f64::from(le / (1.0 - rho));
        let mean = image
            .color
            .iter()
            .map(|c| f64::from(c.element_sum()) / 3.0)
            .sum::<f64>()
            / image.color.len() as f64;
        let sigma = image.stats.standard_error;
        let tolerance = (0.005 * expected).max(3.0 * sigma);
        assert!(
            (mean - expected).abs() <= tolerance,
            "rho {rho}: mean {mean} vs {expected} (3 sigma {}, {} spp)",
            3.0 * sigma,
            image.stats.spp
        );
        // The noise estimate is an estimate, not zero: it bounds something real.
        assert!(sigma > 0.0 && image.stats.relative_noise > 0.0);
        // No pixel escapes the box (a black pixel would be a leak through an edge).
        assert!(
            image.color.iter().all(|c| c.min_element() > le * 0.5),
            "rho {rho}: a pixel below L_e / 2"
        );
    }
}

#[test]
fn lambert_plane_under_a_point_light_gives_the_closed_form() {
    let (rho, ip, light) = (0.8f32, 2.0f32, Vec3::new(0.3, 0.7, -0.2));
    let size = 48u32;
    let ymag = 1.5f32;
    let mut world = World::new();
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(4.0, 4.0, 1, 1)),
        Material::lambertian(Vec3::splat(rho)),
    ));
    world.spawn((
        Transform::from_translation(light),
        PointLight {
            intensity: Vec3::splat(ip),
            attenuation: Attenuation::InverseSquare,
            shadows: false,
        },
    ));
    let eye = Transform::looking_at(Vec3::new(0.0, 5.0, 0.0), Vec3::ZERO, Vec3::NEG_Z);
    let camera = GlobalTransform(eye.to_affine());
    world.spawn((
        eye,
        Camera {
            projection: Projection::Orthographic {
                xmag: ymag,
                ymag,
                znear: 0.1,
                zfar: 100.0,
            },
            width: size,
            height: size,
            order: 0,
        },
    ));
    let image = reference_image(world, &settings(16));
    let right = camera.0.transform_vector3(Vec3::X);
    let up = camera.0.transform_vector3(Vec3::Y);
    for j in 0..size {
        for i in 0..size {
            let x = 2.0 * (i as f32 + 0.5) / size as f32 - 1.0;
            let y = 1.0 - 2.0 * (j as f32 + 0.5) / size as f32;
            let p = camera.translation() + x * ymag * right + y * ymag * up;
            let p = Vec3::new(p.x, 0.0, p.z);
            let d = (light - p).length();
            let expected = rho / std::f32::consts::PI * ip * (light.y - p.y) / d / (d * d);
            let k = (j * size + i) as usize;
            let got = image.color[k].x;
            // The pixel is the mean over its footprint, its centre's value to second order.
            let tolerance = (0.005 * expected).max(3.0 * image.standard_error[k]);
            assert!(
                (got - expected).abs() <= tolerance,
                "pixel {i},{j}: {got} vs {expected}"
            );
        }
    }
}

#[test]
fn same_seed_same_image_on_any_thread_count_and_the_cache_returns_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let opts = |threads| ReferenceOptions {
        scene: "cornell-box".into(),
        width: Some(16),
        height: Some(16),
        threads: Some(threads),
        settings: settings(8),
        cache: Some(dir.path().to_path_buf()),
    };
    let first = reference(&opts(1)).expect("renders");
    assert!(!first.cached);
    let again = reference(&opts(2)).expect("renders");
    assert!(again.cached, "the second call reads the cache");
    assert_eq!(first.image.color, again.image.color);
    // A cold render on 2 threads gives the same bytes as the one on 1.
    let cold = reference(&ReferenceOptions {
        cache: None,
        ..opts(2)
    })
    .expect("renders");
    assert_eq!(first.image.color, cold.image.color);
    // The ceiling light is masked, and not the whole image.
    let masked = first.mask.iter().filter(|m| **m).count();
    assert!(
        masked > 0 && masked < first.mask.len() / 2,
        "{masked} masked"
    );
}

#[test]
fn a_scene_it_cannot_render_is_an_error() {
    // A plane and a camera but no light of any kind: nothing to converge on.
    let mut world = World::new();
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(4.0, 4.0, 1, 1)),
        Material::lambertian(Vec3::splat(0.5)),
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(0.0, 5.0, 0.0), Vec3::ZERO, Vec3::NEG_Z),
        Camera {
            projection: Projection::Orthographic {
                xmag: 1.0,
                ymag: 1.0,
                znear: 0.1,
                zfar: 100.0,
            },
            width: 8,
            height: 8,
            order: 0,
        },
    ));
    let mut o = RenderOptions::new("test", PipelineName::ZBufferFlat);
    o.default_lights = false;
    let out = render_world(world, &LoadedScene::default(), &o).expect("prepares");
    let err = reference_of_world(&out, &settings(4), Some(1)).expect_err("no light");
    assert!(err.to_string().contains("no light"), "{err}");
    // A budget that is not a positive number of seconds is refused by name.
    let mut bad = settings(4);
    bad.seconds = 0.0;
    let err = reference(&ReferenceOptions {
        scene: "cornell-box".into(),
        width: Some(8),
        height: Some(8),
        threads: Some(1),
        settings: bad,
        cache: None,
    })
    .expect_err("zero budget");
    assert!(err.to_string().contains("--reference-seconds"), "{err}");
}
