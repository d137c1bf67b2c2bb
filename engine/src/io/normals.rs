//! Vertex normals from faces, for meshes that come without them (FvDFH 16.2.4, Gouraud shading:
//! `N_v = sum N_i / |sum N_i|` over the polygons sharing the vertex).
//!
//! Faces are weighted by their area (the un-normalised cross product), and a face only joins a
//! vertex's average when it is within the crease angle of the face whose corner is being
//! shaded, so a cube stays faceted and a finely tessellated sphere stays smooth. A vertex whose
//! corners end up with different normals is split.

use std::collections::HashMap;

use glam::Vec3;

use crate::scene::MeshData;

/// The crease angle the importer uses when a glTF primitive has no `NORMAL`: 60 degrees, in
/// radians. Faces meeting at a sharper angle than this keep a hard edge.
pub const DEFAULT_CREASE_ANGLE: f32 = std::f32::consts::FRAC_PI_3;

/// Slack on the crease test so that coplanar faces always smooth together despite rounding.
const CREASE_SLACK: f32 = 1e-6;

/// Corners at a position shared by more faces than this reuse results by face normal.
const SHARE_DEGREE: usize = 32;

/// Corners at a position shared by more faces than this keep their own face's normal.
const MAX_SMOOTH_DEGREE: usize = 1024;

/// Fills `mesh.normals` from the faces with crease angle `crease_angle` (radians, in [0, pi]).
///
/// Each triangle corner gets the normalised sum of the area-weighted normals of every triangle
/// touching the corner's *position* (not just its vertex index, so seams in the texture
/// coordinates do not show) whose unit normal is within `crease_angle` of the corner's own
/// triangle. Corners of one vertex that end up with different normals split the vertex (the
/// copies keep the position and uv); vertices are otherwise kept in place, so indices of
/// unsplit vertices do not change. Degenerate (zero-area) triangles get the smooth average of
/// their neighbours, or +Z if they have none: never NaN.
///
/// Triangles with an index out of range are left alone (the importer rejects them first).
pub fn compute_vertex_normals(mesh: &mut MeshData, crease_angle: f32) {
    let vertex_count = mesh.positions.len();
    let triangle_count = mesh.indices.len() / 3;
    let in_range: Vec<bool> = mesh
        .indices
        .chunks_exact(3)
        .map(|corners| corners.iter().all(|&i| (i as usize) < vertex_count))
        .collect();
    debug_assert!(in_range.iter().all(|&v| v), "index out of range");
    let valid = |t: usize| in_range[t];

    // Face normals: area-weighted (|cross| = 2 area) and unit (zero when degenerate).
    let mut weighted = vec![Vec3::ZERO; triangle_count];
    let mut unit = vec![Vec3::ZERO; triangle_count];
    for t in 0..triangle_count {
        if !valid(t) {
            continue;
        }
        let [a, b, c] = mesh.triangle(t);
        let cross = (b - a).cross(c - a);
        if cross.is_finite() {
            weighted[t] = cross;
            unit[t] = cross.normalize_or_zero();
        }
    }

    // Group vertices by position (bit pattern; -0.0 folded onto 0.0).
    let mut group_of_position: HashMap<[u32; 3], u32> = HashMap::new();
    let group: Vec<u32> = mesh
        .positions
        .iter()
        .map(|p| {
            let key = (*p + Vec3::ZERO).to_array().map(f32::to_bits);
            let next = group_of_position.len() as u32;
            *group_of_position.entry(key).or_insert(next)
        })
        .collect();
    let group_count = group_of_position.len();

    // Triangles incident on each position group, as compressed rows.
    let mut start = vec![0u32; group_count + 1];
    for t in (0..triangle_count).filter(|&t| valid(t)) {
        for &i in &mesh.indices[3 * t..3 * t + 3] {
            start[group[i as usize] as usize + 1] += 1;
        }
    }
    for g in 0..group_count {
        start[g + 1] += start[g];
    }
    let mut fill = start.clone();
    let mut incident = vec![0u32; start[group_count] as usize];
    for t in (0..triangle_count).filter(|&t| valid(t)) {
        for &i in &mesh.indices[3 * t..3 * t + 3] {
            let g = group[i as usize] as usize;
            incident[fill[g] as usize] = t as u32;
            fill[g] += 1;
        }
    }

    // Average, per corner, the faces within the crease angle of the corner's face. Where many
    // faces meet, corners with the same face normal share one result, and past
    // MAX_SMOOTH_DEGREE faces a corner keeps its face normal: the pairwise test is quadratic in
    // the number of faces at a position and must not stall on a pathological fan.
    let cos_crease = crease_angle.clamp(0.0, std::f32::consts::PI).cos() - CREASE_SLACK;
    let mut shared: HashMap<(u32, [u32; 3]), Vec3> = HashMap::new();
    let mut corner_normal = |t: usize, vertex: u32| -> Vec3 {
        let g = group[vertex as usize] as usize;
        let faces = &incident[start[g] as usize..start[g + 1] as usize];
        let own = unit[t];
        if faces.len() > MAX_SMOOTH_DEGREE && own != Vec3::ZERO {
            return own;
        }
        let key = (g as u32, own.to_array().map(f32::to_bits));
        if faces.len() > SHARE_DEGREE
            && let Some(&n) = shared.get(&key)
        {
            return n;
        }
        let mut sum = Vec3::ZERO;
        for &f in faces {
            let f = f as usize;
            // A degenerate face has no direction of its own: it takes every neighbour.
            if f == t || own == Vec3::ZERO || unit[f].dot(own) >= cos_crease {
                sum += weighted[f];
            }
        }
        let n = sum
            .try_normalize()
            .or_else(|| own.try_normalize())
            .unwrap_or(Vec3::Z);
        if faces.len() > SHARE_DEGREE {
            shared.insert(key, n);
        }
        n
    };

    // Assign normals; a vertex keeps its slot for its first normal and is copied for others.
    let mut normals: Vec<Option<Vec3>> = vec![None; vertex_count];
    let mut copies: HashMap<(u32, [u32; 3]), u32> = HashMap::new();
    let has_uvs = mesh.uvs.len() == vertex_count;
    let has_uvs1 = mesh.uvs1.len() == vertex_count;
    let has_colors = mesh.colors.len() == vertex_count;
    let has_tangents = mesh.tangents.len() == vertex_count;
    for t in (0..triangle_count).filter(|&t| valid(t)) {
        for k in 0..3 {
            let vertex = mesh.indices[3 * t + k];
            let n = corner_normal(t, vertex);
            let v = vertex as usize;
            let index = match normals[v] {
                None => {
                    normals[v] = Some(n);
                    vertex
                }
                Some(existing) if existing.to_array() == n.to_array() => vertex,
                Some(_) => *copies
                    .entry((vertex, n.to_array().map(f32::to_bits)))
                    .or_insert_with(|| {
                        let copy = normals.len() as u32;
                        normals.push(Some(n));
                        mesh.positions.push(mesh.positions[v]);
                        if has_uvs {
                            mesh.uvs.push(mesh.uvs[v]);
                        }
                        if has_uvs1 {
                            mesh.uvs1.push(mesh.uvs1[v]);
                        }
                        if has_colors {
                            mesh.colors.push(mesh.colors[v]);
                        }
                        if has_tangents {
                            mesh.tangents.push(mesh.tangents[v]);
                        }
                        copy
                    }),
            };
            mesh.indices[3 * t + k] = index;
        }
    }
    // Vertices no triangle uses keep a unit normal too.
    mesh.normals = normals.into_iter().map(|n| n.unwrap_or(Vec3::Z)).collect();
}

/// Repairs imported normals in place without splitting vertices: normalises each one, and
/// replaces zero-length ones by the area-weighted average of the faces using that vertex (or +Z
/// if none has an area). Returns how many were replaced. `mesh.normals` must have one entry per
/// position and be finite.
pub fn repair_vertex_normals(mesh: &mut MeshData) -> usize {
    debug_assert_eq!(mesh.normals.len(), mesh.positions.len());
    let zero: Vec<bool> = mesh
        .normals
        .iter()
        .map(|n| n.length_squared() <= f32::MIN_POSITIVE)
        .collect();
    let replaced = zero.iter().filter(|&&z| z).count();
    if replaced > 0 {
        let mut sums = vec![Vec3::ZERO; mesh.positions.len()];
        for t in 0..mesh.triangle_count() {
            let corners = &mesh.indices[3 * t..3 * t + 3];
            if corners.iter().any(|&i| i as usize >= mesh.positions.len()) {
                continue;
            }
            let [a, b, c] = mesh.triangle(t);
            let cross = (b - a).cross(c - a);
            if cross.is_finite() {
                for &i in corners {
                    sums[i as usize] += cross;
                }
            }
        }
        for (i, sum) in sums.into_iter().enumerate() {
            if zero[i] {
                mesh.normals[i] = sum.try_normalize().unwrap_or(Vec3::Z);
            }
        }
    }
    for n in &mut mesh.normals {
        *n = n.try_normalize().unwrap_or(Vec3::Z);
    }
    replaced
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    /// A unit cube of 8 shared vertices, 12 counter-clockwise triangles.
    fn shared_cube() -> MeshData {
        let positions = (0..8)
            .map(|i| {
                Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32) * 2.0 - 1.0
            })
            .collect();
        // Quads (counter-clockwise seen from outside): -x, +x, -y, +y, -z, +z.
        let quads: [[u32; 4]; 6] = [
            [0, 4, 6, 2],
            [1, 3, 7, 5],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 2, 3, 1],
            [4, 5, 7, 6],
        ];
        let indices = quads
            .iter()
            .flat_map(|q| [q[0], q[1], q[2], q[0], q[2], q[3]])
            .collect();
        MeshData {
            positions,
            normals: Vec::new(),
            uvs: Vec::new(),
            uvs1: Vec::new(),
            colors: Vec::new(),
            tangents: Vec::new(),
            indices,
        }
    }

    #[test]
    fn cube_becomes_faceted() {
        let mut mesh = shared_cube();
        compute_vertex_normals(&mut mesh, DEFAULT_CREASE_ANGLE);
        assert_eq!(mesh.positions.len(), 24);
        assert_eq!(mesh.normals.len(), 24);
        assert_eq!(mesh.triangle_count(), 12);
        for t in 0..12 {
            let [a, b, c] = mesh.triangle(t);
            let face = (b - a).cross(c - a).normalize();
            // Outward: the cube is centred on the origin.
            assert!(face.dot(a + b + c) > 0.0, "triangle {t} faces inward");
            for &i in &mesh.indices[3 * t..3 * t + 3] {
                assert!((mesh.normals[i as usize] - face).length() < 1e-6);
            }
        }
    }

    #[test]
    fn cube_is_smooth_past_ninety_degrees() {
        let mut mesh = shared_cube();
        compute_vertex_normals(&mut mesh, 100f32.to_radians());
        assert_eq!(mesh.positions.len(), 8);
        // Every corner averages its three faces (weighted by the triangles touching it).
        for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
            assert!(n.dot(p.normalize()) > 0.9, "{p} {n}");
            assert!((0..3).all(|axis| n[axis] * p[axis] > 0.0), "{p} {n}");
        }
    }

    /// A UV sphere with a duplicated seam (different uvs) and one vertex per pole.
    fn uv_sphere(rings: u32, segments: u32) -> MeshData {
        let mut mesh = MeshData::default();
        mesh.positions.push(Vec3::Y);
        mesh.uvs.push(Vec2::new(0.5, 0.0));
        for r in 1..rings {
            let theta = std::f32::consts::PI * r as f32 / rings as f32;
            for s in 0..=segments {
                let phi = std::f32::consts::TAU * s as f32 / segments as f32;
                let s_phi = if s == segments { 0.0 } else { phi };
                mesh.positions.push(Vec3::new(
                    theta.sin() * s_phi.cos(),
                    theta.cos(),
                    -theta.sin() * s_phi.sin(),
                ));
                mesh.uvs.push(Vec2::new(
                    s as f32 / segments as f32,
                    r as f32 / rings as f32,
                ));
            }
        }
        mesh.positions.push(Vec3::NEG_Y);
        mesh.uvs.push(Vec2::new(0.5, 1.0));
        let row = segments + 1;
        let at = |r: u32, s: u32| 1 + (r - 1) * row + s;
        let south = mesh.positions.len() as u32 - 1;
        for s in 0..segments {
            mesh.indices.extend([0, at(1, s), at(1, s + 1)]);
            for r in 1..rings - 1 {
                let (a, b, c, d) = (at(r, s), at(r + 1, s), at(r + 1, s + 1), at(r, s + 1));
                mesh.indices.extend([a, b, c, a, c, d]);
            }
            mesh.indices
                .extend([at(rings - 1, s), south, at(rings - 1, s + 1)]);
        }
        mesh
    }

    #[test]
    fn sphere_stays_smooth() {
        let mut mesh = uv_sphere(24, 48);
        let vertices = mesh.positions.len();
        // Winding check: counter-clockwise seen from outside.
        let [a, b, c] = mesh.triangle(5);
        assert!((b - a).cross(c - a).dot(a) > 0.0);
        compute_vertex_normals(&mut mesh, DEFAULT_CREASE_ANGLE);
        assert_eq!(
            mesh.positions.len(),
            vertices,
            "a smooth sphere needs no split"
        );
        for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
            let analytic = p.normalize();
            assert!(n.dot(analytic) > 0.9995, "normal {n} at {p}");
            assert!((n.length() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn degenerate_triangles_give_no_nan() {
        let mut mesh = MeshData {
            positions: vec![
                Vec3::ZERO,
                Vec3::X,
                Vec3::Y,
                Vec3::new(2.0, 0.0, 0.0),
                Vec3::new(5.0, 5.0, 5.0),
            ],
            normals: Vec::new(),
            uvs: Vec::new(),
            uvs1: Vec::new(),
            colors: Vec::new(),
            tangents: Vec::new(),
            // A real triangle, a collinear sliver sharing an edge, a point triangle.
            indices: vec![0, 1, 2, 0, 1, 3, 4, 4, 4],
        };
        compute_vertex_normals(&mut mesh, DEFAULT_CREASE_ANGLE);
        assert_eq!(mesh.normals.len(), mesh.positions.len());
        for n in &mesh.normals {
            assert!(n.is_finite() && (n.length() - 1.0).abs() < 1e-6, "{n}");
        }
        let i = mesh.indices[0] as usize;
        assert!((mesh.normals[i] - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn pathological_fans_finish() {
        // 200k triangles collapsed onto one point, and a 100k-slice cone around one apex.
        let n = 100_000u32;
        let mut mesh = MeshData::default();
        mesh.positions.push(Vec3::ZERO);
        mesh.indices = vec![0; 3 * 2 * n as usize];
        for i in 0..n {
            let a = std::f32::consts::TAU * i as f32 / n as f32;
            mesh.positions.push(Vec3::new(a.cos(), a.sin(), -1.0));
        }
        mesh.positions.push(Vec3::Z);
        let apex = n + 1;
        for i in 0..n {
            mesh.indices.extend([apex, 1 + i, 1 + (i + 1) % n]);
        }
        let start = std::time::Instant::now();
        compute_vertex_normals(&mut mesh, DEFAULT_CREASE_ANGLE);
        assert!(start.elapsed().as_secs() < 20, "took {:?}", start.elapsed());
        assert!(mesh.normals.iter().all(|n| n.is_finite()));
    }

    #[test]
    fn uvs_follow_split_vertices() {
        let mut mesh = shared_cube();
        mesh.uvs = (0..8).map(|i| Vec2::splat(i as f32)).collect();
        let before = mesh.clone();
        compute_vertex_normals(&mut mesh, DEFAULT_CREASE_ANGLE);
        assert_eq!(mesh.uvs.len(), mesh.positions.len());
        for (t, (old, new)) in before.indices.iter().zip(&mesh.indices).enumerate() {
            assert_eq!(
                mesh.positions[*new as usize], before.positions[*old as usize],
                "corner {t}"
            );
            assert_eq!(mesh.uvs[*new as usize], before.uvs[*old as usize]);
        }
    }

    #[test]
    fn zero_normals_are_repaired() {
        let mut mesh = MeshData {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::splat(9.0)],
            normals: vec![Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), Vec3::Z, Vec3::ZERO],
            uvs: Vec::new(),
            uvs1: Vec::new(),
            colors: Vec::new(),
            tangents: Vec::new(),
            indices: vec![0, 1, 2],
        };
        assert_eq!(repair_vertex_normals(&mut mesh), 2);
        assert_eq!(mesh.normals, vec![Vec3::Z; 4]);
    }
}
