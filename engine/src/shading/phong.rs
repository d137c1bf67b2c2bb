//! Phong shading (Phong 1975; FvDFH 16.2.5): normals (and world positions) interpolated across
//! the polygon, the illumination equation evaluated per pixel in world coordinates.

use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemParam;
use glam::Vec3;

use super::rasterize::{RasterTarget, raster_params, record_raster_counts};
use crate::batch::{WorldBatch, unit_normal};
use crate::lighting::area_batch::AreaBatch;
use crate::lighting::lanes::{Lanes3, illuminate_lanes, lanes_take};
use crate::lighting::{SceneLights, SurfacePoint, illuminate_unshadowed};
use crate::par;
use crate::raster::painter::{Coverage, rasterize_composited};
use crate::raster::stages::ViewBatch;
use crate::raster::{Fragment, LANES, Span, Visibility, store_lanes};
use crate::report::RenderCounts;
use crate::scene::{Ambient, DepthCue, RenderSettings, TransparencyMode, View};
use crate::shadow::depth_map::ShadowLanes;
use crate::shadow::region::TileRegions;
use crate::shadow::shortcut_counts::ShortcutCounts;
use crate::shadow::{
    ShadowMaps, ShadowVolumes, Shadowing, SvbspShadows, ViewShadows, illuminate_scene_with_shadows,
};

/// Payload of Phong shading: world position (3) and normal (3).
pub const PHONG_ATTRIBUTES: usize = 6;

/// Viewing transform (Phong): attaches world position and normal to every vertex, the
/// attributes interpolated in place of colours (the chapter's "inverse mapping" to world space).
pub fn attach_normals(world: Res<WorldBatch>, mut batch: ResMut<ViewBatch<PHONG_ATTRIBUTES>>) {
    let b = &mut *batch;
    b.clip.attrs.clear();
    let (positions, normals) = (&world.positions, &world.normals);
    par::extend_range(
        positions.len(),
        &mut b.clip.attrs,
        0..positions.len() as u32,
        |i| {
            let (p, n) = (positions[i as usize], normals[i as usize]);
            [p.x, p.y, p.z, n.x, n.y, n.z]
        },
    );
}

/// What the Phong rasterize systems read and write.
#[derive(SystemParam)]
pub struct PhongInputs<'w, 's> {
    view: Res<'w, View>,
    settings: Res<'w, RenderSettings>,
    cue: Option<Res<'w, DepthCue>>,
    world: Res<'w, WorldBatch>,
    lights: Res<'w, SceneLights>,
    ambient: Option<Res<'w, Ambient>>,
    shadow_maps: Option<Res<'w, ShadowMaps>>,
    shadow_volumes: Option<Res<'w, ShadowVolumes>>,
    svbsp: Option<Res<'w, SvbspShadows>>,
    batch: Res<'w, ViewBatch<PHONG_ATTRIBUTES>>,
    counts: ResMut<'w, RenderCounts>,
    target: RasterTarget<'w, 's>,
}

/// Rasterize (Phong): z-buffer, perspective-correct interpolation of position and normal, the
/// illumination equation per visible sample. With shadow volumes, their faces go through the
/// viewing transform, clip and divide by w here, and each tile counts them per sample before
/// it shades.
pub fn rasterize_phong<const DEPTH_CUE: bool>(inputs: PhongInputs) {
    rasterize_phong_with::<DEPTH_CUE, false>(inputs);
}

/// Rasterize (Phong, list priority): no depth test, later triangles overwrite earlier ones, so
/// triangles submitted back to front (a BSP traversal) paint correctly; otherwise as
/// [`rasterize_phong`].
pub fn rasterize_phong_list_priority<const DEPTH_CUE: bool>(inputs: PhongInputs) {
    rasterize_phong_with::<DEPTH_CUE, true>(inputs);
}

fn rasterize_phong_with<const DEPTH_CUE: bool, const LIST_PRIORITY: bool>(mut inputs: PhongInputs) {
    let Some(camera) = inputs.view.camera else {
        return;
    };
    let mut params =
        raster_params::<DEPTH_CUE>(&inputs.view, &inputs.settings, inputs.cue.as_deref());
    if LIST_PRIORITY {
        params.visibility = Visibility::ListPriority;
    }
    let ambient = inputs.ambient.map_or(Vec3::ZERO, |a| a.0);
    let (view, world, lights, batch, counts) = (
        &*inputs.view,
        &*inputs.world,
        &*inputs.lights,
        &*inputs.batch,
        &mut *inputs.counts,
    );
    let shadows = ViewShadows::new(
        inputs.shadow_maps.as_deref(),
        inputs.shadow_volumes.as_deref(),
        view,
        counts,
    )
    .with_svbsp(inputs.svbsp.as_deref());
    let shadowing = shadows.shadowing;
    let regions = TileRegions::new(view);
    inputs.target.draw_spans(
        camera,
        batch,
        &params,
        counts,
        (
            // Inlined into the tile pass, in its AVX2 build too.
            #[inline(always)]
            |span: &Span<PHONG_ATTRIBUTES>, out: &mut [Vec3]| {
                shade_phong_span(
                    span,
                    view,
                    world,
                    lights,
                    (ambient, &shadowing, Some(&regions)),
                    out,
                );
            },
            shadows.counter_faces(),
        ),
    );
    if shadowing.maps.is_some() {
        regions.record(counts);
    }
}

/// [`shade_phong`] at every lane of `span`. Without a specular term (and without shadows)
/// the area-light samples' sum runs across the lanes at once, and so does the whole equation
/// when the lights are point and directional ones without shadows (the same arithmetic per
/// lane, so the same bits).
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
#[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
fn shade_phong_span(
    span: &Span<PHONG_ATTRIBUTES>,
    view: &View,
    world: &WorldBatch,
    lights: &SceneLights,
    (ambient, shadowing, regions): (Vec3, &Shadowing, Option<&TileRegions>),
    out: &mut [Vec3],
) {
    let model = world.triangle_material(span.source);
    if span.back && !model.double_sided {
        out.fill(Vec3::ZERO);
        return;
    }
    let maps = batched_area_maps(shadowing, lights);
    let area = match &lights.area_batch {
        Some(batch) if !model.has_specular && (shadowing.is_none() || maps.is_some()) => {
            Some(batch)
        }
        _ => None,
    };
    // Point and directional lights alone, unshadowed: the whole equation in lanes.
    let punctual = area.is_none()
        && lights.area.is_empty()
        && shadowing.is_none()
        && lanes_take(&lights.punctual);
    if area.is_none() && !punctual {
        for (l, o) in out.iter_mut().enumerate() {
            *o = shade_phong(&span.fragment(l), view, world, lights, (ambient, shadowing));
        }
        return;
    }
    let a = &span.attrs;
    let position = [a[0], a[1], a[2]];
    // Unit normals on the side seen, as `try_normalize` gives them (rcp = 1 / length).
    let side = if span.back { -1.0 } else { 1.0 };
    let mut normal = [[0.0f32; LANES]; 3];
    let mut unit = [false; LANES];
    for l in 0..LANES {
        let (x, y, z) = (a[3][l], a[4][l], a[5][l]);
        let rcp = 1.0 / (x * x + y * y + z * z).sqrt();
        // Positive and finite; `rcp * 0` is NaN at infinity. `&`, not `&&`: a branch per lane
        // (and a lane mask shifted together) kept the loop from vectorising.
        unit[l] = (rcp > 0.0) & (rcp * 0.0 == 0.0);
        normal[0][l] = side * (x * rcp);
        normal[1][l] = side * (y * rcp);
        normal[2][l] = side * (z * rcp);
    }
    // One compare of the eight flags in the common case.
    if unit != [true; LANES] {
        for l in (0..span.len).filter(|&l| !unit[l]) {
            // Interpolation cancelled the normal: the face normal, as the scalar path.
            let n = side * unit_normal(world.face_normal(span.source));
            (normal[0][l], normal[1][l], normal[2][l]) = (n.x, n.y, n.z);
        }
    }
    let Some(batch) = area else {
        let to_eye = to_eye_lanes(view, &position);
        let lit = illuminate_lanes(
            model,
            (&position, &normal, &to_eye),
            ambient,
            &lights.punctual,
        );
        store_lanes(&lit, out);
        return;
    };
    let sum = match maps {
        Some(maps) => {
            // The samples this span's image tile decided for all of the triangle it shows.
            let decided = regions.map_or((0, 0), |r| {
                r.decisions(
                    (world, maps, lights),
                    (span.x[0], span.x[span.len - 1], span.y),
                    span.source,
                )
            });
            let mut tally = ShortcutCounts::default();
            let sum = area_sum_shadowed_decided(
                batch,
                maps,
                lights,
                (&position, &normal),
                (span.len, span.source),
                (decided, &mut tally),
            );
            if let Some(r) = regions {
                r.count(&tally);
            }
            sum
        }
        None => batch.diffuse_sum_lanes(&position, &normal),
    };
    let kd = model.kd_od;
    if lights.punctual.is_empty() {
        // I = L_e + I_a k_a O_d + k_d O_d sum, with the first two the same at every lane.
        let base = model.emission + ambient * model.ka_od;
        let mut lit = [[0.0f32; LANES]; 3];
        for l in 0..LANES {
            lit[0][l] = base.x + kd.x * sum[0][l];
            lit[1][l] = base.y + kd.y * sum[1][l];
            lit[2][l] = base.z + kd.z * sum[2][l];
        }
        store_lanes(&lit, out);
        return;
    }
    // The punctual lights lane by lane.
    for (l, o) in out.iter_mut().enumerate() {
        let p = Vec3::new(position[0][l], position[1][l], position[2][l]);
        let point = SurfacePoint {
            position: p,
            normal: Vec3::new(normal[0][l], normal[1][l], normal[2][l]),
            to_eye: view.to_eye(p),
        };
        let base = illuminate_unshadowed(model, &point, ambient, lights.punctual.iter());
        *o = base + kd * Vec3::new(sum[0][l], sum[1][l], sum[2][l]);
    }
}

/// V at each lane, as [`View::to_eye`] gives it: towards the eye (its forward direction
/// reversed where the point is the eye, and everywhere in an orthographic view).
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
#[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
fn to_eye_lanes(view: &View, position: &Lanes3) -> Lanes3 {
    let back = (-view.forward).to_array();
    if view.orthographic {
        return back.map(|c| [c; LANES]);
    }
    let eye = view.eye.to_array();
    let mut d = [[0.0f32; LANES]; 3];
    for k in 0..3 {
        for l in 0..LANES {
            d[k][l] = eye[k] - position[k][l];
        }
    }
    let (mut rcp, mut ok) = ([0.0f32; LANES], [false; LANES]);
    for l in 0..LANES {
        rcp[l] = 1.0 / ((d[0][l] * d[0][l]) + (d[1][l] * d[1][l]) + (d[2][l] * d[2][l])).sqrt();
        // `rcp * 0 == 0`: finite (a form that vectorises).
        ok[l] = (rcp[l] > 0.0) & (rcp[l] * 0.0 == 0.0);
    }
    // The three selects of a lane in separate loops into a new array: under one condition in
    // one loop body they became a branch per lane.
    let mut v = [[0.0f32; LANES]; 3];
    for k in 0..3 {
        for l in 0..LANES {
            v[k][l] = if ok[l] { d[k][l] * rcp[l] } else { back[k] };
        }
    }
    v
}

/// The maps the batched area-light sum reads S_i from, when S_i comes from maps alone: the
/// punctual lights then take the unshadowed sum, so only when none of them casts shadows; and
/// only opaque maps (its S_i is one number per lane; a transparent occluder's is per channel).
#[inline(always)]
pub(crate) fn batched_area_maps<'a>(
    shadowing: &Shadowing<'a>,
    lights: &SceneLights,
) -> Option<&'a ShadowMaps> {
    shadowing
        .maps_only()
        .filter(|m| !m.transmits() && lights.punctual.iter().all(|l| !l.shadows))
}

/// The area samples' diffuse sum over the first `len` lanes with S_i of each sample from its
/// shadow map (lanes facing away from a sample are not looked up: their weight is 0).
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub(crate) fn area_sum_shadowed(
    batch: &AreaBatch,
    maps: &ShadowMaps,
    lights: &SceneLights,
    (position, normal): (&[[f32; LANES]; 3], &[[f32; LANES]; 3]),
    len: usize,
    source: u32,
) -> [[f32; LANES]; 3] {
    area_sum_shadowed_decided(
        batch,
        maps,
        lights,
        (position, normal),
        (len, source),
        ((0, 0), &mut ShortcutCounts::default()),
    )
}

/// [`area_sum_shadowed`] with samples already decided for every lane: bit k of `lit`
/// (`dark`) set where sample k's S_i is 1 (0) at each of them ([`TileRegions::decisions`]);
/// what decided each sample counted in `tally`.
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub(crate) fn area_sum_shadowed_decided(
    batch: &AreaBatch,
    maps: &ShadowMaps,
    lights: &SceneLights,
    (position, normal): (&[[f32; LANES]; 3], &[[f32; LANES]; 3]),
    (len, source): (usize, u32),
    ((lit, dark), tally): ((u64, u64), &mut ShortcutCounts),
) -> [[f32; LANES]; 3] {
    let first = lights.punctual.len();
    let valid = (1u32 << len) - 1;
    // The samples without shadows are 1 at every lane, as are those the quads decided lit.
    let shadowing = batch.shadowing();
    let decided = (lit | dark) & shadowing;
    let (sum, weighted) = batch.diffuse_sum_lanes_shadowed(
        position,
        normal,
        (decided | !shadowing, dark & shadowing),
        #[inline(always)]
        |k, (n_dot_d, d2, w), s| {
            // (Only past the first 64 samples, whose bits the masks have no room for.)
            if !lights.area[k].shadows {
                return;
            }
            tally.span_samples += 1;
            let mut n_dot_l = [0.0f32; LANES];
            let mut weighted = 0u32;
            for l in 0..LANES {
                n_dot_l[l] = n_dot_d[l] / d2[l].sqrt();
                weighted |= u32::from(w[l] > 0.0) << l;
            }
            let lanes = ShadowLanes {
                point: position,
                normal,
                n_dot_l: &n_dot_l,
                source,
            };
            // Only the lanes the sample lights (weight above 0) are looked up.
            maps.visibility_lanes(first + k, &lanes, weighted & valid, s, tally);
        },
    );
    // The pairs the quads decided (the closure counted the others).
    let by_quad = u64::from((weighted & decided).count_ones());
    tally.span_samples += by_quad;
    tally.by_quad += by_quad;
    sum
}

/// The illumination equation at a Phong fragment (black on the back of a one-sided surface),
/// S_i from the fragment's volume counters for the lights `shadowing` has volumes of.
#[inline]
fn shade_phong(
    f: &Fragment<PHONG_ATTRIBUTES>,
    view: &View,
    world: &WorldBatch,
    lights: &SceneLights,
    (ambient, shadowing): (Vec3, &Shadowing),
) -> Vec3 {
    let model = world.triangle_material(f.source);
    if f.back && !model.double_sided {
        return Vec3::ZERO;
    }
    let a = f.attrs;
    let position = Vec3::new(a[0], a[1], a[2]);
    let normal = Vec3::new(a[3], a[4], a[5])
        .try_normalize()
        .unwrap_or_else(|| unit_normal(world.face_normal(f.source)));
    let point = SurfacePoint {
        position,
        normal: if f.back { -normal } else { normal },
        to_eye: view.to_eye(position),
    };
    let shadowing = shadowing.at(f.shadowed).on(f.source);
    illuminate_scene_with_shadows(model, &point, ambient, lights, &shadowing)
}

/// How the source material of triangle `t` composites: opaque without transmission, else by
/// its `transparency` (interpolated or filtered; screen-door surfaces paint opaque where their
/// mask covers, the mask itself is applied in the visibility pass; refractive paint opaque).
#[must_use]
pub fn triangle_coverage(world: &WorldBatch, t: u32) -> Coverage {
    let object = &world.objects[world.triangle_object[t as usize] as usize];
    let m = &world.source_materials[object.material as usize];
    if m.kt <= 0.0 {
        return Coverage::Opaque;
    }
    match m.transparency {
        TransparencyMode::Interpolated => Coverage::Interpolated { kt: m.kt.min(1.0) },
        TransparencyMode::Filtered => Coverage::Filtered { kt: m.kt, ot: m.ot },
        TransparencyMode::ScreenDoor | TransparencyMode::Refractive => Coverage::Opaque,
    }
}

/// Rasterize (Phong, list priority, transparent): triangles painted back to front, each
/// sample composited with the surfaces over it by their [`triangle_coverage`] (FvDFH 16.5.1).
pub fn rasterize_phong_composited<const DEPTH_CUE: bool>(mut inputs: PhongInputs) {
    let Some(camera) = inputs.view.camera else {
        return;
    };
    let Ok(mut fb) = inputs.target.framebuffers.get_mut(camera) else {
        return;
    };
    let mut params =
        raster_params::<DEPTH_CUE>(&inputs.view, &inputs.settings, inputs.cue.as_deref());
    params.visibility = Visibility::ListPriority;
    let ambient = inputs.ambient.map_or(Vec3::ZERO, |a| a.0);
    let shadowing = Shadowing {
        maps: inputs.shadow_maps.as_deref().filter(|m| m.is_active()),
        svbsp: inputs.svbsp.as_deref().filter(|s| s.is_active()),
        ..Shadowing::default()
    };
    let (view, world, lights, batch) = (
        &*inputs.view,
        &*inputs.world,
        &*inputs.lights,
        &*inputs.batch,
    );
    let c = rasterize_composited(
        &batch.screen,
        &batch.clip.attrs,
        &batch.clip.triangles,
        &params,
        |f| {
            (
                shade_phong(f, view, world, lights, (ambient, &shadowing)),
                triangle_coverage(world, f.source),
            )
        },
        &mut fb.color,
    );
    record_raster_counts(&mut inputs.counts, c);
}

#[cfg(test)]
#[path = "phong_tests.rs"]
pub(crate) mod tests;
