//! The built-in `teapot`: Martin Newell's Utah teapot (1975), 32 bicubic Bezier patches over
//! 306 control points (rim, body, handle, spout, lid and the bottom added later), on a floor
//! with a point light. The data (`teapot.txt`) is Newell's published table in its usual form:
//! the patch count, 16 one-based indices per patch, the point count, one `x,y,z` per line,
//! +Z up.

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::LoadedScene;
use super::primitives::grid_plane;
use crate::bezier::BezierSurface;
use crate::scene::{
    Ambient, Attenuation, Camera, DepthCue, Material, Mesh, Overflow, PointLight, Projection,
    Transform,
};

/// Newell's table (see the module docs).
const TEAPOT_TABLE: &str = include_str!("teapot.txt");

/// The Utah teapot as a [`BezierSurface`] in glTF's frame (+Y up: the table's (x, y, z) is
/// (x, z, -y) here), its front outside. The bottom rests on y = 0; the spout points to +X.
///
/// # Panics
/// Never: the table is part of the program and checked by its tests.
#[must_use]
pub fn utah_teapot() -> BezierSurface {
    let mut lines = TEAPOT_TABLE
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty());
    let patch_count: usize = lines.next().and_then(|l| l.parse().ok()).unwrap_or(0);
    let patches: Vec<[u32; 16]> = (&mut lines)
        .take(patch_count)
        .map(|l| {
            let indices: Vec<u32> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            // Rows of the table run along v and columns along u for its P_u x P_v to point
            // inwards: transposed, the front is outside.
            std::array::from_fn(|k| indices[4 * (k % 4) + k / 4] - 1)
        })
        .collect();
    let point_count: usize = lines.next().and_then(|l| l.parse().ok()).unwrap_or(0);
    let control_points: Vec<Vec3> = lines
        .take(point_count)
        .map(|l| {
            let c: Vec<f32> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            Vec3::new(c[0], c[2], -c[1])
        })
        .collect();
    BezierSurface::new(control_points, patches).expect("the teapot table is valid")
}

/// Spawns the `teapot` scene: the teapot (glossy red), a grey floor, a point light above and
/// to the left, a little ambient, and a camera looking down at it.
pub fn spawn_teapot(world: &mut World) {
    let teapot = utah_teapot();
    world
        .spawn((
            Transform::IDENTITY,
            Material {
                name: "teapot".to_owned(),
                ks: 0.4,
                n: 60.0,
                ..Material::lambertian(Vec3::new(0.75, 0.18, 0.12))
            },
        ))
        .insert(teapot.bundle());
    world.spawn((
        Transform::IDENTITY,
        Mesh::new(grid_plane(14.0, 14.0, 1, 1)),
        Material {
            name: "floor".to_owned(),
            ..Material::lambertian(Vec3::splat(0.6))
        },
    ));
    world.spawn((
        Transform::from_translation(Vec3::new(-3.0, 7.0, 4.0)),
        PointLight {
            intensity: Vec3::splat(120.0),
            attenuation: Attenuation::InverseSquare,
            shadows: true,
        },
    ));
    world.spawn((
        Transform::looking_at(Vec3::new(4.5, 5.0, 8.0), Vec3::new(0.2, 1.2, 0.0), Vec3::Y),
        Camera {
            projection: Projection::Perspective {
                yfov: 40f32.to_radians(),
                znear: 0.05,
                zfar: Some(100.0),
            },
            width: 480,
            height: 360,
            order: 0,
        },
    ));
    world.insert_resource(Ambient(Vec3::splat(0.05)));
    world.insert_resource(Overflow::default());
    world.remove_resource::<DepthCue>();
}

/// Loads the `teapot` scene.
pub(super) fn load_teapot(world: &mut World) -> LoadedScene {
    spawn_teapot(world);
    LoadedScene {
        name: "teapot".to_owned(),
        warnings: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_has_newells_counts() {
        let teapot = utah_teapot();
        assert_eq!(teapot.patches.len(), 32);
        assert_eq!(teapot.control_points.len(), 306);
    }

    #[test]
    fn front_faces_outwards() {
        // The body's widest point (the table's (2, 0, 0.9)) faces +X, the bottom's centre -Y,
        // the lid's knob +Y.
        let teapot = utah_teapot();
        let patches = teapot.local_patches();
        let mut checked = 0;
        for patch in &patches {
            for (u, v) in [(0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (0.0, 1.0), (1.0, 0.0)] {
                let p = patch.evaluate(u, v);
                let expected = if (p.position - Vec3::new(2.0, 0.9, 0.0)).length() < 1e-5 {
                    Vec3::X
                } else if p.position.length() < 1e-6 {
                    Vec3::NEG_Y
                } else if (p.position - Vec3::new(0.0, 3.15, 0.0)).length() < 1e-6 {
                    Vec3::Y
                } else {
                    continue;
                };
                assert!(
                    (p.normal - expected).length() < 1e-3,
                    "{} at {}: {}",
                    expected,
                    p.position,
                    p.normal
                );
                checked += 1;
            }
        }
        assert!(checked >= 8, "{checked}");
    }
}
