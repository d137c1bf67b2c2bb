//! Divide by w and map to the viewport: clip space to pixel coordinates (y down, pixel centres
//! at half-integers), depth z/w (reversed: 1 near, 0 far), 1/w for perspective correction and
//! the distance from the eye along the view axis (for depth cueing).

use crate::par;
use glam::Vec4;

/// A vertex after the divide by w.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScreenVertex {
    /// Pixel x, from the left edge.
    pub x: f32,
    /// Pixel y, from the top edge.
    pub y: f32,
    /// Depth z/w in [0, 1], 1 at the near plane.
    pub z: f32,
    /// 1/w (1 for orthographic).
    pub inv_w: f32,
    /// Distance from the eye along the view axis, metres.
    pub view_depth: f32,
}

/// How to recover the view-axis distance from a clip-space vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthFromClip {
    /// Perspective: the distance is w.
    Perspective,
    /// Orthographic: the distance is `far - z (far - near)`.
    Orthographic {
        /// Near plane distance.
        znear: f32,
        /// Far plane distance.
        zfar: f32,
    },
}

/// Maps every clip-space vertex to the viewport (vertices outside the volume map to garbage
/// that no emitted triangle references).
pub fn map_to_viewport(
    clip: &[Vec4],
    width: u32,
    height: u32,
    depth: DepthFromClip,
    out: &mut Vec<ScreenVertex>,
) {
    let (hw, hh) = (0.5 * width as f32, 0.5 * height as f32);
    out.clear();
    par::extend_mapped(clip.len(), out, clip, |c| {
        let inv_w = if c.w != 0.0 { 1.0 / c.w } else { 0.0 };
        let (xn, yn, zn) = (c.x * inv_w, c.y * inv_w, c.z * inv_w);
        let view_depth = match depth {
            DepthFromClip::Perspective => c.w,
            DepthFromClip::Orthographic { znear, zfar } => zfar - zn * (zfar - znear),
        };
        ScreenVertex {
            x: (xn + 1.0) * hw,
            y: (1.0 - yn) * hh,
            z: zn,
            inv_w,
            view_depth,
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_map_to_image_corners() {
        let mut out = Vec::new();
        map_to_viewport(
            &[
                Vec4::new(-2.0, 2.0, 1.0, 2.0),
                Vec4::new(1.0, -1.0, 0.0, 1.0),
            ],
            200,
            100,
            DepthFromClip::Perspective,
            &mut out,
        );
        assert_eq!(
            (out[0].x, out[0].y, out[0].z, out[0].inv_w),
            (0.0, 0.0, 0.5, 0.5)
        );
        assert_eq!((out[1].x, out[1].y), (200.0, 100.0));
        assert_eq!(out[0].view_depth, 2.0);
    }
}
