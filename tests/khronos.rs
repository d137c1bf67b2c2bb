//! The eight Khronos glTF sample models the issues name (issue 11's "what must be shown",
//! issue 13's last bullet), read from `tests/fixtures/`: each renders lit, not black, in every
//! pipeline with the default light rig; BoxVertexColors' `COLOR_0` lands on the faces it
//! colours; TextureCoordinateTest's squares show the part of the texture their uv corners name.

mod common;

use bevy_ecs::prelude::*;
use foley::engine::batch::WorldBatch;
use foley::engine::glam::{Vec2, Vec3, Vec4Swizzles};
use foley::engine::io::gltf_import::load_gltf_file;
use foley::engine::scene::{Framebuffer, Material, Mesh, View};
use foley::engine::texture::Texture;
use foley::pipelines::PipelineName;
use foley::{RenderOptions, RenderOutput, render, render_world};

use common::*;

const MODELS: [&str; 8] = [
    "Box",
    "BoxTextured",
    "BoxVertexColors",
    "Cameras",
    "Duck",
    "SimpleMeshes",
    "TextureCoordinateTest",
    "Triangle",
];

fn fixture(model: &str) -> String {
    format!("{}/tests/fixtures/{model}.gltf", env!("CARGO_MANIFEST_DIR"))
}

/// Pixel centre (x, y) of a `width` x `height` image to normalised device coordinates.
fn ndc(x: u32, y: u32, width: u32, height: u32) -> Vec2 {
    Vec2::new(
        (x as f32 + 0.5) / width as f32 * 2.0 - 1.0,
        1.0 - (y as f32 + 0.5) / height as f32 * 2.0,
    )
}

/// Whether `p` is inside the 2-D triangle `t` (either winding).
fn inside(p: Vec2, t: [Vec2; 3]) -> bool {
    let side = |a: Vec2, b: Vec2| (b - a).perp_dot(p - a);
    let s = [side(t[0], t[1]), side(t[1], t[2]), side(t[2], t[0])];
    s.iter().all(|v| *v >= 0.0) || s.iter().all(|v| *v <= 0.0)
}

/// The pixels the scene's triangles cover, from the rendered view's own projection (every
/// vertex in front of the eye in these models), independent of the pipeline that drew them.
fn object_pixels(out: &RenderOutput) -> Vec<bool> {
    let view = out.world.resource::<View>();
    let batch = out.world.resource::<WorldBatch>();
    let (w, h) = (view.width, view.height);
    let screen: Vec<Option<Vec2>> = batch
        .positions
        .iter()
        .map(|p| {
            let c = view.clip_from_world * p.extend(1.0);
            (c.w > 0.0).then(|| c.xy() / c.w)
        })
        .collect();
    let mut covered = vec![false; (w * h) as usize];
    for t in &batch.triangles {
        let Some(t) = t
            .map(|v| screen[v as usize])
            .into_iter()
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let t = [t[0], t[1], t[2]];
        for y in 0..h {
            for x in 0..w {
                if inside(ndc(x, y, w, h), t) {
                    covered[(y * w + x) as usize] = true;
                }
            }
        }
    }
    covered
}

fn options(model: &str, pipeline: PipelineName, side: u32) -> RenderOptions {
    let mut opts = RenderOptions {
        width: Some(side),
        height: Some(side),
        ..RenderOptions::new(&fixture(model), pipeline)
    };
    if pipeline == PipelineName::Radiosity {
        // The duck's 4,212 triangles are as many patches: a coarse hemicube keeps its first
        // pass short in a debug build (the test is about what is lit, not about accuracy).
        opts.settings
            .insert("hemicube_resolution".into(), "16".into());
    }
    opts
}

#[test]
fn the_eight_khronos_samples_render_lit_in_all_six_pipelines() {
    for model in MODELS {
        for pipeline in PipelineName::ALL {
            let out = render(&options(model, pipeline, 32))
                .unwrap_or_else(|e| panic!("{model} {pipeline}: {e}"));
            assert!(out.report.default_lights, "{model} {pipeline}: no rig");
            let fb = out.framebuffer();
            assert!(
                fb.color
                    .iter()
                    .all(|c| c.is_finite() && c.min_element() >= 0.0),
                "{model} {pipeline}: a NaN, infinite or negative pixel"
            );
            let covered = object_pixels(&out);
            let area = covered.iter().filter(|c| **c).count();
            let lit = fb
                .color
                .iter()
                .zip(&covered)
                .filter(|(c, inside)| **inside && c.max_element() > 0.01)
                .count();
            assert!(
                area >= 40,
                "{model} {pipeline}: the object covers {area} pixels"
            );
            // Silhouette pixels may be missed by either the pipeline or this test's own
            // coverage; the rest of the object is lit.
            assert!(
                lit as f32 >= 0.8 * area as f32,
                "{model} {pipeline}: {lit} of the object's {area} pixels are lit"
            );
        }
    }
}

/// BoxVertexColors' colour is its vertex position as RGB; the framing camera looks from +Z at
/// the unit cube, so the face it sees is z = 1. At each pixel the expected colour is `COLOR_0`
/// at the point it shows: interpolated in the triangle holding it (its mean, in flat shading,
/// one colour per polygon), times one shading factor (the face is flat and the key light
/// directional), so the colour's direction must match.
#[test]
fn box_vertex_colors_shows_its_color_0_where_the_vertices_are() {
    for pipeline in PipelineName::ALL {
        let out = render(&options("BoxVertexColors", pipeline, 48))
            .unwrap_or_else(|e| panic!("{pipeline}: {e}"));
        let view = out.world.resource::<View>();
        let fb = out.framebuffer();
        let batch = out.world.resource::<WorldBatch>();
        let z_face = batch.positions.iter().map(|p| p.z).fold(f32::MIN, f32::max);
        let front: Vec<[u32; 3]> = batch
            .triangles
            .iter()
            .filter(|t| t.iter().all(|v| batch.positions[*v as usize].z == z_face))
            .copied()
            .collect();
        assert_eq!(
            front.len(),
            2,
            "{pipeline}: the face z = 1 is two triangles"
        );
        // The point a pixel shows on the plane of that face.
        let point_at = |x: u32, y: u32| {
            let n = ndc(x, y, fb.width, fb.height);
            let near = view.view_from_clip * n.extend(0.0).extend(1.0);
            let far = view.view_from_clip * n.extend(1.0).extend(1.0);
            let a = view.world_from_view.transform_point3(near.xyz() / near.w);
            let b = view.world_from_view.transform_point3(far.xyz() / far.w);
            a + (z_face - a.z) / (b.z - a.z) * (b - a)
        };
        let (mut checked, mut worst) = (0, 0.0f32);
        for y in 0..fb.height {
            for x in 0..fb.width {
                let p = point_at(x, y);
                for t in &front {
                    let [a, b, c] = t.map(|v| batch.positions[v as usize].truncate());
                    let area = (b - a).perp_dot(c - a);
                    let l = [
                        (c - b).perp_dot(p.truncate() - b) / area,
                        (a - c).perp_dot(p.truncate() - c) / area,
                        (b - a).perp_dot(p.truncate() - a) / area,
                    ];
                    // Well inside the triangle (away from edges and the dark corner).
                    if l.iter().any(|w| *w < 0.12) {
                        continue;
                    }
                    let colours = t.map(|v| batch.colors[v as usize]);
                    let want = if pipeline == PipelineName::ZBufferFlat {
                        (colours[0] + colours[1] + colours[2]) / 3.0
                    } else {
                        colours[0] * l[0] + colours[1] * l[1] + colours[2] * l[2]
                    };
                    let got = fb.color[(y * fb.width + x) as usize];
                    let err = (got.normalize_or_zero() - want.normalize()).length();
                    worst = worst.max(err);
                    checked += 1;
                }
            }
        }
        assert!(checked > 200, "{pipeline}: {checked} pixels on the face");
        assert!(worst < 0.06, "{pipeline}: colour direction off by {worst}");
    }
}

/// TextureCoordinateTest: four squares facing -Z, each mapping a 0.4 x 0.4 corner of one
/// 512^2 texture (labels, checkered corners, crosses) through its own coloured
/// `baseColorFactor`. Seen from -Z by an orthographic camera, each pixel's point and so its uv
/// (bilinear in the square's four vertices, read from the loaded mesh) is known; the rendered
/// brightness over the square, scaled by its brightest pixels, must follow the texture at that
/// uv, and not the texture flipped in u or in v within the square (which a wrong uv origin or
/// a mirrored lookup would show).
#[test]
fn texture_coordinate_test_squares_show_the_texels_their_uvs_name() {
    const SIDE: u32 = 240;
    const HALF: f32 = 1.25;
    for pipeline in [
        PipelineName::ZBufferPhong,
        PipelineName::BspPhong,
        PipelineName::RayTrace,
    ] {
        let mut world = World::new();
        let loaded = load_gltf_file(
            &mut world,
            std::path::Path::new(&fixture("TextureCoordinateTest")),
        )
        .expect("the fixture loads");
        // From -Z, looking +Z: world +X is the image's left, as the model's labels say.
        ortho_camera(
            &mut world,
            Vec3::new(0.0, 0.0, -3.0),
            Vec3::ZERO,
            Vec3::Y,
            HALF,
            SIDE,
            SIDE,
        );
        let squares = textured_squares(&mut world);
        assert_eq!(squares.len(), 4, "four textured squares");
        let opts = RenderOptions {
            width: Some(SIDE),
            height: Some(SIDE),
            ..RenderOptions::new("TextureCoordinateTest", pipeline)
        };
        let out = render_world(world, &loaded, &opts).unwrap_or_else(|e| panic!("{pipeline}: {e}"));
        assert!(out.report.default_lights);
        let fb = out.framebuffer();
        for sq in &squares {
            check_square(fb, sq, HALF, pipeline);
        }
    }
}

/// One textured square of TextureCoordinateTest as loaded.
struct Square {
    name: String,
    /// The four corners' (x, y) in world space (the squares lie in z = 0) and uv.
    corners: Vec<(Vec2, Vec2)>,
    factor: Vec3,
    texture: std::sync::Arc<Texture>,
}

fn textured_squares(world: &mut World) -> Vec<Square> {
    let mut q = world.query::<(&Mesh, &Material)>();
    q.iter(world)
        .filter_map(|(mesh, material)| {
            let map = material.textures.base_color.as_ref()?;
            let d = &mesh.0;
            Some(Square {
                name: material.name.clone(),
                corners: d
                    .positions
                    .iter()
                    .zip(&d.uvs)
                    .map(|(p, uv)| (p.truncate(), *uv))
                    .collect(),
                factor: material.od,
                texture: map.texture.clone(),
            })
        })
        .collect()
}

/// The uv at world point `p` of an axis-aligned square: bilinear in its corners (exact here,
/// the uv map is affine in x and y).
fn uv_at(sq: &Square, p: Vec2) -> Vec2 {
    let (lo, hi) = sq
        .corners
        .iter()
        .fold((Vec2::MAX, Vec2::MIN), |(lo, hi), (c, _)| {
            (lo.min(*c), hi.max(*c))
        });
    let corner = |x: f32, y: f32| {
        sq.corners
            .iter()
            .min_by(|a, b| {
                let da = (a.0 - Vec2::new(x, y)).length();
                let db = (b.0 - Vec2::new(x, y)).length();
                da.total_cmp(&db)
            })
            .map(|c| c.1)
            .unwrap_or_default()
    };
    let s = (p - lo) / (hi - lo);
    let bottom = corner(lo.x, lo.y).lerp(corner(hi.x, lo.y), s.x);
    let top = corner(lo.x, hi.y).lerp(corner(hi.x, hi.y), s.x);
    bottom.lerp(top, s.y)
}

/// Texture brightness (linear luminance, 0 black .. 1 white) at uv, averaged over a texel
/// neighbourhood about the size of one rendered pixel.
fn texture_brightness(t: &Texture, uv: Vec2, radius_texels: f32) -> f32 {
    let (w, h) = t.size();
    let c = uv * Vec2::new(w as f32, h as f32);
    let r = radius_texels.max(0.5);
    let mut sum = 0.0;
    let mut n = 0.0;
    let steps = 4;
    for j in 0..steps {
        for i in 0..steps {
            let o = (Vec2::new(i as f32, j as f32) + 0.5) / steps as f32 * 2.0 - 1.0;
            let q = c + o * r;
            let x = (q.x.floor() as i64).clamp(0, i64::from(w) - 1) as u32;
            let y = (q.y.floor() as i64).clamp(0, i64::from(h) - 1) as u32;
            let v = t.linear(0, x, y);
            // The texture's alpha is 1 where it is drawn; luminance of RGB.
            sum += v.truncate().dot(Vec3::new(0.2126, 0.7152, 0.0722));
            n += 1.0;
        }
    }
    sum / n
}

fn check_square(fb: &Framebuffer, sq: &Square, half: f32, pipeline: PipelineName) {
    let (w, h) = (fb.width, fb.height);
    let (lo, hi) = sq
        .corners
        .iter()
        .fold((Vec2::MAX, Vec2::MIN), |(lo, hi), (c, _)| {
            (lo.min(*c), hi.max(*c))
        });
    // Orthographic from -Z looking +Z with up +Y: image x grows toward world -X.
    let world_at = |x: u32, y: u32| {
        let n = ndc(x, y, w, h);
        Vec2::new(-n.x * half * w as f32 / h as f32, n.y * half)
    };
    let pixel_metres = 2.0 * half / h as f32;
    let texels_per_metre = {
        let (tw, _) = sq.texture.size();
        let du = (uv_at(sq, hi) - uv_at(sq, lo)).abs();
        du.x * tw as f32 / (hi.x - lo.x)
    };
    // The channel the factor is brightest in carries the texture's brightness.
    let channel = if sq.factor.x >= sq.factor.y.max(sq.factor.z) {
        0
    } else if sq.factor.y >= sq.factor.z {
        1
    } else {
        2
    };
    let mut samples = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let p = world_at(x, y);
            // Two pixels in from the square's edge.
            let m = 2.0 * pixel_metres;
            if p.x < lo.x + m || p.x > hi.x - m || p.y < lo.y + m || p.y > hi.y - m {
                continue;
            }
            let c = fb.color[(y * w + x) as usize];
            samples.push((p, c));
        }
    }
    assert!(
        samples.len() > 1000,
        "{}: {} pixels",
        sq.name,
        samples.len()
    );
    // The square's colour is its factor's: chromaticity at its bright pixels.
    let mut bright: Vec<f32> = samples.iter().map(|(_, c)| c[channel]).collect();
    bright.sort_by(f32::total_cmp);
    let white = bright[bright.len() * 9 / 10];
    assert!(white > 0.05, "{pipeline} {}: unlit ({white})", sq.name);
    let (_, at_white) = samples
        .iter()
        .min_by(|a, b| {
            (a.1[channel] - white)
                .abs()
                .total_cmp(&(b.1[channel] - white).abs())
        })
        .expect("samples");
    let hue = (*at_white / at_white[channel] - sq.factor / sq.factor[channel]).abs();
    assert!(
        hue.max_element() < 0.05,
        "{pipeline} {}: colour {at_white} for factor {}",
        sq.name,
        sq.factor
    );
    // Mean brightness error against the texture at the model's uv, and against the texture
    // mirrored within the square.
    let radius = 0.5 * pixel_metres * texels_per_metre;
    let (ulo, uhi) = (
        uv_at(sq, lo).min(uv_at(sq, hi)),
        uv_at(sq, lo).max(uv_at(sq, hi)),
    );
    let error = |mirror_u: bool, mirror_v: bool| {
        samples
            .iter()
            .map(|(p, c)| {
                let mut uv = uv_at(sq, *p);
                if mirror_u {
                    uv.x = ulo.x + uhi.x - uv.x;
                }
                if mirror_v {
                    uv.y = ulo.y + uhi.y - uv.y;
                }
                let want = texture_brightness(&sq.texture, uv, radius);
                let got = (c[channel] / white).min(1.0);
                (got - want).abs()
            })
            .sum::<f32>()
            / samples.len() as f32
    };
    let right = error(false, false);
    let flipped_u = error(true, false);
    let flipped_v = error(false, true);
    eprintln!(
        "{pipeline} {}: colour {at_white}, brightness error {right:.4} (mirrored u {flipped_u:.4}, \
         v {flipped_v:.4})",
        sq.name
    );
    assert!(
        right < 0.08 && right * 2.5 < flipped_u && right * 2.5 < flipped_v,
        "{pipeline} {}: mean brightness error {right:.4} at the model's uv, {flipped_u:.4} \
         mirrored in u, {flipped_v:.4} mirrored in v",
        sq.name
    );
}
