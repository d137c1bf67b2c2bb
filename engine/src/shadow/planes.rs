//! Coplanar groups of triangles, the ids the shadow maps' tile owners record: no surface lying
//! in one plane can shadow itself from a light off that plane (the segment from a point of the
//! plane to the light leaves the plane at the point), so the lit shortcut of
//! [`super::owners`] holds across a quad's diagonal or a polygon's fan as within one triangle.

use std::collections::HashMap;

use glam::Vec3;

/// Quantisation of a plane's unit normal and of its offset (as a fraction of the scene's
/// extent): planes that differ by less are one group. Such a difference is far below the
/// maps' depth bias (half a texel at least), so the depth test would call it lit too; planes
/// that straddle a step of the quantisation get two ids, which only loses the shortcut.
const PLANE_STEPS: f32 = 1e5;

/// A group id per triangle: equal for triangles in one plane (up to [`PLANE_STEPS`]), unique
/// for a degenerate one; `extent` is the scene's size (metres, > 0).
#[must_use]
pub fn coplanar_groups(positions: &[Vec3], triangles: &[[u32; 3]], extent: f32) -> Vec<u32> {
    let mut ids: HashMap<[i64; 4], u32> = HashMap::new();
    let mut next = 0u32;
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let id = (b - a).cross(c - a).try_normalize().and_then(|n| {
                let d = n.dot(a) / extent;
                let key = [n.x, n.y, n.z, d].map(|v| (v * PLANE_STEPS).round() as i64);
                (d.is_finite() && extent > 0.0).then_some(key)
            });
            match id {
                Some(key) => *ids.entry(key).or_insert_with(|| {
                    next += 1;
                    next - 1
                }),
                None => {
                    // Not in any plane: a group of its own.
                    next += 1;
                    next - 1
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quad_is_one_group_and_a_parallel_plane_another() {
        let p = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(0.0, 0.0, 1.0),
            // The same quad 1 mm higher, and a degenerate triangle.
            Vec3::new(0.0, 1e-3, 0.0),
            Vec3::new(1.0, 1e-3, 0.0),
            Vec3::new(1.0, 1e-3, 1.0),
        ];
        let t = [[0, 2, 1], [0, 3, 2], [4, 6, 5], [0, 1, 1]];
        let g = coplanar_groups(&p, &t, 2.0);
        assert_eq!(g[0], g[1]);
        assert_ne!(g[0], g[2]);
        assert_ne!(g[3], g[0]);
        assert_ne!(g[3], g[2]);
    }
}
