//! The peers' scenes for `sphere_bench --anchor`, built here with nothing read from disk: the
//! anchor harness's `scenes.py` 998,284-triangle UV sphere and 32-triangle Cornell box, with the
//! camera, the one directional light and the shading constants its `llvmpipe_raster.py` draws
//! them with (and
//! `export_gltf.py` writes as glTF: its `gltfgen` helper is not on these machines, so the
//! scenes are built here from the same generators), so foley's frame and llvmpipe's draw the
//! same triangles with the same light.
//!
//! llvmpipe's shading, in the chapter's terms: `I = I_a k_a O_d + I_p [k_d O_d (N.L) + k_s
//! (N.H)^n]` with `I_a = I_p = 1`, `k_a = 0.15`, `k_d = 0.85`, `O_d = (0.8, 0.7, 0.6)`, `k_s =
//! 0.3`, `n = 32`, both sides lit (no culling), `L = normalize(0.4, 0.8, 0.45)`. Its Gouraud
//! vertex shader leaves the specular term out; foley's Gouraud keeps it (at the vertices only,
//! a few more operations per vertex).

use bevy_ecs::prelude::*;
use foley_engine::scene::{
    Ambient, Camera, DirectionalLight, Material, Mesh, MeshData, Overflow, Projection,
    SpecularModel, Transform,
};
use glam::{DVec3, Vec3};

/// Triangles of `scenes.py`'s `uv_sphere()`.
pub const SPHERE_TRIANGLES: usize = 998_284;

/// A scene of `scenes.py`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnchorScene {
    /// `sphere_1m`: radius 1 at the origin, 708 stacks, 706 slices, pole caps as fans.
    Sphere,
    /// `cornell`: the Cornell data's 16 quads (millimetres), two triangles each.
    Cornell,
}

impl AnchorScene {
    /// `scenes.py`'s name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sphere => "sphere_1m",
            Self::Cornell => "cornell",
        }
    }
}

/// `scenes.py`'s `CORNELL_QUADS`, in its order.
const CORNELL_QUADS: [[[f32; 3]; 4]; 16] = [
    [
        [552.8, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 559.2],
        [549.6, 0.0, 559.2],
    ],
    [
        [343.0, 548.7, 227.0],
        [343.0, 548.7, 332.0],
        [213.0, 548.7, 332.0],
        [213.0, 548.7, 227.0],
    ],
    [
        [556.0, 548.8, 0.0],
        [556.0, 548.8, 559.2],
        [0.0, 548.8, 559.2],
        [0.0, 548.8, 0.0],
    ],
    [
        [549.6, 0.0, 559.2],
        [0.0, 0.0, 559.2],
        [0.0, 548.8, 559.2],
        [556.0, 548.8, 559.2],
    ],
    [
        [0.0, 0.0, 559.2],
        [0.0, 0.0, 0.0],
        [0.0, 548.8, 0.0],
        [0.0, 548.8, 559.2],
    ],
    [
        [552.8, 0.0, 0.0],
        [549.6, 0.0, 559.2],
        [556.0, 548.8, 559.2],
        [556.0, 548.8, 0.0],
    ],
    [
        [130.0, 165.0, 65.0],
        [82.0, 165.0, 225.0],
        [240.0, 165.0, 272.0],
        [290.0, 165.0, 114.0],
    ],
    [
        [290.0, 0.0, 114.0],
        [290.0, 165.0, 114.0],
        [240.0, 165.0, 272.0],
        [240.0, 0.0, 272.0],
    ],
    [
        [130.0, 0.0, 65.0],
        [130.0, 165.0, 65.0],
        [290.0, 165.0, 114.0],
        [290.0, 0.0, 114.0],
    ],
    [
        [82.0, 0.0, 225.0],
        [82.0, 165.0, 225.0],
        [130.0, 165.0, 65.0],
        [130.0, 0.0, 65.0],
    ],
    [
        [240.0, 0.0, 272.0],
        [240.0, 165.0, 272.0],
        [82.0, 165.0, 225.0],
        [82.0, 0.0, 225.0],
    ],
    [
        [423.0, 330.0, 247.0],
        [265.0, 330.0, 296.0],
        [314.0, 330.0, 456.0],
        [472.0, 330.0, 406.0],
    ],
    [
        [423.0, 0.0, 247.0],
        [423.0, 330.0, 247.0],
        [472.0, 330.0, 406.0],
        [472.0, 0.0, 406.0],
    ],
    [
        [472.0, 0.0, 406.0],
        [472.0, 330.0, 406.0],
        [314.0, 330.0, 456.0],
        [314.0, 0.0, 456.0],
    ],
    [
        [314.0, 0.0, 456.0],
        [314.0, 330.0, 456.0],
        [265.0, 330.0, 296.0],
        [265.0, 0.0, 296.0],
    ],
    [
        [265.0, 0.0, 296.0],
        [265.0, 330.0, 296.0],
        [423.0, 330.0, 247.0],
        [423.0, 0.0, 247.0],
    ],
];

/// `scenes.py`'s `uv_sphere(708, 706)`: positions (f64 trigonometry, then f32) and triangles.
fn sphere() -> (Vec<Vec3>, Vec<u32>) {
    let (stacks, slices) = (708u32, 706u32);
    let mut positions = Vec::new();
    for i in 1..stacks {
        let theta = std::f64::consts::PI * f64::from(i) / f64::from(stacks);
        for j in 0..slices {
            let phi = std::f64::consts::TAU * f64::from(j) / f64::from(slices);
            let p = DVec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            positions.push(p.as_vec3());
        }
    }
    let rings = stacks - 1;
    let (top, bottom) = (rings * slices, rings * slices + 1);
    positions.extend([Vec3::Y, -Vec3::Y]);
    let at = |i: u32, j: u32| i * slices + j % slices;
    let mut indices = Vec::with_capacity(3 * SPHERE_TRIANGLES);
    for i in 0..rings - 1 {
        for j in 0..slices {
            indices.extend([at(i, j), at(i, j + 1), at(i + 1, j)]);
        }
    }
    for i in 0..rings - 1 {
        for j in 0..slices {
            indices.extend([at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    for j in 0..slices {
        indices.extend([top, at(0, j + 1), at(0, j)]);
    }
    for j in 0..slices {
        indices.extend([bottom, at(rings - 1, j), at(rings - 1, j + 1)]);
    }
    (positions, indices)
}

/// `scenes.py`'s `cornell()`: each quad's four corners, triangles (0, 1, 2) and (0, 2, 3).
fn cornell() -> (Vec<Vec3>, Vec<u32>) {
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for q in CORNELL_QUADS {
        let b = positions.len() as u32;
        positions.extend(q.map(Vec3::from_array));
        indices.extend([b, b + 1, b + 2, b, b + 2, b + 3]);
    }
    (positions, indices)
}

/// The scripts' `vertex_normals`: the face normals (cross products, so area-weighted) summed
/// at each vertex, in f64, then normalised.
fn vertex_normals(positions: &[Vec3], indices: &[u32]) -> Vec<Vec3> {
    let mut sum = vec![DVec3::ZERO; positions.len()];
    for t in indices.chunks_exact(3) {
        let p = [0, 1, 2].map(|k| positions[t[k] as usize].as_dvec3());
        let face = (p[1] - p[0]).cross(p[2] - p[0]);
        for &v in t {
            sum[v as usize] += face;
        }
    }
    sum.iter()
        .map(|n| (*n / n.length().max(1e-20)).as_vec3())
        .collect()
}

/// Spawns `scene` with llvmpipe's camera (`llvmpipe_raster.py`'s `look_at_proj`: near at 5%
/// of the eye's distance, far 4 extents past it), light and material into `world`; returns
/// the triangle count.
pub fn spawn(world: &mut World, scene: AnchorScene) -> usize {
    let ((positions, indices), eye, at, vfov) = match scene {
        AnchorScene::Sphere => (sphere(), Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 45.0f32),
        AnchorScene::Cornell => (
            cornell(),
            Vec3::new(278.0, 273.0, -800.0),
            Vec3::new(278.0, 273.0, 0.0),
            39.3,
        ),
    };
    let normals = vertex_normals(&positions, &indices);
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let extent = (hi - lo).max_element();
    let distance = (at - eye).length();
    let triangles = indices.len() / 3;
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(MeshData {
            positions,
            normals,
            indices,
            ..MeshData::default()
        }),
        Material {
            name: scene.name().into(),
            od: Vec3::new(0.8, 0.7, 0.6),
            ka: 0.15,
            kd: 0.85,
            ks: 0.3,
            n: 32.0,
            specular: SpecularModel::Halfway,
            double_sided: true,
            ..Material::default()
        },
    ));
    let to_light = Vec3::new(0.4, 0.8, 0.45).normalize();
    world.spawn((
        Transform::looking_at(to_light, Vec3::ZERO, Vec3::Y),
        DirectionalLight {
            irradiance: Vec3::ONE,
            shadows: false,
        },
    ));
    world.spawn((
        Transform::looking_at(eye, at, Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: vfov.to_radians(),
                znear: 0.05 * distance,
                zfar: Some(distance + 4.0 * extent),
            },
            width: 1,
            height: 1,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::ONE));
    world.insert_resource(Overflow::default());
    triangles
}
