//! `KHR_texture_transform`: an affine map of the texture coordinates before lookup,
//! `uv' = T(offset) R(rotation) S(scale) uv`, with glTF's rotation sense
//! (`[cos sin; -sin cos]`, counter-clockwise in the image as uv's v points down).

use glam::{Affine2, Mat2, Vec2};

/// The affine map from a mesh's texture coordinates to the texture's (identity by default).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvTransform(pub Affine2);

impl Default for UvTransform {
    fn default() -> Self {
        Self(Affine2::IDENTITY)
    }
}

impl UvTransform {
    /// From `KHR_texture_transform`'s offset, rotation (radians) and scale.
    #[must_use]
    pub fn new(offset: Vec2, rotation: f32, scale: Vec2) -> Self {
        let (s, c) = rotation.sin_cos();
        // Columns of R S: R = [c s; -s c] in row form.
        let linear = Mat2::from_cols(Vec2::new(c, -s) * scale.x, Vec2::new(s, c) * scale.y);
        Self(Affine2::from_mat2_translation(linear, offset))
    }

    /// Whether this is the identity (lookups skip it).
    #[must_use]
    pub fn is_identity(&self) -> bool {
        self.0 == Affine2::IDENTITY
    }

    /// A point (texture coordinates).
    #[must_use]
    #[inline(always)]
    pub fn point(&self, uv: Vec2) -> Vec2 {
        self.0.transform_point2(uv)
    }

    /// A difference of coordinates (a derivative): the linear part only.
    #[must_use]
    #[inline(always)]
    pub fn vector(&self, duv: Vec2) -> Vec2 {
        self.0.transform_vector2(duv)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_extension_matrices() {
        // The extension's reference: translation * rotation * scale as 3x3 matrices.
        let (offset, rotation, scale) = (Vec2::new(0.5, -0.25), 0.3f32, Vec2::new(2.0, 3.0));
        let t = UvTransform::new(offset, rotation, scale);
        let uv = Vec2::new(0.7, 0.2);
        let (s, c) = rotation.sin_cos();
        let scaled = uv * scale;
        let expected =
            Vec2::new(c * scaled.x + s * scaled.y, -s * scaled.x + c * scaled.y) + offset;
        assert!((t.point(uv) - expected).length() < 1e-6);
        assert!((t.vector(uv) - (expected - offset)).length() < 1e-6);
        assert!(UvTransform::default().is_identity());
    }
}
