//! Gouraud shading (Gouraud 1971; FvDFH 16.2.4): the illumination equation at the vertices, in
//! world coordinates, then colours interpolated across the polygon.

use bevy_ecs::prelude::*;
use glam::Vec3;

use crate::batch::WorldBatch;
use crate::lighting::{SceneLights, SurfacePoint};
use crate::par;
use crate::raster::stages::{ViewBatch, visible_len};
use crate::report::RenderCounts;
use crate::scene::{Ambient, View};
use crate::shadow::{ShadowMaps, illuminate_scene_shadowed};

/// Lighting (Gouraud): a colour per vertex of the accepted objects; for double-sided surfaces
/// seen from the back, a second colour with the normal flipped (attributes `n + v`).
pub fn light_vertices(
    view: Res<View>,
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    ambient: Option<Res<Ambient>>,
    shadow_maps: Option<Res<ShadowMaps>>,
    mut batch: ResMut<ViewBatch<3>>,
    mut counts: ResMut<RenderCounts>,
) {
    let ambient = ambient.map_or(Vec3::ZERO, |a| a.0);
    let shadow_maps = shadow_maps.as_deref();
    let b = &mut *batch;
    let (view, world, lights) = (&*view, &*world, &*lights);
    let n = world.positions.len();
    b.clip.attrs.clear();
    b.clip.attrs.resize(2 * n, [0.0; 3]);
    let (front, back) = b.clip.attrs.split_at_mut(n);
    let mut lit = 0u64;
    // Double-sided objects with a back-facing triangle need the flipped colours too.
    let double_sided = |o: usize| world.materials[world.objects[o].material as usize].double_sided;
    let any_double_sided = b.visible_objects.iter().any(|&o| double_sided(o as usize));
    let mut needs_back = vec![false; world.objects.len()];
    if any_double_sided {
        for tri in b.clip.triangles.iter().filter(|t| t.back) {
            let o = world.triangle_object[tri.source as usize] as usize;
            needs_back[o] |= double_sided(o);
        }
    }
    // Vertices to light in all: decides parallel or serial once for the stage.
    let stage = visible_len(&b.visible_objects, world, |o| o.vertices.len());
    for &o in &b.visible_objects {
        let object = &world.objects[o as usize];
        let model = &world.materials[object.material as usize];
        let r = object.vertices.start as usize..object.vertices.end as usize;
        let shade = |i: usize, side: f32| {
            let p = world.positions[i];
            let point = SurfacePoint {
                position: p,
                normal: side * world.normals[i],
                to_eye: view.to_eye(p),
            };
            illuminate_scene_shadowed(model, &point, ambient, lights, shadow_maps).to_array()
        };
        par::for_each_mut(stage, &mut front[r.clone()], |k, c| {
            *c = shade(r.start + k, 1.0)
        });
        lit += r.len() as u64;
        if needs_back[o as usize] {
            par::for_each_mut(stage, &mut back[r.clone()], |k, c| {
                *c = shade(r.start + k, -1.0)
            });
            lit += r.len() as u64;
        }
    }
    if any_double_sided {
        par::for_each_mut(b.clip.triangles.len(), &mut b.clip.triangles, |_, tri| {
            if tri.back && world.triangle_material(tri.source).double_sided {
                tri.a = tri.v.map(|v| v + n as u32);
            }
        });
    }
    counts.set("vertices_lit", lit);
}
