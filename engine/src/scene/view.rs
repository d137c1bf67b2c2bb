//! The view being rendered: which camera, and its matrices for this frame.

use bevy_ecs::prelude::*;
use glam::{Affine3A, Mat4, Vec3};

use super::{Camera, Framebuffer, GlobalTransform, Projection};
use crate::batch::WorldOrigin;
use crate::raster::DepthFromClip;

/// Renders this camera (else the camera with the lowest `order`).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActiveCamera(pub Entity);

/// The view of this frame, written by [`select_view`]. Positions are relative to
/// [`WorldOrigin`].
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The camera entity; `None` when the world has no camera (nothing is drawn).
    pub camera: Option<Entity>,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `world_from_view` (rigid part of the camera's transform).
    pub world_from_view: Affine3A,
    /// `clip_from_world`.
    pub clip_from_world: Mat4,
    /// `view_from_clip`: the projection's inverse alone, without the camera's translation, so
    /// rays unprojected through it keep their precision however far the eye is from the world
    /// origin (a primary ray is `eye + world_from_view.rotation * p_view`).
    pub view_from_clip: Mat4,
    /// Eye position, world space.
    pub eye: Vec3,
    /// Viewing direction (camera -Z), world space, unit.
    pub forward: Vec3,
    /// Orthographic projection: V is `-forward` everywhere.
    pub orthographic: bool,
    /// How raster recovers the view-axis distance.
    pub depth_from_clip: DepthFromClip,
}

impl Default for View {
    fn default() -> Self {
        Self {
            camera: None,
            width: 1,
            height: 1,
            world_from_view: Affine3A::IDENTITY,
            clip_from_world: Mat4::IDENTITY,
            view_from_clip: Mat4::IDENTITY,
            eye: Vec3::ZERO,
            forward: Vec3::NEG_Z,
            orthographic: false,
            depth_from_clip: DepthFromClip::Perspective,
        }
    }
}

impl View {
    /// V: unit vector from `point` towards the eye.
    #[must_use]
    #[inline]
    pub fn to_eye(&self, point: Vec3) -> Vec3 {
        if self.orthographic {
            -self.forward
        } else {
            (self.eye - point).normalize_or(-self.forward)
        }
    }

    /// Whether the eye sees the front of a plane with (unnormalised) normal `n` through `p`.
    #[must_use]
    #[inline]
    pub fn sees_front(&self, p: Vec3, n: Vec3) -> bool {
        if self.orthographic {
            n.dot(-self.forward) > 0.0
        } else {
            n.dot(self.eye - p) > 0.0
        }
    }
}

/// Traverse database (view): picks the camera, computes its matrices, and makes sure it has a
/// framebuffer of its size.
pub fn select_view(
    mut commands: Commands,
    active: Option<Res<ActiveCamera>>,
    cameras: Query<(Entity, &Camera, &GlobalTransform, Option<&Framebuffer>)>,
    origin: Res<WorldOrigin>,
    mut view: ResMut<View>,
) {
    let chosen = active
        .and_then(|a| cameras.get(a.0).ok())
        .or_else(|| cameras.iter().min_by_key(|(e, c, _, _)| (c.order, *e)));
    let Some((entity, camera, global, framebuffer)) = chosen else {
        view.set_if_neq(View::default());
        return;
    };
    // The camera's rigid frame: scale on a camera node must not distort the view, but a
    // uniformly scaled scene (camera included) must look the same, so distances in the
    // projection (near, far, orthographic extents) scale with the node.
    let (scale, rotation, translation) = global.0.to_scale_rotation_translation();
    let s = (scale.x * scale.y * scale.z).abs().cbrt();
    let s = if s.is_finite() && s > 0.0 { s } else { 1.0 };
    // A singular node (scale 0) has no rotation either: keep the image finite (the CLI refuses
    // such a camera, see `precision::check_camera_frames`).
    let rotation = if rotation.is_finite() {
        rotation
    } else {
        glam::Quat::IDENTITY
    };
    let camera = camera.scaled(s);
    let camera = &camera;
    // Relative to the world origin (see `WorldOrigin`): the eye's offset is formed first.
    let translation = origin.relative(translation);
    let world_from_view = Affine3A::from_rotation_translation(rotation, translation);
    let view_from_world = Mat4::from(world_from_view.inverse());
    let (orthographic, depth_from_clip) = match camera.projection {
        Projection::Perspective { .. } => (false, DepthFromClip::Perspective),
        Projection::Orthographic { znear, zfar, .. } => {
            (true, DepthFromClip::Orthographic { znear, zfar })
        }
    };
    // Written only when it differs, so `Res<View>::is_changed()` says the view moved (the
    // per-view tessellation of curved surfaces waits for that).
    view.set_if_neq(View {
        camera: Some(entity),
        width: camera.width,
        height: camera.height,
        world_from_view,
        clip_from_world: camera.clip_from_view() * view_from_world,
        view_from_clip: camera.clip_from_view().inverse(),
        eye: translation,
        forward: (rotation * Vec3::NEG_Z).normalize(),
        orthographic,
        depth_from_clip,
    });
    if framebuffer.is_none_or(|f| f.width != camera.width || f.height != camera.height) {
        commands
            .entity(entity)
            .insert(Framebuffer::new(camera.width, camera.height));
    }
}
