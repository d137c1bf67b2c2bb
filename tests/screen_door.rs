//! Screen-door transparency (FvDFH 16.5.1) in every raster pipeline: a mask lets exactly k_t of
//! the pixels of each 4x4 block show what is behind, so the block average is the interpolated
//! formula `(1 - k_t) I_1 + k_t I_2`.

use bevy_ecs::prelude::*;
use foley::engine::glam::Vec3;
use foley::engine::io::LoadedScene;
use foley::engine::io::primitives::grid_plane;
use foley::engine::scene::{
    Ambient, Camera, Material, Mesh, Projection, Transform, TransparencyMode,
};
use foley::pipelines::PipelineName;
use foley::{RenderOptions, render_world};

const SIZE: u32 = 64;

/// A red screen-door quad (k_t) at z = 1 over a green opaque wall at z = 0, both ambient-lit
/// (I = k_a O_d), filling an orthographic view.
fn scene(kt: f32) -> World {
    let mut world = World::new();
    let facing_z = Transform {
        rotation: foley::engine::glam::Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
        ..Transform::IDENTITY
    };
    let unlit = |od: Vec3| Material {
        ka: 1.0,
        kd: 0.0,
        ..Material::lambertian(od)
    };
    world.spawn((
        facing_z,
        Mesh::new(grid_plane(4.0, 4.0, 2, 2)),
        unlit(Vec3::Y),
    ));
    world.spawn((
        Transform {
            translation: Vec3::new(0.0, 0.0, 1.0),
            ..facing_z
        },
        Mesh::new(grid_plane(4.0, 4.0, 2, 2)),
        Material {
            kt,
            transparency: TransparencyMode::ScreenDoor,
            ..unlit(Vec3::X)
        },
    ));
    world.insert_resource(Ambient(Vec3::ONE));
    world.spawn((
        Transform::from_translation(Vec3::new(0.0, 0.0, 5.0)),
        Camera {
            projection: Projection::Orthographic {
                xmag: 1.0,
                ymag: 1.0,
                znear: 0.1,
                zfar: 10.0,
            },
            width: SIZE,
            height: SIZE,
            order: 0,
        },
    ));
    world
}

#[test]
fn screen_door_shows_exactly_kt_of_each_block_in_every_pipeline() {
    for pipeline in [
        PipelineName::ZBufferFlat,
        PipelineName::ZBufferGouraud,
        PipelineName::ZBufferPhong,
        PipelineName::BspPhong,
    ] {
        for kt in [0.0f32, 0.25, 0.5, 0.75] {
            let out = render_world(
                scene(kt),
                &LoadedScene::default(),
                &RenderOptions::new("door", pipeline),
            )
            .expect("renders");
            let fb = out.framebuffer();
            for by in 0..SIZE / 4 {
                for bx in 0..SIZE / 4 {
                    let mut sum = Vec3::ZERO;
                    for y in 4 * by..4 * by + 4 {
                        for x in 4 * bx..4 * bx + 4 {
                            let c = fb.pixel(x, y);
                            assert!(
                                c == Vec3::X || c == Vec3::Y,
                                "{pipeline} kt {kt}: pixel {x},{y} is {c}"
                            );
                            sum += c;
                        }
                    }
                    let expected = (1.0 - kt) * Vec3::X + kt * Vec3::Y;
                    assert!(
                        (sum / 16.0 - expected).abs().max_element() < 1e-6,
                        "{pipeline} kt {kt}: block {bx},{by} averages {} not {expected}",
                        sum / 16.0
                    );
                }
            }
        }
    }
}
