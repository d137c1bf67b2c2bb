//! Modeling transforms with hierarchy: `Transform` is local, `GlobalTransform` is
//! `world_from_local`, propagated down `ChildOf` relations.

use bevy_ecs::prelude::*;
use glam::{Affine3A, Mat4, Quat, Vec3};

/// A node's transform relative to its parent (glTF TRS).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(GlobalTransform)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vec3,
    /// Rotation (unit quaternion).
    pub rotation: Quat,
    /// Non-uniform scale.
    pub scale: Vec3,
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Transform {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    /// A pure translation.
    #[must_use]
    pub fn from_translation(translation: Vec3) -> Self {
        Self {
            translation,
            ..Self::IDENTITY
        }
    }

    /// From a column-major 4x4 matrix (glTF `matrix`), decomposed into TRS.
    #[must_use]
    pub fn from_matrix(m: Mat4) -> Self {
        let (scale, rotation, translation) = m.to_scale_rotation_translation();
        Self {
            translation,
            rotation,
            scale,
        }
    }

    /// A transform at `eye` whose -Z axis points at `target`, +Y as close to `up` as possible.
    #[must_use]
    pub fn looking_at(eye: Vec3, target: Vec3, up: Vec3) -> Self {
        let forward = (target - eye).normalize();
        let right = forward
            .cross(up)
            .try_normalize()
            .unwrap_or_else(|| forward.any_orthonormal_vector());
        let up = right.cross(forward);
        let rotation = Quat::from_mat3(&glam::Mat3::from_cols(right, up, -forward));
        Self {
            translation: eye,
            rotation,
            scale: Vec3::ONE,
        }
    }

    /// `parent_from_local` as an affine matrix.
    #[must_use]
    pub fn to_affine(&self) -> Affine3A {
        Affine3A::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// `world_from_local`, written by [`propagate_transforms`].
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct GlobalTransform(pub Affine3A);

impl GlobalTransform {
    /// The origin of the local frame in world space.
    #[must_use]
    pub fn translation(&self) -> Vec3 {
        self.0.translation.into()
    }

    /// The local -Z axis in world space, normalised (the direction cameras and lights face).
    #[must_use]
    pub fn forward(&self) -> Vec3 {
        self.0.transform_vector3(Vec3::NEG_Z).normalize_or_zero()
    }
}

/// Modeling transform: writes `GlobalTransform = parent's GlobalTransform * Transform` from the
/// roots down. Only entities whose own or an ancestor's `Transform` changed are written, so
/// change detection downstream sees exactly what moved.
pub fn propagate_transforms(
    roots: Query<(Entity, Ref<Transform>), Without<ChildOf>>,
    children_of: Query<&Children>,
    transforms: Query<Ref<Transform>>,
    mut globals: Query<&mut GlobalTransform>,
) {
    let mut stack: Vec<(Entity, Affine3A, bool)> = Vec::new();
    for (root, transform) in &roots {
        stack.push((root, Affine3A::IDENTITY, false));
        let _ = transform;
        while let Some((entity, parent, parent_changed)) = stack.pop() {
            let Ok(local) = transforms.get(entity) else {
                continue;
            };
            let changed = parent_changed || local.is_changed();
            let world_from_local = parent * local.to_affine();
            if changed && let Ok(mut global) = globals.get_mut(entity) {
                global.set_if_neq(GlobalTransform(world_from_local));
            }
            if let Ok(children) = children_of.get(entity) {
                for &child in children {
                    stack.push((child, world_from_local, changed));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hierarchy_composes_parent_then_child() {
        let mut world = World::new();
        let parent = world
            .spawn(Transform {
                scale: Vec3::splat(2.0),
                ..Transform::from_translation(Vec3::X)
            })
            .id();
        let child = world
            .spawn((Transform::from_translation(Vec3::Y), ChildOf(parent)))
            .id();
        let mut schedule = Schedule::default();
        schedule.add_systems(propagate_transforms);
        schedule.run(&mut world);
        let g = world.get::<GlobalTransform>(child).unwrap();
        assert!((g.translation() - Vec3::new(1.0, 2.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn looking_at_faces_target() {
        let t = Transform::looking_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y);
        let fwd = t.rotation * Vec3::NEG_Z;
        assert!((fwd - Vec3::NEG_Z).length() < 1e-6);
    }
}
