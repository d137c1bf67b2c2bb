//! Bump mapping at each shading frequency (FvDFH 16.3.3): the surface frames the perturbation
//! ([`crate::texture::bump`]) needs, made once per geometry change by [`build_tangent_frames`]
//! (a system only bump-mapped scenes schedule), and read where each frequency evaluates the
//! normal.
//!
//! - Phong, BSP and the ray tracer perturb per pixel (per hit): the frame of the triangle the
//!   pixel lies on, with the vertex tangents interpolated at the pixel.
//! - Gouraud perturbs at the vertices, flat once per polygon, with the map filtered at the
//!   mesh's own scale: a vertex or a polygon cannot show a bump smaller than the polygons
//!   around it, which is the chapter's point that bump mapping needs per-pixel normals.

use bevy_ecs::prelude::*;
use glam::{Mat3, Vec2, Vec3, Vec4};

use crate::batch::{WorldBatch, robust_length};
use crate::scene::{GlobalTransform, Mesh};
use crate::texture::bump::uv_derivatives;
use crate::texture::{Footprint, SurfaceTextures, TangentFrame};

/// The uv frames of the bump-mapped objects of the [`WorldBatch`] (zero elsewhere).
#[derive(Resource, Clone, Debug, Default)]
pub struct TangentFrames {
    /// dP/du of each triangle, world space, in the uv set of its material's bump map (else of
    /// its normal map).
    pub dp_du: Vec<Vec3>,
    /// dP/dv of each triangle.
    pub dp_dv: Vec<Vec3>,
    /// World-space unit tangent of each vertex with the bitangent's sign in w (zero where the
    /// mesh has no tangents).
    pub tangents: Vec<Vec4>,
    /// dP/du at each vertex: the area-weighted mean of its triangles'.
    pub vertex_dp_du: Vec<Vec3>,
    /// dP/dv at each vertex.
    pub vertex_dp_dv: Vec<Vec3>,
    /// The mean uv length of the edges at each vertex: the footprint a vertex's lookup filters.
    pub vertex_extent: Vec<f32>,
}

impl TangentFrames {
    /// Whether `build_tangent_frames` has built them (it sizes them to the batch's triangles;
    /// a batch without triangles has no pixel to read them).
    #[must_use]
    pub fn is_built(&self) -> bool {
        !self.dp_du.is_empty()
    }

    /// The frame at barycentric coordinates `w` of batch triangle `t`.
    #[must_use]
    #[inline]
    pub fn at(&self, world: &WorldBatch, t: u32, w: [f32; 3]) -> TangentFrame {
        let v = world.triangles[t as usize].map(|i| i as usize);
        TangentFrame {
            dp_du: self.dp_du[t as usize],
            dp_dv: self.dp_dv[t as usize],
            tangent: self.tangents[v[0]] * w[0]
                + self.tangents[v[1]] * w[1]
                + self.tangents[v[2]] * w[2],
        }
    }

    /// The frame at the point `position` of batch triangle `t` (its barycentric coordinates
    /// from the position: a rasterized or BSP-split fragment lies in its source triangle's
    /// plane).
    #[must_use]
    #[inline]
    pub fn at_point(&self, world: &WorldBatch, t: u32, position: Vec3) -> TangentFrame {
        let p = world.triangles[t as usize].map(|i| world.positions[i as usize]);
        self.at(world, t, barycentric(p, position))
    }

    /// The frame at batch vertex `v` (Gouraud).
    #[must_use]
    #[inline]
    pub fn at_vertex(&self, v: usize) -> TangentFrame {
        TangentFrame {
            dp_du: self.vertex_dp_du[v],
            dp_dv: self.vertex_dp_dv[v],
            tangent: self.tangents[v],
        }
    }
}

/// Barycentric coordinates of `q` projected onto the plane of triangle `p` (the centroid for a
/// degenerate triangle).
#[must_use]
#[inline]
pub fn barycentric(p: [Vec3; 3], q: Vec3) -> [f32; 3] {
    let (e1, e2, d) = (p[1] - p[0], p[2] - p[0], q - p[0]);
    let (a11, a12, a22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let det = a11 * a22 - a12 * a12;
    if det.is_nan() || det.abs() <= f32::MIN_POSITIVE {
        return [1.0 / 3.0; 3];
    }
    let (b1, b2) = (d.dot(e1), d.dot(e2));
    let w1 = (a22 * b1 - a12 * b2) / det;
    let w2 = (a11 * b2 - a12 * b1) / det;
    [1.0 - w1 - w2, w1, w2]
}

/// The uv set a material's bump (else normal) map reads, 0 or 1.
fn frame_set(textures: &SurfaceTextures) -> u8 {
    match (&textures.bump, &textures.normal) {
        (Some(b), _) => b.map.tex_coord.min(1),
        (None, Some(n)) => n.map.tex_coord.min(1),
        (None, None) => 0,
    }
}

/// A vertex's footprint for Gouraud's lookups: its uv set's coordinates and the mean uv length
/// of its edges along both axes.
#[must_use]
#[inline]
pub fn vertex_footprints(world: &WorldBatch, frames: &TangentFrames, v: usize) -> [Footprint; 2] {
    let e = frames.vertex_extent[v];
    let at = |uv: Vec2| Footprint {
        uv,
        ddx: Vec2::new(e, 0.0),
        ddy: Vec2::new(0.0, e),
    };
    [at(world.uvs[v]), at(world.uvs1[v])]
}

/// Modeling transform (bump-mapped scenes): the uv frames of every bump- or normal-mapped
/// object in world space. It rebuilds them whenever it runs: recipes schedule it with the run
/// condition `resource_changed::<WorldBatch>` (bevy's change detection: a schedule's first run
/// counts as a change), so it runs only when the world batch was rebuilt.
pub fn build_tangent_frames(
    world: Res<WorldBatch>,
    meshes: Query<(&Mesh, &GlobalTransform)>,
    mut frames: ResMut<TangentFrames>,
) {
    let w = &*world;
    let f = &mut *frames;
    let (nt, nv) = (w.triangles.len(), w.positions.len());
    for (v, n) in [
        (&mut f.dp_du, nt),
        (&mut f.dp_dv, nt),
        (&mut f.vertex_dp_du, nv),
        (&mut f.vertex_dp_dv, nv),
    ] {
        v.clear();
        v.resize(n, Vec3::ZERO);
    }
    f.tangents.clear();
    f.tangents.resize(nv, Vec4::ZERO);
    f.vertex_extent.clear();
    f.vertex_extent.resize(nv, 0.0);
    let mut edges = vec![0u32; nv];
    let mut total = vec![0.0f32; nv];
    for object in &w.objects {
        let textures = &w.source_materials[object.material as usize].textures;
        if !textures.bump_mapped() {
            continue;
        }
        let uvs = if frame_set(textures) == 0 {
            &w.uvs
        } else {
            &w.uvs1
        };
        // Each triangle's affine uv parametrisation, and its area-weighted share at its corners.
        for t in object.triangles.start as usize..object.triangles.end as usize {
            let v = w.triangles[t].map(|i| i as usize);
            let p = v.map(|i| w.positions[i]);
            let uv = v.map(|i| uvs[i]);
            let Some((du, dv)) = uv_derivatives(p, uv) else {
                continue;
            };
            f.dp_du[t] = du;
            f.dp_dv[t] = dv;
            let area = robust_length((p[1] - p[0]).cross(p[2] - p[0]));
            for (k, &i) in v.iter().enumerate() {
                f.vertex_dp_du[i] += area * du;
                f.vertex_dp_dv[i] += area * dv;
                f.vertex_extent[i] += (uv[(k + 1) % 3] - uv[k]).length();
                edges[i] += 1;
                total[i] += area;
            }
        }
        // The mesh's tangents to world space: T like an edge, w flipped by a mirror.
        if let Ok((mesh, global)) = meshes.get(object.entity)
            && mesh.0.tangents.len() == object.vertices.len()
        {
            let linear = Mat3::from(global.0.matrix3);
            let sign = if linear.determinant() < 0.0 {
                -1.0
            } else {
                1.0
            };
            let start = object.vertices.start as usize;
            for (k, t) in mesh.0.tangents.iter().enumerate() {
                let along = (linear * t.truncate()).normalize_or_zero();
                f.tangents[start + k] = along.extend(sign * t.w.signum());
            }
        }
    }
    // Back from area-weighted sums to means.
    for i in 0..nv {
        if total[i] > 0.0 {
            f.vertex_dp_du[i] /= total[i];
            f.vertex_dp_dv[i] /= total[i];
        }
        if edges[i] > 0 {
            f.vertex_extent[i] /= edges[i] as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barycentric_recovers_the_weights() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let w = barycentric(p, Vec3::new(0.25, 0.5, 0.0));
        assert!((w[0] - 0.25).abs() < 1e-6 && (w[1] - 0.25).abs() < 1e-6);
        assert!((w[2] - 0.5).abs() < 1e-6);
        assert_eq!(barycentric([Vec3::ZERO; 3], Vec3::X), [1.0 / 3.0; 3]);
    }
}
