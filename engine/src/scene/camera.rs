//! Cameras: a projection plus its own render target (so one world can hold several views).

use bevy_ecs::prelude::*;
use glam::{Mat4, Vec4};

/// The camera's projection (glTF conventions: looks down local -Z, +Y up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Perspective with vertical field of view `yfov` (radians); the horizontal extent follows the
    /// image aspect. `zfar = None` is an infinite far plane.
    Perspective {
        /// Vertical field of view, radians, in (0, pi).
        yfov: f32,
        /// Near plane distance, > 0.
        znear: f32,
        /// Far plane distance, > znear, or infinite.
        zfar: Option<f32>,
    },
    /// Orthographic with half-extents `xmag`, `ymag` (metres).
    Orthographic {
        /// Half-width of the view volume (used when the image aspect matches; see `clip_from_view`).
        xmag: f32,
        /// Half-height of the view volume.
        ymag: f32,
        /// Near plane distance (>= 0 in front, may be negative).
        znear: f32,
        /// Far plane distance, > znear.
        zfar: f32,
    },
}

/// A view of the world. Its entity's `GlobalTransform` is `world_from_view`.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
#[require(crate::scene::Transform)]
pub struct Camera {
    /// The projection.
    pub projection: Projection,
    /// Render target width, pixels.
    pub width: u32,
    /// Render target height, pixels.
    pub height: u32,
    /// Cameras render in increasing order; the CLI renders the first.
    pub order: i32,
}

impl Camera {
    /// Image aspect, width / height.
    #[must_use]
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }

    /// The camera with every distance of its projection multiplied by `s` (a scaled camera
    /// node): near, far and the orthographic half-extents; angles are unchanged.
    #[must_use]
    pub fn scaled(&self, s: f32) -> Self {
        let projection = match self.projection {
            Projection::Perspective { yfov, znear, zfar } => Projection::Perspective {
                yfov,
                znear: znear * s,
                zfar: zfar.map(|f| f * s),
            },
            Projection::Orthographic {
                xmag,
                ymag,
                znear,
                zfar,
            } => Projection::Orthographic {
                xmag: xmag * s,
                ymag: ymag * s,
                znear: znear * s,
                zfar: zfar * s,
            },
        };
        Self {
            projection,
            ..*self
        }
    }

    /// Whether the projection is orthographic (V is the same everywhere).
    #[must_use]
    pub fn is_orthographic(&self) -> bool {
        matches!(self.projection, Projection::Orthographic { .. })
    }

    /// `clip_from_view` with a reversed depth range: after the divide by w, depth is 1 at the
    /// near plane and 0 at the far plane (0 at infinity when `zfar` is `None`). Reversed depth
    /// keeps float precision where perspective crowds it; clipping is `0 <= z <= w`.
    ///
    /// Perspective keeps `yfov`; the horizontal half-extent is `tan(yfov/2) * aspect`.
    /// Orthographic keeps `ymag` and widens or narrows x with the aspect unless `xmag/ymag` equals
    /// it (glTF's xmag is a hint: the image aspect wins so pixels stay square).
    #[must_use]
    pub fn clip_from_view(&self) -> Mat4 {
        let aspect = self.aspect();
        match self.projection {
            Projection::Perspective { yfov, znear, zfar } => {
                let f = 1.0 / (0.5 * yfov).tan();
                // z_clip = a z_view + b w_view, w_clip = -z_view; z/w = near at near, far -> 0.
                let (a, b) = match zfar {
                    Some(far) => {
                        let a = znear / (far - znear);
                        (a, far * a)
                    }
                    None => (0.0, znear),
                };
                Mat4::from_cols(
                    Vec4::new(f / aspect, 0.0, 0.0, 0.0),
                    Vec4::new(0.0, f, 0.0, 0.0),
                    Vec4::new(0.0, 0.0, a, -1.0),
                    Vec4::new(0.0, 0.0, b, 0.0),
                )
            }
            Projection::Orthographic {
                ymag, znear, zfar, ..
            } => {
                let xmag = ymag * aspect;
                // z_ndc = (z_view + far) / (far - near): 1 at -near, 0 at -far.
                let r = 1.0 / (zfar - znear);
                Mat4::from_cols(
                    Vec4::new(1.0 / xmag, 0.0, 0.0, 0.0),
                    Vec4::new(0.0, 1.0 / ymag, 0.0, 0.0),
                    Vec4::new(0.0, 0.0, r, 0.0),
                    Vec4::new(0.0, 0.0, zfar * r, 1.0),
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn ndc(m: Mat4, p: Vec3) -> Vec3 {
        let c = m * p.extend(1.0);
        c.truncate() / c.w
    }

    #[test]
    fn perspective_depth_is_reversed() {
        let cam = Camera {
            projection: Projection::Perspective {
                yfov: 1.0,
                znear: 0.1,
                zfar: Some(10.0),
            },
            width: 100,
            height: 100,
            order: 0,
        };
        let m = cam.clip_from_view();
        assert!((ndc(m, Vec3::new(0.0, 0.0, -0.1)).z - 1.0).abs() < 1e-6);
        assert!(ndc(m, Vec3::new(0.0, 0.0, -10.0)).z.abs() < 1e-6);
        let top = ndc(m, Vec3::new(0.0, (0.5f32).tan(), -1.0));
        assert!((top.y - 1.0).abs() < 1e-6);
    }

    #[test]
    fn orthographic_depth_is_reversed() {
        let cam = Camera {
            projection: Projection::Orthographic {
                xmag: 2.0,
                ymag: 2.0,
                znear: 1.0,
                zfar: 5.0,
            },
            width: 10,
            height: 10,
            order: 0,
        };
        let m = cam.clip_from_view();
        assert!((ndc(m, Vec3::new(2.0, -2.0, -1.0)) - Vec3::new(1.0, -1.0, 1.0)).length() < 1e-6);
        assert!(ndc(m, Vec3::new(0.0, 0.0, -5.0)).z.abs() < 1e-6);
    }
}
