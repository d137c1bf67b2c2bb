//! The angle an edge subtends at a point, `atan2(|a x b|, a . b)` in [0, pi], as a polynomial.
//!
//! The analytic form factor ([`super::form_factor::point_to_polygon`]) takes one such angle per
//! edge, and hierarchical radiosity evaluates it for every receiving point of every link: libm's
//! correctly rounded `atan2` was a fifth of the 10^5-element solve. Octant reduction to
//! `[0, tan(pi/8)]` and an odd degree-15 least-squares fit keep the error under 1e-12 radians,
//! far below the f32 the factor is returned in.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// `tan(pi / 8)`: above it, `atan t = pi/4 + atan((t - 1) / (t + 1))`.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// `atan(t) / t` as a polynomial in `t^2` on `[0, tan(pi/8)]` (fitted at 4,000 Chebyshev nodes).
const ATAN_OVER_T: [f64; 8] = [
    0.999_999_999_999_708_9,
    -0.333_333_332_930_282_4,
    0.199_999_942_995_828_13,
    -0.142_854_256_390_890_47,
    0.111_040_617_470_385_34,
    -0.089_974_537_792_761_02,
    0.069_941_360_278_148_76,
    -0.037_976_475_995_294_835,
];

/// `atan t` for `|t| <= tan(pi/8)`. Horner without `mul_add`: without the FMA target feature
/// that is a libm call.
#[inline]
fn atan_small(t: f64) -> f64 {
    let u = t * t;
    let p = ATAN_OVER_T.iter().rev().fold(0.0f64, |acc, &c| acc * u + c);
    t * p
}

/// `atan t` for `t` in `[0, 1]`.
#[inline]
fn atan_unit(t: f64) -> f64 {
    if t > TAN_PI_8 {
        FRAC_PI_4 + atan_small((t - 1.0) / (t + 1.0))
    } else {
        atan_small(t)
    }
}

/// `atan2(y, x)` for `y >= 0` (the sine-like part is a length): in `[0, pi]`; 0 at the origin.
#[inline]
#[must_use]
pub fn edge_angle(y: f64, x: f64) -> f64 {
    let ax = x.abs();
    let a = if y <= ax {
        if ax == 0.0 {
            return 0.0;
        }
        atan_unit(y / ax)
    } else {
        FRAC_PI_2 - atan_unit(ax / y)
    };
    if x < 0.0 { PI - a } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_libm_over_the_half_plane() {
        let mut worst = 0.0f64;
        // Every direction of the upper half plane, finely, and lengths over 24 decades.
        for k in 0..=200_000 {
            let theta = PI * f64::from(k) / 200_000.0;
            for scale in [1e-12, 1e-3, 1.0, 7.5e4, 1e12] {
                let (y, x) = (scale * theta.sin().max(0.0), scale * theta.cos());
                worst = worst.max((edge_angle(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 1e-12, "worst error {worst:e} rad");
        // The octant boundaries and the axes exactly where libm is exact.
        assert_eq!(edge_angle(0.0, 1.0), 0.0);
        assert!((edge_angle(0.0, -1.0) - PI).abs() < 1e-15);
        assert!((edge_angle(1.0, 0.0) - FRAC_PI_2).abs() < 1e-15);
        assert!((edge_angle(1.0, 1.0) - FRAC_PI_4).abs() < 1e-15);
        assert_eq!(edge_angle(0.0, 0.0), 0.0);
    }

    #[test]
    fn is_monotone_in_the_direction() {
        // The form factor's sign rests on beta growing with the angle: no dips at octant seams.
        let mut last = -1.0;
        for k in 0..=100_000 {
            let theta = PI * f64::from(k) / 100_000.0;
            let b = edge_angle(theta.sin().max(0.0), theta.cos());
            assert!(b >= last, "dip at {theta}: {b} < {last}");
            last = b;
        }
    }
}
