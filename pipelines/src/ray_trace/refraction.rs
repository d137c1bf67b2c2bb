//! Mirror reflection and Snell's law (FvDFH 16.12.1, eq. 16.27-16.30), with total internal
//! reflection past the critical angle, and the stack of media a ray is inside (nested
//! dielectrics: the index on the far side of an exit is that of the medium around the object
//! left, not always air).

use glam::Vec3;

/// `R = D - 2 (N.D) N`: the mirror direction of unit `d` about unit `n`.
#[must_use]
#[inline]
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * n.dot(d) * n
}

/// The refracted direction of unit `d` through a surface with unit normal `n` facing the
/// incoming ray (`n.d < 0`), from index `eta_i` into `eta_t`; `None` on total internal
/// reflection (`sin theta_t > 1`).
///
/// `T = eta_r D + (eta_r cos theta_i - cos theta_t) N`, `eta_r = eta_i / eta_t`,
/// `cos theta_t = sqrt(1 - eta_r^2 (1 - cos^2 theta_i))`.
#[must_use]
#[inline]
pub fn refract(d: Vec3, n: Vec3, eta_i: f32, eta_t: f32) -> Option<Vec3> {
    let eta_r = eta_i / eta_t;
    let cos_i = (-n.dot(d)).clamp(0.0, 1.0);
    let sin2_t = eta_r * eta_r * (1.0 - cos_i * cos_i).max(0.0);
    if sin2_t > 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((eta_r * d + (eta_r * cos_i - cos_t) * n).normalize())
}

/// Deepest nesting of media tracked (deeper entries are dropped, the outermost kept).
pub const MAX_MEDIA: usize = 8;

/// The media a ray is inside, innermost last: (object, index of refraction).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Media {
    entries: [(u32, f32); MAX_MEDIA],
    len: u8,
}

impl Media {
    /// The index of the medium the ray travels in (1 outside everything).
    #[must_use]
    #[inline]
    pub fn current(&self) -> f32 {
        if self.len == 0 {
            1.0
        } else {
            self.entries[self.len as usize - 1].1
        }
    }

    /// After entering `object` of index `eta`.
    #[must_use]
    #[inline]
    pub fn enter(mut self, object: u32, eta: f32) -> Self {
        if (self.len as usize) < MAX_MEDIA {
            self.entries[self.len as usize] = (object, eta);
            self.len += 1;
        }
        self
    }

    /// After leaving `object`: its innermost entry removed (a ray that starts inside an
    /// object it was never seen entering leaves into the medium around it).
    #[must_use]
    #[inline]
    pub fn leave(mut self, object: u32) -> Self {
        let n = self.len as usize;
        if let Some(i) = self.entries[..n].iter().rposition(|e| e.0 == object) {
            self.entries.copy_within(i + 1..n, i);
            self.len -= 1;
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snell_holds() {
        let n = Vec3::Y;
        for deg in [0.0f32, 10.0, 30.0, 60.0, 89.0] {
            let th = deg.to_radians();
            let d = Vec3::new(th.sin(), -th.cos(), 0.0);
            let t = refract(d, n, 1.0, 1.5).unwrap();
            let sin_t = t.x;
            assert!((1.0 * th.sin() - 1.5 * sin_t).abs() < 1e-5, "{deg}");
            assert!(t.y < 0.0 && (t.length() - 1.0).abs() < 1e-5);
        }
        // eta = 1: no bend.
        let d = Vec3::new(0.6, -0.8, 0.0);
        assert!((refract(d, n, 1.3, 1.3).unwrap() - d).length() < 1e-6);
    }

    #[test]
    fn critical_angle_switches_to_total_internal_reflection() {
        let n = Vec3::Y;
        for eta in [1.5f32, 3.34] {
            let critical = (1.0 / eta).asin();
            let below = critical - 1e-3;
            let above = critical + 1e-3;
            let dir = |th: f32| Vec3::new(th.sin(), -th.cos(), 0.0);
            assert!(refract(dir(below), n, eta, 1.0).is_some(), "eta {eta}");
            assert!(refract(dir(above), n, eta, 1.0).is_none(), "eta {eta}");
        }
    }

    #[test]
    fn reflect_mirrors() {
        let r = reflect(Vec3::new(1.0, -1.0, 0.0).normalize(), Vec3::Y);
        assert!((r - Vec3::new(1.0, 1.0, 0.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn nested_media() {
        let m = Media::default().enter(1, 1.5).enter(2, 1.33);
        assert_eq!(m.current(), 1.33);
        assert_eq!(m.leave(2).current(), 1.5);
        // Leaving the outer object first (overlapping volumes) keeps the inner one.
        assert_eq!(m.leave(1).current(), 1.33);
        assert_eq!(m.leave(2).leave(1).current(), 1.0);
        // Leaving what was never entered: outside.
        assert_eq!(Media::default().leave(7).current(), 1.0);
    }
}
