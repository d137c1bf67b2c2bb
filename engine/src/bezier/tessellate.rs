//! Tessellation of bicubic patches into triangles without cracks (FvDFH 11.3.5, "displaying
//! bicubic surfaces"; the seed's note that curved surfaces are tessellated by their size).
//!
//! Each patch edge gets its own number of segments, chosen from that edge's four control
//! points alone, and its vertices are evaluated on that edge's control curve taken in one
//! canonical direction: two patches sharing an edge therefore place the same vertices, bit for
//! bit, along it at every level. The interior is a regular `n_u x n_v` grid at the patch's own
//! level, stitched to the four edges by a zipper strip (Moreton 2001 calls it the transition
//! region of a fractional tessellation; here with integer levels).

use glam::{Vec2, Vec3};

use super::patch::{BicubicPatch, curve_point};
use crate::batch::unit_normal;
use crate::scene::MeshData;

/// Most segments along any patch edge or grid line: bounds a patch at
/// `2 MAX_LEVEL^2` triangles however close the camera comes.
pub const MAX_LEVEL: u32 = 64;

/// The segments of one patch: along each edge (`edges[0]` the `u = 0` edge, `[1]` `u = 1`,
/// `[2]` `v = 0`, `[3]` `v = 1`), and of the interior grid along u and v.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PatchLevels {
    /// Segments along the four edges, each in `1..=MAX_LEVEL`.
    pub edges: [u32; 4],
    /// Segments of the interior grid along u, in `2..=MAX_LEVEL`.
    pub n_u: u32,
    /// Segments of the interior grid along v, in `2..=MAX_LEVEL`.
    pub n_v: u32,
}

/// The control curve `b` in its canonical direction (the lexicographically smaller of `b` and
/// its reverse, by bits), and whether that is the reverse.
#[must_use]
pub fn canonical_curve(b: &[Vec3; 4]) -> ([Vec3; 4], bool) {
    let key = |c: &[Vec3; 4]| c.map(|p| p.to_array().map(f32::to_bits));
    let reversed = [b[3], b[2], b[1], b[0]];
    if key(&reversed) < key(b) {
        (reversed, true)
    } else {
        (*b, false)
    }
}

/// Segments a cubic control curve `b` needs for its chord error to stay within `tolerance`
/// (metres): a segment of parameter length h deviates from its chord by at most
/// `h^2 max|B''| / 8`, and `|B''| <= 6 max(|b0 - 2 b1 + b2|, |b1 - 2 b2 + b3|)`. At least 1, at
/// most [`MAX_LEVEL`]; a non-positive or non-finite tolerance gives the most.
#[must_use]
pub fn flatness_level(b: &[Vec3; 4], tolerance: f32) -> u32 {
    let second = (b[0] - 2.0 * b[1] + b[2])
        .length()
        .max((b[1] - 2.0 * b[2] + b[3]).length());
    if second == 0.0 {
        return 1;
    }
    if !(tolerance > 0.0 && tolerance.is_finite()) {
        return MAX_LEVEL;
    }
    let n = (0.75 * second / tolerance).sqrt().ceil();
    if n.is_finite() {
        (n as u32).clamp(1, MAX_LEVEL)
    } else {
        MAX_LEVEL
    }
}

/// The levels of `patch` (in the frame the tolerance is measured in), where `level_of` gives a
/// control curve's segments. Edges are measured in their canonical direction, so a shared edge
/// gets one level from both patches; the interior takes the finest of its rows or columns
/// (convex combinations of which bound P_uu and P_vv everywhere) and at least 2, so the grid
/// has an inside to stitch to.
#[must_use]
pub fn patch_levels(patch: &BicubicPatch, level_of: &impl Fn(&[Vec3; 4]) -> u32) -> PatchLevels {
    let edge = |b: [Vec3; 4]| level_of(&canonical_curve(&b).0).clamp(1, MAX_LEVEL);
    let edges = [
        edge(patch.row(0)),
        edge(patch.row(3)),
        edge(patch.column(0)),
        edge(patch.column(3)),
    ];
    let inner = |b: [Vec3; 4]| level_of(&b).clamp(1, MAX_LEVEL);
    let n_u = [
        edges[2],
        edges[3],
        inner(patch.column(1)),
        inner(patch.column(2)),
        2,
    ]
    .into_iter()
    .max()
    .unwrap_or(2);
    let n_v = [
        edges[0],
        edges[1],
        inner(patch.row(1)),
        inner(patch.row(2)),
        2,
    ]
    .into_iter()
    .max()
    .unwrap_or(2);
    PatchLevels { edges, n_u, n_v }
}

/// The `n + 1` points at parameters `k / n` of the control curve `b`, in `b`'s direction,
/// evaluated in the canonical direction (so both patches of an edge get the same bits).
#[must_use]
pub fn edge_points(b: &[Vec3; 4], n: u32) -> Vec<Vec3> {
    let (canonical, reversed) = canonical_curve(b);
    let mut points: Vec<Vec3> = (0..=n)
        .map(|k| curve_point(&canonical, k as f32 / n as f32))
        .collect();
    if reversed {
        points.reverse();
    }
    points
}

/// One side of a patch for stitching: its control curve, its level, where its running
/// parameter is in (u, v), and the grid's vertices along it.
type Side = ([Vec3; 4], u32, fn(f32) -> (f32, f32), Vec<u32>);

/// Appends one patch's triangles to `mesh`: vertices carry the analytic normal and `(u, v)`
/// as texture coordinates; triangles run counter-clockwise seen from the side P_u x P_v
/// points to. Triangles with two corners at one position (along an edge collapsed to a
/// point) are dropped.
pub fn tessellate_patch(patch: &BicubicPatch, levels: &PatchLevels, mesh: &mut MeshData) {
    let (n_u, n_v) = (levels.n_u.max(2), levels.n_v.max(2));
    let mut uv: Vec<Vec2> = Vec::new();
    let base = mesh.positions.len() as u32;
    let mut push = |mesh: &mut MeshData, u: f32, v: f32, position: Vec3| -> u32 {
        let point = patch.evaluate(u, v);
        mesh.positions.push(position);
        mesh.normals.push(point.normal);
        mesh.uvs.push(Vec2::new(u, v));
        uv.push(Vec2::new(u, v));
        mesh.positions.len() as u32 - 1
    };
    // Interior grid, (i, j) for i in 1..n_u, j in 1..n_v.
    let (cols, rows) = (n_u - 1, n_v - 1);
    let mut grid = Vec::with_capacity((cols * rows) as usize);
    for i in 1..n_u {
        let u = i as f32 / n_u as f32;
        for j in 1..n_v {
            let v = j as f32 / n_v as f32;
            let p = patch.position(u, v);
            grid.push(push(mesh, u, v, p));
        }
    }
    let at = |i: u32, j: u32| grid[((i - 1) * rows + (j - 1)) as usize];
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for i in 1..n_u - 1 {
        for j in 1..n_v - 1 {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    // The four sides: the edge's own vertices (outer) zipped to the grid's outer ring (inner),
    // both in increasing running parameter.
    let sides: [Side; 4] = [
        (
            patch.row(0),
            levels.edges[0],
            |s| (0.0, s),
            (1..n_v).map(|j| at(1, j)).collect(),
        ),
        (
            patch.row(3),
            levels.edges[1],
            |s| (1.0, s),
            (1..n_v).map(|j| at(n_u - 1, j)).collect(),
        ),
        (
            patch.column(0),
            levels.edges[2],
            |s| (s, 0.0),
            (1..n_u).map(|i| at(i, 1)).collect(),
        ),
        (
            patch.column(3),
            levels.edges[3],
            |s| (s, 1.0),
            (1..n_u).map(|i| at(i, n_v - 1)).collect(),
        ),
    ];
    for (side, (curve, level, place, inner)) in sides.into_iter().enumerate() {
        let level = level.clamp(1, MAX_LEVEL);
        let outer: Vec<u32> = edge_points(&curve, level)
            .into_iter()
            .enumerate()
            .map(|(k, p)| {
                let (u, v) = place(k as f32 / level as f32);
                push(mesh, u, v, p)
            })
            .collect();
        // Running parameter of the inner ring: j / n_v on the u edges, i / n_u on the v edges.
        let n_inner = if side < 2 { n_v } else { n_u };
        let a = |k: usize| k as f32 / level as f32;
        let b = |k: usize| (k + 1) as f32 / n_inner as f32;
        let (mut i, mut j) = (0, 0);
        let (p, q) = (outer.len() - 1, inner.len() - 1);
        while i < p || j < q {
            if i < p && (j == q || a(i + 1) <= b(j + 1)) {
                triangles.push([outer[i], outer[i + 1], inner[j]]);
                i += 1;
            } else {
                triangles.push([outer[i], inner[j + 1], inner[j]]);
                j += 1;
            }
        }
    }
    for mut t in triangles {
        let [a, b, c] = t.map(|k| uv[(k - base) as usize]);
        // Counter-clockwise in (u, v) is counter-clockwise around P_u x P_v.
        if (b - a).perp_dot(c - a) < 0.0 {
            t.swap(1, 2);
        }
        let [pa, pb, pc] = t.map(|k| mesh.positions[k as usize]);
        if pa == pb || pb == pc || pc == pa {
            continue;
        }
        mesh.indices.extend_from_slice(&t);
    }
}

/// Every patch of `patches` tessellated at `levels` into one mesh. A vertex whose patch gives
/// it no normal (a patch collapsed to a curve there) takes the mean of its triangles' normals.
#[must_use]
pub fn tessellate_patches(patches: &[BicubicPatch], levels: &[PatchLevels]) -> MeshData {
    let mut mesh = MeshData::default();
    for (patch, levels) in patches.iter().zip(levels) {
        tessellate_patch(patch, levels, &mut mesh);
    }
    if mesh.normals.contains(&Vec3::ZERO) {
        let mut sums = vec![Vec3::ZERO; mesh.positions.len()];
        for t in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|k| mesh.positions[k as usize]);
            let n = (b - a).cross(c - a);
            for k in t {
                sums[*k as usize] += n;
            }
        }
        for (n, sum) in mesh.normals.iter_mut().zip(sums) {
            if *n == Vec3::ZERO {
                *n = unit_normal(sum);
                if *n == Vec3::ZERO {
                    *n = Vec3::Y;
                }
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> BicubicPatch {
        BicubicPatch {
            points: std::array::from_fn(|k| {
                Vec3::new((k / 4) as f32 / 3.0, (k % 4) as f32 / 3.0, 0.0)
            }),
        }
    }

    #[test]
    fn uneven_edges_cover_the_domain_once() {
        // Any edge levels: the triangles' (u, v) areas sum to the unit square.
        for edges in [[1, 1, 1, 1], [3, 7, 2, 5], [64, 1, 9, 2]] {
            let levels = PatchLevels {
                edges,
                n_u: 6,
                n_v: 4,
            };
            let mut mesh = MeshData::default();
            tessellate_patch(&quad(), &levels, &mut mesh);
            let area: f32 = mesh
                .indices
                .chunks_exact(3)
                .map(|t| {
                    let [a, b, c] = [t[0], t[1], t[2]].map(|k| mesh.uvs[k as usize]);
                    let signed = (b - a).perp_dot(c - a);
                    assert!(signed > 0.0, "{edges:?}: a clockwise triangle");
                    0.5 * signed
                })
                .sum();
            assert!((area - 1.0).abs() < 1e-5, "{edges:?}: area {area}");
        }
    }

    #[test]
    fn shared_edge_points_agree_in_either_direction() {
        let b = [
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(1.7, -0.4, 0.9),
            Vec3::new(2.2, 1.3, -0.7),
            Vec3::new(3.0, 0.1, 0.25),
        ];
        let forward = edge_points(&b, 7);
        let mut backward = edge_points(&[b[3], b[2], b[1], b[0]], 7);
        backward.reverse();
        assert_eq!(forward, backward);
        assert_eq!(forward[0], b[0]);
        assert_eq!(forward[7], b[3]);
    }

    #[test]
    fn flatness_level_bounds_the_chord_error() {
        let b = [
            Vec3::ZERO,
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(2.0, -1.0, 0.5),
            Vec3::new(3.0, 0.0, 0.0),
        ];
        for tolerance in [0.1, 0.01, 0.001] {
            let n = flatness_level(&b, tolerance);
            let points = edge_points(&b, n);
            for k in 0..n as usize {
                for s in 1..8 {
                    let f = s as f32 / 8.0;
                    let t = (k as f32 + f) / n as f32;
                    let chord = points[k].lerp(points[k + 1], f);
                    let error = (curve_point(&b, t) - chord).length();
                    assert!(error <= tolerance * 1.01, "{tolerance}: {error}");
                }
            }
        }
    }
}
