//! Vertex normals (stub, being written).
use crate::scene::MeshData;
/// Computes vertex normals with a crease angle (radians).
pub fn compute_vertex_normals(_mesh: &mut MeshData, _crease_angle: f32) { todo!() }
