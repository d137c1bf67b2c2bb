//! Lambert's diffuse reflection (FvDFH 16.1.2): proportional to `cos(theta) = N.L`.

use glam::Vec3;

/// `max(N.L, 0)` for unit `normal` and unit `to_light`.
#[must_use]
#[inline]
pub fn lambert(normal: Vec3, to_light: Vec3) -> f32 {
    normal.dot(to_light).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_law_and_cutoff() {
        let n = Vec3::Y;
        let l = Vec3::new(0.6, 0.8, 0.0);
        assert!((lambert(n, l) - 0.8).abs() < 1e-7);
        assert_eq!(lambert(n, Vec3::X), 0.0);
        assert_eq!(lambert(n, -l), 0.0);
    }
}
