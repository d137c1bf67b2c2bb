//! Moving the vertices along their normals by the filtered height, then recomputing the
//! normals from the displaced triangles.

use std::collections::HashMap;

use glam::{Quat, Vec2, Vec3, Vec4};

use super::{Displacement, subdivide};
use crate::scene::MeshData;
use crate::texture::{Footprint, TextureFilter};

/// Original normals closer than this (cosine) at one position belong to one smooth surface
/// split only for its texture coordinates (a uv seam): their displaced normals are shared.
/// Normals further apart are a crease the mesh meant (a cube's edge) and stay apart.
const SAME_SURFACE_COS: f32 = 0.99;

/// `mesh` subdivided as `displacement` says, each vertex moved by D along its normal, with
/// normals recomputed from the displaced surface: each turned as the area-weighted face normals
/// around it turned (shared across uv seams, kept apart across creases), so a height that
/// leaves the surface's direction alone leaves the mesh's own normals as they were. A mesh without
/// the map's texture coordinates comes back unchanged (nothing says where the map lies).
#[must_use]
pub fn displaced_mesh(mesh: &MeshData, displacement: &Displacement) -> MeshData {
    let uvs = mesh.uv_set(displacement.map.tex_coord);
    if uvs.is_empty() || uvs.len() != mesh.positions.len() || mesh.normals.len() != uvs.len() {
        return mesh.clone();
    }
    let mut out = subdivide(mesh, displacement.levels_for(mesh.triangle_count()));
    let heights = vertex_heights(&out, displacement);
    // Vertices at one position move together (one mean height along their summed normal), so a
    // mesh split at uv seams, poles or creases stays closed: no cracks open between them.
    // The groups are found once: they move together, so they stay the groups after it.
    let groups = coincident(&out.positions);
    let moves: Vec<Vec3> = {
        let mut moves = vec![Vec3::ZERO; out.positions.len()];
        for group in &groups {
            let direction = group
                .iter()
                .map(|&v| out.normals[v as usize])
                .sum::<Vec3>()
                .try_normalize()
                .unwrap_or(out.normals[group[0] as usize]);
            let d = group.iter().map(|&v| heights[v as usize]).sum::<f32>() / group.len() as f32;
            for &v in group {
                moves[v as usize] = direction * d;
            }
        }
        moves
    };
    let before = face_normal_sums(&out, &groups);
    for (p, m) in out.positions.iter_mut().zip(moves) {
        *p += m;
    }
    let after = face_normal_sums(&out, &groups);
    turn_normals(&mut out, &before, &after);
    out
}

/// The vertices grouped by identical position (each group in index order, every vertex once).
fn coincident(positions: &[Vec3]) -> Vec<Vec<u32>> {
    let mut by_position: HashMap<[u32; 3], usize> = HashMap::with_capacity(positions.len());
    let mut groups: Vec<Vec<u32>> = Vec::new();
    for (v, p) in positions.iter().enumerate() {
        // -0.0 and 0.0 are one position.
        let key = (*p + Vec3::ZERO).to_array().map(f32::to_bits);
        let g = *by_position.entry(key).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(v as u32);
    }
    groups
}

/// D at each vertex: the map filtered over the uv spacing of the vertex's edges (trilinear),
/// so a vertex does not point-sample detail finer than the mesh can hold (it would alias).
fn vertex_heights(mesh: &MeshData, displacement: &Displacement) -> Vec<f32> {
    let uvs = mesh.uv_set(displacement.map.tex_coord);
    let n = mesh.positions.len();
    let (mut spacing, mut edges) = (vec![0.0f32; n], vec![0u32; n]);
    for t in mesh.indices.chunks_exact(3) {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let l = uvs[a as usize].distance(uvs[b as usize]);
            for v in [a, b] {
                spacing[v as usize] += l;
                edges[v as usize] += 1;
            }
        }
    }
    (0..n)
        .map(|v| {
            let l = if edges[v] == 0 {
                0.0
            } else {
                spacing[v] / edges[v] as f32
            };
            let footprint = Footprint {
                uv: uvs[v],
                ddx: Vec2::new(l, 0.0),
                ddy: Vec2::new(0.0, l),
            };
            let texel = displacement
                .map
                .sample(TextureFilter::Trilinear, &[footprint; 2]);
            let d = displacement.scale * texel.x;
            if d.is_finite() { d } else { 0.0 }
        })
        .collect()
}

/// Area-weighted face normals summed per vertex, then per position over the vertices whose
/// normals agree ([`SAME_SURFACE_COS`]): one smooth surface split only at a uv seam or a pole
/// gets one sum, a crease keeps its sides apart.
fn face_normal_sums(mesh: &MeshData, groups: &[Vec<u32>]) -> Vec<Vec3> {
    let mut sums = vec![Vec3::ZERO; mesh.positions.len()];
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize]);
        // |cross| is twice the area: the area weighting.
        let face = (b - a).cross(c - a);
        for &v in t {
            sums[v as usize] += face;
        }
    }
    let mut shared = sums.clone();
    for group in groups.iter().filter(|g| g.len() > 1) {
        for &v in group {
            let n = mesh.normals[v as usize];
            shared[v as usize] = group
                .iter()
                .filter(|&&w| n.dot(mesh.normals[w as usize]) > SAME_SURFACE_COS)
                .map(|&w| sums[w as usize])
                .sum();
        }
    }
    shared
}

/// Each vertex normal turned by the rotation that takes the surface's normal before the
/// displacement (`before`, from the faces) to the one after it (`after`): the displaced
/// surface's normals, and a mesh's own smooth normals kept exactly where the height does not
/// change the surface's direction (a zero or constant height). Tangents are turned with them.
fn turn_normals(mesh: &mut MeshData, before: &[Vec3], after: &[Vec3]) {
    for (v, normal) in mesh.normals.iter_mut().enumerate() {
        let (Some(a), Some(b)) = (before[v].try_normalize(), after[v].try_normalize()) else {
            // Degenerate faces only: nothing says how the surface turned.
            continue;
        };
        let turn = Quat::from_rotation_arc(a, b);
        *normal = (turn * *normal).normalize();
        if let Some(tangent) = mesh.tangents.get_mut(v) {
            let t = turn * tangent.truncate();
            let t = (t - *normal * normal.dot(t)).try_normalize().unwrap_or(t);
            *tangent = Vec4::from((t, tangent.w));
        }
    }
}
