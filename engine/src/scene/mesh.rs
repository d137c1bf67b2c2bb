//! Triangle meshes, shared between entities through `Arc` (never copied per instance).

use std::sync::Arc;

use bevy_ecs::prelude::*;
use glam::{Vec2, Vec3, Vec4};

/// Vertex data in the mesh's local frame. Triangles are counter-clockwise seen from the front.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshData {
    /// Vertex positions, local frame.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals, one per position.
    pub normals: Vec<Vec3>,
    /// Texture coordinates (glTF `TEXCOORD_0`), empty or one per position.
    pub uvs: Vec<Vec2>,
    /// The second texture coordinate set (glTF `TEXCOORD_1`), empty or one per position.
    pub uvs1: Vec<Vec2>,
    /// Linear RGB vertex colours multiplying O_d (glTF `COLOR_0`), empty or one per position.
    pub colors: Vec<Vec3>,
    /// Unit tangents along +u with the bitangent's sign in w (glTF `TANGENT`: bitangent =
    /// `w (normal x tangent)`), empty or one per position. Read from the file, else made by
    /// MikkTSpace for a material with a normal map.
    pub tangents: Vec<Vec4>,
    /// Three indices per triangle into the vertex arrays.
    pub indices: Vec<u32>,
}

impl MeshData {
    /// Number of triangles.
    #[must_use]
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// Texture coordinate set `set` (0: `TEXCOORD_0`, else `TEXCOORD_1`); empty when absent.
    #[must_use]
    pub fn uv_set(&self, set: u8) -> &[Vec2] {
        if set == 0 { &self.uvs } else { &self.uvs1 }
    }

    /// Corner positions of triangle `t`.
    #[must_use]
    pub fn triangle(&self, t: usize) -> [Vec3; 3] {
        let i = &self.indices[3 * t..3 * t + 3];
        [
            self.positions[i[0] as usize],
            self.positions[i[1] as usize],
            self.positions[i[2] as usize],
        ]
    }

    /// Fills `normals` from the faces: a face's normal joins a vertex's average only where it is
    /// within `crease_angle` (radians) of the faces sharing that vertex position, so a cube stays
    /// faceted and a sphere smooth (the chapter's `N_v = sum N_i / |sum N_i|`, area-weighted).
    /// Vertices are split where a crease demands it.
    pub fn compute_normals(&mut self, crease_angle: f32) {
        crate::io::normals::compute_vertex_normals(self, crease_angle);
    }
}

/// A mesh instance: the component users attach to an entity (with `Transform` and `Material`).
#[derive(Component, Clone, Debug)]
pub struct Mesh(pub Arc<MeshData>);

impl Mesh {
    /// Wraps mesh data for sharing.
    #[must_use]
    pub fn new(data: MeshData) -> Self {
        Self(Arc::new(data))
    }
}
