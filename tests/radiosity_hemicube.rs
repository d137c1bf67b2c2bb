//! The hemicube's culling (issue 14.6): the rows a hemicube makes after walking the scene's
//! hierarchy against its faces' view volumes are, bit for bit, the rows of the unculled
//! hemicube that tests every triangle on every face, on the Cornell box (element rows, and the
//! shots' patch-to-element rows) and on a scene of random, interpenetrating, partly coincident
//! triangles seen from random points; and the walk transforms only what the faces can show.

mod common;

use bevy_ecs::prelude::*;
use common::*;
use foley::RenderOptions;
use foley::engine::glam::Vec3;
use foley::engine::scene::{Material, MeshData, Transform};
use foley::pipelines::PipelineName;
use foley::pipelines::radiosity::RadiositySolution;
use foley::pipelines::radiosity::hemicube::{
    DeltaFormFactors, HemicubeScene, HemicubeScratch, hemicube_row, hemicube_row_unculled,
};
use foley::pipelines::radiosity::meshing::PatchMesh;

/// The mesh the first pass makes of `world` (one shot of progressive refinement: the cheapest
/// solve).
fn mesh_of(world: World, patch_size: &str) -> PatchMesh {
    let mut o = RenderOptions::new("hemicube", PipelineName::Radiosity);
    (o.width, o.height) = (Some(16), Some(16));
    for (k, v) in [
        ("solver", "progressive"),
        ("max_iterations", "1"),
        ("patch_size", patch_size),
    ] {
        o.settings.insert(k.into(), v.into());
    }
    let out = render_with(world, &o);
    out.world.resource::<RadiositySolution>().mesh.clone()
}

/// [`mesh_of`] a world of loose triangles, seen by an orthographic camera on the z axis.
fn mesh_seen_along_z(mut world: World, patch_size: &str) -> PatchMesh {
    ortho_camera(
        &mut world,
        Vec3::new(0.0, 0.0, 5.0),
        Vec3::ZERO,
        Vec3::Y,
        2.0,
        16,
        16,
    );
    mesh_of(world, patch_size)
}

/// Culled and unculled rows over `centre` with `normal`, and the triangles the culled one
/// transformed.
fn rows(
    scene: &HemicubeScene,
    deltas: &DeltaFormFactors,
    centre: Vec3,
    normal: Vec3,
    own: u32,
) -> (Vec<f32>, Vec<f32>, usize) {
    let mut scratch = HemicubeScratch::default();
    let mut culled = vec![0.0; scene.patches];
    let mut unculled = vec![0.0; scene.patches];
    hemicube_row(
        scene,
        deltas,
        centre,
        normal,
        own,
        &mut scratch,
        &mut culled,
    );
    let transformed = scratch.transformed();
    hemicube_row_unculled(
        scene,
        deltas,
        centre,
        normal,
        own,
        &mut scratch,
        &mut unculled,
    );
    assert_eq!(scratch.transformed(), scene.triangles.len());
    (culled, unculled, transformed)
}

fn assert_bits_equal(a: &[f32], b: &[f32], what: &str) {
    for (j, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(
            x.to_bits(),
            y.to_bits(),
            "{what}: entry {j}: {x} culled, {y} unculled"
        );
    }
}

/// A small deterministic generator (LCG), uniform in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    fn point(&mut self, scale: f32) -> Vec3 {
        Vec3::new(self.next(), self.next(), self.next()) * scale
    }
}

#[test]
fn culled_rows_are_the_unculled_rows_on_the_cornell_box() {
    let m = mesh_of(cornell_world(None, None), "0.2");
    assert!(m.element_count() > 600, "{} elements", m.element_count());
    let deltas = DeltaFormFactors::new(64);
    let scene = HemicubeScene::new(&m, 1e-5 * 2.0);
    let mut transformed = 0usize;
    for e in 0..m.element_count() {
        let (culled, unculled, t) = rows(
            &scene,
            &deltas,
            m.element_centre[e],
            m.element_normal(e),
            m.element_patch[e],
        );
        assert_bits_equal(&culled, &unculled, &format!("element {e}"));
        // Inside the closed box every element sees about its whole hemisphere.
        let sum: f32 = culled.iter().sum();
        assert!(sum <= 1.0 + 1e-5, "element {e}: row sum {sum}");
        transformed += t;
    }
    // What lies behind each element's tangent plane (its own wall, at least) is not
    // transformed.
    let mean = transformed as f64 / m.element_count() as f64;
    assert!(
        mean < 0.9 * m.triangles.len() as f64,
        "{mean:.0} of {} triangles transformed per hemicube",
        m.triangles.len()
    );
    // The shots of progressive refinement: patch to element, over each patch's centre.
    let to_elements = HemicubeScene::to_elements(&m, 1e-5 * 2.0);
    for p in (0..m.patch_count()).step_by(3) {
        let (culled, unculled, _) = rows(
            &to_elements,
            &deltas,
            m.patch_centre[p],
            m.patch_normal[p],
            p as u32,
        );
        assert_bits_equal(&culled, &unculled, &format!("shot from patch {p}"));
    }
}

/// 300 random triangles in a 2 m cube, one-sided and double-sided, crossing one another, a
/// tenth of them repeated exactly on another object (cells where two triangles tie in depth):
/// from their own elements and from random points and directions (triangles crossing the near
/// plane and every face's edges), at two resolutions.
#[test]
fn culled_rows_are_the_unculled_rows_on_random_triangles() {
    let mut rng = Lcg(14);
    let mut world = World::new();
    let mut kept = Vec::new();
    for k in 0..300 {
        let corners = if k % 10 == 9 {
            kept[k / 10]
        } else {
            let c = rng.point(2.0) - Vec3::ONE;
            [
                c,
                c + rng.point(0.8) - Vec3::splat(0.4),
                c + rng.point(0.8) - Vec3::splat(0.4),
            ]
        };
        kept.push(corners);
        let n = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        if n.length() < 1e-3 {
            continue;
        }
        let data = MeshData {
            positions: corners.to_vec(),
            normals: vec![n.normalize(); 3],
            uvs: Vec::new(),
            uvs1: Vec::new(),
            colors: Vec::new(),
            tangents: Vec::new(),
            indices: vec![0, 1, 2],
        };
        let material = Material {
            double_sided: k % 3 == 0,
            ..Material::lambertian(Vec3::splat(0.5))
        };
        spawn_mesh(&mut world, data, Transform::default(), material);
    }
    let m = mesh_seen_along_z(world, "0.3");
    assert!(m.triangles.len() > 500, "{} triangles", m.triangles.len());
    let scene = HemicubeScene::new(&m, 1e-3);
    for r in [16, 64] {
        let deltas = DeltaFormFactors::new(r);
        for e in (0..m.element_count()).step_by(2) {
            let (culled, unculled, _) = rows(
                &scene,
                &deltas,
                m.element_centre[e],
                m.element_normal(e),
                m.element_patch[e],
            );
            assert_bits_equal(&culled, &unculled, &format!("resolution {r}, element {e}"));
        }
        for k in 0..200 {
            let centre = rng.point(2.4) - Vec3::splat(1.2);
            let normal = (rng.point(2.0) - Vec3::ONE).normalize_or(Vec3::Z);
            let (culled, unculled, _) = rows(&scene, &deltas, centre, normal, u32::MAX);
            assert_bits_equal(&culled, &unculled, &format!("resolution {r}, point {k}"));
        }
    }
}

/// A receiver on a floor of 20 x 20 patches under a small square: the floor lies in its
/// tangent plane and the hemicube transforms only the square's two triangles (and those of
/// the floor that share its leaf); the row is the unculled one.
#[test]
fn what_lies_in_the_tangent_plane_is_not_transformed() {
    let mut world = World::new();
    let m = Material::lambertian(Vec3::splat(0.5));
    spawn_mesh(
        &mut world,
        quad_z(4.0, true),
        Transform::default(),
        m.clone(),
    );
    spawn_mesh(
        &mut world,
        quad_z(0.2, false),
        Transform::from_translation(Vec3::new(0.0, 0.0, 1.0)),
        m,
    );
    let mesh = mesh_seen_along_z(world, "0.2");
    let scene = HemicubeScene::new(&mesh, 1e-5 * 4.0);
    let deltas = DeltaFormFactors::new(64);
    let floor = (0..mesh.element_count())
        .filter(|&e| mesh.element_normal(e).z > 0.0)
        .min_by(|&a, &b| {
            let d = |e: usize| mesh.element_centre[e].truncate().length();
            d(a).total_cmp(&d(b))
        })
        .expect("elements");
    let (culled, unculled, transformed) = rows(
        &scene,
        &deltas,
        mesh.element_centre[floor],
        mesh.element_normal(floor),
        mesh.element_patch[floor],
    );
    assert_bits_equal(&culled, &unculled, "floor centre");
    assert!(culled.iter().sum::<f32>() > 0.0);
    // 800 floor triangles and 2 of the square (one patch of 0.2 m): the square's, and the
    // floor's that share their leaves (at most 3 each, a leaf holding 4).
    assert!(
        mesh.triangles.len() > 800,
        "{} triangles",
        mesh.triangles.len()
    );
    assert!(
        (2..=8).contains(&transformed),
        "{transformed} triangles transformed"
    );
}

/// Progressive refinement's report times its first displayable image (one shot and its
/// preview with the ambient term): between the convergence points of shots 0 and 1, within
/// the render; a gathering solve, which has no such image, does not report it.
#[test]
fn the_first_progressive_image_is_timed() {
    let render = |solver: &str| {
        let mut o = RenderOptions::new("cornell-box", PipelineName::Radiosity);
        (o.width, o.height) = (Some(32), Some(32));
        for (k, v) in [("solver", solver), ("max_iterations", "4")] {
            o.settings.insert(k.into(), v.into());
        }
        render_with(cornell_world(None, None), &o).report
    };
    let r = render("progressive");
    let first = r.counts["radiosity_first_image_microseconds"] as f64 * 1e-6;
    let at = |k: u64| {
        r.convergence
            .iter()
            .find(|p| p.iteration == k)
            .unwrap_or_else(|| panic!("shot {k} recorded"))
            .seconds
    };
    assert!(
        first > 0.0 && first <= r.seconds,
        "{first} s of {} s",
        r.seconds
    );
    // Made after shot 0's point and before shot 1's is recorded (whole microseconds).
    assert!(
        at(0) <= first + 1e-6 && first <= at(1),
        "image at {first} s, shots 0 and 1 recorded at {} s and {} s",
        at(0),
        at(1)
    );
    let r = render("gauss-seidel");
    assert!(!r.counts.contains_key("radiosity_first_image_microseconds"));
}
