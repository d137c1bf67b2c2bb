//! Default camera framing: a scene without a camera gets one that frames its bounds (DESIGN 6).
//!
//! The camera looks down -Z at the centre of the bounding sphere of every mesh in world space,
//! far enough back that the whole sphere fits the vertical field of view.

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::scene::{Camera, GlobalTransform, Mesh, Projection, Transform, propagate_transforms};

/// Vertical field of view of the framing camera, radians (45 degrees).
pub const FRAMING_YFOV: f32 = std::f32::consts::FRAC_PI_4;

/// Image size of the framing camera, pixels (width, height).
pub const FRAMING_SIZE: (u32, u32) = (512, 512);

/// Extra room around the bounding sphere: the distance is 5 % more than the tight fit.
const MARGIN: f32 = 1.05;

/// Smallest radius framed, relative to the distance of the bounds' centre from the origin:
/// below about 8 f32 ulps of the centre the eye could not be told apart from its target.
const RELATIVE_MIN_RADIUS: f32 = 1e-6;

/// Radius framed when there is nothing to frame (no mesh, or bounds of zero size): the eye is
/// then 1 m from the centre.
fn default_radius() -> f32 {
    (0.5 * FRAMING_YFOV).sin() / MARGIN
}

/// World-space axis-aligned bounds `(min, max)` of every vertex of every `Mesh` entity, through
/// its `GlobalTransform` (propagated first). Non-finite positions are skipped. `None` when the
/// world has no mesh vertex.
pub fn world_bounds(world: &mut World) -> Option<(Vec3, Vec3)> {
    let mut schedule = Schedule::default();
    schedule.add_systems(propagate_transforms);
    schedule.run(world);

    let mut min = Vec3::splat(f32::INFINITY);
    let mut max = Vec3::splat(f32::NEG_INFINITY);
    let mut meshes = world.query::<(&Mesh, &GlobalTransform)>();
    for (mesh, global) in meshes.iter(world) {
        for &p in &mesh.0.positions {
            let p = global.0.transform_point3(p);
            if p.is_finite() {
                min = min.min(p);
                max = max.max(p);
            }
        }
    }
    min.cmple(max).all().then_some((min, max))
}

/// The framing camera for `bounds` (as from [`world_bounds`]): its `Transform` and `Camera`.
///
/// The eye is at the bounding sphere's centre + (0, 0, dist), looking at the centre, with
/// `dist = r / sin(yfov / 2) * 1.05`, `znear = max(dist - r, 1e-4 dist) / 2` and
/// `zfar = dist + 2 r`. Empty or zero-size bounds get r such that dist = 1 m; a radius too small
/// to resolve at the bounds' distance from the origin is raised to `1e-6` of that distance.
#[must_use]
pub fn framing_camera(bounds: Option<(Vec3, Vec3)>) -> (Transform, Camera) {
    let (centre, radius) = match bounds {
        Some((min, max)) => {
            let centre = 0.5 * (min + max);
            let radius = 0.5 * (max - min).length();
            let min_radius = RELATIVE_MIN_RADIUS * centre.abs().max_element();
            if radius > 0.0 && radius.is_finite() {
                (centre, radius.max(min_radius))
            } else {
                (centre, default_radius().max(min_radius))
            }
        }
        None => (Vec3::ZERO, default_radius()),
    };
    let dist = radius / (0.5 * FRAMING_YFOV).sin() * MARGIN;
    let znear = (dist - radius).max(dist * 1e-4) * 0.5;
    let zfar = dist + 2.0 * radius;
    let eye = centre + Vec3::new(0.0, 0.0, dist);
    let transform = Transform::looking_at(eye, centre, Vec3::Y);
    let camera = Camera {
        projection: Projection::Perspective {
            yfov: FRAMING_YFOV,
            znear,
            zfar: Some(zfar),
        },
        width: FRAMING_SIZE.0,
        height: FRAMING_SIZE.1,
        order: 0,
    };
    (transform, camera)
}

/// Adds a camera framing the scene's bounds if no entity has a `Camera` (see
/// [`framing_camera`]). Transforms are propagated first; the new camera's `GlobalTransform` is
/// written at once, so it is usable without another propagation.
pub fn ensure_camera(world: &mut World) {
    if world.query::<&Camera>().iter(world).next().is_some() {
        return;
    }
    let (transform, camera) = framing_camera(world_bounds(world));
    world.spawn((transform, GlobalTransform(transform.to_affine()), camera));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::primitives::cuboid;
    use crate::scene::{Material, MeshData};
    use glam::Vec4;

    fn only_camera(world: &mut World) -> (GlobalTransform, Camera) {
        let mut q = world.query::<(&GlobalTransform, &Camera)>();
        let cams: Vec<_> = q.iter(world).map(|(g, c)| (*g, *c)).collect();
        assert_eq!(cams.len(), 1);
        cams[0]
    }

    /// Every bounds corner is inside the camera's view volume (NDC in [-1, 1]^2, depth in
    /// (0, 1) with reversed depth).
    fn assert_frames(world: &mut World, min: Vec3, max: Vec3) {
        let (global, camera) = only_camera(world);
        assert!(global.0.is_finite());
        let clip_from_world = camera.clip_from_view() * glam::Mat4::from(global.0.inverse());
        for i in 0..8 {
            let corner = Vec3::select(
                glam::BVec3::new(i & 1 != 0, i & 2 != 0, i & 4 != 0),
                max,
                min,
            );
            let clip: Vec4 = clip_from_world * corner.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            assert!(ndc.is_finite(), "corner {corner}: ndc {ndc}");
            assert!(
                ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0,
                "corner {corner}: ndc {ndc}"
            );
            assert!(
                ndc.z > 0.0 && ndc.z < 1.0,
                "corner {corner}: depth {}",
                ndc.z
            );
        }
    }

    fn spawn_box(world: &mut World, centre: Vec3, half: Vec3) {
        world.spawn((
            Transform::from_translation(centre),
            Mesh::new(cuboid(half)),
            Material::default(),
        ));
    }

    #[test]
    fn bounds_go_through_global_transforms() {
        let mut world = World::new();
        let parent = world
            .spawn(Transform {
                scale: Vec3::splat(2.0),
                ..Transform::from_translation(Vec3::new(10.0, 0.0, 0.0))
            })
            .id();
        world.spawn((
            Transform::from_translation(Vec3::Y),
            Mesh::new(cuboid(Vec3::ONE)),
            Material::default(),
            ChildOf(parent),
        ));
        spawn_box(&mut world, Vec3::new(-1.0, 0.0, 0.0), Vec3::splat(0.5));
        let (min, max) = world_bounds(&mut world).unwrap();
        assert!(min.abs_diff_eq(Vec3::new(-1.5, -0.5, -2.0), 1e-6), "{min}");
        assert!(max.abs_diff_eq(Vec3::new(12.0, 4.0, 2.0), 1e-6), "{max}");
    }

    #[test]
    fn no_mesh_no_bounds() {
        let mut world = World::new();
        assert_eq!(world_bounds(&mut world), None);
        world.spawn((Transform::IDENTITY, Mesh::new(MeshData::default())));
        assert_eq!(world_bounds(&mut world), None);
    }

    #[test]
    fn frames_a_box() {
        let mut world = World::new();
        let (c, h) = (Vec3::new(1.0, 2.0, -3.0), Vec3::new(2.0, 1.0, 0.5));
        spawn_box(&mut world, c, h);
        ensure_camera(&mut world);
        assert_frames(&mut world, c - h, c + h);
        let (global, camera) = only_camera(&mut world);
        assert!(global.forward().abs_diff_eq(Vec3::NEG_Z, 1e-6));
        assert_eq!((camera.width, camera.height), FRAMING_SIZE);
        let Projection::Perspective { yfov, znear, zfar } = camera.projection else {
            panic!("framing camera is perspective");
        };
        assert_eq!(yfov, FRAMING_YFOV);
        let r = h.length();
        let dist = r / (0.5 * yfov).sin() * 1.05;
        assert!((global.translation() - (c + Vec3::Z * dist)).length() < 1e-5);
        assert!((znear - 0.5 * (dist - r)).abs() < 1e-5);
        assert!((zfar.unwrap() - (dist + 2.0 * r)).abs() < 1e-5);
    }

    #[test]
    fn keeps_an_existing_camera() {
        let mut world = World::new();
        spawn_box(&mut world, Vec3::ZERO, Vec3::ONE);
        let (t, mut camera) = framing_camera(None);
        camera.width = 7;
        world.spawn((t, camera));
        ensure_camera(&mut world);
        let (_, camera) = only_camera(&mut world);
        assert_eq!(camera.width, 7);
    }

    #[test]
    fn empty_scene_gets_a_unit_camera() {
        let mut world = World::new();
        ensure_camera(&mut world);
        let (global, camera) = only_camera(&mut world);
        assert!(global.translation().abs_diff_eq(Vec3::Z, 1e-6));
        assert!(global.forward().abs_diff_eq(Vec3::NEG_Z, 1e-6));
        let Projection::Perspective { znear, zfar, .. } = camera.projection else {
            panic!("perspective");
        };
        let zfar = zfar.unwrap();
        assert!(znear > 0.0 && znear < 1.0 && zfar > 1.0 && zfar < 10.0);
        assert!(camera.clip_from_view().is_finite());
    }

    #[test]
    fn zero_size_bounds_get_a_valid_camera() {
        for at in [
            Vec3::ZERO,
            Vec3::new(3.0, -2.0, 1.0),
            Vec3::splat(1e6),
            Vec3::splat(1e9),
        ] {
            let (t, camera) = framing_camera(Some((at, at)));
            assert!(t.translation.is_finite() && t.rotation.is_finite());
            assert!(t.translation != at, "eye equals target at {at}");
            assert!((t.rotation * Vec3::NEG_Z).abs_diff_eq(Vec3::NEG_Z, 1e-6));
            let Projection::Perspective { znear, zfar, .. } = camera.projection else {
                panic!("perspective");
            };
            let dist = (t.translation - at).length();
            assert!(znear > 0.0 && znear < dist && zfar.unwrap() > dist);
            assert!(camera.clip_from_view().is_finite());
        }
    }

    #[test]
    fn frames_a_tiny_scene() {
        let mut world = World::new();
        let (c, h) = (Vec3::new(1e-4, 0.0, 0.0), Vec3::splat(0.5e-4));
        spawn_box(&mut world, c, h);
        ensure_camera(&mut world);
        assert_frames(&mut world, c - h, c + h);
    }

    #[test]
    fn frames_a_scene_far_from_the_origin() {
        for (c, h) in [
            (Vec3::new(1e6, -1e6, 1e6), Vec3::splat(0.5)),
            (Vec3::new(1e6, 0.0, 0.0), Vec3::new(100.0, 50.0, 10.0)),
        ] {
            let mut world = World::new();
            spawn_box(&mut world, c, h);
            ensure_camera(&mut world);
            assert_frames(&mut world, c - h, c + h);
        }
    }
}
