//! World frames f32 cannot hold (issue 15, item 5), found before a render instead of giving a
//! black or NaN image without a word:
//!
//! - a camera node whose transform is singular (scale 0 on an axis) or not finite has no view
//!   frame at all: refused, naming the camera;
//! - a scene so far from the origin that f32's spacing there is a visible part of the scene's
//!   size: node translations and the eye snap to that grid (at 1e10 m it is 1,024 m, so a
//!   camera 4 m from a model lands inside it): one warning, with the figures.
//!
//! Positions inside the pipelines are relative to [`WorldOrigin`](crate::batch::WorldOrigin),
//! so vertices keep their precision wherever the scene is; what cannot be rebased is each node's
//! own world translation, an f32 in [`GlobalTransform`].

use bevy_ecs::name::Name;
use bevy_ecs::prelude::*;
use bevy_ecs::system::RunSystemOnce;
use glam::{DVec3, Vec3};

use super::{Camera, GlobalTransform, Mesh, propagate_transforms};

/// The grid spacing, as a fraction of the scene's size, above which [`precision_warning`]
/// speaks: 1e-3 moves a camera 4 m from a 1 m model by 1 mm per metre, about a pixel at 1024^2.
pub const MAX_RELATIVE_SPACING: f64 = 1e-3;

/// The largest scene, m, the pipelines light correctly: a triangle's edge cross product is
/// about edge^2 and its squared length edge^4, which must stay below f32's 3.4e38 (edges up to
/// about 4e9 m; measured on the Cornell box scaled up: right at 1e9 (5.7e9 m across with the
/// camera), black in the ray tracer at 1e10).
pub const MAX_SCENE_SIZE: f64 = 1e10;

/// Brings every `GlobalTransform` up to date (the checks read them before any schedule ran).
fn propagate(world: &mut World) {
    // The system's parameters always exist, so running it cannot fail.
    let _ = world.run_system_once(propagate_transforms);
}

/// Refuses a camera whose node's transform has no inverse (a zero scale, or a non-finite
/// value): its view would be NaN.
pub fn check_camera_frames(world: &mut World) -> Result<(), String> {
    propagate(world);
    for (global, name) in world
        .query_filtered::<(&GlobalTransform, Option<&Name>), With<Camera>>()
        .iter(world)
    {
        let m = global.0;
        let det = m.matrix3.determinant();
        if !m.is_finite() || !det.is_normal() {
            let what = name.map_or_else(
                || "the camera".to_owned(),
                |n| format!("camera {:?}", n.as_str()),
            );
            return Err(format!(
                "{what}: its node's world transform is singular or not finite (determinant {det:e}, \
                 e.g. a scale of 0 on an axis), so it has no view frame"
            ));
        }
    }
    Ok(())
}

/// The spacing of f32 values at magnitude `x` (one unit in the last place).
fn f32_spacing(x: f64) -> f64 {
    let x = x.abs().min(f64::from(f32::MAX)) as f32;
    if x < f32::MIN_POSITIVE {
        return f64::from(f32::from_bits(1));
    }
    f64::from(f32::from_bits(x.to_bits() + 1)) - f64::from(x)
}

/// Warnings when f32's spacing at the scene's largest world coordinate exceeds
/// [`MAX_RELATIVE_SPACING`] of the scene's size (the box around every mesh and camera, in f64),
/// and when that size exceeds [`MAX_SCENE_SIZE`].
pub fn precision_warnings(world: &mut World) -> Vec<String> {
    propagate(world);
    let mut lo = DVec3::INFINITY;
    let mut hi = DVec3::NEG_INFINITY;
    let mut farthest = 0.0f64;
    let mut grow = |p: DVec3| {
        lo = lo.min(p);
        hi = hi.max(p);
    };
    for (global, mesh) in world.query::<(&GlobalTransform, &Mesh)>().iter(world) {
        let t = global.0.translation.as_dvec3();
        farthest = farthest.max(t.abs().max_element());
        let m = global.0.matrix3;
        let (mut a, mut b) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for p in &mesh.0.positions {
            a = a.min(*p);
            b = b.max(*p);
        }
        if a.x > b.x {
            continue;
        }
        // The local box's corners through the linear part, offset by the translation in f64.
        for corner in 0..8 {
            let pick = |bit: u32, lo: f32, hi: f32| if corner & bit == 0 { lo } else { hi };
            let local = Vec3::new(pick(1, a.x, b.x), pick(2, a.y, b.y), pick(4, a.z, b.z));
            grow(t + Vec3::from(m * glam::Vec3A::from(local)).as_dvec3());
        }
    }
    for global in world
        .query_filtered::<&GlobalTransform, With<Camera>>()
        .iter(world)
    {
        let t = global.0.translation.as_dvec3();
        farthest = farthest.max(t.abs().max_element());
        grow(t);
    }
    let size = (hi - lo).length();
    if !size.is_finite() || size <= 0.0 || !farthest.is_finite() {
        return Vec::new();
    }
    let mut warnings = Vec::new();
    let spacing = f32_spacing(farthest);
    if spacing > MAX_RELATIVE_SPACING * size {
        let share = if spacing < size {
            format!("{:.2}% of the scene's {size:.3e} m", 100.0 * spacing / size)
        } else {
            format!("more than the scene's {size:.3e} m")
        };
        warnings.push(format!(
            "the scene lies {farthest:.3e} m from the origin, where f32 spaces positions \
             {spacing:.3e} m apart, {share}: node and camera positions snap to that grid, so \
             the image may be wrong; move the scene towards the origin"
        ));
    }
    if size > MAX_SCENE_SIZE {
        warnings.push(format!(
            "the scene is {size:.3e} m across, above the {MAX_SCENE_SIZE:.0e} m where squared \
             areas and distances overflow f32 in the illumination equation, so parts of the \
             image may be black; scale the scene down (a root node's scale)"
        ));
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{MeshData, Projection, Transform};

    fn world_at(offset: Vec3, camera_scale: Vec3) -> World {
        let mut world = World::new();
        let quad = MeshData {
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            normals: vec![Vec3::Z; 3],
            uvs: Vec::new(),
            uvs1: Vec::new(),
            colors: Vec::new(),
            tangents: Vec::new(),
            indices: vec![0, 1, 2],
        };
        world.spawn((Transform::from_translation(offset), Mesh::new(quad)));
        world.spawn((
            Transform {
                translation: offset + Vec3::new(0.0, 0.0, 4.0),
                scale: camera_scale,
                ..Transform::IDENTITY
            },
            Camera {
                projection: Projection::Perspective {
                    yfov: 0.8,
                    znear: 0.01,
                    zfar: None,
                },
                width: 8,
                height: 8,
                order: 0,
            },
        ));
        world
    }

    #[test]
    fn spacing_is_one_ulp() {
        assert_eq!(f32_spacing(1.0), f64::from(f32::EPSILON));
        assert_eq!(f32_spacing(1e10), 1024.0);
        assert_eq!(f32_spacing(-1e6), 0.0625);
        assert!(f32_spacing(0.0) > 0.0);
    }

    #[test]
    fn a_scene_far_from_the_origin_is_warned_about_and_a_near_one_is_not() {
        // 4 m across at 1e4 m: spacing 1e-3 m, 0.02 % of the size: silent.
        assert!(precision_warnings(&mut world_at(Vec3::splat(1e4), Vec3::ONE)).is_empty());
        // At 1e10 m the spacing is 1,024 m.
        let warnings = precision_warnings(&mut world_at(Vec3::splat(1e10), Vec3::ONE));
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("1.024e3 m apart"), "{warnings:?}");
        // At 1e6 m the spacing is 6 cm, 1.5 % of the 4 m scene: above the threshold.
        assert_eq!(
            precision_warnings(&mut world_at(Vec3::splat(1e6), Vec3::ONE)).len(),
            1
        );
    }

    #[test]
    fn a_scene_too_large_for_f32_products_is_warned_about() {
        let mut world = world_at(Vec3::ZERO, Vec3::ONE);
        for mut t in world.query::<&mut Transform>().iter_mut(&mut world) {
            t.scale = Vec3::splat(1e10);
            t.translation *= 1e10;
        }
        let warnings = precision_warnings(&mut world);
        assert!(
            warnings.iter().any(|w| w.contains("m across")),
            "{warnings:?}"
        );
    }

    #[test]
    fn a_camera_scaled_to_zero_is_refused() {
        assert!(check_camera_frames(&mut world_at(Vec3::ZERO, Vec3::ONE)).is_ok());
        let message = check_camera_frames(&mut world_at(Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0)))
            .expect_err("singular camera");
        assert!(message.contains("singular"), "{message}");
        assert!(check_camera_frames(&mut world_at(Vec3::ZERO, Vec3::splat(f32::NAN))).is_err());
    }
}
