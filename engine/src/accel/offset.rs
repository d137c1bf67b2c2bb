//! Robust secondary-ray origins. A hit point computed in f32 is off the true surface by a few
//! ulps of its coordinates; offsetting it along the geometric normal by a conservative bound on
//! that error (PBRT 3.9.5, the same idea as Waechter and Binder, Ray Tracing Gems ch. 6) puts
//! the origin strictly on the side the ray leaves, whatever the scene's scale or distance from
//! the origin. A fixed epsilon is either too small far away (acne) or too large up close (leaks).

use glam::Vec3;

/// `gamma(n) = n u / (1 - n u)`, u the f32 unit roundoff (PBRT 3.9.1).
#[must_use]
#[inline]
pub const fn gamma(n: u32) -> f32 {
    let u = f32::EPSILON * 0.5;
    (n as f32 * u) / (1.0 - n as f32 * u)
}

/// Error bound, per component, of the point `b0 p0 + b1 p1 + b2 p2` computed in f32 from
/// barycentric coordinates (PBRT 3.9.4).
#[must_use]
#[inline]
pub fn point_error(p: [Vec3; 3], b: [f32; 3]) -> Vec3 {
    ((p[0] * b[0]).abs() + (p[1] * b[1]).abs() + (p[2] * b[2]).abs()) * gamma(7)
}

/// The next f32 above `v` (towards +infinity).
#[must_use]
#[inline]
fn next_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    f32::from_bits(if v >= 0.0 { bits + 1 } else { bits - 1 })
}

/// The next f32 below `v`.
#[must_use]
#[inline]
fn next_down(v: f32) -> f32 {
    -next_up(-v)
}

/// `point` moved off its surface (geometric unit normal `normal`, error bound `error`) to the
/// side `direction` leaves on; each coordinate is then rounded away from the surface, so the
/// bound holds after the addition too.
#[must_use]
#[inline]
pub fn offset_ray_origin(point: Vec3, error: Vec3, normal: Vec3, direction: Vec3) -> Vec3 {
    let d = normal.abs().dot(error);
    let side = if direction.dot(normal) < 0.0 {
        -normal
    } else {
        normal
    };
    let mut out = point + side * d;
    // Rounded away from the surface, at least one ulp along the normal even where the bound is
    // 0 (a coordinate the plane holds exactly).
    for i in 0..3 {
        if side[i] > 0.0 {
            out[i] = next_up(out[i]);
        } else if side[i] < 0.0 {
            out[i] = next_down(out[i]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_moves_to_the_leaving_side() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let b = [0.2, 0.3, 0.5];
        let hit = p[0] * b[0] + p[1] * b[1] + p[2] * b[2];
        let e = point_error(p, b);
        let up = offset_ray_origin(hit, e, Vec3::Z, Vec3::new(0.3, 0.0, 1.0));
        let down = offset_ray_origin(hit, e, Vec3::Z, Vec3::new(0.3, 0.0, -1.0));
        assert!(up.z > 0.0 && down.z < 0.0);
        // The offset is a few ulps of the coordinates, not a fixed epsilon.
        assert!(up.z < 1e-6);
    }

    #[test]
    fn offset_scales_with_magnitude() {
        for scale in [1e-4f32, 1.0, 1e6] {
            let p = [Vec3::ZERO, Vec3::X, Vec3::Y].map(|v| (v + Vec3::splat(1.0)) * scale);
            let b = [1.0 / 3.0; 3];
            let e = point_error(p, b);
            let o = offset_ray_origin(p[0], e, Vec3::Z, Vec3::Z);
            let d = o.z - p[0].z;
            assert!(d > 0.0 && d < scale * 1e-5, "scale {scale}: offset {d}");
        }
    }

    #[test]
    fn next_float() {
        assert!(next_up(1.0) > 1.0 && next_down(1.0) < 1.0);
        assert!(next_up(0.0) > 0.0 && next_down(0.0) < 0.0);
        assert!(next_up(-0.0) > 0.0);
    }
}
