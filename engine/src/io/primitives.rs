//! Mesh primitives for the built-in scenes: a UV sphere, a grid plane and a cuboid.
//!
//! Pure generators returning [`MeshData`] in glTF conventions (right-handed, +Y up,
//! counter-clockwise front faces seen from outside, unit normals, uvs with v = 0 at the top).
//! Curved surfaces get analytic normals, so per-vertex lighting (FvDFH 16.2.4, Gouraud) and
//! normal interpolation (16.2.5, Phong) see the true surface, not an average of facets.

use std::f32::consts::{PI, TAU};

use glam::{Vec2, Vec3};

use crate::scene::MeshData;

/// A sphere of `radius` (metres, > 0) about the origin, `stacks` rows of latitude (>= 2) and
/// `slices` columns of longitude (>= 3); smaller counts are raised to those minimums.
///
/// The rows touching the poles are fans of single triangles, so the sphere has
/// `2 stacks slices - 2 slices` triangles and `(stacks + 1)(slices + 1)` vertices (the seam and
/// the poles are duplicated so every vertex has its own uv; duplicated positions are bitwise
/// equal, so the surface is watertight). Normals are analytic, `position / radius`, and exactly
/// `+-Y` at the poles. Longitude `phi` runs from +X towards -Z (u = phi / 2 pi), latitude `theta`
/// from +Y (v = 0) to -Y (v = 1).
#[must_use]
pub fn uv_sphere(radius: f32, stacks: u32, slices: u32) -> MeshData {
    debug_assert!(radius > 0.0 && radius.is_finite(), "radius {radius}");
    let stacks = stacks.max(2);
    let slices = slices.max(3);
    let ring = slices as usize + 1;
    let vertex_count = (stacks as usize + 1) * ring;
    let mut positions = Vec::with_capacity(vertex_count);
    let mut normals = Vec::with_capacity(vertex_count);
    let mut uvs = Vec::with_capacity(vertex_count);

    // Rings of latitude from the north pole down; the pole rings hold one vertex per slice,
    // each with u at the middle of its triangle so the texture does not swirl at the pole.
    for i in 0..=stacks {
        let v = i as f32 / stacks as f32;
        let (sin_theta, cos_theta) = if i == 0 {
            (0.0, 1.0)
        } else if i == stacks {
            (0.0, -1.0)
        } else {
            (PI * v).sin_cos()
        };
        let pole = i == 0 || i == stacks;
        for j in 0..=slices {
            // The seam column reuses column 0's angle so its positions match bitwise.
            let (sin_phi, cos_phi) = (TAU * (j % slices) as f32 / slices as f32).sin_cos();
            let normal = Vec3::new(sin_theta * cos_phi, cos_theta, -sin_theta * sin_phi);
            let normal = if pole { normal } else { normal.normalize() };
            let u = if pole {
                // (The pole's last copy, j = slices, closes the ring but is in no triangle.)
                ((j as f32 + 0.5) / slices as f32).min(1.0)
            } else {
                j as f32 / slices as f32
            };
            positions.push(radius * normal);
            normals.push(normal);
            uvs.push(Vec2::new(u, v));
        }
    }

    let triangle_count = 2 * stacks as usize * slices as usize - 2 * slices as usize;
    let mut indices = Vec::with_capacity(3 * triangle_count);
    let at = |i: u32, j: u32| i * (slices + 1) + j;
    for i in 0..stacks {
        for j in 0..slices {
            // Quad corners: a upper-left, b lower-left, c lower-right, d upper-right (seen from
            // outside, u to the right, v downwards); (a, b, c) and (a, c, d) are CCW.
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if i == 0 {
                // North pole row: a and d are the same pole; one triangle.
                indices.extend_from_slice(&[a, b, c]);
            } else if i == stacks - 1 {
                // South pole row: b and c are the same pole; one triangle.
                indices.extend_from_slice(&[a, b, d]);
            } else {
                indices.extend_from_slice(&[a, b, c, a, c, d]);
            }
        }
    }
    debug_assert_eq!(indices.len(), 3 * triangle_count);

    MeshData {
        positions,
        normals,
        uvs,
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices,
    }
}

/// A rectangle in the plane y = 0, centred on the origin, `size_x` by `size_z` metres (> 0),
/// split into `nx` by `nz` cells (each >= 1; 0 is raised to 1) of two triangles each, facing +Y.
///
/// `(nx + 1)(nz + 1)` vertices, `2 nx nz` triangles; u runs with +X, v with +Z (so seen from
/// above with -Z up, v = 0 is the top edge).
#[must_use]
pub fn grid_plane(size_x: f32, size_z: f32, nx: u32, nz: u32) -> MeshData {
    debug_assert!(size_x > 0.0 && size_z > 0.0, "size {size_x} x {size_z}");
    let nx = nx.max(1);
    let nz = nz.max(1);
    let vertex_count = (nx as usize + 1) * (nz as usize + 1);
    let mut positions = Vec::with_capacity(vertex_count);
    let mut uvs = Vec::with_capacity(vertex_count);
    for k in 0..=nz {
        let v = k as f32 / nz as f32;
        for i in 0..=nx {
            let u = i as f32 / nx as f32;
            positions.push(Vec3::new((u - 0.5) * size_x, 0.0, (v - 0.5) * size_z));
            uvs.push(Vec2::new(u, v));
        }
    }
    let normals = vec![Vec3::Y; vertex_count];

    let at = |i: u32, k: u32| k * (nx + 1) + i;
    let mut indices = Vec::with_capacity(6 * nx as usize * nz as usize);
    for k in 0..nz {
        for i in 0..nx {
            // a at (x, z), b one step +Z, c one step +X+Z, d one step +X: CCW seen from +Y.
            let (a, b, c, d) = (at(i, k), at(i, k + 1), at(i + 1, k + 1), at(i + 1, k));
            indices.extend_from_slice(&[a, b, c, a, c, d]);
        }
    }

    MeshData {
        positions,
        normals,
        uvs,
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices,
    }
}

/// An axis-aligned box about the origin with the given half-extents (metres, each > 0):
/// 6 faces of 4 vertices (24, faceted: each face has its own normals) and 2 triangles (12).
/// Each face's uvs span [0, 1]^2 with v = 0 at the face's top (+Y, or -Z for the top and
/// bottom faces seen from outside).
#[must_use]
pub fn cuboid(half_extents: Vec3) -> MeshData {
    debug_assert!(
        half_extents.min_element() > 0.0,
        "half extents {half_extents}"
    );
    // (normal, u axis, v axis) with u x v = normal, so corners in (u, v) order are CCW.
    const FACES: [(Vec3, Vec3, Vec3); 6] = [
        (Vec3::X, Vec3::NEG_Z, Vec3::Y),
        (Vec3::NEG_X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::X, Vec3::NEG_Z),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::NEG_X, Vec3::Y),
    ];
    // Corner signs along (u, v) and their texture coordinates, counter-clockwise.
    const CORNERS: [(f32, f32, Vec2); 4] = [
        (-1.0, -1.0, Vec2::new(0.0, 1.0)),
        (1.0, -1.0, Vec2::new(1.0, 1.0)),
        (1.0, 1.0, Vec2::new(1.0, 0.0)),
        (-1.0, 1.0, Vec2::new(0.0, 0.0)),
    ];
    let mut mesh = MeshData {
        positions: Vec::with_capacity(24),
        normals: Vec::with_capacity(24),
        uvs: Vec::with_capacity(24),
        uvs1: Vec::new(),
        colors: Vec::new(),
        tangents: Vec::new(),
        indices: Vec::with_capacity(36),
    };
    for (face, &(normal, u_axis, v_axis)) in FACES.iter().enumerate() {
        for &(su, sv, uv) in &CORNERS {
            mesh.positions
                .push((normal + su * u_axis + sv * v_axis) * half_extents);
            mesh.normals.push(normal);
            mesh.uvs.push(uv);
        }
        let base = 4 * face as u32;
        mesh.indices
            .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks unit normals, uvs in [0, 1], indices in range, and that every non-degenerate
    /// triangle's geometric normal (CCW) agrees with its vertex normals and, for a closed convex
    /// mesh about the origin, points outward. Returns the number of degenerate triangles.
    fn check(mesh: &MeshData, convex_about_origin: bool) -> usize {
        assert_eq!(mesh.positions.len(), mesh.normals.len());
        assert_eq!(mesh.positions.len(), mesh.uvs.len());
        assert_eq!(mesh.indices.len() % 3, 0);
        for (v, n) in mesh.normals.iter().enumerate() {
            assert!(n.is_finite(), "normal {v} is {n}");
            assert!((n.length() - 1.0).abs() < 1e-5, "normal {v} is {n}");
        }
        for uv in &mesh.uvs {
            assert!(
                uv.cmpge(Vec2::ZERO).all() && uv.cmple(Vec2::ONE).all(),
                "uv {uv}"
            );
        }
        let n_vertices = mesh.positions.len() as u32;
        assert!(mesh.indices.iter().all(|&i| i < n_vertices));
        let mut degenerate = 0;
        for t in 0..mesh.triangle_count() {
            let [p0, p1, p2] = mesh.triangle(t);
            let cross = (p1 - p0).cross(p2 - p0);
            let Some(geometric) = cross.try_normalize() else {
                degenerate += 1;
                continue;
            };
            for &i in &mesh.indices[3 * t..3 * t + 3] {
                let n = mesh.normals[i as usize];
                assert!(
                    geometric.dot(n) > 0.5,
                    "triangle {t}: face normal {geometric} vs vertex normal {n}"
                );
            }
            if convex_about_origin {
                let centroid = (p0 + p1 + p2) / 3.0;
                assert!(geometric.dot(centroid) > 0.0, "triangle {t} faces inward");
            }
        }
        degenerate
    }

    #[test]
    fn sphere_counts_follow_the_pole_fans() {
        for (stacks, slices) in [(2, 3), (3, 4), (8, 12), (48, 64)] {
            let m = uv_sphere(1.0, stacks, slices);
            let (s, l) = (stacks as usize, slices as usize);
            assert_eq!(m.triangle_count(), 2 * s * l - 2 * l);
            assert_eq!(m.positions.len(), (s + 1) * (l + 1));
        }
    }

    #[test]
    fn sphere_708_by_706_has_998284_triangles() {
        let m = uv_sphere(1.0, 708, 706);
        assert_eq!(m.triangle_count(), 998_284);
        assert_eq!(check(&m, true), 0);
    }

    #[test]
    fn sphere_is_outward_ccw_with_analytic_normals() {
        let radius = 2.5;
        let m = uv_sphere(radius, 16, 24);
        assert_eq!(check(&m, true), 0);
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!((p.length() - radius).abs() < 1e-5);
            assert!((*p / radius - *n).length() < 1e-6);
        }
        assert_eq!(m.normals[0], Vec3::Y);
        assert_eq!(*m.normals.last().unwrap(), Vec3::NEG_Y);
    }

    #[test]
    fn sphere_seam_is_watertight() {
        let slices = 7;
        let m = uv_sphere(1.0, 5, slices);
        let ring = slices as usize + 1;
        for i in 0..=5 {
            assert_eq!(
                m.positions[i * ring],
                m.positions[i * ring + slices as usize]
            );
        }
    }

    #[test]
    fn tiny_and_huge_spheres_have_unit_normals() {
        for radius in [1e-4, 1e6] {
            let m = uv_sphere(radius, 6, 8);
            assert_eq!(check(&m, true), 0);
        }
    }

    #[test]
    fn grid_plane_faces_up() {
        let m = grid_plane(8.0, 4.0, 16, 8);
        assert_eq!(m.triangle_count(), 2 * 16 * 8);
        assert_eq!(m.positions.len(), 17 * 9);
        assert_eq!(check(&m, false), 0);
        for t in 0..m.triangle_count() {
            let [p0, p1, p2] = m.triangle(t);
            assert!(
                (p1 - p0)
                    .cross(p2 - p0)
                    .normalize()
                    .abs_diff_eq(Vec3::Y, 1e-6)
            );
        }
        let (min, max) = m.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        assert_eq!(min, Vec3::new(-4.0, 0.0, -2.0));
        assert_eq!(max, Vec3::new(4.0, 0.0, 2.0));
    }

    #[test]
    fn cuboid_is_faceted_outward_ccw() {
        let h = Vec3::new(1.0, 2.0, 0.5);
        let m = cuboid(h);
        assert_eq!(m.positions.len(), 24);
        assert_eq!(m.triangle_count(), 12);
        assert_eq!(check(&m, true), 0);
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert_eq!(p.abs(), h);
            // On the face of its normal.
            assert_eq!(p.dot(*n), (h * *n).abs().max_element());
        }
        // Each normal exactly matches its face's geometric normal.
        for t in 0..12 {
            let [p0, p1, p2] = m.triangle(t);
            let face = (p1 - p0).cross(p2 - p0).normalize();
            let n = m.normals[m.indices[3 * t] as usize];
            assert!(face.abs_diff_eq(n, 1e-6));
        }
    }
}
