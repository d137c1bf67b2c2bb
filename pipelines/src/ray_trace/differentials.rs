//! Ray differentials (Igehy 1999, "Tracing ray differentials"): the texture footprint of a
//! primary ray. The rays through the neighbouring pixel positions (one pixel right, one down)
//! are transferred to the hit's tangent plane; the offsets `dP/dx`, `dP/dy` there, expressed in
//! the triangle's barycentric coordinates, give `d(uv)/dx` and `d(uv)/dy`, the same footprint
//! the rasterizer gets from its plane equations. Secondary rays carry none: their lookups are
//! point samples of the base level (reflections of textures alias).

use foley_engine::accel::Ray;
use foley_engine::batch::WorldBatch;
use foley_engine::texture::{Footprint, SurfaceSample};
use glam::{Affine3A, Vec2, Vec3};

/// The rays through the pixel positions one pixel right and one pixel down of a primary ray.
pub type Neighbours = [Ray; 2];

/// The surface-detail sample at a hit on triangle `tri` at `barycentric` (`position` on it,
/// geometric normal `normal`), with the footprint of `neighbours` scaled by `scale` (one
/// sample's share of the pixel), or a point footprint without them.
#[must_use]
pub fn hit_sample(
    batch: &WorldBatch,
    frames: &[Affine3A],
    tri: u32,
    barycentric: [f32; 3],
    (position, normal): (Vec3, Vec3),
    neighbours: Option<&Neighbours>,
    scale: f32,
) -> SurfaceSample {
    let idx = batch.triangles[tri as usize].map(|i| i as usize);
    let [w0, w1, w2] = barycentric;
    let blend2 = |v: &[Vec2]| v[idx[0]] * w0 + v[idx[1]] * w1 + v[idx[2]] * w2;
    let color = batch.colors[idx[0]] * w0 + batch.colors[idx[1]] * w1 + batch.colors[idx[2]] * w2;
    let p = idx.map(|i| batch.positions[i]);
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    // Barycentric offsets (along e1, e2) of a tangent-plane offset: the normal equations.
    let (a11, a12, a22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let det = a11 * a22 - a12 * a12;
    let to_barycentric = |d: Vec3| {
        if det.abs() <= f32::MIN_POSITIVE {
            return Vec2::ZERO;
        }
        let (b1, b2) = (d.dot(e1), d.dot(e2));
        Vec2::new(a22 * b1 - a12 * b2, a11 * b2 - a12 * b1) / det
    };
    // Transfer a neighbouring ray to the tangent plane at the hit.
    let offset = |r: &Ray| {
        let denom = r.direction.dot(normal);
        if denom.abs() <= 1e-12 {
            return Vec3::ZERO;
        }
        let t = (position - r.origin).dot(normal) / denom;
        let d = (r.origin + t * r.direction - position) * scale;
        if d.is_finite() { d } else { Vec3::ZERO }
    };
    let (dx, dy) = match neighbours {
        Some([rx, ry]) => (to_barycentric(offset(rx)), to_barycentric(offset(ry))),
        None => (Vec2::ZERO, Vec2::ZERO),
    };
    let footprint = |v: &[Vec2]| {
        let (t0, t1, t2) = (v[idx[0]], v[idx[1]], v[idx[2]]);
        let (d1, d2) = (t1 - t0, t2 - t0);
        Footprint {
            uv: blend2(v),
            ddx: dx.x * d1 + dx.y * d2,
            ddy: dy.x * d1 + dy.y * d2,
        }
    };
    let object = batch.triangle_object[tri as usize] as usize;
    SurfaceSample {
        uv: [footprint(&batch.uvs), footprint(&batch.uvs1)],
        color,
        object_point: frames[object].transform_point3(position),
    }
}
