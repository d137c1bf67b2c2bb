//! Vertex tangents for glTF normal maps (glTF 2.0, 3.7.2.1): MikkTSpace (Mikkelsen 2008,
//! "Simulation of wrinkled surfaces revisited"), the tangent space the tools that bake normal
//! maps use, through `bevy_mikktspace`.

use glam::{Vec2, Vec4};

use crate::scene::MeshData;

/// MikkTSpace tangents (Mikkelsen 2008) of `mesh` for its uv set `set` (0 or 1) into
/// `mesh.tangents`, in glTF's convention (w the sign of the bitangent `w (N x T)`, which points
/// up the image). MikkTSpace, like the tools that bake normal maps, has v up the image: glTF's
/// v runs down, so it is given `1 - v`. Returns whether tangents were made.
pub fn generate_tangents(mesh: &mut MeshData, set: u32) -> bool {
    struct Geometry<'m> {
        mesh: &'m MeshData,
        uvs: &'m [Vec2],
        tangents: Vec<Vec4>,
    }
    impl bevy_mikktspace::Geometry for Geometry<'_> {
        fn num_faces(&self) -> usize {
            self.mesh.triangle_count()
        }
        fn num_vertices_of_face(&self, _face: usize) -> usize {
            3
        }
        fn position(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.positions[self.mesh.indices[3 * face + vert] as usize].to_array()
        }
        fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
            self.mesh.normals[self.mesh.indices[3 * face + vert] as usize].to_array()
        }
        fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
            let uv = self.uvs[self.mesh.indices[3 * face + vert] as usize];
            [uv.x, 1.0 - uv.y]
        }
        fn set_tangent(
            &mut self,
            tangent_space: Option<bevy_mikktspace::TangentSpace>,
            face: usize,
            vert: usize,
        ) {
            if let Some(t) = tangent_space {
                let v = self.mesh.indices[3 * face + vert] as usize;
                self.tangents[v] = Vec4::from_array(t.tangent_encoded());
            }
        }
    }
    let uvs = if set == 0 { &mesh.uvs } else { &mesh.uvs1 };
    let n = mesh.positions.len();
    if uvs.len() != n || mesh.normals.len() != n {
        return false;
    }
    let mut geometry = Geometry {
        mesh,
        uvs,
        tangents: vec![Vec4::ZERO; n],
    };
    if bevy_mikktspace::generate_tangents(&mut geometry).is_err() {
        return false;
    }
    let tangents = geometry.tangents;
    mesh.tangents = tangents;
    true
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;

    #[test]
    fn a_quad_upright_in_the_image_gets_plus_x_and_w_one() {
        // u along +x, v down the image (along -y): T = +x, and the bitangent n x T = +y is
        // up the image, so w = +1.
        let mut mesh = MeshData {
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
            normals: vec![Vec3::Z; 4],
            uvs: vec![
                Vec2::new(0.0, 1.0),
                Vec2::new(1.0, 1.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(0.0, 0.0),
            ],
            indices: vec![0, 1, 2, 0, 2, 3],
            ..MeshData::default()
        };
        assert!(generate_tangents(&mut mesh, 0));
        for t in &mesh.tangents {
            assert!(t.abs_diff_eq(Vec4::new(1.0, 0.0, 0.0, 1.0), 1e-6), "{t}");
        }
        // No second uv set: nothing made.
        let mut other = mesh.clone();
        other.tangents.clear();
        assert!(!generate_tangents(&mut other, 1));
        assert!(other.tangents.is_empty());
    }
}
