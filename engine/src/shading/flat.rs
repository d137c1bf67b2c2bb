//! Flat (constant) shading: the illumination equation once per polygon, at its centroid with its
//! true (geometric) normal (FvDFH 16.2.1).

use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use crate::batch::WorldBatch;
use crate::lighting::{SceneLights, SurfacePoint, illuminate_unshadowed};
use crate::raster::stages::ViewBatch;
use crate::report::RenderCounts;
use crate::scene::{Ambient, View};

/// Lighting (flat): one colour per accepted triangle.
pub fn light_polygons(
    view: Res<View>,
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    ambient: Option<Res<Ambient>>,
    mut batch: ResMut<ViewBatch<3>>,
    mut counts: ResMut<RenderCounts>,
) {
    let ambient = ambient.map_or(Vec3::ZERO, |a| a.0);
    let b = &mut *batch;
    let (view, world, lights) = (&*view, &*world, &*lights);
    b.clip.attrs.clear();
    b.clip
        .attrs
        .par_extend(b.clip.triangles.par_iter().map(|tri| {
            let model = world.triangle_material(tri.source);
            if tri.back && !model.double_sided {
                return [0.0; 3];
            }
            let [p0, p1, p2] = tri.v.map(|i| world.positions[i as usize]);
            let centroid = (p0 + p1 + p2) / 3.0;
            let n = world.face_normal(tri.source).normalize_or_zero();
            let normal = if tri.back { -n } else { n };
            let point = SurfacePoint {
                position: centroid,
                normal,
                to_eye: view.to_eye(centroid),
            };
            illuminate_unshadowed(model, &point, ambient, lights.iter()).to_array()
        }));
    for (k, tri) in b.clip.triangles.iter_mut().enumerate() {
        tri.a = [k as u32; 3];
    }
    counts.set("polygons_lit", b.clip.triangles.len() as u64);
}
