//! Shadows on textured surfaces (issue 12): every textured rasterizer reads S_i as its
//! untextured counterpart does (per pixel in textured Phong, at the vertices or once per polygon
//! in textured Gouraud and flat), from the shadow maps and from the shadow volumes' counters.
//! A texture that is the same colour everywhere must give the untextured image, shadows
//! included.

mod common;

use std::sync::Arc;

use bevy_ecs::prelude::*;
use common::{ortho_camera, render_with, spawn_mesh};
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::io::primitives::{cuboid, grid_plane};
use foley::engine::scene::{Attenuation, Framebuffer, Material, PointLight, Transform};
use foley::engine::texture::{SolidKind, SolidTexture, TexelEncoding, Texture, TextureMap};
use foley::pipelines::PipelineName;

/// The floor's diffuse colour O_d.
const FLOOR_OD: Vec3 = Vec3::new(0.8, 0.6, 0.4);

/// A floor 8 x 8 with a specular term (so textured Gouraud's and flat's split light has both
/// parts), a box held over it and a point light above, seen from straight above, `size`
/// pixels square. `textured`: the floor's O_d comes from a solid texture of one colour (O_d =
/// 1 times the texture) and the box carries a white 1 x 1 image texture; otherwise both are
/// plain materials of the same colours.
fn scene(textured: bool, size: u32) -> World {
    let mut world = World::new();
    let mut floor = Material {
        ks: 0.3,
        n: 20.0,
        ..Material::lambertian(FLOOR_OD)
    };
    let mut occluder = Material::lambertian(Vec3::splat(0.5));
    if textured {
        floor.od = Vec3::ONE;
        floor.textures.solid = Some(SolidTexture {
            kind: SolidKind::Checker,
            scale: 0.5,
            colors: [FLOOR_OD; 2],
        });
        let white = Texture::from_rgba8("white", 1, 1, vec![[255; 4]], TexelEncoding::Srgb);
        occluder.textures.base_color = Some(TextureMap::new(Arc::new(white)));
    }
    spawn_mesh(
        &mut world,
        grid_plane(8.0, 8.0, 8, 8),
        Transform::default(),
        floor,
    );
    spawn_mesh(
        &mut world,
        cuboid(Vec3::new(1.0, 0.25, 1.0)),
        Transform::from_translation(Vec3::new(-0.3, 1.5, -0.2)),
        occluder,
    );
    world.spawn((
        Transform::from_translation(Vec3::new(0.4, 4.0, 0.3)),
        PointLight {
            intensity: Vec3::splat(16.0),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 10.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        3.0,
        size,
        size,
    );
    world
}

/// Renders `world` with `pipeline` and `--set shadows=<shadows>`; the image, how many
/// shadow-volume faces the tile pass counted, and whether a textured system ran.
fn render(world: World, pipeline: PipelineName, shadows: &str) -> (Framebuffer, u64, bool) {
    let mut o = RenderOptions::new("textured shadow test", pipeline);
    o.settings.insert("shadows".into(), shadows.into());
    let out = render_with(world, &o);
    let faces = out.report.counts.get("shadow_volume_faces_drawn");
    let textured = out.report.systems.iter().any(|s| s.contains("textured"));
    (
        out.framebuffer().clone(),
        faces.copied().unwrap_or(0),
        textured,
    )
}

/// The largest per-channel difference between `a` and `b` relative to `1e-2 + |b|`, and where.
fn worst(a: &Framebuffer, b: &Framebuffer) -> (f32, u32, u32) {
    let mut w = (0.0f32, 0, 0);
    for (i, (x, y)) in a.color.iter().zip(&b.color).enumerate() {
        let d = ((*x - *y).abs() / (y.abs() + Vec3::splat(1e-2))).max_element();
        if d > w.0 {
            w = (d, i as u32 % a.width, i as u32 / a.width);
        }
    }
    w
}

/// Pixels of `lit` brighter than `shadowed` by more than 0.01 (in their largest channel).
fn darker(shadowed: &Framebuffer, lit: &Framebuffer) -> usize {
    shadowed
        .color
        .iter()
        .zip(&lit.color)
        .filter(|(s, l)| (**l - **s).max_element() > 0.01)
        .count()
}

/// A texture of one colour shadows as the plain material of that colour does, pixel for
/// pixel, with maps and with volumes, in every local pipeline (flat and Gouraud take volumes'
/// lights from the maps, as untextured); and the shadow is really there: with `shadows=off`
/// the same textured scene is brighter over a tenth of the image or more. Textured Phong
/// counts the volumes itself (no fallback to the maps).
#[test]
fn textured_surfaces_shadow_as_untextured_ones() {
    const SIZE: u32 = 64;
    let pipelines = [
        PipelineName::ZBufferPhong,
        PipelineName::BspPhong,
        PipelineName::ZBufferGouraud,
        PipelineName::ZBufferFlat,
    ];
    for pipeline in pipelines {
        let (off, _, _) = render(scene(true, SIZE), pipeline, "off");
        let (plain_off, _, _) = render(scene(false, SIZE), pipeline, "off");
        let (e, x, y) = worst(&off, &plain_off);
        assert!(e < 1e-3, "{pipeline} shadows=off: {e} at ({x}, {y})");
        for method in ["map", "volume"] {
            let (textured, faces, textured_path) = render(scene(true, SIZE), pipeline, method);
            let (plain, _, plain_textured) = render(scene(false, SIZE), pipeline, method);
            assert!(
                textured_path && !plain_textured,
                "{pipeline}: textured systems"
            );
            let (e, x, y) = worst(&textured, &plain);
            let shadowed = darker(&textured, &off);
            eprintln!(
                "{pipeline} shadows={method}: worst {e:.2e} at ({x}, {y}), {shadowed} px in shadow"
            );
            assert!(
                e < 1e-3,
                "{pipeline} shadows={method}: textured differs from untextured by {e} at ({x}, {y})"
            );
            assert!(
                shadowed > (SIZE * SIZE / 10) as usize,
                "{pipeline} shadows={method}: only {shadowed} pixels darker than shadows=off"
            );
            let phong = matches!(
                pipeline,
                PipelineName::ZBufferPhong | PipelineName::BspPhong
            );
            if method == "volume" && phong {
                assert!(faces > 0, "{pipeline}: no shadow-volume face counted");
            }
        }
    }
}
