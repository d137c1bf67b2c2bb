//! The modeling transform's output: every mesh instance in world space, flattened into one
//! structure-of-arrays batch the per-view stages read. Rebuilt only when a mesh, material or
//! mesh transform changed (a camera move does not touch it).
//!
//! World coordinates inside the pipelines are relative to [`WorldOrigin`], a point at the
//! centre of the scene: f32 keeps 24 bits, so a scene 10^6 m from the origin would otherwise be
//! quantised to 6 cm. The rebase subtracts two nearby translations (exact), never a large
//! coordinate from a small one.

use std::ops::Range;

use bevy_ecs::prelude::*;
use glam::{Mat3, Vec2, Vec3};
use rayon::prelude::*;

use crate::lighting::LocalModel;
use crate::par;
use crate::report::RenderCounts;
use crate::scene::{DetailOf, DetailRank, GlobalTransform, Material, Mesh, detail::detail_ranks};

/// The point every pipeline-internal world position is relative to (see the module docs).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct WorldOrigin(pub Vec3);

impl WorldOrigin {
    /// `point` relative to the origin.
    #[must_use]
    #[inline]
    pub fn relative(&self, point: Vec3) -> Vec3 {
        point - self.0
    }

    /// `local` through `world_from_local`, relative to the origin, without forming the large
    /// absolute coordinate first.
    #[must_use]
    #[inline]
    pub fn transform_point(&self, world_from_local: &GlobalTransform, local: Vec3) -> Vec3 {
        let m = &world_from_local.0;
        let offset = glam::Vec3A::from(Vec3::from(m.translation) - self.0);
        (m.matrix3 * glam::Vec3A::from(local) + offset).into()
    }
}

/// Traverse database: re-centres [`WorldOrigin`] on the mesh instances when they moved, were
/// added or removed (so it is stable while only the camera moves).
#[allow(clippy::type_complexity)]
pub fn choose_world_origin(
    mut origin: ResMut<WorldOrigin>,
    meshes: Query<&GlobalTransform, With<Mesh>>,
    changed: Query<(), (With<Mesh>, Or<(Changed<GlobalTransform>, Added<Mesh>)>)>,
    mut removed: RemovedComponents<Mesh>,
) {
    if changed.is_empty() && removed.read().count() == 0 {
        return;
    }
    let (lo, hi) = meshes
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), g| {
            let t = g.translation();
            (lo.min(t), hi.max(t))
        });
    let centre = if lo.x <= hi.x {
        0.5 * lo + 0.5 * hi
    } else {
        Vec3::ZERO
    };
    origin.set_if_neq(WorldOrigin(if centre.is_finite() {
        centre
    } else {
        Vec3::ZERO
    }));
}

/// One mesh instance inside the batch.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchObject {
    /// The entity.
    pub entity: Entity,
    /// Index into [`WorldBatch::materials`].
    pub material: u32,
    /// Its vertices in the batch.
    pub vertices: Range<u32>,
    /// Its triangles in the batch.
    pub triangles: Range<u32>,
    /// World-space bounds (min, max).
    pub bounds: (Vec3, Vec3),
    /// Its place among coplanar detail polygons ([`DetailRank::NONE`] outside any).
    pub detail: DetailRank,
}

/// World-space geometry of the whole scene.
#[derive(Resource, Clone, Debug, Default)]
pub struct WorldBatch {
    /// Positions, world space.
    pub positions: Vec<Vec3>,
    /// Unit normals, world space.
    pub normals: Vec<Vec3>,
    /// Texture coordinates, set 0 (zero where the mesh has none).
    pub uvs: Vec<Vec2>,
    /// Texture coordinates, set 1 (set 0's where the mesh has no second set).
    pub uvs1: Vec<Vec2>,
    /// Vertex colours (white where the mesh has none).
    pub colors: Vec<Vec3>,
    /// No mesh has vertex colours (`colors` is all white), so shading may leave them out.
    /// `false` claims nothing.
    pub colors_all_white: bool,
    /// Triangles as batch vertex indices, counter-clockwise from the front.
    pub triangles: Vec<[u32; 3]>,
    /// Object of each triangle.
    pub triangle_object: Vec<u32>,
    /// Mesh instances.
    pub objects: Vec<BatchObject>,
    /// Folded materials, one per object.
    pub materials: Vec<LocalModel>,
    /// The source materials, one per object.
    pub source_materials: Vec<Material>,
}

impl WorldBatch {
    /// Barycentric coordinates of `p` in the plane of triangle `t` (outside it too, extended
    /// affinely): how the pipelines that cut or re-mesh triangles carry the vertex attributes
    /// (uv, colour) to their new points. A degenerate triangle gives its first corner.
    #[must_use]
    pub fn barycentric(&self, t: u32, p: Vec3) -> Vec3 {
        let [a, b, c] = self.triangles[t as usize].map(|v| self.positions[v as usize]);
        let (e1, e2, d) = (b - a, c - a, p - a);
        let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let (d20, d21) = (d.dot(e1), d.dot(e2));
        let denom = d00 * d11 - d01 * d01;
        if !(denom.is_finite() && denom.abs() > f32::MIN_POSITIVE) {
            return Vec3::X;
        }
        let v = (d11 * d20 - d01 * d21) / denom;
        let w = (d00 * d21 - d01 * d20) / denom;
        Vec3::new(1.0 - v - w, v, w)
    }

    /// The vertex colour at `p` on triangle `t` (`COLOR_0`, white without), interpolated.
    #[must_use]
    pub fn color_at(&self, t: u32, p: Vec3) -> Vec3 {
        let l = self.barycentric(t, p);
        let [a, b, c] = self.triangles[t as usize].map(|v| self.colors[v as usize]);
        l.x * a + l.y * b + l.z * c
    }

    /// The folded material of triangle `t`.
    #[must_use]
    #[inline]
    pub fn triangle_material(&self, t: u32) -> &LocalModel {
        let object = &self.objects[self.triangle_object[t as usize] as usize];
        &self.materials[object.material as usize]
    }

    /// Screen-door level of triangle `t`'s material (see [`crate::raster::clip::screen_door_level`]).
    #[must_use]
    #[inline]
    pub fn triangle_door(&self, t: u32) -> u8 {
        self.object_door(self.triangle_object[t as usize])
    }

    /// Screen-door level of object `o`'s material (every triangle of it has this one).
    #[must_use]
    #[inline]
    pub fn object_door(&self, o: u32) -> u8 {
        let object = &self.objects[o as usize];
        crate::raster::clip::screen_door_level(&self.source_materials[object.material as usize])
    }

    /// The detail rank of triangle `t`'s object.
    #[must_use]
    #[inline]
    pub fn triangle_detail(&self, t: u32) -> DetailRank {
        self.objects[self.triangle_object[t as usize] as usize].detail
    }

    /// Whether any object is a detail polygon (or a base of one).
    #[must_use]
    pub fn has_details(&self) -> bool {
        self.objects.iter().any(|o| o.detail.priority > 0)
    }

    /// Geometric (face) normal of triangle `t`, unnormalised (length = twice the area).
    #[must_use]
    #[inline]
    pub fn face_normal(&self, t: u32) -> Vec3 {
        let [a, b, c] = self.triangles[t as usize].map(|i| self.positions[i as usize]);
        (b - a).cross(c - a)
    }
}

/// `n` scaled to unit length, or zero if it has no direction. Unlike `normalize_or_zero` it
/// holds for any finite `n`: a cross product of 1e10 m edges is 1e20, whose squared length
/// overflows f32 (so the triangle would count as degenerate), hence the division by the
/// largest component first.
#[must_use]
#[inline]
pub fn unit_normal(n: Vec3) -> Vec3 {
    let largest = n.abs().max_element();
    if largest > 0.0 && largest.is_finite() {
        (n / largest).normalize_or_zero()
    } else {
        Vec3::ZERO
    }
}

/// The length of `n`, finite for any finite `n` (see [`unit_normal`]).
#[must_use]
#[inline]
pub fn robust_length(n: Vec3) -> f32 {
    let largest = n.abs().max_element();
    if largest > 0.0 && largest.is_finite() {
        largest * (n / largest).length()
    } else {
        largest
    }
}

/// The matrix that carries normals under the linear map `m`: its cofactor matrix, `det(m)
/// m^-T` up to the determinant's sign. Unlike the inverse transpose it stays finite for a
/// singular `m` (a node scaled by 0 on one axis flattens its mesh, whose normals then point
/// along the collapsed axis), and the sign keeps mirrored normals pointing outwards.
#[must_use]
pub fn normal_matrix(m: Mat3) -> Mat3 {
    let cofactor = Mat3::from_cols(
        m.y_axis.cross(m.z_axis),
        m.z_axis.cross(m.x_axis),
        m.x_axis.cross(m.y_axis),
    );
    if m.determinant() < 0.0 {
        -cofactor
    } else {
        cofactor
    }
}

/// Modeling transform: (re)builds [`WorldBatch`] when geometry changed. The resource is
/// borrowed mutably only then, so it is marked changed exactly when it was rebuilt: the caches
/// downstream (BSP tree, BVH, shadow maps...) rebuild on `Res<WorldBatch>::is_changed()`.
#[allow(clippy::type_complexity, clippy::too_many_arguments)] // a system's parameters
pub fn transform_to_world(
    origin: Res<WorldOrigin>,
    mut batch: ResMut<WorldBatch>,
    mut counts: ResMut<RenderCounts>,
    meshes: Query<(Entity, &Mesh, &Material, &GlobalTransform, Option<&ChildOf>)>,
    changed: Query<
        (),
        (
            With<Mesh>,
            Or<(Changed<Mesh>, Changed<GlobalTransform>, Changed<Material>)>,
        ),
    >,
    details: Query<&DetailOf>,
    changed_details: Query<(), Changed<DetailOf>>,
    mut removed: RemovedComponents<Mesh>,
    mut removed_details: RemovedComponents<DetailOf>,
) {
    let removed_any = removed.read().count() > 0 || removed_details.read().count() > 0;
    // Added since this system last ran: a fresh world, or a schedule running for the first time.
    let stale = batch.is_added()
        || removed_any
        || !changed.is_empty()
        || !changed_details.is_empty()
        || meshes.iter().len() != batch.objects.len();
    counts.set("world_batch_rebuilt", stale as u64);
    if !stale {
        return;
    }
    let b = &mut *batch;
    b.positions.clear();
    b.normals.clear();
    b.uvs.clear();
    b.uvs1.clear();
    b.colors.clear();
    b.colors_all_white = true;
    b.triangles.clear();
    b.triangle_object.clear();
    b.objects.clear();
    b.materials.clear();
    b.source_materials.clear();
    // Entity order, so the batch (and so every image) does not depend on query order.
    let mut instances: Vec<_> = meshes.iter().collect();
    instances.sort_by_key(|(e, ..)| *e);
    // Vertices and triangles in all: each loop below is parallel or serial for the whole stage.
    let vertices: usize = instances.iter().map(|(_, m, ..)| m.0.positions.len()).sum();
    let triangles: usize = instances
        .iter()
        .map(|(_, m, ..)| m.0.indices.len() / 3)
        .sum();
    // Detail polygons: the target of the object's own `DetailOf`, else its parent node's.
    let entities: Vec<Entity> = instances.iter().map(|(e, ..)| *e).collect();
    let parents: Vec<Option<Entity>> = instances
        .iter()
        .map(|(.., c)| c.map(ChildOf::parent))
        .collect();
    let targets: Vec<Option<Entity>> = entities
        .iter()
        .zip(&parents)
        .map(|(e, p)| {
            details
                .get(*e)
                .ok()
                .or_else(|| p.and_then(|p| details.get(p).ok()))
                .map(|d| d.0)
        })
        .collect();
    let ranks = detail_ranks(&entities, &parents, &targets);
    for ((entity, mesh, material, global, _), detail) in instances.into_iter().zip(ranks) {
        let data = &mesh.0;
        let base = b.positions.len() as u32;
        let tri_base = b.triangles.len() as u32;
        let linear = Mat3::from(global.0.matrix3);
        let normal_matrix = normal_matrix(linear);
        // A mirroring transform turns counter-clockwise into clockwise: swap to keep fronts.
        let mirrored = linear.determinant() < 0.0;
        let origin = *origin;
        par::extend_mapped(vertices, &mut b.positions, &data.positions, |p| {
            origin.transform_point(global, *p)
        });
        par::extend_mapped(vertices, &mut b.normals, &data.normals, |n| {
            (normal_matrix * *n).normalize_or_zero()
        });
        if data.uvs.len() == data.positions.len() {
            b.uvs.extend_from_slice(&data.uvs);
        } else {
            b.uvs.resize(b.positions.len(), Vec2::ZERO);
        }
        if data.uvs1.len() == data.positions.len() {
            b.uvs1.extend_from_slice(&data.uvs1);
        } else {
            let start = b.uvs1.len();
            b.uvs1.extend_from_slice(&b.uvs[start..]);
        }
        if data.colors.len() == data.positions.len() {
            b.colors.extend_from_slice(&data.colors);
            b.colors_all_white = false;
        } else {
            b.colors.resize(b.positions.len(), Vec3::ONE);
        }
        let indices = &data.indices;
        par::extend_range(
            triangles,
            &mut b.triangles,
            0..(indices.len() / 3) as u32,
            |t| {
                let t = &indices[3 * t as usize..3 * t as usize + 3];
                if mirrored {
                    [base + t[0], base + t[2], base + t[1]]
                } else {
                    [base + t[0], base + t[1], base + t[2]]
                }
            },
        );
        let object = b.objects.len() as u32;
        b.triangle_object.resize(b.triangles.len(), object);
        let positions = &b.positions[base as usize..];
        let empty = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        let grow = |(lo, hi): (Vec3, Vec3), p: &Vec3| (lo.min(*p), hi.max(*p));
        // min and max are exact, so the split into parts cannot change the box.
        let bounds = if vertices < par::SERIAL_BELOW {
            positions.iter().fold(empty, grow)
        } else {
            positions
                .par_iter()
                .fold(|| empty, grow)
                .reduce(|| empty, |a, c| (a.0.min(c.0), a.1.max(c.1)))
        };
        b.materials.push(LocalModel::from_material(material));
        b.source_materials.push(material.clone());
        b.objects.push(BatchObject {
            entity,
            material: object,
            vertices: base..b.positions.len() as u32,
            triangles: tri_base..b.triangles.len() as u32,
            bounds,
            detail,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_survive_singular_and_mirroring_transforms() {
        // Scale 0 on y flattens a mesh into the xz plane: its normals become +-y, finite.
        let flat = normal_matrix(Mat3::from_diagonal(Vec3::new(2.0, 0.0, 3.0)));
        let n = (flat * Vec3::new(0.3, 0.8, 0.1)).normalize_or_zero();
        assert!((n - Vec3::Y).length() < 1e-6, "{n}");
        // A regular transform agrees with the inverse transpose, direction for direction.
        let m = Mat3::from_cols(
            Vec3::new(1.0, 0.2, 0.0),
            Vec3::new(0.0, 2.0, 0.5),
            Vec3::new(0.3, 0.0, 0.7),
        );
        for mirror in [1.0, -1.0] {
            let m = m * Mat3::from_diagonal(Vec3::new(mirror, 1.0, 1.0));
            let v = Vec3::new(0.2, -0.4, 0.9);
            let expected = (m.inverse().transpose() * v).normalize();
            let got = (normal_matrix(m) * v).normalize();
            assert!((got - expected).length() < 1e-5, "{got} vs {expected}");
        }
    }
}
