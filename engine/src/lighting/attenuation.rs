//! Light-source attenuation f_att (FvDFH 16.1.3).

use crate::scene::Attenuation;

impl Attenuation {
    /// f_att at distance `d` (metres, >= 0).
    ///
    /// The chapter's form is clamped at 1 so a light near the surface does not blow up; the
    /// physical form bounds `d` below by [`Attenuation::MIN_DISTANCE`] instead.
    #[must_use]
    #[inline]
    pub fn factor(&self, d: f32) -> f32 {
        match *self {
            Attenuation::Chapter { c1, c2, c3 } => {
                let denom = c1 + c2 * d + c3 * d * d;
                // A non-positive denominator (all c zero at d = 0) means "no attenuation".
                if denom > 1.0 { 1.0 / denom } else { 1.0 }
            }
            Attenuation::InverseSquare => {
                let d = d.max(Self::MIN_DISTANCE);
                1.0 / (d * d)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chapter_form_is_clamped_at_one() {
        let a = Attenuation::Chapter {
            c1: 0.5,
            c2: 0.0,
            c3: 1.0,
        };
        assert_eq!(a.factor(0.0), 1.0);
        assert_eq!(a.factor(1e-9), 1.0);
        assert!((a.factor(2.0) - 1.0 / 4.5).abs() < 1e-7);
    }

    #[test]
    fn inverse_square_is_bounded_at_zero_distance() {
        let a = Attenuation::InverseSquare;
        assert!((a.factor(2.0) - 0.25).abs() < 1e-7);
        let at_zero = a.factor(0.0);
        assert!(at_zero.is_finite());
        assert_eq!(at_zero, a.factor(Attenuation::MIN_DISTANCE));
        // Very far: tiny but not NaN or negative.
        let far = a.factor(1e18);
        assert!(far >= 0.0 && far.is_finite());
    }
}
