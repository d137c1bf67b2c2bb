//! One bicubic Bezier patch (FvDFH 11.3.5): `P(u, v) = sum_i sum_j B_i(u) B_j(v) P_ij` over the
//! cubic Bernstein polynomials, with its partial derivatives P_u, P_v and the normal
//! `N = P_u x P_v`.

use glam::Vec3;

use crate::batch::unit_normal;

/// The 16 control points of a patch, row-major: `points[4 i + j]` is `P_ij`, row `i` along u,
/// column `j` along v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BicubicPatch {
    /// `P_ij` at `4 i + j`.
    pub points: [Vec3; 16],
}

/// A point of the surface with its first derivatives and unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// P(u, v).
    pub position: Vec3,
    /// dP/du.
    pub p_u: Vec3,
    /// dP/dv.
    pub p_v: Vec3,
    /// Unit normal along P_u x P_v (its limit where a derivative vanishes), zero only where
    /// the patch collapses to a curve or a point around (u, v).
    pub normal: Vec3,
}

/// The cubic Bernstein basis `B_0..B_3` at `t`: exactly `[1, 0, 0, 0]` at 0 and `[0, 0, 0, 1]`
/// at 1, so an edge of the patch evaluates to its own control curve bit for bit.
#[must_use]
#[inline]
pub fn bernstein(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t]
}

/// The derivatives of the cubic Bernstein basis at `t`.
#[must_use]
#[inline]
pub fn bernstein_derivative(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [
        -3.0 * s * s,
        3.0 * s * s - 6.0 * s * t,
        6.0 * s * t - 3.0 * t * t,
        3.0 * t * t,
    ]
}

/// The point at `t` of the cubic Bezier curve with control points `b`.
#[must_use]
#[inline]
pub fn curve_point(b: &[Vec3; 4], t: f32) -> Vec3 {
    let w = bernstein(t);
    w[0] * b[0] + w[1] * b[1] + w[2] * b[2] + w[3] * b[3]
}

impl BicubicPatch {
    /// `sum_i a_i sum_j b_j P_ij`, summed over i outside: a row of zero weights adds exact
    /// zeros, so an edge shared by two patches evaluates to the same bits from both.
    fn weighted(&self, a: [f32; 4], b: [f32; 4]) -> Vec3 {
        let mut sum = Vec3::ZERO;
        for (i, ai) in a.iter().enumerate() {
            let row = &self.points[4 * i..4 * i + 4];
            let inner = b[0] * row[0] + b[1] * row[1] + b[2] * row[2] + b[3] * row[3];
            sum += *ai * inner;
        }
        sum
    }

    /// P(u, v).
    #[must_use]
    pub fn position(&self, u: f32, v: f32) -> Vec3 {
        self.weighted(bernstein(u), bernstein(v))
    }

    /// P(u, v), P_u, P_v and the unit normal. Where P_u x P_v vanishes (a whole edge collapsed
    /// to a point, as at the teapot's lid knob and bottom) the normal is its limit from the
    /// inside: P_u x P_uv on a collapsed u = const edge (P_v = 0 there, and P_v ~ du P_uv
    /// beside it), P_uv x P_v on a collapsed v = const edge; failing both, the normal a little
    /// way towards the patch's centre.
    #[must_use]
    pub fn evaluate(&self, u: f32, v: f32) -> SurfacePoint {
        let (bu, bv) = (bernstein(u), bernstein(v));
        let (du, dv) = (bernstein_derivative(u), bernstein_derivative(v));
        let position = self.weighted(bu, bv);
        let p_u = self.weighted(du, bv);
        let p_v = self.weighted(bu, dv);
        let mut normal = self.normal_from(p_u, p_v, du, dv);
        if normal == Vec3::ZERO {
            // Both derivatives degenerate (a cusp): step towards the centre until it is not.
            for step in [1e-4_f32, 1e-3, 1e-2, 5e-2] {
                let (u2, v2) = (u + (0.5 - u) * step, v + (0.5 - v) * step);
                let (bu, bv) = (bernstein(u2), bernstein(v2));
                let (du, dv) = (bernstein_derivative(u2), bernstein_derivative(v2));
                normal = self.normal_from(self.weighted(du, bv), self.weighted(bu, dv), du, dv);
                if normal != Vec3::ZERO {
                    break;
                }
            }
        }
        SurfacePoint {
            position,
            p_u,
            p_v,
            normal,
        }
    }

    /// Unit `P_u x P_v`, or its limit through the mixed derivative where one factor vanishes
    /// (zero if neither gives a direction).
    fn normal_from(&self, p_u: Vec3, p_v: Vec3, du: [f32; 4], dv: [f32; 4]) -> Vec3 {
        let scale = self.size();
        // Relative to the patch's size, so a 1e-6 m patch and a 1e6 m patch agree.
        let tiny = 1e-5 * scale;
        let n = p_u.cross(p_v);
        let (lu, lv) = (p_u.length(), p_v.length());
        if lu > tiny && lv > tiny && n.length() > 1e-4 * lu * lv {
            return unit_normal(n);
        }
        let p_uv = self.weighted(du, dv);
        let limit = if lv <= tiny && lu > tiny {
            p_u.cross(p_uv)
        } else if lu <= tiny && lv > tiny {
            p_uv.cross(p_v)
        } else {
            n
        };
        if limit.length() > 1e-8 * scale * scale {
            unit_normal(limit)
        } else {
            Vec3::ZERO
        }
    }

    /// The largest extent of the control net's bounding box (the patch's length scale).
    #[must_use]
    pub fn size(&self) -> f32 {
        let (lo, hi) = self
            .points
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        (hi - lo).max_element().max(f32::MIN_POSITIVE)
    }

    /// Row `i` of the control net (a curve along v).
    #[must_use]
    pub fn row(&self, i: usize) -> [Vec3; 4] {
        std::array::from_fn(|j| self.points[4 * i + j])
    }

    /// Column `j` of the control net (a curve along u).
    #[must_use]
    pub fn column(&self, j: usize) -> [Vec3; 4] {
        std::array::from_fn(|i| self.points[4 * i + j])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(f: impl Fn(f32, f32) -> Vec3) -> BicubicPatch {
        BicubicPatch {
            points: std::array::from_fn(|k| f((k / 4) as f32 / 3.0, (k % 4) as f32 / 3.0)),
        }
    }

    #[test]
    fn bernstein_sums_to_one_and_derivative_matches_differences() {
        for t in [0.0, 0.1, 0.37, 0.5, 0.9, 1.0] {
            let b = bernstein(t);
            assert!((b.iter().sum::<f32>() - 1.0).abs() < 1e-6);
            let h = 1e-3;
            let d = bernstein_derivative(t);
            let (lo, hi) = (bernstein((t - h).max(0.0)), bernstein((t + h).min(1.0)));
            let span = (t + h).min(1.0) - (t - h).max(0.0);
            for k in 0..4 {
                assert!(((hi[k] - lo[k]) / span - d[k]).abs() < 1e-2, "{t} {k}");
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let patch = grid(|u, v| Vec3::new(u, v, (3.0 * u).sin() * v * v));
        let (u, v, h) = (0.3, 0.6, 1e-3);
        let p = patch.evaluate(u, v);
        let fu = (patch.position(u + h, v) - patch.position(u - h, v)) / (2.0 * h);
        let fv = (patch.position(u, v + h) - patch.position(u, v - h)) / (2.0 * h);
        assert!((p.p_u - fu).length() < 1e-2, "{} {fu}", p.p_u);
        assert!((p.p_v - fv).length() < 1e-2, "{} {fv}", p.p_v);
        assert!((p.normal - p.p_u.cross(p.p_v).normalize()).length() < 1e-5);
    }

    #[test]
    fn collapsed_edge_has_the_limit_normal() {
        // A fan: row 0 collapsed to the apex, the rest spreading out
        // in the plane z = 0: the normal is +-z everywhere, the apex included.
        let patch = grid(|u, v| {
            let a = v * std::f32::consts::FRAC_PI_2;
            Vec3::new(u * a.cos(), u * a.sin(), 0.0)
        });
        for v in [0.0, 0.5, 1.0] {
            let apex = patch.evaluate(0.0, v);
            assert!(apex.p_v.length() < 1e-6);
            assert!((apex.normal.z.abs() - 1.0).abs() < 1e-5, "{}", apex.normal);
            let inside = patch.evaluate(0.2, v);
            assert!((apex.normal - inside.normal).length() < 1e-5);
        }
    }
}
