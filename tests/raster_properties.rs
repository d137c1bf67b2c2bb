//! Properties of the rasterizer against exact geometry: perspective-correct interpolation of a
//! checkerboard on a tilted quad (and the affine artefact), and clipping of random triangles,
//! some behind the eye, against ray casting through every pixel.

use foley::engine::glam::{Mat4, Vec3};
use foley::engine::raster::{
    ClipBatch, DepthFromClip, Derivatives, Interpolated, RasterParams, ViewTriangle, Visibility,
    clip_triangles_in_batch, map_to_viewport, rasterize,
};
use foley::engine::scene::{Camera, Projection};

const SIZE: u32 = 96;

fn camera() -> Camera {
    Camera {
        projection: Projection::Perspective {
            yfov: 1.0,
            znear: 0.1,
            zfar: Some(50.0),
        },
        width: SIZE,
        height: SIZE,
        order: 0,
    }
}

/// Renders view-space triangles with three attributes each through clip, divide and raster;
/// the shader sees the attributes and returns them offset by 10 (so coverage is visible).
fn render(triangles: &[[(Vec3, [f32; 3]); 3]], affine: bool) -> Vec<Vec3> {
    let clip_from_view: Mat4 = camera().clip_from_view();
    let mut batch = ClipBatch::<3>::default();
    for (k, tri) in triangles.iter().enumerate() {
        let base = batch.clip.len() as u32;
        for (p, a) in tri {
            batch.clip.push(clip_from_view * p.extend(1.0));
            batch.attrs.push(*a);
        }
        batch.triangles.push(ViewTriangle {
            door: 0,
            detail: foley_engine::scene::DetailRank::NONE,
            v: [base, base + 1, base + 2],
            a: [base, base + 1, base + 2],
            source: k as u32,
            back: false,
        });
    }
    clip_triangles_in_batch(&mut batch, &mut Vec::new());
    let mut screen = Vec::new();
    map_to_viewport(
        &batch.clip,
        SIZE,
        SIZE,
        DepthFromClip::Perspective,
        &mut screen,
    );
    let params = RasterParams {
        width: SIZE,
        height: SIZE,
        spp: 1,
        seed: 0,
        affine,
        depth_cue: None,
        derivatives: Derivatives::NONE,
        interpolated: Interpolated::ALL,
        visibility: Visibility::ZBuffer,
    };
    let mut color = vec![Vec3::ZERO; (SIZE * SIZE) as usize];
    rasterize(
        &screen,
        &batch.attrs,
        &batch.triangles,
        &params,
        |f| Vec3::from_array(f.attrs) + 10.0,
        &mut color,
    );
    color
}

/// The view-space ray through the centre of pixel (i, j).
fn pixel_ray(i: u32, j: u32) -> Vec3 {
    let t = 0.5f32.tan();
    let x = 2.0 * (i as f32 + 0.5) / SIZE as f32 - 1.0;
    let y = 1.0 - 2.0 * (j as f32 + 0.5) / SIZE as f32;
    Vec3::new(x * t, y * t, -1.0)
}

/// Ray (from the eye) against a triangle: distance along the ray and barycentrics.
fn hit(dir: Vec3, tri: [Vec3; 3]) -> Option<(f32, [f32; 3])> {
    let (e1, e2) = (tri[1] - tri[0], tri[2] - tri[0]);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let s = -tri[0];
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = dir.dot(q) / det;
    let t = e2.dot(q) / det;
    (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some((t, [1.0 - u - v, u, v]))
}

fn checker(u: f32, v: f32) -> f32 {
    (((u * 8.0).floor() + (v * 8.0).floor()) as i32 & 1) as f32
}

#[test]
fn checkerboard_on_a_tilted_quad_is_perspective_correct() {
    // A floor-like quad receding from z = -0.5 to z = -12, uv from 0 to 1.
    let q = [
        Vec3::new(-2.0, -1.0, -0.5),
        Vec3::new(2.0, -1.0, -0.5),
        Vec3::new(2.0, -1.0, -12.0),
        Vec3::new(-2.0, -1.0, -12.0),
    ];
    let uv = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let tris = [
        [(q[0], uv[0]), (q[1], uv[1]), (q[2], uv[2])],
        [(q[0], uv[0]), (q[2], uv[2]), (q[3], uv[3])],
    ];
    let mismatches = |affine: bool| {
        let image = render(&tris, affine);
        let (mut bad, mut total) = (0, 0);
        for j in 0..SIZE {
            for i in 0..SIZE {
                let d = pixel_ray(i, j);
                // The exact uv where the pixel's ray meets the floor y = -1.
                if d.y >= 0.0 {
                    continue;
                }
                let p = d * (-1.0 / d.y);
                let (u, v) = ((p.x + 2.0) / 4.0, (-0.5 - p.z) / 11.5);
                if !(0.0..=1.0).contains(&u) || !(0.0..=1.0).contains(&v) {
                    continue;
                }
                // Skip samples within 2% of a checker boundary.
                let near_edge = |c: f32| {
                    let f = (c * 8.0).fract();
                    !(0.02..=0.98).contains(&f)
                };
                if near_edge(u) || near_edge(v) {
                    continue;
                }
                let c = image[(j * SIZE + i) as usize];
                assert!(c.x >= 10.0, "pixel {i},{j} on the quad is covered");
                total += 1;
                if checker(c.x - 10.0, c.y - 10.0) != checker(u, v) {
                    bad += 1;
                }
            }
        }
        (bad, total)
    };
    let (bad, total) = mismatches(false);
    assert!(total > 2000, "{total} pixels tested");
    assert_eq!(
        bad, 0,
        "perspective-correct: {bad} of {total} pixels show the wrong square"
    );
    let (bad_affine, _) = mismatches(true);
    assert!(
        bad_affine * 10 > total,
        "the affine artefact is visible: {bad_affine} of {total}"
    );
}

/// A small deterministic generator (xorshift), so the property test needs no crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
}

#[test]
fn random_triangles_clip_to_exactly_what_the_eye_sees() {
    // Random triangles, many crossing the eye plane or the view volume's sides: the clipped
    // rasterization covers exactly the pixels whose ray hits the triangle between the near and
    // far planes, and the interpolated attributes (barycentrics) match the ray hit.
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let (near, far) = (0.1f32, 50.0f32);
    let mut checked = 0;
    for _ in 0..150 {
        let tri = [0; 3].map(|_| {
            Vec3::new(
                rng.range(-4.0, 4.0),
                rng.range(-4.0, 4.0),
                rng.range(-6.0, 2.0),
            )
        });
        let image = render(
            &[[
                (tri[0], [1.0, 0.0, 0.0]),
                (tri[1], [0.0, 1.0, 0.0]),
                (tri[2], [0.0, 0.0, 1.0]),
            ]],
            false,
        );
        for j in 0..SIZE {
            for i in 0..SIZE {
                let d = pixel_ray(i, j);
                let c = image[(j * SIZE + i) as usize];
                let expected = hit(d, tri).filter(|(t, _)| {
                    let z = t * d.z;
                    -z >= near && -z <= far
                });
                match expected {
                    Some((t, l)) => {
                        // Pixels within a hair of an edge or the near plane may go either way.
                        let margin = l.iter().cloned().fold(f32::INFINITY, f32::min);
                        if margin < 2e-3 || (-t * d.z - near).abs() < 1e-3 {
                            continue;
                        }
                        assert!(c.x >= 10.0, "pixel {i},{j} inside {tri:?} not covered");
                        let got = [c.x - 10.0, c.y - 10.0, c.z - 10.0];
                        for k in 0..3 {
                            assert!(
                                (got[k] - l[k]).abs() < 2e-3,
                                "pixel {i},{j}: attrs {got:?} vs {l:?} for {tri:?}"
                            );
                        }
                        checked += 1;
                    }
                    None => {
                        // Covered although the ray misses: allowed only on an edge.
                        if c.x >= 10.0 {
                            assert!(
                                edge_distance(d, tri) < 3e-3,
                                "pixel {i},{j} covered outside {tri:?}"
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 10_000, "{checked} covered pixels checked");
}

/// How far outside the triangle (in barycentric terms) the ray passes.
fn edge_distance(dir: Vec3, tri: [Vec3; 3]) -> f32 {
    let (e1, e2) = (tri[1] - tri[0], tri[2] - tri[0]);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return 0.0;
    }
    let s = -tri[0];
    let u = s.dot(p) / det;
    let v = dir.dot(s.cross(e1)) / det;
    let w = 1.0 - u - v;
    -(u.min(v).min(w))
}

#[test]
fn a_fine_grid_cut_by_the_near_plane_and_the_sides_has_no_cracks() {
    // A jittered 60x60 grid floor passing under and behind the eye and out of the image sides:
    // every shared edge the clipper cuts must give both neighbours the same new vertex, so
    // each covered pixel is covered exactly once and none inside the floor is left out.
    use bevy_ecs::prelude::*;
    use foley::engine::io::LoadedScene;
    use foley::engine::io::primitives::grid_plane;
    use foley::engine::scene::{Ambient, Material, Mesh, Transform};
    use foley::pipelines::PipelineName;
    let mut mesh = grid_plane(30.0, 30.0, 60, 60);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for p in &mut mesh.positions {
        if p.x.abs() < 14.9 && p.z.abs() < 14.9 {
            // At most 0.14 m on a 0.5 m grid: no triangle folds over.
            p.x += rng.range(-0.1, 0.1);
            p.z += rng.range(-0.1, 0.1);
        }
    }
    let mesh = Mesh::new(mesh);
    for pose in 0..8 {
        let a = pose as f32 * 0.7;
        let eye = Vec3::new(0.3 * a.cos(), 0.5 + 0.1 * pose as f32, 2.0 * a.sin());
        let mut world = World::new();
        world.spawn((
            Transform::IDENTITY,
            mesh.clone(),
            Material {
                ka: 1.0,
                ..Material::lambertian(Vec3::ONE)
            },
        ));
        world.insert_resource(Ambient(Vec3::ONE));
        world.spawn((
            Transform::looking_at(eye, Vec3::new(a.sin(), 0.0, -3.0), Vec3::Y),
            Camera {
                projection: Projection::Perspective {
                    yfov: 1.2,
                    znear: 0.05,
                    zfar: None,
                },
                width: 640,
                height: 360,
                order: 0,
            },
        ));
        let opts = foley::RenderOptions::new("grid", PipelineName::ZBufferGouraud);
        let out = foley::render_world(world, &LoadedScene::default(), &opts).unwrap();
        let fb = out.framebuffer();
        let covered = fb.color.iter().filter(|c| c.x > 0.0).count() as u64;
        let counts = &out.report.counts;
        assert!(
            counts["triangles_clipped"] > 50,
            "pose {pose}: the near plane and the sides cut triangles"
        );
        assert_eq!(
            counts["samples_covered"], covered,
            "pose {pose}: no pixel covered twice"
        );
        // No holes: every pixel below the first fully covered row is covered.
        let first = (0..fb.height)
            .find(|&y| (0..fb.width).all(|x| fb.pixel(x, y).x > 0.0))
            .unwrap();
        for y in first..fb.height {
            for x in 0..fb.width {
                assert!(
                    fb.pixel(x, y).x > 0.0,
                    "pose {pose}: crack at pixel {x},{y}"
                );
            }
        }
    }
}
