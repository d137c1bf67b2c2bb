//! Where each light's shadow map looks (Williams 1978; FvDFH 16.4.4): a parallel projection
//! fitted to the scene's bounds for a directional light, a perspective face over the cone for
//! a Warn or spot light, a cube of six 90-degree faces for a point light, and for a one-sided
//! light (every area-light sample: it lights only the half space in front of it) one face
//! fitted to the scene when the scene lies wholly in front of it, else a hemicube (the cube
//! without its back face, as Cohen and Greenberg's form-factor hemicube).

use glam::{Mat3, Vec3};

use super::depth_map::{DepthFace, FaceProjection};
use crate::lighting::{LightKind, LightSource};

/// A face's field is widened by this many texels on each side, so the 2x2 filter near a cube
/// face's edge still reads its own face.
const OVERSCAN_TEXELS: f32 = 2.0;
/// The widest half-angle one perspective face covers before a cube (or hemicube) is used.
const MAX_SINGLE_FACE_DEGREES: f32 = 70.0;
/// Near plane of a perspective face as a fraction of the farthest scene point.
const NEAR_FRACTION: f32 = 1e-5;

/// How a light's faces are laid out.
#[derive(Clone, Debug, PartialEq)]
pub enum MapLayout {
    /// One face.
    Single,
    /// Six faces, +x, -x, +y, -y, +z, -z of `frame` (columns), around `origin`; absent faces
    /// (a hemicube's back) are `None`.
    Cube {
        /// The light's position.
        origin: Vec3,
        /// The cube's axes (columns).
        frame: Mat3,
    },
}

/// The faces of one light, not yet drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct MapFaces {
    /// Layout.
    pub layout: MapLayout,
    /// The faces (six for a cube, in layout order).
    pub faces: Vec<Option<DepthFace>>,
}

/// The scene's bounds (min, max), world space.
pub type Bounds = (Vec3, Vec3);

/// The eight corners of `bounds`.
fn corners((lo, hi): Bounds) -> [Vec3; 8] {
    std::array::from_fn(|k| {
        Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// The faces for `light` over a scene within `bounds`, with `size` texels across a single
/// face and `cube_size` across a cube face; `None` if the light cannot shadow anything (empty
/// bounds, or a light at the scene's scale of zero).
#[must_use]
pub fn fit_light(
    light: &LightSource,
    bounds: Bounds,
    size: u32,
    cube_size: u32,
) -> Option<MapFaces> {
    let (lo, hi) = bounds;
    if !(lo.cmple(hi).all() && lo.is_finite() && hi.is_finite()) {
        return None;
    }
    match light.kind {
        LightKind::Directional => directional(light, bounds, size),
        LightKind::Point => cube(light.position, Mat3::IDENTITY, bounds, cube_size, false),
        LightKind::Warn => {
            let cone = light
                .cos_cone
                .or(light.smooth.map(|(_, outer)| outer))
                .map(|c| c.clamp(-1.0, 1.0).acos().to_degrees());
            match cone {
                Some(d) if d <= MAX_SINGLE_FACE_DEGREES => {
                    let tan = d.to_radians().tan();
                    let near = near_plane(light.position, bounds)?;
                    let m = light.frame.transpose();
                    Some(single(light.position, m, tan, near, size))
                }
                _ => {
                    let one_sided = light.one_sided || cone.is_some_and(|d| d <= 90.0);
                    if one_sided && let Some(faces) = fitted_front(light, bounds, size) {
                        return Some(faces);
                    }
                    cube(light.position, light.frame, bounds, cube_size, one_sided)
                }
            }
        }
    }
}

/// The near plane for a light at `position` over `bounds`: a small fraction of the distance to
/// the farthest corner, so occluders at any scale keep their depth resolution.
fn near_plane(position: Vec3, bounds: Bounds) -> Option<f32> {
    let far = corners(bounds)
        .iter()
        .map(|c| (*c - position).length())
        .fold(0.0f32, f32::max);
    (far > 0.0 && far.is_finite()).then_some(NEAR_FRACTION * far)
}

/// One perspective face with rows `light_from_world` and half-angle tangent `tan`.
fn single(origin: Vec3, light_from_world: Mat3, tan: f32, near: f32, size: u32) -> MapFaces {
    let widen = 1.0 + 2.0 * OVERSCAN_TEXELS / size as f32;
    MapFaces {
        layout: MapLayout::Single,
        faces: vec![Some(DepthFace::new(
            origin,
            light_from_world,
            FaceProjection::Perspective {
                scale: 1.0 / (tan * widen),
                near,
            },
            size,
        ))],
    }
}

/// A one-sided light whose front half space holds the whole scene (every corner in front of
/// it, within the widest single face): one face along its beam fitted to the corners.
fn fitted_front(light: &LightSource, bounds: Bounds, size: u32) -> Option<MapFaces> {
    let m = light.frame.transpose();
    let mut tan = 0.0f32;
    for c in corners(bounds) {
        let l = m * (c - light.position);
        if l.z <= 0.0 {
            return None;
        }
        tan = tan.max(l.x.abs() / l.z).max(l.y.abs() / l.z);
    }
    if tan > MAX_SINGLE_FACE_DEGREES.to_radians().tan() {
        return None;
    }
    let near = near_plane(light.position, bounds)?;
    Some(single(light.position, m, tan.max(1e-6), near, size))
}

/// Six (or, `one_sided`, five: no face behind the beam) 90-degree faces around `origin`.
fn cube(origin: Vec3, frame: Mat3, bounds: Bounds, size: u32, one_sided: bool) -> Option<MapFaces> {
    let near = near_plane(origin, bounds)?;
    let widen = 1.0 + 2.0 * OVERSCAN_TEXELS / size as f32;
    let faces = (0..6)
        .map(|k| {
            let (axis, sign) = (k / 2, if k % 2 == 0 { 1.0 } else { -1.0 });
            if one_sided && axis == 2 && sign < 0.0 {
                return None;
            }
            let w = sign * frame.col(axis);
            let u = frame.col((axis + 1) % 3);
            let v = frame.col((axis + 2) % 3);
            let mut face = DepthFace::new(
                origin,
                Mat3::from_cols(u, v, w).transpose(),
                FaceProjection::Perspective {
                    scale: 1.0 / widen,
                    near,
                },
                size,
            );
            face.seamless = true;
            Some(face)
        })
        .collect();
    Some(MapFaces {
        layout: MapLayout::Cube { origin, frame },
        faces,
    })
}

/// The orthographic face of a directional light: the scene's bounds seen along the light's
/// direction of travel, square texels, a little depth margin on either side.
fn directional(light: &LightSource, bounds: Bounds, size: u32) -> Option<MapFaces> {
    let frame = light.frame;
    let m = Mat3::from_cols(frame.x_axis, frame.y_axis, frame.z_axis).transpose();
    let origin = 0.5 * (bounds.0 + bounds.1);
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for c in corners(bounds) {
        let l = m * (c - origin);
        lo = lo.min(l);
        hi = hi.max(l);
    }
    let extent = (hi - lo).max_element();
    if !(extent > 0.0 && extent.is_finite()) {
        return None;
    }
    let half = 0.5 * (hi.x - lo.x).max(hi.y - lo.y).max(1e-6 * extent);
    let widen = 1.0 + 2.0 * OVERSCAN_TEXELS / size as f32;
    let margin = 1e-3 * extent;
    Some(MapFaces {
        layout: MapLayout::Single,
        faces: vec![Some(DepthFace::new(
            origin,
            m,
            FaceProjection::Orthographic {
                centre: [0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y)],
                scale: 1.0 / (half * widen),
                near: lo.z - margin,
                range: (hi.z - lo.z) + 2.0 * margin,
            },
            size,
        ))],
    })
}

/// Which face of a cube around `origin` with axes `frame` sees `p`: the major axis of
/// `p - origin` in the cube's frame.
#[must_use]
#[inline]
pub fn cube_face(origin: Vec3, frame: &Mat3, p: Vec3) -> usize {
    let l = frame.transpose() * (p - origin);
    let a = l.abs();
    let (axis, value) = if a.x >= a.y && a.x >= a.z {
        (0, l.x)
    } else if a.y >= a.z {
        (1, l.y)
    } else {
        (2, l.z)
    };
    2 * axis + usize::from(value < 0.0)
}
