//! The analytic form factor from a differential area to a polygon (Lambert 1760; FvDFH 16.13.2;
//! Baum, Rushmeier and Winget 1989): with `r_k` the vectors from the point to the polygon's
//! corners, `F_dA-P = (1 / 2 pi) sum_k beta_k (n . Gamma_k)`, `Gamma_k` the unit normal of the
//! plane through the point and edge k, `beta_k` the angle the edge subtends.
//!
//! Exact for an unoccluded polygon wholly above the point's tangent plane; the part below the
//! horizon is clipped away first, so any polygon may be given.

use glam::{DVec3, Vec3};

use super::edge_angle::edge_angle;

/// Corners a clipped polygon can have (a quad cut by one plane gains at most one).
const MAX_CORNERS: usize = 8;

/// Form factor from the differential area at `x` with unit normal `n` to the planar, convex
/// `polygon` (3 to 7 corners, either winding), in [0, 1]. Occlusion is not considered. A point
/// on the polygon's boundary (where the integrand is singular) gets a finite value: edges through
/// the point are skipped.
#[must_use]
pub fn point_to_polygon(x: Vec3, n: Vec3, polygon: &[Vec3]) -> f32 {
    debug_assert!(polygon.len() >= 3 && polygon.len() < MAX_CORNERS);
    let x = x.as_dvec3();
    let n = n.as_dvec3();
    // Clip to the hemisphere above the tangent plane (Sutherland-Hodgman, one plane).
    let mut r = [DVec3::ZERO; MAX_CORNERS];
    let mut len = 0;
    let m = polygon.len().min(MAX_CORNERS - 1);
    for i in 0..m {
        let a = polygon[i].as_dvec3() - x;
        let b = polygon[(i + 1) % m].as_dvec3() - x;
        let (da, db) = (a.dot(n), b.dot(n));
        if da >= 0.0 {
            r[len] = a;
            len += 1;
        }
        if (da >= 0.0) != (db >= 0.0) && len < MAX_CORNERS {
            let t = da / (da - db);
            r[len] = a + (b - a) * t;
            len += 1;
        }
    }
    if len < 3 {
        return 0.0;
    }
    let mut sum = 0.0f64;
    for k in 0..len {
        let (a, b) = (r[k], r[(k + 1) % len]);
        let cross = a.cross(b);
        let c = cross.length();
        // An edge through the point (or of no length) subtends nothing measurable.
        if c <= 1e-12 * a.length() * b.length() || c == 0.0 {
            continue;
        }
        let beta = edge_angle(c, a.dot(b));
        sum += beta * n.dot(cross) / c;
    }
    let f = (sum.abs() / (2.0 * std::f64::consts::PI)) as f32;
    if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Parallel, directly opposed `a x b` rectangles at distance `c` (Howell C-11).
#[must_use]
pub fn parallel_rectangles(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (x2, y2) = (x * x, y * y);
    2.0 / (std::f64::consts::PI * x * y)
        * ((((1.0 + x2) * (1.0 + y2)) / (1.0 + x2 + y2)).sqrt().ln()
            + x * (1.0 + y2).sqrt() * (x / (1.0 + y2).sqrt()).atan()
            + y * (1.0 + x2).sqrt() * (y / (1.0 + x2).sqrt()).atan()
            - x * x.atan()
            - y * y.atan())
}

/// Perpendicular rectangles sharing an edge of length `l`, from the one of width `w` to the one
/// of height `h` (Howell C-14).
#[must_use]
pub fn perpendicular_rectangles(l: f64, w: f64, h: f64) -> f64 {
    let (w, h) = (w / l, h / l);
    let (w2, h2) = (w * w, h * h);
    let s = (w2 + h2).sqrt();
    let log = ((1.0 + w2) * (1.0 + h2) / (1.0 + w2 + h2)).ln()
        + w2 * (w2 * (1.0 + w2 + h2) / ((1.0 + w2) * (w2 + h2))).ln()
        + h2 * (h2 * (1.0 + h2 + w2) / ((1.0 + h2) * (h2 + w2))).ln();
    (w * (1.0 / w).atan() + h * (1.0 / h).atan() - s * (1.0 / s).atan() + 0.25 * log)
        / (std::f64::consts::PI * w)
}

/// A differential area to a parallel, coaxial disk of radius `r` at distance `h` (Howell B-13):
/// `r^2 / (r^2 + h^2)`.
#[must_use]
pub fn differential_area_to_disk(r: f64, h: f64) -> f64 {
    r * r / (r * r + h * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(z: f32) -> [Vec3; 4] {
        [
            Vec3::new(0.0, 0.0, z),
            Vec3::new(1.0, 0.0, z),
            Vec3::new(1.0, 1.0, z),
            Vec3::new(0.0, 1.0, z),
        ]
    }

    #[test]
    fn closed_forms_match_the_catalogue_values() {
        assert!((parallel_rectangles(1.0, 1.0, 1.0) - 0.199_824_895_698_387_46).abs() < 1e-12);
        assert!((perpendicular_rectangles(1.0, 1.0, 1.0) - 0.200_043_776_075_403_16).abs() < 1e-12);
    }

    #[test]
    fn point_under_a_huge_square_sees_everything() {
        let big = [
            Vec3::new(-1e4, -1e4, 1.0),
            Vec3::new(1e4, -1e4, 1.0),
            Vec3::new(1e4, 1e4, 1.0),
            Vec3::new(-1e4, 1e4, 1.0),
        ];
        let f = point_to_polygon(Vec3::ZERO, Vec3::Z, &big);
        assert!((f - 1.0).abs() < 1e-3, "{f}");
    }

    #[test]
    fn point_to_square_corner_matches_the_closed_form() {
        // Howell B-3: a differential area below the corner of an a x b rectangle at distance c.
        let (a, b, c) = (1.0f64, 1.0f64, 1.0f64);
        let (x, y) = (a / c, b / c);
        let exact = 1.0 / (2.0 * std::f64::consts::PI)
            * (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
                + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan());
        let f = point_to_polygon(Vec3::ZERO, Vec3::Z, &square(1.0));
        assert!((f64::from(f) - exact).abs() < 1e-6, "{f} vs {exact}");
        // Either winding.
        let mut rev = square(1.0);
        rev.reverse();
        assert_eq!(point_to_polygon(Vec3::ZERO, Vec3::Z, &rev), f);
    }

    #[test]
    fn below_the_horizon_is_clipped_and_edges_are_not_singular() {
        // A wall standing on the point's tangent plane, half of it below.
        let wall = [
            Vec3::new(1.0, -1.0, -1.0),
            Vec3::new(1.0, 1.0, -1.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, -1.0, 1.0),
        ];
        let half = [
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(1.0, -1.0, 1.0),
        ];
        let f = point_to_polygon(Vec3::ZERO, Vec3::Z, &wall);
        assert!((f - point_to_polygon(Vec3::ZERO, Vec3::Z, &half)).abs() < 1e-7);
        // The point on the polygon's edge line: finite.
        let touching = point_to_polygon(Vec3::new(1.0, 0.0, 0.0), Vec3::Z, &half);
        assert!(touching.is_finite() && (0.0..=1.0).contains(&touching));
        // Wholly below: nothing.
        assert_eq!(point_to_polygon(Vec3::ZERO, Vec3::Z, &square(-1.0)), 0.0);
    }
}
