//! A ray, validated before it reaches the BVH: obvhs asserts (and its node test misbehaves) on
//! NaN or infinite components, so a bad ray is refused here with a reason.

use glam::Vec3;

/// A ray `origin + t direction`, `t` in `[t_min, t_max]`, with a unit direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Origin, world space (relative to the world origin).
    pub origin: Vec3,
    /// Unit direction.
    pub direction: Vec3,
    /// Nearest accepted distance (>= 0).
    pub t_min: f32,
    /// Farthest accepted distance (may be infinite).
    pub t_max: f32,
}

/// Why a ray was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RayError {
    /// The origin has a NaN or infinite component.
    #[error("ray origin is not finite")]
    Origin,
    /// The direction is zero, NaN or infinite.
    #[error("ray direction is zero or not finite")]
    Direction,
    /// `t_min` is negative or NaN, or `t_max < t_min`.
    #[error("ray interval is empty or not a number")]
    Interval,
}

impl Ray {
    /// A ray from `origin` along `direction` (normalised here) over `[t_min, t_max]`.
    ///
    /// # Errors
    /// If the origin or direction is not finite, the direction is zero, or the interval is
    /// empty.
    pub fn new(origin: Vec3, direction: Vec3, t_min: f32, t_max: f32) -> Result<Self, RayError> {
        if !origin.is_finite() {
            return Err(RayError::Origin);
        }
        // Scale by the largest component first: the squared length of a tiny direction would
        // underflow to 0, of a huge one overflow.
        let largest = direction.abs().max_element();
        if !(largest.is_finite() && largest > 0.0) {
            return Err(RayError::Direction);
        }
        let direction = (direction / largest).normalize();
        if !direction.is_finite() {
            return Err(RayError::Direction);
        }
        if !(t_min >= 0.0 && t_max >= t_min) {
            return Err(RayError::Interval);
        }
        Ok(Self {
            origin,
            direction,
            t_min,
            t_max,
        })
    }

    /// The point at distance `t`.
    #[must_use]
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.direction * t
    }

    /// The obvhs form of the ray, with true reciprocal directions, as the sorted walk takes
    /// them: a zero component gives an infinite one, so a ray lying in a box face's plane
    /// sees that slab as unbounded (a finite stand-in such as obvhs's `safe_inverse` makes it
    /// an exit at ~0 and culls the box); the 0 x inf lanes are NaN, which
    /// [`super::node::child_hits`]' min and max drop (the conservative side).
    #[must_use]
    #[inline]
    pub fn to_obvhs(&self) -> obvhs::ray::Ray {
        obvhs::ray::Ray {
            origin: self.origin.into(),
            direction: self.direction.into(),
            inv_direction: glam::Vec3A::ONE / glam::Vec3A::from(self.direction),
            tmin: self.t_min,
            tmax: self.t_max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_bad_rays() {
        let o = Vec3::ZERO;
        assert_eq!(
            Ray::new(Vec3::NAN, Vec3::X, 0.0, 1.0),
            Err(RayError::Origin)
        );
        assert_eq!(Ray::new(o, Vec3::ZERO, 0.0, 1.0), Err(RayError::Direction));
        assert_eq!(
            Ray::new(o, Vec3::new(f32::NAN, 0.0, 1.0), 0.0, 1.0),
            Err(RayError::Direction)
        );
        assert_eq!(
            Ray::new(o, Vec3::splat(f32::INFINITY), 0.0, 1.0),
            Err(RayError::Direction)
        );
        assert_eq!(Ray::new(o, Vec3::X, 2.0, 1.0), Err(RayError::Interval));
        assert_eq!(Ray::new(o, Vec3::X, f32::NAN, 1.0), Err(RayError::Interval));
        let r = Ray::new(o, Vec3::new(3.0, 0.0, 4.0), 0.0, f32::INFINITY).unwrap();
        assert!((r.direction.length() - 1.0).abs() < 1e-6);
        // Tiny but non-zero directions are fine (normalised).
        assert!(Ray::new(o, Vec3::splat(1e-30), 0.0, 1.0).is_ok());
    }

    #[test]
    fn obvhs_reciprocals_are_true_ones() {
        let r = Ray::new(Vec3::ZERO, Vec3::new(0.0, -0.0, 1.0), 0.0, 1.0).unwrap();
        let o = r.to_obvhs();
        assert_eq!(o.inv_direction.x, f32::INFINITY);
        assert_eq!(o.inv_direction.y, f32::NEG_INFINITY);
        assert_eq!(o.inv_direction.z, 1.0);
    }
}
