//! The second pass (FvDFH 16.13.1): the elements' triangles through the shared z-buffer stages
//! with the vertex radiance `L = B / pi` interpolated (Gouraud), no lighting stage. The same
//! steps as plain functions make progressive refinement's preview images.

use bevy_ecs::prelude::*;
use foley_engine::batch::WorldBatch;
use foley_engine::raster::clip::{ClipBatch, ViewTriangle, clip_triangles_in_batch};
use foley_engine::raster::stages::{ViewBatch, box_outside_view_volume};
use foley_engine::raster::{RasterParams, Visibility, map_to_viewport, rasterize};
use foley_engine::report::RenderCounts;
use foley_engine::scene::{RenderSettings, View};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::RadiositySolution;
use super::meshing::PatchMesh;

/// The display triangles of the objects not wholly outside the view volume, with the side the
/// eye sees; `source` is the world triangle (its material decides one-sidedness).
fn visible_triangles(
    view: &View,
    world: &WorldBatch,
    mesh: &PatchMesh,
    out: &mut Vec<ViewTriangle>,
) -> u64 {
    let visible: Vec<bool> = world
        .objects
        .iter()
        .map(|o| !box_outside_view_volume(view, o.bounds))
        .collect();
    out.par_extend(
        mesh.triangles
            .par_iter()
            .zip(&mesh.triangle_element)
            .filter_map(|(t, &e)| {
                let polygon = &mesh.polygons
                    [mesh.patch_polygon[mesh.element_patch[e as usize] as usize] as usize];
                if !visible[polygon.object as usize] {
                    return None;
                }
                let p0 = mesh.positions[t[0] as usize];
                let back = !view.sees_front(p0, polygon.normal);
                // A double-sided surface is meshed once per side: the eye sees the side facing
                // it, never the other copy's back (they would fight in the z-buffer).
                if back && polygon.double_sided {
                    return None;
                }
                Some(ViewTriangle {
                    v: *t,
                    a: *t,
                    source: polygon.source,
                    back,
                    door: 0,
                    detail: foley_engine::scene::DetailRank::NONE,
                })
            }),
    );
    visible.iter().filter(|v| !**v).count() as u64
}

/// Trivial accept/reject: the elements of objects inside the view volume, listed for the view.
pub fn list_elements_in_view(
    view: Res<View>,
    world: Res<WorldBatch>,
    solution: Res<RadiositySolution>,
    mut batch: ResMut<ViewBatch<3>>,
    mut counts: ResMut<RenderCounts>,
) {
    let b = &mut *batch;
    if !b.begin_view(&view, &world, &mut counts) {
        return;
    }
    let rejected = visible_triangles(&view, &world, &solution.mesh, &mut b.clip.triangles);
    counts.set("objects_rejected", rejected);
    counts.set("triangles_accepted", b.clip.triangles.len() as u64);
}

/// Viewing transform: the display vertices to clip space, each carrying its radiance.
pub fn transform_elements_to_clip(
    view: Res<View>,
    solution: Res<RadiositySolution>,
    mut batch: ResMut<ViewBatch<3>>,
) {
    let b = &mut *batch;
    let clip_from_world = view.clip_from_world;
    let mesh = &solution.mesh;
    b.clip.clip.clear();
    b.clip.clip.par_extend(
        mesh.positions
            .par_iter()
            .map(|p| clip_from_world * p.extend(1.0)),
    );
    b.clip.attrs.clear();
    b.clip
        .attrs
        .extend(solution.vertex_radiance.iter().map(|l| l.to_array()));
    debug_assert!(b.clip.clip.iter().all(|c: &Vec4| !c.is_nan()));
}

/// A preview of the view with `vertex_radiance` (one per display vertex), the same stages as
/// the second pass: for progressive refinement's intermediate images.
#[must_use]
pub fn preview_image(
    view: &View,
    settings: &RenderSettings,
    world: &WorldBatch,
    mesh: &PatchMesh,
    vertex_radiance: &[Vec3],
) -> Vec<Vec3> {
    let mut image = vec![Vec3::ZERO; view.width as usize * view.height as usize];
    if view.camera.is_none() {
        return image;
    }
    let mut clip = ClipBatch::<3> {
        clip: mesh
            .positions
            .iter()
            .map(|p| view.clip_from_world * p.extend(1.0))
            .collect(),
        attrs: vertex_radiance.iter().map(|l| l.to_array()).collect(),
        triangles: Vec::new(),
    };
    visible_triangles(view, world, mesh, &mut clip.triangles);
    let mut scratch = Vec::new();
    clip_triangles_in_batch(&mut clip, &mut scratch);
    let mut screen = Vec::new();
    map_to_viewport(
        &clip.clip,
        view.width,
        view.height,
        view.depth_from_clip,
        &mut screen,
    );
    let params = RasterParams {
        width: view.width,
        height: view.height,
        spp: settings.spp.max(1),
        seed: settings.seed,
        affine: settings.affine,
        depth_cue: None,
        derivatives: false,
        visibility: Visibility::ZBuffer,
    };
    rasterize(
        &screen,
        &clip.attrs,
        &clip.triangles,
        &params,
        |f| {
            if f.back && !world.triangle_material(f.source).double_sided {
                Vec3::ZERO
            } else {
                Vec3::from_array(f.attrs)
            }
        },
        &mut image,
    );
    image
}
