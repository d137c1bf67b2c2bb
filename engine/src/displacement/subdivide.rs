//! Midpoint subdivision of a triangle mesh (each triangle into four), every vertex attribute
//! interpolated at the edge midpoints, so a coarse mesh can carry a displacement map's detail.
//! Edges shared by two triangles share their midpoint (no cracks).

use std::collections::HashMap;

use crate::scene::MeshData;

/// `mesh` subdivided `levels` times (4^levels as many triangles). The new normals and tangents
/// are the normalised means of the edge's ends; displacement recomputes the normals anyway.
#[must_use]
pub fn subdivide(mesh: &MeshData, levels: u32) -> MeshData {
    let mut out = mesh.clone();
    for _ in 0..levels {
        out = subdivide_once(&out);
    }
    out
}

fn subdivide_once(mesh: &MeshData) -> MeshData {
    let mut out = mesh.clone();
    out.indices = Vec::with_capacity(mesh.indices.len() * 4);
    let mut midpoints: HashMap<(u32, u32), u32> =
        HashMap::with_capacity(mesh.indices.len() * 3 / 2);
    let mut midpoint = |a: u32, b: u32, out: &mut MeshData| -> u32 {
        let key = (a.min(b), a.max(b));
        *midpoints.entry(key).or_insert_with(|| {
            let (a, b) = (a as usize, b as usize);
            let m = out.positions.len() as u32;
            out.positions
                .push((out.positions[a] + out.positions[b]) * 0.5);
            let n = (out.normals[a] + out.normals[b]).normalize_or(out.normals[a]);
            out.normals.push(n);
            if !out.uvs.is_empty() {
                out.uvs.push((out.uvs[a] + out.uvs[b]) * 0.5);
            }
            if !out.uvs1.is_empty() {
                out.uvs1.push((out.uvs1[a] + out.uvs1[b]) * 0.5);
            }
            if !out.colors.is_empty() {
                out.colors.push((out.colors[a] + out.colors[b]) * 0.5);
            }
            if !out.tangents.is_empty() {
                let (ta, tb) = (out.tangents[a], out.tangents[b]);
                let t = (ta.truncate() + tb.truncate()).normalize_or(ta.truncate());
                out.tangents.push(t.extend(ta.w));
            }
            m
        })
    };
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]];
        let ab = midpoint(a, b, &mut out);
        let bc = midpoint(b, c, &mut out);
        let ca = midpoint(c, a, &mut out);
        // Counter-clockwise kept: three corners and the middle.
        out.indices
            .extend_from_slice(&[a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca]);
    }
    out
}
