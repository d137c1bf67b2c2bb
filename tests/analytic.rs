//! Closed-form checks of the z-buffer pipelines: a Lambertian plane under a point light, the
//! chapter's sphere figure against the true spheres (error against tessellation for flat,
//! Gouraud and Phong), Gouraud = Phong on a flat uniformly lit quad.

use bevy_ecs::prelude::*;
use foley::engine::glam::Vec3;
use foley::engine::io::LoadedScene;
use foley::engine::io::builtin::{
    PHONG_SPHERES_KA, PHONG_SPHERES_KD, PHONG_SPHERES_LIGHT_DIR, PHONG_SPHERES_OD,
    phong_spheres_layout, spawn_phong_spheres,
};
use foley::engine::io::primitives::grid_plane;
use foley::engine::scene::{
    Ambient, Attenuation, Camera, DepthCue, DirectionalLight, GlobalTransform, Material, Mesh,
    PointLight, Projection, Transform,
};
use foley::pipelines::PipelineName;
use foley::{RenderOptions, render_world};

const LOCAL: [PipelineName; 3] = [
    PipelineName::ZBufferFlat,
    PipelineName::ZBufferGouraud,
    PipelineName::ZBufferPhong,
];

/// An orthographic camera at `eye` looking at `target`; returns its entity.
fn ortho_camera(
    world: &mut World,
    eye: Vec3,
    target: Vec3,
    up: Vec3,
    ymag: f32,
    size: u32,
) -> Entity {
    world
        .spawn((
            Transform::looking_at(eye, target, up),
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
        ))
        .id()
}

/// World point seen at the centre of pixel (i, j) by an orthographic camera, on the plane y = 0.
fn ortho_pixel_on_floor(camera: &GlobalTransform, ymag: f32, size: u32, i: u32, j: u32) -> Vec3 {
    let x = 2.0 * (i as f32 + 0.5) / size as f32 - 1.0;
    let y = 1.0 - 2.0 * (j as f32 + 0.5) / size as f32;
    let right = camera.0.transform_vector3(Vec3::X);
    let up = camera.0.transform_vector3(Vec3::Y);
    let p = camera.translation() + x * ymag * right + y * ymag * up;
    Vec3::new(p.x, 0.0, p.z)
}

fn render(world: World, pipeline: PipelineName) -> foley::RenderOutput {
    render_world(
        world,
        &LoadedScene::default(),
        &RenderOptions::new("test", pipeline),
    )
    .expect("renders")
}

#[test]
fn lambertian_plane_under_a_point_light() {
    // I = k_d O_d I_p cos(theta) / d^2 per pixel, for both forms of f_att.
    let rho = 0.8f32;
    let light = Vec3::new(0.3, 0.7, -0.2);
    let ip = 2.0f32;
    let chapter = Attenuation::Chapter {
        c1: 0.2,
        c2: 0.5,
        c3: 0.1,
    };
    for attenuation in [Attenuation::InverseSquare, chapter] {
        for (pipeline, cells, tolerance) in [
            (PipelineName::ZBufferPhong, 1, 2e-4),
            (PipelineName::ZBufferGouraud, 64, 0.02),
            (PipelineName::ZBufferFlat, 64, 1e-5),
        ] {
            let mut world = World::new();
            world.spawn((
                Transform::IDENTITY,
                Mesh::new(grid_plane(4.0, 4.0, cells, cells)),
                Material::lambertian(Vec3::splat(rho)),
            ));
            world.spawn((
                Transform::from_translation(light),
                PointLight {
                    intensity: Vec3::splat(ip),
                    attenuation,
                    shadows: false,
                },
            ));
            let cam = ortho_camera(
                &mut world,
                Vec3::new(0.0, 5.0, 0.0),
                Vec3::ZERO,
                Vec3::NEG_Z,
                1.5,
                48,
            );
            let out = render(world, pipeline);
            let global = *out.world.get::<GlobalTransform>(cam).unwrap();
            let fb = out.framebuffer();
            let mut worst = 0.0f32;
            for j in 0..48 {
                for i in 0..48 {
                    let mut p = ortho_pixel_on_floor(&global, 1.5, 48, i, j);
                    if pipeline == PipelineName::ZBufferFlat {
                        // Flat shading lights the polygon (the whole plane) once, at its
                        // centroid: the same value everywhere.
                        p = Vec3::ZERO;
                    }
                    let d = (light - p).length();
                    let cos = (light.y - p.y) / d;
                    let expected = rho / std::f32::consts::PI * ip * cos * attenuation.factor(d);
                    let got = fb.pixel(i, j);
                    assert!(got.is_finite(), "{pipeline} pixel {i},{j} is {got}");
                    worst = worst.max((got.x - expected).abs() / expected);
                    assert!((got.x - got.y).abs() < 1e-6 && (got.y - got.z).abs() < 1e-6);
                }
            }
            assert!(
                worst < tolerance,
                "{pipeline} {attenuation:?}: worst relative error {worst}"
            );
        }
    }
}

#[test]
fn gouraud_equals_phong_on_a_flat_uniformly_lit_quad() {
    let build = || {
        let mut world = World::new();
        world.spawn((
            Transform {
                rotation: foley::engine::glam::Quat::from_rotation_x(0.4),
                ..Transform::IDENTITY
            },
            Mesh::new(grid_plane(2.0, 2.0, 3, 3)),
            Material::lambertian(Vec3::new(0.7, 0.5, 0.3)),
        ));
        world.spawn((
            Transform::looking_at(Vec3::new(1.0, 3.0, 1.0), Vec3::ZERO, Vec3::Y),
            DirectionalLight {
                irradiance: Vec3::splat(3.0),
                shadows: false,
            },
        ));
        world.insert_resource(Ambient(Vec3::splat(0.1)));
        world.spawn((
            Transform::looking_at(Vec3::new(0.0, 2.0, 3.0), Vec3::ZERO, Vec3::Y),
            Camera {
                projection: Projection::Perspective {
                    yfov: 0.8,
                    znear: 0.01,
                    zfar: None,
                },
                width: 64,
                height: 64,
                order: 0,
            },
        ));
        world
    };
    let images: Vec<Vec<Vec3>> = LOCAL
        .iter()
        .map(|p| render(build(), *p).framebuffer().color.clone())
        .collect();
    let lit = images[2].iter().filter(|c| c.x > 0.0).count();
    assert!(lit > 1000, "the quad is in view ({lit} pixels)");
    for (k, image) in images.iter().enumerate() {
        for (a, b) in image.iter().zip(&images[2]) {
            assert!(
                (*a - *b).abs().max_element() < 1e-5,
                "{} differs from Phong: {a} vs {b}",
                LOCAL[k]
            );
        }
    }
}

/// The chapter's illumination equation on the true sphere seen at pixel (i, j), with the
/// sphere's N.V (to exclude silhouettes); `None` where the ray misses every sphere.
fn analytic_sphere_pixel(
    i: u32,
    j: u32,
    w: u32,
    h: u32,
    xmag: f32,
    ymag: f32,
) -> Option<(Vec3, f32, f32)> {
    let x = (2.0 * (i as f32 + 0.5) / w as f32 - 1.0) * xmag;
    let y = (1.0 - 2.0 * (j as f32 + 0.5) / h as f32) * ymag;
    let v = Vec3::Z;
    let l = -PHONG_SPHERES_LIGHT_DIR;
    for s in phong_spheres_layout() {
        let (dx, dy) = (x - s.center.x, y - s.center.y);
        let r2 = s.radius * s.radius - dx * dx - dy * dy;
        if r2 < 0.0 {
            continue;
        }
        let n = Vec3::new(dx, dy, r2.sqrt()) / s.radius;
        let od = PHONG_SPHERES_OD;
        let n_dot_l = n.dot(l).max(0.0);
        let r = 2.0 * n * n.dot(l) - l;
        let spec = if n_dot_l > 0.0 {
            r.dot(v).max(0.0).powf(s.n)
        } else {
            0.0
        };
        let intensity =
            PHONG_SPHERES_KA * od + PHONG_SPHERES_KD * od * n_dot_l + Vec3::splat(s.ks * spec);
        return Some((intensity, n.dot(v), s.ks * spec));
    }
    None
}

#[test]
fn phong_spheres_error_falls_with_tessellation_phong_below_gouraud_below_flat() {
    let (w, h) = (320u32, 192u32);
    // The orthographic camera frames 5 x 3 cells of 2.5 m.
    let (xmag, ymag) = (6.25f32, 3.75f32);
    let mut table = Vec::new();
    for (stacks, slices) in [(6, 8), (12, 16), (24, 32), (48, 64)] {
        let mut row = Vec::new();
        for pipeline in LOCAL {
            let mut world = World::new();
            spawn_phong_spheres(&mut world, stacks, slices);
            let opts = RenderOptions {
                width: Some(w),
                height: Some(h),
                ..RenderOptions::new("phong-spheres", pipeline)
            };
            let out = render_world(world, &LoadedScene::default(), &opts).unwrap();
            let fb = out.framebuffer();
            let (mut sum, mut count, mut hsum, mut hcount) = (0.0f64, 0u32, 0.0f64, 0u32);
            for j in 0..h {
                for i in 0..w {
                    let Some((expected, n_dot_v, spec)) =
                        analytic_sphere_pixel(i, j, w, h, xmag, ymag)
                    else {
                        continue;
                    };
                    // Away from silhouettes, where the polygon outline differs from the circle.
                    if n_dot_v < 0.35 {
                        continue;
                    }
                    let e = (fb.pixel(i, j) - expected).length_squared() as f64;
                    sum += e;
                    count += 1;
                    if spec > 0.02 {
                        hsum += e;
                        hcount += 1;
                    }
                }
            }
            row.push((
                (sum / count as f64).sqrt(),
                (hsum / hcount.max(1) as f64).sqrt(),
            ));
        }
        table.push(((stacks, slices), row));
    }
    eprintln!(
        "phong-spheres RMSE against the true spheres (all interior pixels / highlight pixels):"
    );
    eprintln!("tessellation   flat              gouraud           phong");
    for ((st, sl), row) in &table {
        eprintln!(
            "{st:>3}x{sl:<4}     {:.4} / {:.4}   {:.4} / {:.4}   {:.4} / {:.4}",
            row[0].0, row[0].1, row[1].0, row[1].1, row[2].0, row[2].1
        );
    }
    for (k, pipeline) in LOCAL.iter().enumerate() {
        for pair in table.windows(2) {
            assert!(
                pair[1].1[k].0 < pair[0].1[k].0,
                "{pipeline}: error must fall with tessellation"
            );
        }
    }
    for (tess, row) in &table {
        let (flat, gouraud, phong) = (row[0].1, row[1].1, row[2].1);
        assert!(
            phong < gouraud && gouraud < flat,
            "{tess:?}: highlight error phong {phong} < gouraud {gouraud} < flat {flat}"
        );
    }
    let finest = &table.last().unwrap().1;
    assert!(
        finest[2].0 < 0.01,
        "Phong at 48x64 is within 1% of the true sphere: {}",
        finest[2].0
    );
}

#[test]
fn ortho_pixel_helper_maps_back_onto_the_floor() {
    // Sanity of the closed-form helper the plane test relies on.
    let mut world = World::new();
    let cam = ortho_camera(
        &mut world,
        Vec3::new(0.0, 5.0, 0.0),
        Vec3::ZERO,
        Vec3::NEG_Z,
        1.0,
        2,
    );
    let mut schedule = Schedule::default();
    schedule.add_systems(foley::engine::scene::propagate_transforms);
    schedule.run(&mut world);
    let g = *world.get::<GlobalTransform>(cam).unwrap();
    let p = ortho_pixel_on_floor(&g, 1.0, 2, 1, 1);
    assert!((p - Vec3::new(0.5, 0.0, 0.5)).length() < 1e-6, "{p}");
}

#[test]
fn depth_cue_blends_by_distance_along_the_view_axis() {
    // Ambient only (I = I_a k_a O_d = 0.5 everywhere) on a receding floor: every pixel is
    // s_o I + (1 - s_o) I_dc with s_o from the hit's distance along the view axis (not the
    // Euclidean distance), for perspective and orthographic cameras.
    let cue = DepthCue {
        zf: 2.0,
        zb: 8.0,
        sf: 1.0,
        sb: 0.2,
        color: Vec3::new(0.0, 0.0, 1.0),
    };
    let size = 48u32;
    for orthographic in [false, true] {
        for pipeline in LOCAL {
            let mut world = World::new();
            world.spawn((
                Transform::IDENTITY,
                Mesh::new(grid_plane(40.0, 40.0, 4, 4)),
                Material {
                    ka: 1.0,
                    ..Material::lambertian(Vec3::ONE)
                },
            ));
            world.insert_resource(Ambient(Vec3::splat(0.5)));
            world.insert_resource(cue);
            let eye = Vec3::new(0.0, 1.5, 0.0);
            let target = Vec3::new(0.0, 0.0, -4.0);
            let projection = if orthographic {
                Projection::Orthographic {
                    xmag: 2.0,
                    ymag: 2.0,
                    znear: 0.01,
                    zfar: 100.0,
                }
            } else {
                Projection::Perspective {
                    yfov: 1.0,
                    znear: 0.01,
                    zfar: None,
                }
            };
            let cam = world
                .spawn((
                    Transform::looking_at(eye, target, Vec3::Y),
                    Camera {
                        projection,
                        width: size,
                        height: size,
                        order: 0,
                    },
                ))
                .id();
            let out = render(world, pipeline);
            assert!(
                out.report
                    .systems
                    .iter()
                    .any(|s| s.ends_with("_depth_cued")),
                "{pipeline}: the depth-cued rasterizer runs"
            );
            let g = *out.world.get::<GlobalTransform>(cam).unwrap();
            let (right, up, forward) = (
                g.0.transform_vector3(Vec3::X),
                g.0.transform_vector3(Vec3::Y),
                g.0.transform_vector3(Vec3::NEG_Z),
            );
            let fb = out.framebuffer();
            let mut checked = 0;
            for j in 0..size {
                for i in 0..size {
                    let x = 2.0 * (i as f32 + 0.5) / size as f32 - 1.0;
                    let y = 1.0 - 2.0 * (j as f32 + 0.5) / size as f32;
                    let (origin, dir) = if orthographic {
                        (eye + 2.0 * x * right + 2.0 * y * up, forward)
                    } else {
                        let t = 0.5f32.tan();
                        (eye, (forward + x * t * right + y * t * up).normalize())
                    };
                    if dir.y >= -1e-3 {
                        continue;
                    }
                    let hit = origin + dir * (-origin.y / dir.y);
                    if hit.x.abs() > 19.0 || hit.z.abs() > 19.0 {
                        continue;
                    }
                    let d = (hit - eye).dot(forward);
                    if d < 0.02 {
                        // In front of the near plane: clipped away.
                        continue;
                    }
                    let s = if d <= cue.zf {
                        cue.sf
                    } else if d >= cue.zb {
                        cue.sb
                    } else {
                        cue.sb + (d - cue.zb) * (cue.sf - cue.sb) / (cue.zf - cue.zb)
                    };
                    let expected = s * Vec3::splat(0.5) + (1.0 - s) * cue.color;
                    let got = fb.pixel(i, j);
                    assert!(
                        (got - expected).abs().max_element() < 2e-3,
                        "{pipeline} ortho={orthographic} pixel {i},{j}: {got} vs {expected} (d = {d})"
                    );
                    checked += 1;
                }
            }
            assert!(checked > 500, "{checked} pixels checked");
        }
    }
}
