//! Specular reflection (FvDFH 16.1.4): Phong's `(R.V)^n` and the halfway vector's `(N.H)^n`.

use glam::Vec3;

use crate::scene::SpecularModel;

/// Phong's specular term `max(R.V, 0)^n`, `R = 2N(N.L) - L` (all unit vectors; V towards the eye).
#[must_use]
#[inline]
pub fn phong_specular(normal: Vec3, to_light: Vec3, to_eye: Vec3, n: f32) -> f32 {
    let reflected = 2.0 * normal.dot(to_light) * normal - to_light;
    power(reflected.dot(to_eye), n)
}

/// The halfway-vector term `max(N.H, 0)^n`, `H = (L + V)/|L + V|`. When L and V are opposite,
/// H is undefined and the term is 0 (the light is behind the view direction's mirror).
#[must_use]
#[inline]
pub fn halfway_specular(normal: Vec3, to_light: Vec3, to_eye: Vec3, n: f32) -> f32 {
    match (to_light + to_eye).try_normalize() {
        Some(halfway) => power(normal.dot(halfway), n),
        None => 0.0,
    }
}

/// The material's specular term.
#[must_use]
#[inline]
pub fn specular_term(
    model: SpecularModel,
    normal: Vec3,
    to_light: Vec3,
    to_eye: Vec3,
    n: f32,
) -> f32 {
    match model {
        SpecularModel::Phong => phong_specular(normal, to_light, to_eye, n),
        SpecularModel::Halfway => halfway_specular(normal, to_light, to_eye, n),
    }
}

/// `max(c, 0)^n`, with `c` clamped to 1 so rounding never makes it exceed 1 (n in the
/// thousands would amplify it).
#[inline]
fn power(c: f32, n: f32) -> f32 {
    if c <= 0.0 { 0.0 } else { c.min(1.0).powf(n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_direction_gives_one() {
        let n = Vec3::Y;
        let l = Vec3::new(1.0, 1.0, 0.0).normalize();
        let v = Vec3::new(-1.0, 1.0, 0.0).normalize();
        assert!((phong_specular(n, l, v, 50.0) - 1.0).abs() < 1e-5);
        assert!((halfway_specular(n, l, v, 50.0) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn closed_form_off_mirror() {
        // L at 45 deg, V straight up: R.V = cos 45, N.H = cos 22.5.
        let n = Vec3::Y;
        let l = Vec3::new(1.0, 1.0, 0.0).normalize();
        let v = Vec3::Y;
        let c45 = std::f32::consts::FRAC_1_SQRT_2;
        assert!((phong_specular(n, l, v, 3.0) - c45.powi(3)).abs() < 1e-6);
        let c22 = (std::f32::consts::PI / 8.0).cos();
        assert!((halfway_specular(n, l, v, 3.0) - c22.powi(3)).abs() < 1e-6);
    }

    #[test]
    fn at_and_past_zero_is_zero() {
        let n = Vec3::Y;
        let l = Vec3::new(1.0, 1.0, 0.0).normalize();
        // V perpendicular to R: R.V = 0 exactly.
        let v = Vec3::new(1.0, 1.0, 0.0).normalize();
        assert_eq!(phong_specular(n, l, v, 1.0), 0.0);
        // V past the cut-off.
        assert_eq!(
            phong_specular(n, l, Vec3::new(1.0, 0.2, 0.0).normalize(), 10.0),
            0.0
        );
        // L and V opposite: no halfway vector.
        assert_eq!(halfway_specular(n, Vec3::X, -Vec3::X, 10.0), 0.0);
    }

    #[test]
    fn huge_exponent_stays_finite() {
        let n = Vec3::Y;
        let l = Vec3::new(0.001, 1.0, 0.0).normalize();
        let v = Vec3::new(-0.001, 1.0, 0.0).normalize();
        let s = phong_specular(n, l, v, 1e4);
        assert!(s.is_finite() && (0.0..=1.0).contains(&s));
        assert!((phong_specular(n, l, Vec3::new(-0.2, 1.0, 0.0).normalize(), 1e4)).abs() < 1e-30);
        assert!((phong_specular(n, Vec3::Y, Vec3::Y, 1e4) - 1.0).abs() < 1e-6);
    }
}
