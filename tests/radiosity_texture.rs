//! Radiosity with texture (issue 11, item 8): each element's rho is the base colour texture's
//! mean over it (times the factor and the vertex colour), checked against rho > 1 there; the
//! display multiplies by texture / element mean per pixel, so the texture's detail shows at
//! the element's radiosity.

mod common;

use std::sync::Arc;

use bevy_ecs::prelude::*;
use common::*;
use foley::engine::glam::{Vec2, Vec3};
use foley::engine::io::LoadedScene;
use foley::engine::scene::{Material, MeshData, Transform};
use foley::engine::texture::{TexelEncoding, Texture, TextureMap};
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::RadiositySolution;
use foley::{RenderOptions, render_world};

/// A texture of `side` x `side` texels in two colours, as a checkerboard of one-texel squares.
fn checker(name: &str, side: u32, dark: [u8; 4], light: [u8; 4]) -> Arc<Texture> {
    let texels = (0..side * side)
        .map(|k| {
            if (k % side + k / side).is_multiple_of(2) {
                dark
            } else {
                light
            }
        })
        .collect();
    Arc::new(Texture::from_rgba8(
        name,
        side,
        side,
        texels,
        TexelEncoding::Srgb,
    ))
}

/// sRGB code to linear, the glTF transfer function.
fn linear(code: u8) -> f32 {
    let c = f32::from(code) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// A quad with corners `c` (counter-clockwise about its front) and uv `uv` at them.
fn quad(c: [Vec3; 4], uv: [Vec2; 4]) -> MeshData {
    let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize();
    MeshData {
        positions: c.to_vec(),
        normals: vec![n; 4],
        uvs: uv.to_vec(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: vec![0, 1, 2, 0, 2, 3],
    }
}

/// The six faces of the unit cube, counter-clockwise seen from inside.
fn cube_faces_inward() -> Vec<[Vec3; 4]> {
    let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let mut faces = vec![
        [v(0., 0., 0.), v(1., 0., 0.), v(1., 1., 0.), v(0., 1., 0.)],
        [v(0., 0., 1.), v(1., 0., 1.), v(1., 1., 1.), v(0., 1., 1.)],
        [v(0., 0., 0.), v(0., 1., 0.), v(0., 1., 1.), v(0., 0., 1.)],
        [v(1., 0., 0.), v(1., 1., 0.), v(1., 1., 1.), v(1., 0., 1.)],
        [v(0., 0., 0.), v(1., 0., 0.), v(1., 0., 1.), v(0., 0., 1.)],
        [v(0., 1., 0.), v(1., 1., 0.), v(1., 1., 1.), v(0., 1., 1.)],
    ];
    let centre = Vec3::splat(0.5);
    for f in &mut faces {
        let n = (f[1] - f[0]).cross(f[2] - f[0]);
        let mid = 0.25 * (f[0] + f[1] + f[2] + f[3]);
        if n.dot(centre - mid) < 0.0 {
            f.reverse();
        }
    }
    faces
}

fn textured(name: &str, od: Vec3, texture: &Arc<Texture>, emission: Vec3) -> Material {
    let mut m = Material {
        name: name.to_owned(),
        emission,
        ..Material::lambertian(od)
    };
    m.textures.base_color = Some(TextureMap::new(texture.clone()));
    m
}

fn radiosity_options(side: u32, settings: &[(&str, &str)]) -> RenderOptions {
    let mut o = RenderOptions::new("test", PipelineName::Radiosity);
    o.width = Some(side);
    o.height = Some(side);
    for (k, v) in settings {
        o.settings.insert((*k).to_owned(), (*v).to_owned());
    }
    o
}

fn run(world: World, opts: &RenderOptions) -> Result<foley::RenderOutput, String> {
    let loaded = LoadedScene {
        name: opts.scene.clone(),
        warnings: Vec::new(),
    };
    render_world(world, &loaded, opts).map_err(|e| e.to_string())
}

/// A closed unit cube whose walls emit E and carry a 2x2 checker of mean m per channel, repeated
/// once per element (uv 0..k over k elements a side, so every element covers whole periods and
/// its mean is the texture's): every element is a furnace element, B = E / (1 - m).
#[test]
fn a_textured_closed_furnace_reaches_e_over_one_minus_the_texture_mean() {
    let (dark, light) = ([40u8, 90, 160, 255], [200u8, 230, 250, 255]);
    let texture = checker("furnace checker", 2, dark, light);
    let m = Vec3::new(
        0.5 * (linear(dark[0]) + linear(light[0])),
        0.5 * (linear(dark[1]) + linear(light[1])),
        0.5 * (linear(dark[2]) + linear(light[2])),
    );
    let e = 1.0f32;
    let k = 4.0; // elements per side at patch_size 0.25
    let mut world = World::new();
    for f in cube_faces_inward() {
        let uv = [
            Vec2::ZERO,
            Vec2::new(k, 0.0),
            Vec2::new(k, k),
            Vec2::new(0.0, k),
        ];
        spawn_mesh(
            &mut world,
            quad(f, uv),
            Transform::default(),
            textured(
                "furnace wall",
                Vec3::ONE,
                &texture,
                Vec3::splat(e / std::f32::consts::PI),
            ),
        );
    }
    ortho_camera(
        &mut world,
        Vec3::new(0.5, 0.5, 0.9),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::Y,
        0.5,
        16,
        16,
    );
    let out = run(
        world,
        &radiosity_options(
            16,
            &[
                ("patch_size", "0.25"),
                ("tolerance", "1e-6"),
                ("max_iterations", "100000"),
            ],
        ),
    )
    .expect("renders");
    let s = out.world.resource::<RadiositySolution>();
    assert_eq!(s.mesh.element_count(), 6 * 16);
    // The mip chain keeps 8-bit sRGB codes: its 1x1 mean is within half a code of m.
    let half_code = |x: f32| {
        let code = (x.powf(1.0 / 2.4) * 255.0).round() as u8;
        (linear(code.saturating_add(1)) - linear(code.saturating_sub(1))) / 4.0
    };
    let quantum = Vec3::new(half_code(m.x), half_code(m.y), half_code(m.z));
    for (el, rho) in s.element_reflectance.iter().enumerate() {
        assert!(
            ((*rho - m).abs() - quantum).max_element() <= 1e-6,
            "element {el}: rho {rho}, texture mean {m} (+- {quantum})"
        );
    }
    let mut worst = 0.0f32;
    for b in &s.element_radiosity {
        for c in 0..3 {
            let exact = e / (1.0 - m[c]);
            // rho off by q moves B by E q / (1 - rho)^2.
            let bound = e * quantum[c] / (1.0 - m[c]).powi(2) + 1e-3 * exact;
            let err = (b[c] - exact).abs();
            assert!(
                err <= bound,
                "B {b} channel {c}: closed form {exact}, bound {bound}"
            );
            worst = worst.max(err / exact);
        }
    }
    eprintln!("textured furnace: m = {m}, worst |B / (E / (1 - m)) - 1| = {worst:.2e}");
}

/// A 1 m floor in z = 0 with an 8x8 checker (uv 0..1), lit by the default rig's directional key
/// light alone (an open scene: no interreflection, so every element's B = rho_e H with one H),
/// seen from above. The elements (5 a side) do not line up with the squares, so their means
/// differ; still each pixel shows H k_d T(uv): at the squares' centres the image's dark/light
/// ratio is the texels' linear ratio, per channel.
#[test]
fn a_checkered_floor_shows_its_checker_at_the_texel_ratio() {
    let (dark, light) = ([30u8, 60, 90, 255], [220u8, 200, 180, 255]);
    let texture = checker("floor checker", 8, dark, light);
    let mut world = World::new();
    let c = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];
    let uv = [
        Vec2::new(0.0, 1.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(0.0, 0.0),
    ];
    spawn_mesh(
        &mut world,
        quad(c, uv),
        Transform::default(),
        textured("checkered floor", Vec3::ONE, &texture, Vec3::ZERO),
    );
    // 9 pixels a texel: a texel's centre is a pixel's centre (bilinear magnification gives
    // the texel itself there).
    const SIDE: u32 = 72;
    ortho_camera(
        &mut world,
        Vec3::new(0.5, 0.5, 3.0),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::Y,
        0.5,
        SIDE,
        SIDE,
    );
    let out = run(world, &radiosity_options(SIDE, &[])).expect("renders");
    let s = out.world.resource::<RadiositySolution>();
    // The elements' means are not all alike (the test's premise).
    let (lo, hi) = s
        .element_reflectance
        .iter()
        .fold((f32::MAX, f32::MIN), |(lo, hi), r| {
            (lo.min(r.x), hi.max(r.x))
        });
    assert!(hi - lo > 0.05, "element rho from {lo} to {hi}");
    let fb = out.framebuffer();
    let (mut darks, mut lights) = (Vec::new(), Vec::new());
    for j in 0..8u32 {
        for i in 0..8u32 {
            // Square (i, j) of the texture: texel column i, row j from the top (v = 0), shown
            // at x = (i + 0.5) / 8, y = 1 - (j + 0.5) / 8 on the floor.
            let (px, py) = (9 * i + 4, 9 * j + 4);
            let colour = fb.color[(py * SIDE + px) as usize];
            if (i + j).is_multiple_of(2) {
                darks.push(colour);
            } else {
                lights.push(colour);
            }
        }
    }
    let want = Vec3::new(
        linear(dark[0]) / linear(light[0]),
        linear(dark[1]) / linear(light[1]),
        linear(dark[2]) / linear(light[2]),
    );
    let light_mean = lights.iter().sum::<Vec3>() / lights.len() as f32;
    for (k, d) in darks.iter().enumerate() {
        let ratio = *d / light_mean;
        assert!(
            ((ratio - want) / want).abs().max_element() < 0.01,
            "dark square {k}: {d} / {light_mean} = {ratio}, texels {want}"
        );
    }
    // Every light square alike (the element means do not show through).
    for l in &lights {
        assert!(
            ((*l - light_mean) / light_mean).abs().max_element() < 0.01,
            "{l}"
        );
    }
}

/// The factor's rho may exceed one when the texture darkens it: the check is the texture's
/// mean per element. rho = 2 x 0.25 passes, 2 x 0.75 is refused naming material and texture;
/// a white texture on a white material (rho exactly 1, glTF's default) passes.
#[test]
fn rho_over_one_from_a_texture_is_refused_by_name() {
    let grey =
        |code: u8, name: &str| checker(name, 4, [code, code, code, 255], [code, code, code, 255]);
    // Codes whose linear values are about 0.25 and 0.75.
    let (dim, bright) = (137u8, 225u8);
    assert!((linear(dim) - 0.25).abs() < 0.01 && (linear(bright) - 0.75).abs() < 0.01);
    for (code, name, factor, refused) in [
        (dim, "dim grey", 2.0, false),
        (bright, "bright grey", 2.0, true),
        (255, "white", 1.0, false),
    ] {
        let mut world = World::new();
        let c = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let uv = [Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
        spawn_mesh(
            &mut world,
            quad(c, uv),
            Transform::default(),
            textured(
                "Overbright",
                Vec3::splat(factor),
                &grey(code, name),
                Vec3::ZERO,
            ),
        );
        ortho_camera(
            &mut world,
            Vec3::new(0.5, 0.5, 3.0),
            Vec3::new(0.5, 0.5, 0.0),
            Vec3::Y,
            0.5,
            8,
            8,
        );
        let result = run(world, &radiosity_options(8, &[]));
        if refused {
            let e = result.err().expect("rho 1.5 is refused");
            assert!(
                e.contains("\"Overbright\"")
                    && e.contains(&format!("{name:?}"))
                    && e.contains("rho"),
                "{e}"
            );
        } else {
            let out =
                result.unwrap_or_else(|e| panic!("{name}: rho {factor} x its mean renders: {e}"));
            let s = out.world.resource::<RadiositySolution>();
            assert!(
                s.element_reflectance
                    .iter()
                    .all(|r| (r.x - factor * linear(code)).abs() < 0.01 && r.max_element() <= 1.0)
            );
        }
    }
}
