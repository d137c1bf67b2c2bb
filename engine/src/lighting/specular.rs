//! Specular reflection (FvDFH 16.1.4): Phong's `(R.V)^n` and the halfway vector's `(N.H)^n`.

use glam::Vec3;

use crate::raster::LANES;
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
    if c <= 0.0 {
        0.0
    } else if let Some(e) = whole_exponent(n) {
        let mut p = [c.min(1.0)];
        squarings(&mut p, e);
        p[0]
    } else {
        c.min(1.0).powf(n)
    }
}

/// [`power`] at each lane, bit for bit: the per-pixel lane shaders' form.
#[must_use]
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
#[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
pub fn power_lanes(c: [f32; LANES], n: f32) -> [f32; LANES] {
    let mut p = [0.0f32; LANES];
    for l in 0..LANES {
        // f32::min(c, 1) as a select: NaN gives 1 in both.
        p[l] = if c[l] < 1.0 { c[l] } else { 1.0 };
    }
    match whole_exponent(n) {
        Some(e) => squarings(&mut p, e),
        None => {
            for p in &mut p {
                *p = p.powf(n);
            }
        }
    }
    for l in 0..LANES {
        p[l] = if c[l] <= 0.0 { 0.0 } else { p[l] };
    }
    p
}

/// A whole exponent up to 2^16 (the usual `n`), taken by squaring: a few multiplies that run
/// in lanes, where `powf` is a call per value.
#[inline(always)]
fn whole_exponent(n: f32) -> Option<u32> {
    ((0.0..=65_536.0).contains(&n) && n == n.trunc()).then_some(n as u32)
}

/// `b^e` in place at each element by repeated squaring (one order of multiplies, so a lane
/// and a scalar give the same bits).
#[inline(always)]
fn squarings<const K: usize>(b: &mut [f32; K], mut e: u32) {
    let mut r = [1.0f32; K];
    while e != 0 {
        if e & 1 == 1 {
            for (r, b) in r.iter_mut().zip(b.iter()) {
                *r *= *b;
            }
        }
        e >>= 1;
        if e != 0 {
            for b in b.iter_mut() {
                *b *= *b;
            }
        }
    }
    *b = r;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_exponents_by_squaring_stay_within_ulps_of_powf_and_lanes_match() {
        // c^n by squaring against f64's powf: each squaring doubles the relative error so far
        // and adds one rounding (2^-24), and each product adds its own: at most n 2^-23 (for
        // the usual n = 32, 4 10^-6; the highlight's 8-bit code is 1/255).
        let mut c = 0.013f32;
        for n in [0.0f32, 1.0, 2.0, 3.0, 5.0, 20.0, 32.0, 127.0, 4096.0] {
            for _ in 0..200 {
                c = (c * 1.618 + 0.137).fract().max(1e-3);
                let exact = f64::from(c).powf(f64::from(n));
                let got = f64::from(power(c, n));
                assert!(
                    (got - exact).abs() <= f64::from(n.max(1.0)) * 2f64.powi(-23) * exact + 1e-30,
                    "{c}^{n}: {got} vs {exact}"
                );
            }
        }
        let c = [0.5, -0.1, 0.0, 1.5, f32::NAN, 0.999, 1e-3, 0.25];
        for n in [0.0f32, 7.0, 32.0, 2.5, 1e6] {
            let lanes = power_lanes(c, n);
            for l in 0..LANES {
                assert_eq!(lanes[l].to_bits(), power(c[l], n).to_bits(), "{}^{n}", c[l]);
            }
        }
        // Non-positive is 0, NaN and past 1 are clamped to 1 first.
        assert_eq!(power(-0.1, 32.0), 0.0);
        assert_eq!(power(f32::NAN, 32.0), 1.0);
        assert_eq!(power(1.5, 32.0), 1.0);
    }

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
