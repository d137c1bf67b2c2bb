//! Back-face culling for the depth pass (FvDFH 15.2.4): a mesh that bounds a solid polyhedron
//! (every edge shared by exactly two triangles, wound consistently and outward once equal
//! positions are welded) shows a light outside it its front faces first along every ray, so
//! the faces turned away from the light never hold a texel's nearest depth and need not be
//! drawn into its map: half a closed mesh's triangles.

use std::collections::{HashMap, HashSet};

use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use crate::batch::WorldBatch;
use crate::scene::{Mesh, MeshData};

/// Whether `mesh` bounds a solid: closed (each directed edge once, its reverse once, no
/// triangle with two corners welded together) and wound outward (positive signed volume of
/// every connected shell).
/// Positions are welded by their exact values (`-0` as `0`).
#[must_use]
pub fn is_solid(mesh: &MeshData) -> bool {
    let n = mesh.positions.len();
    let key = |i: usize| {
        let p = mesh.positions[i] + Vec3::ZERO; // -0 + 0 = +0
        (p.x.to_bits(), p.y.to_bits(), p.z.to_bits(), i as u32)
    };
    // Weld: the first vertex (in sorted order) with these exact coordinates stands for all.
    let mut order: Vec<(u32, u32, u32, u32)> = (0..n).into_par_iter().map(key).collect();
    order.par_sort_unstable();
    let mut weld = vec![0u32; n];
    let mut first = 0;
    for (k, o) in order.iter().enumerate() {
        if k == 0 || (o.0, o.1, o.2) != (order[k - 1].0, order[k - 1].1, order[k - 1].2) {
            first = o.3;
        }
        weld[o.3 as usize] = first;
    }
    let tris = mesh.indices.chunks_exact(3);
    if tris.len() == 0
        || !tris.remainder().is_empty()
        || mesh.indices.iter().any(|i| *i as usize >= n)
    {
        return false;
    }
    // Directed edges a -> b as a << 32 | b: each once, and each reversed once.
    let mut edges: Vec<u64> = mesh
        .indices
        .par_chunks_exact(3)
        .flat_map_iter(|t| {
            let w = [t[0], t[1], t[2]].map(|i| u64::from(weld[i as usize]));
            [(w[0], w[1]), (w[1], w[2]), (w[2], w[0])].map(|(a, b)| a << 32 | b)
        })
        .collect();
    if edges.par_iter().any(|e| (e >> 32) == (e & 0xffff_ffff)) {
        return false;
    }
    edges.par_sort_unstable();
    let once = edges.par_windows(2).all(|w| w[0] != w[1]);
    let reversed = edges.par_iter().all(|e| {
        edges
            .binary_search(&((e & 0xffff_ffff) << 32 | e >> 32))
            .is_ok()
    });
    if !once || !reversed {
        return false;
    }
    // Outward, shell by shell: the signed volume sum of (a . (b x c)) / 6 over each connected
    // component is positive (one sum for the whole mesh would let a small inside-out shell
    // pass inside a larger outward one).
    let volumes: Vec<f64> = mesh
        .indices
        .par_chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| mesh.positions[i as usize].as_dvec3());
            a.dot(b.cross(c))
        })
        .collect();
    let shell = shells(&weld, &mesh.indices);
    let mut volume = vec![0.0f64; n];
    for (t, v) in mesh.indices.chunks_exact(3).zip(volumes) {
        volume[shell[weld[t[0] as usize] as usize] as usize] += v;
    }
    mesh.indices
        .chunks_exact(3)
        .all(|t| volume[shell[weld[t[0] as usize] as usize] as usize] > 0.0)
}

/// Per welded vertex (`weld`, a vertex's representative), the representative of its connected
/// component through the triangles of `indices` (union-find, paths halved).
fn shells(weld: &[u32], indices: &[u32]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..weld.len() as u32).collect();
    let find = |parent: &mut [u32], mut x: u32| {
        while parent[x as usize] != x {
            let up = parent[parent[x as usize] as usize];
            parent[x as usize] = up;
            x = up;
        }
        x
    };
    for t in indices.chunks_exact(3) {
        let a = find(&mut parent, weld[t[0] as usize]);
        for &i in &t[1..] {
            let b = find(&mut parent, weld[i as usize]);
            if a != b {
                parent[b as usize] = a;
            }
        }
    }
    (0..weld.len() as u32)
        .map(|x| find(&mut parent, x))
        .collect()
}

/// Which meshes bound a solid, by entity, recomputed only for meshes that changed (bevy's
/// change detection on [`Mesh`]; a transform keeps it: the batch keeps a mirrored mesh's
/// fronts).
#[derive(Debug, Default)]
pub struct SolidMeshes {
    solid: HashMap<Entity, bool>,
}

impl SolidMeshes {
    /// Brings the cache up to date with the meshes of `world`'s objects; per object, whether
    /// it bounds a solid.
    pub fn update(&mut self, world: &WorldBatch, meshes: &Query<Ref<Mesh>>) -> Vec<bool> {
        let current: HashSet<Entity> = world.objects.iter().map(|o| o.entity).collect();
        self.solid.retain(|e, _| current.contains(e));
        world
            .objects
            .iter()
            .map(|o| {
                let Ok(mesh) = meshes.get(o.entity) else {
                    return false;
                };
                match self.solid.get(&o.entity) {
                    Some(s) if !mesh.is_changed() => *s,
                    _ => {
                        let s = is_solid(&mesh.0);
                        self.solid.insert(o.entity, s);
                        s
                    }
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use glam::Mat3;

    use super::*;
    use crate::io::primitives::uv_sphere;
    use crate::shadow::depth_map::{DepthFace, FaceProjection};

    /// The six 90-degree faces of a cube map around `origin` (the negative ones' frames are
    /// reflections, det -1) and an orthographic face looking along `travel`, 256 texels.
    fn faces(origin: Vec3, travel: Vec3) -> Vec<DepthFace> {
        let mut faces: Vec<DepthFace> = (0..6)
            .map(|k| {
                let (axis, sign) = (k / 2, if k % 2 == 0 { 1.0 } else { -1.0 });
                let w = sign * Mat3::IDENTITY.col(axis);
                let u = Mat3::IDENTITY.col((axis + 1) % 3);
                let v = Mat3::IDENTITY.col((axis + 2) % 3);
                let projection = FaceProjection::Perspective {
                    scale: 1.0,
                    near: 0.05,
                };
                DepthFace::new(
                    origin,
                    Mat3::from_cols(u, v, w).transpose(),
                    projection,
                    256,
                )
            })
            .collect();
        let w = travel.normalize();
        let u = w.any_orthonormal_vector();
        let projection = FaceProjection::Orthographic {
            centre: [0.0, 0.0],
            scale: 0.5,
            near: -4.0,
            range: 8.0,
        };
        let rows = Mat3::from_cols(u, w.cross(u), w).transpose();
        faces.push(DepthFace::new(Vec3::ZERO, rows, projection, 256));
        faces
    }

    /// A sphere drawn without the faces it turns away from the light gives every face of a
    /// cube map (light 1.6 m from its centre: the sphere spans five faces) and an orthographic
    /// face the same depth at every texel as drawn whole; turned inside out (its fronts
    /// inward), culling keeps the far side, so most of its texels are farther than the whole
    /// draw's: the culling is on, and oriented as the light sees the triangles in every face's
    /// frame.
    #[test]
    fn culling_a_solids_back_faces_keeps_every_texel() {
        let sphere = uv_sphere(1.0, 48, 64);
        let mut inside_out = sphere.clone();
        for t in inside_out.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
        let triangles = |m: &MeshData| -> Vec<[u32; 3]> {
            m.indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect()
        };
        let origin = Vec3::new(0.4, 1.5, 0.3);
        let mut drawn = 0;
        for (whole, culled) in faces(origin, -origin).into_iter().map(|f| (f.clone(), f)) {
            let (mut whole, mut culled, mut reversed) = (whole, culled.clone(), culled);
            let t = triangles(&sphere);
            whole.draw(&sphere.positions, &t, |_| true, |_| false);
            culled.draw(&sphere.positions, &t, |_| true, |_| true);
            assert_eq!(whole.closeness, culled.closeness);
            reversed.draw(
                &inside_out.positions,
                &triangles(&inside_out),
                |_| true,
                |_| true,
            );
            let covered = whole.closeness.iter().filter(|c| c.is_finite()).count();
            let farther = whole
                .closeness
                .iter()
                .zip(&reversed.closeness)
                .filter(|(w, r)| w.is_finite() && *r < *w)
                .count();
            // (Triangles the face's frustum clips are drawn either way: equal there.)
            assert!(
                farther * 4 >= covered * 3,
                "{farther} of {covered} texels farther"
            );
            drawn += covered;
        }
        assert!(drawn > 50_000, "{drawn} texels drawn");
    }

    /// The UV sphere (its poles' copies welded, `-0` with `0`) bounds a solid; turned inside
    /// out (every triangle reversed) it does not, nor does it with a triangle taken away.
    #[test]
    fn a_sphere_is_solid_inside_out_or_open_it_is_not() {
        let sphere = uv_sphere(1.5, 24, 32);
        assert!(is_solid(&sphere));
        let mut inside_out = sphere.clone();
        for t in inside_out.indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
        assert!(!is_solid(&inside_out));
        let mut open = sphere.clone();
        open.indices.truncate(open.indices.len() - 3);
        assert!(!is_solid(&open));
        assert!(!is_solid(&MeshData::default()));
    }

    /// Two shells in one mesh: an outward sphere with a small sphere inside it turned inside
    /// out is not solid (its whole signed volume is positive, the small shell's is not); with
    /// the small one outward too it is.
    #[test]
    fn every_shell_must_be_wound_outward() {
        let outer = uv_sphere(1.5, 24, 32);
        let with_inner = |inward: bool| {
            let mut inner = uv_sphere(0.2, 12, 16);
            if inward {
                for t in inner.indices.chunks_exact_mut(3) {
                    t.swap(1, 2);
                }
            }
            let mut mesh = outer.clone();
            let base = mesh.positions.len() as u32;
            mesh.positions.extend(&inner.positions);
            mesh.normals.extend(&inner.normals);
            mesh.uvs.extend(&inner.uvs);
            mesh.indices.extend(inner.indices.iter().map(|i| i + base));
            mesh
        };
        assert!(is_solid(&with_inner(false)));
        assert!(!is_solid(&with_inner(true)));
    }
}
