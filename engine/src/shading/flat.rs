//! Flat (constant) shading: the illumination equation once per polygon, at its centroid with its
//! true (geometric) normal (FvDFH 16.2.1). Polygons are the coplanar triangle groups of
//! [`super::polygons`].

use bevy_ecs::prelude::*;
use glam::Vec3;

use super::polygons::Polygons;
use crate::batch::WorldBatch;
use crate::lighting::{SceneLights, SurfacePoint};
use crate::par;
use crate::raster::stages::ViewBatch;
use crate::report::RenderCounts;
use crate::scene::{Ambient, View};
use crate::shadow::{ShadowMaps, illuminate_scene_shadowed};

/// Lighting (flat): one colour per polygon, attached to each of its accepted triangles.
pub fn light_polygons(
    view: Res<View>,
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    (ambient, shadow_maps): (Option<Res<Ambient>>, Option<Res<ShadowMaps>>),
    polygons: Res<Polygons>,
    mut batch: ResMut<ViewBatch<3>>,
    mut counts: ResMut<RenderCounts>,
) {
    let ambient = ambient.map_or(Vec3::ZERO, |a| a.0);
    let shadow_maps = shadow_maps.as_deref();
    let b = &mut *batch;
    let (view, world, lights) = (&*view, &*world, &*lights);
    b.clip.attrs.clear();
    par::extend_mapped(
        b.clip.triangles.len(),
        &mut b.clip.attrs,
        &b.clip.triangles,
        |tri| {
            let model = world.triangle_material(tri.source);
            if tri.back && !model.double_sided {
                return [0.0; 3];
            }
            // The polygon's centroid and normal: every triangle of it gets the same colour.
            let polygon = polygons.of_triangle[tri.source as usize] as usize;
            let (centroid, n) = (polygons.centroid[polygon], polygons.normal[polygon]);
            let normal = if tri.back { -n } else { n };
            let point = SurfacePoint {
                position: centroid,
                normal,
                to_eye: view.to_eye(centroid),
            };
            illuminate_scene_shadowed(model, &point, ambient, lights, shadow_maps).to_array()
        },
    );
    for (k, tri) in b.clip.triangles.iter_mut().enumerate() {
        tri.a = [k as u32; 3];
    }
    let mut lit = vec![false; polygons.centroid.len()];
    for t in &b.clip.triangles {
        lit[polygons.of_triangle[t.source as usize] as usize] = true;
    }
    counts.set("polygons_lit", lit.iter().filter(|l| **l).count() as u64);
}
