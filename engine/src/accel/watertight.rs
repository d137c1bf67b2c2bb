//! Watertight ray-triangle intersection (Woop, Benthin and Wald, JCGT 2013): the triangle is
//! sheared into the ray's own frame, so the edge functions of two triangles sharing an edge are
//! computed from the same numbers and a ray through an edge or a vertex hits at least one of
//! them. Edge functions that round to exactly zero are recomputed in f64, as the paper does.
//! Hits closer than the test's own rounding bound are refused (PBRT 3.9.6), so a ray leaving a
//! surface from an offset origin never re-hits it at t ~ 0.

use glam::Vec3;

use super::node::max;
use super::offset::gamma;
use super::ray::Ray;

/// The per-ray part of the test: the axis the direction is largest along (z after
/// permutation) and the shear that maps the direction to +z.
#[derive(Clone, Copy, Debug)]
pub struct RayPrecomputed {
    /// Origin.
    pub origin: Vec3,
    /// Permuted axes (x, y, z).
    pub k: [usize; 3],
    /// Which of the six permutations `k` is (the index [`with_axes!`] dispatches on, so the
    /// dispatch is one jump rather than comparisons of three axes per arm).
    pub perm: u8,
    /// Shear `(S_x, S_y, S_z)`.
    pub shear: Vec3,
    /// The ray's interval.
    pub t_min: f32,
    /// The ray's interval.
    pub t_max: f32,
}

impl RayPrecomputed {
    /// Precomputes `ray`.
    #[must_use]
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        let d = ray.direction;
        let a = d.abs();
        let kz = if a.x > a.y {
            if a.x > a.z { 0 } else { 2 }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        // x and y follow z cyclically, swapped when the ray points along -z (keeping the
        // winding): the permutation PERMS[2 kz + swapped].
        // Components read from an array: glam's `Vec3` index by a runtime axis is a match
        // with a panic arm, six of them cost more than the rest of the set-up.
        let d = d.to_array();
        let perm = 2 * kz + usize::from(d[kz] < 0.0);
        let [kx, ky, _] = PERMS[perm];
        let sz = 1.0 / d[kz];
        Self {
            origin: ray.origin,
            k: [kx, ky, kz],
            perm: perm as u8,
            shear: Vec3::new(d[kx] * sz, d[ky] * sz, sz),
            t_min: ray.t_min,
            t_max: ray.t_max,
        }
    }

    /// [`Self::new`]'s permutation index alone (what [`with_perm!`] dispatches on), by
    /// comparisons: a caller that goes on with [`Self::for_axes`] reads no component by a
    /// runtime axis (each such read spilled the direction to memory).
    #[must_use]
    #[inline(always)]
    pub fn permutation(ray: &Ray) -> u8 {
        let d = ray.direction;
        let a = d.abs();
        let (kz, negative) = if a.x > a.y {
            if a.x > a.z {
                (0, d.x < 0.0)
            } else {
                (2, d.z < 0.0)
            }
        } else if a.y > a.z {
            (1, d.y < 0.0)
        } else {
            (2, d.z < 0.0)
        };
        2 * kz + u8::from(negative)
    }

    /// [`Self::new`] for the permutation `(KX, KY, KZ)` the ray has (index `perm`): the same
    /// operations on components picked by constants, so the same bits.
    #[must_use]
    #[inline(always)]
    pub fn for_axes<const KX: usize, const KY: usize, const KZ: usize>(
        ray: &Ray,
        perm: u8,
    ) -> Self {
        let d = ray.direction.to_array();
        let sz = 1.0 / d[KZ];
        Self {
            origin: ray.origin,
            k: [KX, KY, KZ],
            perm,
            shear: Vec3::new(d[KX] * sz, d[KY] * sz, sz),
            t_min: ray.t_min,
            t_max: ray.t_max,
        }
    }
}

/// A hit on a triangle: distance and the barycentric weights of its three vertices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    /// Distance along the ray.
    pub t: f32,
    /// Weights of `p0`, `p1`, `p2` (summing to 1).
    pub barycentric: [f32; 3],
}

/// Intersects the ray with triangle `p` (either side), inside `(t_min, t_max)`.
#[must_use]
#[inline]
pub fn intersect_triangle(ray: &RayPrecomputed, p: [Vec3; 3], t_max: f32) -> Option<TriangleHit> {
    with_axes!(ray, intersect_triangle_axes, ray, p, t_max)
}

/// The axis permutations `(kx, ky, kz)` by [`RayPrecomputed::perm`]: `kz`, then whether x
/// and y are swapped.
pub(crate) const PERMS: [[usize; 3]; 6] = [
    [1, 2, 0],
    [2, 1, 0],
    [2, 0, 1],
    [0, 2, 1],
    [0, 1, 2],
    [1, 0, 2],
];

/// Calls `$f::<KX, KY, KZ>($args)` for the ray's axis permutation (`$pre`'s
/// [`RayPrecomputed::perm`], one of six), so the hot loop indexes coordinates by constants.
#[macro_export]
#[doc(hidden)]
macro_rules! with_axes {
    ($pre:expr, $f:ident, $($args:expr),*) => {
        $crate::with_perm!($pre.perm, $f, $($args),*)
    };
}
pub use with_axes;

/// [`with_axes!`] on a permutation index (as [`RayPrecomputed::permutation`] gives it).
#[macro_export]
#[doc(hidden)]
macro_rules! with_perm {
    ($perm:expr, $f:ident, $($args:expr),*) => {
        match $perm {
            0 => $f::<1, 2, 0>($($args),*),
            1 => $f::<2, 1, 0>($($args),*),
            2 => $f::<2, 0, 1>($($args),*),
            3 => $f::<0, 2, 1>($($args),*),
            4 => $f::<0, 1, 2>($($args),*),
            _ => $f::<1, 0, 2>($($args),*),
        }
    };
}
pub use with_perm;

/// [`intersect_triangle`] for the ray's axis permutation `(KX, KY, KZ)` (`ray.k`).
#[must_use]
#[inline(always)]
pub fn intersect_triangle_axes<const KX: usize, const KY: usize, const KZ: usize>(
    ray: &RayPrecomputed,
    p: [Vec3; 3],
    t_max: f32,
) -> Option<TriangleHit> {
    debug_assert_eq!(ray.k, [KX, KY, KZ]);
    let s = ray.shear;
    let a = (p[0] - ray.origin).to_array();
    let b = (p[1] - ray.origin).to_array();
    let c = (p[2] - ray.origin).to_array();
    let (kx, ky, kz) = (KX, KY, KZ);
    // Shear and scale into the ray's frame.
    let ax = a[kx] - s.x * a[kz];
    let ay = a[ky] - s.y * a[kz];
    let bx = b[kx] - s.x * b[kz];
    let by = b[ky] - s.y * b[kz];
    let cx = c[kx] - s.x * c[kz];
    let cy = c[ky] - s.y * c[kz];
    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        let (ax, ay, bx, by, cx, cy) = (
            f64::from(ax),
            f64::from(ay),
            f64::from(bx),
            f64::from(by),
            f64::from(cx),
            f64::from(cy),
        );
        u = (cx * by - cy * bx) as f32;
        v = (ax * cy - ay * cx) as f32;
        w = (bx * ay - by * ax) as f32;
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    let az = s.z * a[kz];
    let bz = s.z * b[kz];
    let cz = s.z * c[kz];
    let t_scaled = u * az + v * bz + w * cz;
    // t in (t_min, t_max) without a division first: compare with det's sign folded in, with a
    // margin of the two roundings the division below makes (so no hit is refused here that
    // the exact comparison of t would keep).
    let (t_s, d_abs) = if det < 0.0 {
        (-t_scaled, -det)
    } else {
        (t_scaled, det)
    };
    let margin = 4.0 * f32::EPSILON;
    if t_s <= ray.t_min * d_abs * (1.0 - margin) || t_s >= t_max * d_abs * (1.0 + margin) {
        return None;
    }
    let inv_det = 1.0 / det;
    let t = t_scaled * inv_det;
    // The interval on t itself, so the nearest hit does not depend on the order triangles are
    // tested in (a scaled comparison can refuse a hit 1 ulp nearer than t_max).
    if t <= ray.t_min || t >= t_max {
        return None;
    }
    // Conservative lower bound on t (PBRT 3.9.6): reject hits within the rounding error.
    let delta_t = t_rounding_bound([ax, bx, cx], [ay, by, cy], [az, bz, cz], [u, v, w], inv_det);
    if t <= delta_t {
        return None;
    }
    Some(TriangleHit {
        t,
        barycentric: [u * inv_det, v * inv_det, w * inv_det],
    })
}

/// PBRT's bound (3.9.6) on the rounding error of the watertight test's `t`, from the sheared
/// vertex coordinates `x`, `y`, `z` (z already scaled by `S_z`), the edge functions `e` and
/// `1 / det`: a hit nearer than it may be the surface the ray left.
#[must_use]
#[inline(always)]
pub(crate) fn t_rounding_bound(
    x: [f32; 3],
    y: [f32; 3],
    z: [f32; 3],
    e: [f32; 3],
    inv_det: f32,
) -> f32 {
    // `_mm_max_ps`'s maximum (the second operand where either is NaN), as the lanes' `Vec4`.
    let largest = |v: [f32; 3]| max(max(v[0].abs(), v[1].abs()), v[2].abs());
    let (max_xt, max_yt, max_zt) = (largest(x), largest(y), largest(z));
    let delta_z = gamma(3) * max_zt;
    let delta_x = gamma(5) * (max_xt + max_zt);
    let delta_y = gamma(5) * (max_yt + max_zt);
    let delta_e = 2.0 * (gamma(2) * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    let max_e = largest(e);
    3.0 * (gamma(3) * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * inv_det.abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pre(o: Vec3, d: Vec3) -> RayPrecomputed {
        RayPrecomputed::new(&Ray::new(o, d, 0.0, f32::INFINITY).unwrap())
    }

    const TRI: [Vec3; 3] = [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
    ];

    #[test]
    fn hits_inside_with_barycentrics() {
        let r = pre(Vec3::new(0.25, 0.5, 2.0), Vec3::NEG_Z);
        let h = intersect_triangle(&r, TRI, f32::INFINITY).unwrap();
        assert!((h.t - 2.0).abs() < 1e-6);
        let [b0, b1, b2] = h.barycentric;
        assert!((b0 - 0.25).abs() < 1e-6 && (b1 - 0.25).abs() < 1e-6 && (b2 - 0.5).abs() < 1e-6);
        // From behind too (no culling), and both windings.
        let r = pre(Vec3::new(0.25, 0.5, -2.0), Vec3::Z);
        assert!(intersect_triangle(&r, TRI, f32::INFINITY).is_some());
        assert!(intersect_triangle(&r, [TRI[0], TRI[2], TRI[1]], f32::INFINITY).is_some());
    }

    #[test]
    fn misses_outside_and_beyond_t_max() {
        let r = pre(Vec3::new(0.75, 0.5, 2.0), Vec3::NEG_Z);
        assert!(intersect_triangle(&r, TRI, f32::INFINITY).is_none());
        let r = pre(Vec3::new(0.25, 0.25, 2.0), Vec3::NEG_Z);
        assert!(intersect_triangle(&r, TRI, 1.5).is_none());
        // Behind the origin.
        let r = pre(Vec3::new(0.25, 0.25, 2.0), Vec3::Z);
        assert!(intersect_triangle(&r, TRI, f32::INFINITY).is_none());
    }

    #[test]
    fn shared_edge_and_vertex_never_both_missed() {
        // Two triangles sharing the diagonal of a square; rays exactly along the diagonal.
        let quad = [
            [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0)],
            [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
        ];
        // Inside the shared edge (its ends are the square's outer corners, which a rounded
        // direction may legitimately pass outside).
        for i in 1..100 {
            let s = i as f32 / 100.0;
            for o in [Vec3::new(s, s, 3.0), Vec3::new(0.3, 0.7, 3.0)] {
                let d = Vec3::new(s, s, 0.0) - o + Vec3::new(0.0, 0.0, 0.0);
                let r = pre(o, d);
                let hits = quad
                    .iter()
                    .filter(|t| intersect_triangle(&r, **t, f32::INFINITY).is_some())
                    .count();
                assert!(hits >= 1, "ray through ({s}, {s}) missed both triangles");
            }
        }
    }

    #[test]
    fn degenerate_triangles_never_hit() {
        let line = [Vec3::ZERO, Vec3::X, Vec3::new(2.0, 0.0, 0.0)];
        let point = [Vec3::ZERO; 3];
        let r = pre(Vec3::new(0.5, 0.0, 1.0), Vec3::NEG_Z);
        assert!(intersect_triangle(&r, line, f32::INFINITY).is_none());
        assert!(intersect_triangle(&r, point, f32::INFINITY).is_none());
    }
}
