//! The list-priority pipeline `bsp-phong` (issue 5): the tree is valid after every build,
//! painter's visibility equals z-buffer visibility (per-pixel visible-object ids and lit images
//! agree away from edges), determinism across thread counts, and change detection (a camera
//! move re-runs only the second pass, a mesh move rebuilds the tree).

mod common;

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::batch::WorldBatch;
use foley::engine::glam::{Vec2, Vec3};
use foley::engine::io::load_scene;
use foley::engine::report::RenderCounts;
use foley::engine::scene::{
    Ambient, Attenuation, Camera, DirectionalLight, Framebuffer, Material, Mesh, MeshData,
    PointLight, Transform, TransparencyMode, View,
};
use foley::pipelines::PipelineName;
use foley::pipelines::bsp::BspTree;
use foley::pipelines::bsp::scenes::stream;

const BSP: PipelineName = PipelineName::BspPhong;
const ZBUF: PipelineName = PipelineName::ZBufferPhong;

fn triangle_mesh(t: [Vec3; 3]) -> MeshData {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or(Vec3::Z);
    MeshData {
        positions: t.to_vec(),
        normals: vec![n; 3],
        uvs: vec![Vec2::ZERO, Vec2::X, Vec2::Y],
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: vec![0, 1, 2],
    }
}

/// A random soup, one entity per triangle: `n` intersecting triangles in [-1, 1]^3, plus a
/// row of coplanar, non-overlapping triangles in the plane z = 0.1 and a quad in x = 0.
fn soup(n: usize, seed: u64) -> Vec<[Vec3; 3]> {
    let mut r = stream(seed);
    let mut tris = Vec::new();
    for _ in 0..n {
        let mut v = || Vec3::new(r(), r(), r()) * 2.0 - Vec3::ONE;
        let c = v();
        tris.push([c + 0.6 * v(), c + 0.6 * v(), c + 0.6 * v()]);
    }
    for k in 0..6 {
        let x = -1.2 + 0.4 * k as f32;
        tris.push([
            Vec3::new(x, -1.0, 0.1),
            Vec3::new(x + 0.35, -1.0, 0.1),
            Vec3::new(x + 0.1, 1.0, 0.1),
        ]);
    }
    tris.push([
        Vec3::new(0.0, -0.8, -0.8),
        Vec3::new(0.0, -0.8, 0.8),
        Vec3::new(0.0, 0.8, 0.0),
    ]);
    tris
}

/// The colour that encodes object `id` under ambient-only shading (I = I_a k_a O_d, I_a = 1).
fn id_colour(id: usize) -> Vec3 {
    let k = id + 1;
    Vec3::new(
        (k % 16) as f32 / 16.0,
        (k / 16 % 16) as f32 / 16.0,
        (k / 256 % 16) as f32 / 16.0,
    )
}

fn decode_id(c: Vec3) -> i64 {
    let q = (c * 16.0).round();
    q.x as i64 + 16 * q.y as i64 + 256 * q.z as i64 - 1
}

/// Every material replaced by its object's id colour, ambient only (no diffuse, specular or
/// emission), so the image is the visible-object id per pixel.
fn make_id_world(world: &mut World) {
    let mut entities: Vec<Entity> = world
        .query_filtered::<Entity, With<Mesh>>()
        .iter(world)
        .collect();
    entities.sort();
    for (i, e) in entities.into_iter().enumerate() {
        let mut m = world.get_mut::<Material>(e).expect("a material");
        *m = Material {
            od: id_colour(i),
            ka: 1.0,
            kd: 0.0,
            ks: 0.0,
            emission: Vec3::ZERO,
            double_sided: true,
            ..Material::default()
        };
    }
    world.insert_resource(Ambient(Vec3::ONE));
}

/// A soup world (lit: a point and a directional light) with a perspective camera at `eye`.
fn soup_world(tris: &[[Vec3; 3]], offset: Vec3, eye: Vec3, size: u32) -> World {
    let mut world = world_with_ambient(Vec3::splat(0.05));
    for (i, t) in tris.iter().enumerate() {
        let hue = id_colour(i * 37 % 4096) * 0.8 + Vec3::splat(0.1);
        spawn_mesh(
            &mut world,
            triangle_mesh(*t),
            Transform::from_translation(offset),
            Material {
                od: hue,
                ks: 0.2,
                n: 10.0,
                double_sided: i % 3 != 0,
                ..Material::default()
            },
        );
    }
    world.spawn((
        Transform::from_translation(offset + Vec3::new(1.5, 2.0, 3.0)),
        PointLight {
            intensity: Vec3::splat(8.0),
            attenuation: Attenuation::InverseSquare,
            shadows: false,
        },
    ));
    world.spawn((
        Transform::looking_at(offset + Vec3::new(-1.0, 1.0, 1.0), offset, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::splat(1.0),
            shadows: false,
        },
    ));
    perspective_camera(
        &mut world,
        offset + eye,
        offset,
        Vec3::Y,
        0.9,
        0.05,
        size,
        size,
    );
    world
}

/// Pixels whose 3x3 neighbourhood in the id image `ids` is not constant.
fn edges(ids: &[i64], w: usize, h: usize) -> Vec<bool> {
    let mut e = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let c = ids[y * w + x];
            'n: for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx >= 0
                        && ny >= 0
                        && (nx as usize) < w
                        && (ny as usize) < h
                        && ids[ny as usize * w + nx as usize] != c
                    {
                        e[y * w + x] = true;
                        break 'n;
                    }
                }
            }
        }
    }
    e
}

/// Agreement of two images: (pixels differing by more than `tol` relative, of them on edges,
/// all pixels, edge pixels).
fn compare(a: &Framebuffer, b: &Framebuffer, edge: &[bool], tol: f32) -> (usize, usize, usize) {
    let mut off_edge = 0;
    let mut on_edge = 0;
    for (i, (x, y)) in a.color.iter().zip(&b.color).enumerate() {
        if rel_diff(*x, *y, 1e-2) > tol {
            if edge[i] {
                on_edge += 1;
            } else {
                off_edge += 1;
            }
        }
    }
    (off_edge, on_edge, edge.iter().filter(|e| **e).count())
}

fn ids_of(fb: &Framebuffer) -> Vec<i64> {
    fb.color.iter().map(|c| decode_id(*c)).collect()
}

/// Renders `make()` with both pipelines as id images and lit images; asserts the tree is
/// valid and that they agree away from edges; returns (differing id pixels, differing lit
/// pixels, edge pixels, pixels).
fn painter_equals_zbuffer(what: &str, make: &dyn Fn() -> World, lit_tol: f32) -> [usize; 4] {
    let render_pair = |id: bool| {
        let mut out = Vec::new();
        for p in [BSP, ZBUF] {
            let mut w = make();
            if id {
                make_id_world(&mut w);
            }
            // Visibility, not S_i: split polygons shade a rounding apart, which can fall on
            // either side of a shadow map's filtered edge.
            for mut area in w
                .query::<&mut foley::engine::scene::AreaLight>()
                .iter_mut(&mut w)
            {
                area.shadows = false;
            }
            let o = render(w, p);
            if p == BSP {
                let tree = o.world.resource::<BspTree>();
                assert_eq!(
                    tree.validate(o.world.resource::<WorldBatch>()),
                    Ok(()),
                    "{what}"
                );
                assert!(o.report.systems.iter().any(|s| s == "build_bsp_tree"));
            }
            out.push(image(&o));
        }
        out
    };
    let ids = render_pair(true);
    let (w, h) = (ids[1].width as usize, ids[1].height as usize);
    let (bsp_ids, zb_ids) = (ids_of(&ids[0]), ids_of(&ids[1]));
    let edge = edges(&zb_ids, w, h);
    let mut id_diff = 0;
    for i in 0..w * h {
        if bsp_ids[i] != zb_ids[i] {
            id_diff += 1;
            assert!(
                edge[i],
                "{what}: pixel ({}, {}) sees object {} with bsp-phong, {} with zbuffer-phong, away from any edge",
                i % w,
                i / w,
                bsp_ids[i],
                zb_ids[i]
            );
        }
    }
    let lit = render_pair(false);
    let (off, on, n_edge) = compare(&lit[0], &lit[1], &edge, lit_tol);
    assert_eq!(
        off, 0,
        "{what}: {off} lit pixels differ away from edges ({on} on edges)"
    );
    assert!(
        zb_ids.iter().filter(|&&i| i >= 0).count() > w * h / 10,
        "{what}: the scene hardly covers the image"
    );
    println!(
        "{what}: id pixels differing {id_diff} ({:.3}%), lit pixels differing {on} ({:.3}%), all on the {n_edge} edge pixels of {}",
        100.0 * id_diff as f64 / (w * h) as f64,
        100.0 * on as f64 / (w * h) as f64,
        w * h
    );
    [id_diff, on, n_edge, w * h]
}

fn cornell(size: u32) -> World {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in scene");
    for mut camera in world.query::<&mut Camera>().iter_mut(&mut world) {
        camera.width = size;
        camera.height = size;
    }
    world
}

#[test]
fn painter_visibility_equals_zbuffer_on_the_cornell_box() {
    let [id_diff, lit_diff, _, n] = painter_equals_zbuffer("cornell-box", &|| cornell(128), 1e-4);
    assert!(id_diff * 100 < n && lit_diff * 100 < n);
}

#[test]
fn painter_visibility_equals_zbuffer_on_random_soups() {
    for seed in 0..4 {
        let tris = soup(80, seed);
        let [id_diff, _, n_edge, n] = painter_equals_zbuffer(
            &format!("soup {seed}"),
            &|| soup_world(&tris, Vec3::ZERO, Vec3::new(0.4, 0.3, 3.5), 128),
            1e-4,
        );
        assert!(id_diff <= n_edge && n_edge < n);
    }
}

#[test]
fn eye_on_a_splitting_plane() {
    // The soup's quad lies in x = 0, a node's plane; the eye is in it too.
    let tris = soup(40, 9);
    painter_equals_zbuffer(
        "eye in x = 0",
        &|| soup_world(&tris, Vec3::ZERO, Vec3::new(0.0, 0.0, 3.5), 96),
        1e-4,
    );
}

#[test]
fn a_scene_far_from_the_origin() {
    let tris = soup(40, 4);
    painter_equals_zbuffer(
        "soup at 10^6 m",
        &|| {
            soup_world(
                &tris,
                Vec3::new(1.0e6, -1.0e6, 1.0e6),
                Vec3::new(0.4, 0.3, 3.5),
                96,
            )
        },
        1e-3,
    );
}

#[test]
fn thread_counts_give_identical_images() {
    for scene in ["cornell-box", "phong-spheres"] {
        let colour = |threads: usize| {
            let opts = RenderOptions {
                width: Some(64),
                spp: 3,
                seed: 4,
                threads: Some(threads),
                ..RenderOptions::new(scene, BSP)
            };
            foley::render(&opts).expect("renders").framebuffer().clone()
        };
        let one = colour(1);
        assert!(one.color.iter().any(|c| *c != Vec3::ZERO), "{scene}: black");
        for threads in [2, 5] {
            assert_eq!(one, colour(threads), "{scene}: {threads} threads");
        }
    }
    let tris = soup(60, 1);
    let colour = |threads: usize| {
        let opts = RenderOptions {
            threads: Some(threads),
            ..RenderOptions::new("soup", BSP)
        };
        image(&render_with(
            soup_world(&tris, Vec3::ZERO, Vec3::new(0.4, 0.3, 3.5), 64),
            &opts,
        ))
    };
    assert_eq!(colour(1), colour(4), "soup");
}

#[test]
fn a_camera_move_keeps_the_tree_and_a_mesh_move_rebuilds_it() {
    for scene in ["cornell-box", "phong-spheres"] {
        let (mut world, mut recipe) = scheduled_builtin(scene, BSP, 48);
        let mut run = |world: &mut World| {
            recipe.run(world);
            let tree = world.resource::<BspTree>();
            assert_eq!(tree.validate(world.resource::<WorldBatch>()), Ok(()));
            let camera = world.resource::<View>().camera.expect("a camera");
            let fb = world
                .get::<Framebuffer>(camera)
                .expect("a framebuffer")
                .clone();
            (fb, world.resource::<RenderCounts>().get("bsp_rebuilt"))
        };
        let first_of = |world: &mut World, mesh: bool| {
            if mesh {
                world
                    .query_filtered::<Entity, With<Mesh>>()
                    .iter(world)
                    .min()
            } else {
                world
                    .query_filtered::<Entity, With<Camera>>()
                    .iter(world)
                    .min()
            }
            .expect("an entity")
        };
        let (first, rebuilt) = run(&mut world);
        assert_eq!(rebuilt, 1, "{scene}: the first run builds the tree");
        let (second, rebuilt) = run(&mut world);
        assert_eq!(rebuilt, 0, "{scene}: rebuilt with nothing moved");
        assert_eq!(first, second, "{scene}");
        // The camera moves: second pass only, a new image.
        let camera = first_of(&mut world, false);
        world.get_mut::<Transform>(camera).expect("t").translation += Vec3::new(0.05, 0.0, 0.0);
        let (moved, rebuilt) = run(&mut world);
        assert_eq!(rebuilt, 0, "{scene}: a camera move rebuilt the tree");
        assert_ne!(
            moved.color, second.color,
            "{scene}: the camera move changed nothing"
        );
        // A mesh moves: the tree is rebuilt.
        let mesh = first_of(&mut world, true);
        world.get_mut::<Transform>(mesh).expect("t").translation += Vec3::new(0.0, 0.05, 0.0);
        let (_, rebuilt) = run(&mut world);
        assert_eq!(rebuilt, 1, "{scene}: a mesh move kept a stale tree");
        let (_, rebuilt) = run(&mut world);
        assert_eq!(rebuilt, 0, "{scene}: rebuilt again after the move");
    }
}

#[test]
fn the_report_carries_the_tree_and_the_left_out_z_buffer() {
    let out = foley::render(&RenderOptions {
        width: Some(32),
        ..RenderOptions::new("cornell-box", BSP)
    })
    .expect("renders");
    for key in [
        "bsp_nodes",
        "bsp_depth",
        "bsp_splits",
        "bsp_polygons",
        "bsp_build_microseconds",
        "bsp_rebuilt",
    ] {
        assert!(out.report.counts.contains_key(key), "no count {key}");
    }
    assert!(out.report.counts["bsp_nodes"] > 0);
    for system in [
        "rasterize_phong",
        "clip_triangles",
        "reject_outside_view_volume",
    ] {
        assert!(
            out.report.left_out.iter().any(|l| l.system == system),
            "{system} not reported left out"
        );
    }
    assert!(
        out.report
            .systems
            .iter()
            .any(|s| s == "rasterize_phong_list_priority")
    );
}

// ---------------------------------------------------------------------------------------------
// Transparency in painter order

/// An ambient-only material (I = I_a k_a O_d with I_a = 1: the surface's intensity is `od`).
fn flat_colour(od: Vec3, kt: f32, ot: Vec3, transparency: TransparencyMode) -> Material {
    Material {
        od,
        ka: 1.0,
        kd: 0.0,
        ks: 0.0,
        kt,
        ot,
        transparency,
        double_sided: true,
        ..Material::default()
    }
}

/// An axis-aligned quad in the plane z, `[x0, x1] x [y0, y1]`, facing +z.
fn quad_at(x0: f32, y0: f32, x1: f32, y1: f32, z: f32) -> MeshData {
    MeshData {
        positions: vec![
            Vec3::new(x0, y0, z),
            Vec3::new(x1, y0, z),
            Vec3::new(x1, y1, z),
            Vec3::new(x0, y1, z),
        ],
        normals: vec![Vec3::Z; 4],
        uvs: Vec::new(),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: vec![0, 1, 2, 0, 2, 3],
    }
}

struct Layer {
    half: f32,
    z: f32,
    od: Vec3,
    kt: f32,
    ot: Vec3,
    mode: TransparencyMode,
}

const CHECKER: [Vec3; 2] = [Vec3::new(0.9, 0.8, 0.1), Vec3::new(0.1, 0.2, 0.7)];

fn checker_at(x: f32, y: f32) -> Vec3 {
    let (i, j) = (
        ((x + 1.0) * 2.0).floor() as i32,
        ((y + 1.0) * 2.0).floor() as i32,
    );
    CHECKER[((i + j) & 1) as usize]
}

/// The checkerboard in z = 0 over [-1, 1]^2 and `layers` listed in `order`, seen from +z.
fn transparent_stack(layers: &[Layer], order: &[usize], size: u32) -> World {
    let mut world = world_with_ambient(Vec3::ONE);
    for i in 0..4 {
        for j in 0..4 {
            let (x, y) = (-1.0 + 0.5 * i as f32, -1.0 + 0.5 * j as f32);
            spawn_mesh(
                &mut world,
                quad_at(x, y, x + 0.5, y + 0.5, 0.0),
                Transform::default(),
                flat_colour(
                    CHECKER[(i + j) & 1],
                    0.0,
                    Vec3::ONE,
                    TransparencyMode::Filtered,
                ),
            );
        }
    }
    for &k in order {
        let l = &layers[k];
        spawn_mesh(
            &mut world,
            quad_at(-l.half, -l.half, l.half, l.half, l.z),
            Transform::default(),
            flat_colour(l.od, l.kt, l.ot, l.mode),
        );
    }
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 0.0, 5.0),
        Vec3::ZERO,
        Vec3::Y,
        1.0,
        size,
        size,
    );
    world
}

#[test]
fn transparent_quads_over_a_checkerboard_match_the_closed_forms_in_any_order() {
    let ot = [
        Vec3::new(1.0, 0.3, 0.3),
        Vec3::new(0.3, 1.0, 0.3),
        Vec3::new(0.5, 0.5, 1.0),
    ];
    let od = [
        Vec3::new(0.3, 0.0, 0.0),
        Vec3::new(0.0, 0.25, 0.05),
        Vec3::new(0.1, 0.1, 0.2),
    ];
    let modes = [
        [TransparencyMode::Interpolated; 3],
        [TransparencyMode::Filtered; 3],
        [
            TransparencyMode::Filtered,
            TransparencyMode::Interpolated,
            TransparencyMode::Filtered,
        ],
    ];
    let size = 32;
    for mode in modes {
        let layers: Vec<Layer> = (0..3)
            .map(|k| Layer {
                half: 0.8 - 0.15 * k as f32,
                z: 0.2 * (k + 1) as f32,
                od: od[k],
                kt: [0.6, 0.4, 0.7][k],
                ot: ot[k],
                mode: mode[k],
            })
            .collect();
        for order in [[0, 1, 2], [2, 1, 0], [1, 2, 0]] {
            let out = render(transparent_stack(&layers, &order, size), BSP);
            assert!(
                out.report
                    .systems
                    .iter()
                    .any(|s| s == "rasterize_phong_composited")
            );
            let fb = image(&out);
            let mut worst = 0.0f32;
            for py in 0..size {
                for px in 0..size {
                    // The pixel centre on the board (image y down).
                    let x = -1.0 + (px as f32 + 0.5) * 2.0 / size as f32;
                    let y = 1.0 - (py as f32 + 0.5) * 2.0 / size as f32;
                    // Back to front: the board, then the layers by increasing z.
                    let mut c = checker_at(x, y);
                    for l in &layers {
                        if x.abs() < l.half && y.abs() < l.half {
                            c = match l.mode {
                                TransparencyMode::Interpolated => (1.0 - l.kt) * l.od + l.kt * c,
                                _ => l.od + l.kt * l.ot * c,
                            };
                        }
                    }
                    let got = fb.color[(py * size + px) as usize];
                    let d = (got - c).abs().max_element();
                    worst = worst.max(d);
                    assert!(
                        d < 1e-5,
                        "{mode:?} order {order:?}: pixel ({px}, {py}) is {got}, closed form {c}"
                    );
                }
            }
            println!("{mode:?} order {order:?}: worst |error| {worst:e}");
        }
    }
}

#[test]
fn transparency_is_deterministic_across_thread_counts() {
    let layers: Vec<Layer> = (0..3)
        .map(|k| Layer {
            half: 0.9 - 0.2 * k as f32,
            z: 0.3 * (k + 1) as f32,
            od: Vec3::new(0.2, 0.1 * k as f32, 0.05),
            kt: 0.5,
            ot: Vec3::new(0.9, 0.6, 0.3),
            mode: TransparencyMode::Filtered,
        })
        .collect();
    let colour = |threads: usize| {
        let opts = RenderOptions {
            threads: Some(threads),
            spp: 4,
            seed: 3,
            ..RenderOptions::new("stack", BSP)
        };
        image(&render_with(
            transparent_stack(&layers, &[1, 0, 2], 40),
            &opts,
        ))
    };
    assert_eq!(colour(1), colour(3));
}
