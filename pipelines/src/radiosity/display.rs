//! The second pass (FvDFH 16.13.1): the elements' triangles through the shared z-buffer stages
//! with the vertex radiance `L = B / pi` interpolated (Gouraud), no lighting stage. A textured
//! surface shows its texture per pixel: the payload is `L / T` (T the base colour texture's
//! mean at the vertex, from the elements') and both uv sets, and each pixel multiplies by the
//! texture filtered over its footprint ([`super::texture`]). The same steps as plain functions
//! make progressive refinement's preview images (untextured: `L` itself).

use bevy_ecs::prelude::*;
use foley_engine::batch::WorldBatch;
use foley_engine::raster::clip::{ClipBatch, ViewTriangle, clip_triangles_in_batch};
use foley_engine::raster::stages::{ViewBatch, box_outside_view_volume};
use foley_engine::raster::{
    Derivatives, Interpolated, RasterParams, Visibility, map_to_viewport, rasterize,
};
use foley_engine::raster::{LANES, Span};
use foley_engine::report::RenderCounts;
use foley_engine::scene::{DepthCue, RenderSettings, View};
use foley_engine::shading::rasterize::{RasterTarget, raster_params};
use foley_engine::shading::textured::texture_filter;
use foley_engine::texture::Footprint;
use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;

use super::final_gather::{FinalGather, Sight};
use super::meshing::PatchMesh;
use super::{RadiositySettings, RadiositySolution};

/// Payload of the display: `L / T` (0..3), uv set 0 (3..5), uv set 1 (5..7), the world
/// position (7..10) and the elements' sight of the emitters (10, [`Sight::class`]), for the
/// final pass's direct light.
pub const RADIANCE_ATTRIBUTES: usize = 11;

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
    mut batch: ResMut<ViewBatch<RADIANCE_ATTRIBUTES>>,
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

/// Viewing transform: the display vertices to clip space, each carrying its radiance over
/// its texture mean and its uv.
pub fn transform_elements_to_clip(
    view: Res<View>,
    solution: Res<RadiositySolution>,
    radiosity: Res<RadiositySettings>,
    gather: Option<Res<FinalGather>>,
    mut batch: ResMut<ViewBatch<RADIANCE_ATTRIBUTES>>,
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
    // Without the final pass (or before it ran), or without `sight_classes=on`, every pixel is
    // `Sight::PARTLY`: it casts its shadow rays.
    let sight = gather
        .as_deref()
        .filter(|_| radiosity.sight_classes)
        .map(|g| g.vertex_sight.as_slice())
        .filter(|s| s.len() == mesh.positions.len());
    b.clip.attrs.clear();
    b.clip.attrs.extend(
        solution
            .vertex_radiance
            .iter()
            .zip(&solution.vertex_texture)
            .zip(&solution.vertex_uv)
            .zip(&mesh.positions)
            .enumerate()
            .map(|(v, (((l, t), [uv0, uv1]), p))| {
                // A channel the texture blacks out has no light to spread: keep L there.
                let q = Vec3::select(t.cmpgt(Vec3::splat(1e-4)), *l / *t, *l);
                let s = sight.map_or(0.0, |s| s[v]);
                [q.x, q.y, q.z, uv0.x, uv0.y, uv1.x, uv1.y, p.x, p.y, p.z, s]
            }),
    );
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
        derivatives: Derivatives::NONE,
        interpolated: Interpolated::ALL,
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

/// Rasterize: z-buffer and the interpolated `L / T`, times the base colour texture filtered
/// over the pixel's footprint (one without a texture); with the final pass, plus each
/// sample's direct light `k_d O_d H` ([`FinalGather`]) under the same texture; black on the
/// back of one-sided surfaces; the display's overflow control per tile.
#[allow(clippy::too_many_arguments)]
pub fn rasterize_radiance<const DEPTH_CUE: bool>(
    view: Res<View>,
    settings: Res<RenderSettings>,
    radiosity: Res<RadiositySettings>,
    gather: Option<Res<FinalGather>>,
    cue: Option<Res<DepthCue>>,
    world: Res<WorldBatch>,
    batch: Res<ViewBatch<RADIANCE_ATTRIBUTES>>,
    mut counts: ResMut<RenderCounts>,
    mut target: RasterTarget,
) {
    let Some(camera) = view.camera else { return };
    let mut params = raster_params::<DEPTH_CUE>(&view, &settings, cue.as_deref());
    // The derivatives of both uv sets (3..7), where a texture is filtered.
    if world
        .source_materials
        .iter()
        .any(|m| m.textures.base_color.is_some())
    {
        params.derivatives = Derivatives::of(3..7);
    }
    let filter = texture_filter(&settings);
    // Derivatives per sample: 1/sqrt(spp) of the pixel's side.
    let scale = 1.0 / (params.spp as f32).sqrt();
    let world = &*world;
    let lights = gather
        .as_deref()
        .filter(|_| radiosity.final_gather)
        .and_then(|g| g.pixel_lights(params.spp));
    let (eye, forward, orthographic) = (view.eye, view.forward, view.orthographic);
    let spp = params.spp.max(1);
    target.draw_spans(
        camera,
        &batch,
        &params,
        &mut counts,
        (
            |span: &Span<RADIANCE_ATTRIBUTES>, out: &mut [Vec3]| {
                let m = world.objects[world.triangle_object[span.source as usize] as usize].material
                    as usize;
                let material = &world.source_materials[m];
                if span.back && !material.double_sided {
                    out.fill(Vec3::ZERO);
                    return;
                }
                let (a, dx, dy) = (&span.attrs, &span.ddx, &span.ddy);
                let mut q: [Vec3; LANES] =
                    std::array::from_fn(|l| Vec3::new(a[0][l], a[1][l], a[2][l]));
                if let Some(lights) = &lights {
                    let kd_od = world.materials[m].kd_od;
                    for (l, q) in q.iter_mut().enumerate().take(span.len) {
                        let p = Vec3::new(a[7][l], a[8][l], a[9][l]);
                        let k = (span.sample + l as u32) % spp;
                        let to_eye = if orthographic { -forward } else { eye - p };
                        let sight = Sight::of_class(a[10][l]);
                        let h = lights.irradiance(
                            p,
                            span.source,
                            to_eye,
                            (span.x[l], span.y),
                            k,
                            sight,
                        );
                        *q += kd_od * h;
                    }
                }
                let Some(map) = &material.textures.base_color else {
                    out.copy_from_slice(&q[..out.len()]);
                    return;
                };
                for (l, o) in out.iter_mut().enumerate() {
                    let sets = [3, 5].map(|k| Footprint {
                        uv: Vec2::new(a[k][l], a[k + 1][l]),
                        ddx: scale * Vec2::new(dx[k][l], dx[k + 1][l]),
                        ddy: scale * Vec2::new(dy[k][l], dy[k + 1][l]),
                    });
                    *o = q[l] * map.sample(filter, &sets).truncate();
                }
            },
            None,
        ),
    );
}
