//! The default light rig (issue 13, item 4): a scene with no light is lit as glTF viewers light
//! it, by a directional key light of pi W/m^2 from the camera's upper left and I_a = 0.05;
//! `--no-default-lights` keeps it black.

mod common;

use bevy_ecs::prelude::*;
use common::*;
use foley::engine::glam::{Quat, Vec3};
use foley::engine::scene::{Material, Transform};
use foley::pipelines::PipelineName;
use foley::{RenderOptions, render};

const SIDE: u32 = 33;

/// A white Lambertian quad at the origin turned to face the key light, seen from +Z by a
/// camera looking down -Z (so the camera's frame is the world's).
fn facing_the_key_light() -> World {
    let mut world = World::new();
    let toward_light = -Vec3::new(1.0, -1.0, -1.0).normalize();
    spawn_mesh(
        &mut world,
        quad_z(1.0, true),
        Transform {
            rotation: Quat::from_rotation_arc(Vec3::Z, toward_light),
            ..Transform::IDENTITY
        },
        Material::lambertian(Vec3::ONE),
    );
    perspective_camera(
        &mut world,
        Vec3::new(0.0, 0.0, 4.0),
        Vec3::ZERO,
        Vec3::Y,
        0.5,
        0.01,
        SIDE,
        SIDE,
    );
    world
}

#[test]
fn a_white_surface_facing_the_key_light_shows_one_plus_the_ambient() {
    // k_d O_d E cos = (1/pi) pi 1 = 1, plus k_a O_d I_a = 0.05.
    for pipeline in [
        PipelineName::ZBufferFlat,
        PipelineName::ZBufferGouraud,
        PipelineName::ZBufferPhong,
        PipelineName::BspPhong,
        PipelineName::RayTrace,
    ] {
        let opts = RenderOptions {
            width: Some(SIDE),
            height: Some(SIDE),
            ..RenderOptions::new("unlit", pipeline)
        };
        let out = render_with(facing_the_key_light(), &opts);
        assert!(out.report.default_lights, "{pipeline}");
        let fb = out.framebuffer();
        let centre = fb.color[(SIDE / 2 * SIDE + SIDE / 2) as usize];
        assert!(
            (centre - Vec3::splat(1.05)).abs().max_element() < 1e-3,
            "{pipeline}: {centre}"
        );
    }
}

#[test]
fn khronos_samples_without_lights_render_lit_in_every_pipeline() {
    for model in ["Box", "BoxTextured", "Duck"] {
        let path = format!("{}/tests/fixtures/{model}.gltf", env!("CARGO_MANIFEST_DIR"));
        for pipeline in PipelineName::ALL {
            // The duck's 4,212 triangles make a slow radiosity solve in a debug build; the two
            // boxes cover radiosity.
            if model == "Duck" && pipeline == PipelineName::Radiosity {
                continue;
            }
            for default_lights in [true, false] {
                let opts = RenderOptions {
                    width: Some(24),
                    height: Some(24),
                    default_lights,
                    ..RenderOptions::new(&path, pipeline)
                };
                let out = render(&opts).unwrap_or_else(|e| panic!("{model} {pipeline}: {e}"));
                let fb = out.framebuffer();
                let lit = fb.color.iter().filter(|c| c.max_element() > 0.02).count();
                assert_eq!(
                    out.report.default_lights, default_lights,
                    "{model} {pipeline}"
                );
                if default_lights {
                    assert!(lit > 24, "{model} {pipeline}: {lit} lit pixels");
                } else {
                    assert_eq!(lit, 0, "{model} {pipeline} without the rig");
                }
            }
        }
    }
}
