//! Primary rays (the seed's pseudocode (1)): from the centre of projection through a point of
//! the pixel, starting on the near plane and ending on the far plane, so the tracer sees what
//! the z-buffer pipelines' clipped view volume holds.

use foley_engine::accel::Ray;
use foley_engine::scene::View;
use glam::{Mat3A, Mat4, Vec3, Vec3A, Vec4};

/// Turns pixel positions into world-space rays for one view.
#[derive(Clone, Copy, Debug)]
pub struct PrimaryRays {
    view_from_clip: Mat4,
    /// The camera's rotation (`world_from_view` without its translation).
    rotation: Mat3A,
    width: f32,
    height: f32,
    /// Eye (perspective) position.
    pub eye: Vec3,
    /// Viewing direction.
    pub forward: Vec3,
    orthographic: bool,
}

impl PrimaryRays {
    /// For `view`.
    #[must_use]
    pub fn new(view: &View) -> Self {
        Self {
            view_from_clip: view.view_from_clip,
            rotation: view.world_from_view.matrix3,
            width: view.width as f32,
            height: view.height as f32,
            eye: view.eye,
            forward: view.forward,
            orthographic: view.orthographic,
        }
    }

    /// The clip-space point in view space, rotated to world axes but still relative to the
    /// eye: unprojecting through `clip_from_world`'s inverse instead would add the eye's
    /// position before the near plane's tiny offset, losing it when the eye is far from the
    /// world origin or znear is small.
    fn unproject(&self, x: f32, y: f32, z: f32) -> Option<Vec3> {
        let p = self.view_from_clip * Vec4::new(x, y, z, 1.0);
        (p.w.abs() > 0.0)
            .then(|| Vec3::from(self.rotation * Vec3A::from(p.truncate() / p.w)))
            .filter(|p| p.is_finite())
    }

    /// The ray through pixel position `(px, py)` (pixels from the top-left corner).
    #[must_use]
    pub fn ray(&self, px: f32, py: f32) -> Option<Ray> {
        let x = 2.0 * px / self.width - 1.0;
        let y = 1.0 - 2.0 * py / self.height;
        // Reversed depth: 1 on the near plane, 0 on the far one (at infinity without a far).
        // Both relative to the eye.
        let near = self.unproject(x, y, 1.0)?;
        let far = self.unproject(x, y, 0.0);
        let direction = if self.orthographic {
            self.forward
        } else {
            near
        };
        let t_max = match far {
            Some(f) if !self.orthographic || f != near => {
                let d = direction.normalize_or_zero();
                (f - near).dot(d).max(0.0)
            }
            _ => f32::INFINITY,
        };
        Ray::new(self.eye + near, direction, 0.0, t_max).ok()
    }

    /// Distance from the eye along the view axis (the depth cue's d).
    #[must_use]
    #[inline]
    pub fn view_depth(&self, point: Vec3) -> f32 {
        (point - self.eye).dot(self.forward)
    }
}
