//! Texture mapping at each shading frequency (FvDFH 16.3.2): the per-pixel half of surface
//! detail. The texture coordinates ride in the interpolated payload next to what the shading
//! frequency interpolates anyway, perspective-correct (the rasterizer divides by the
//! interpolated 1/w, unless `--affine` asks for the chapter's distortion), and the rasterizer
//! gives their screen-space derivatives from the triangle's planes, which span the pixel's
//! footprint in texture space ([`crate::texture::footprint`]).
//!
//! - Phong: [`DETAIL_ATTRIBUTES`] = position, normal, uv set 0 and 1, vertex colour and the
//!   object-space point (solid textures); the maps modulate the coefficients per pixel, then
//!   the equation runs as in [`super::phong`].
//! - Gouraud and flat: the classic split. Lighting at the vertices (or once per polygon) gives
//!   the part O_d multiplies (ambient and diffuse, without O_d's texture) apart from the rest
//!   (specular); per pixel the texture modulates the first and the second is added
//!   ([`COLOR_DETAIL_ATTRIBUTES`]).

use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemParam;
use glam::{Affine3A, Vec2, Vec3, Vec3A};

use super::bumped::{TangentFrames, vertex_footprints};
use super::phong::{area_sum_shadowed, batched_area_maps};
use super::rasterize::{RasterTarget, raster_params};
use crate::batch::{WorldBatch, WorldOrigin, unit_normal};
use crate::lighting::{
    LocalModel, SceneLights, SurfacePoint, illuminate_unshadowed, lambert, light_terms,
    unlit_intensity,
};
use crate::par;
use crate::raster::stages::ViewBatch;
use crate::raster::{Derivatives, Interpolated, LANES, Span, Visibility, store_lanes};
use crate::report::RenderCounts;
use crate::scene::{Ambient, DepthCue, GlobalTransform, RenderSettings, View};
use crate::shadow::{
    ShadowMaps, ShadowVolumes, SvbspShadows, ViewShadows, illuminate_scene_shadowed,
    illuminate_scene_with_shadows,
};
use crate::simd::mul_add8;
use crate::texture::{
    Footprint, FootprintLanes, SurfaceTextures, TextureFilter, modulated_model, modulation_lanes,
    perturbed_normal,
};

/// Payload of textured Phong shading: world position (0..3), normal (3..6), uv set 0 (6..8),
/// uv set 1 (8..10), vertex colour (10..13), object-space point (13..16).
pub const DETAIL_ATTRIBUTES: usize = 16;

/// Payload of textured Gouraud and flat shading: the light O_d multiplies (0..3), the light
/// it does not (3..6), uv set 0 (6..8), uv set 1 (8..10), object-space point (10..13).
pub const COLOR_DETAIL_ATTRIBUTES: usize = 13;

/// Where the uv sets sit in [`DETAIL_ATTRIBUTES`] and [`COLOR_DETAIL_ATTRIBUTES`] alike: the
/// attributes whose screen-space derivatives span the footprint.
const UV_ATTRIBUTES: std::ops::Range<usize> = 6..10;
/// Set 0, then set 1, within [`UV_ATTRIBUTES`].
const UV_SETS: [std::ops::Range<usize>; 2] = [6..8, 8..10];
/// The Gouraud and flat payload's object-space point.
const COLOR_OBJECT_POINT: std::ops::Range<usize> = 10..13;
/// The Phong payload's vertex colour and object-space point.
const DETAIL_COLOR: std::ops::Range<usize> = 10..13;
const DETAIL_OBJECT_POINT: std::ops::Range<usize> = 13..16;

/// The `--set texture_filter` setting (default anisotropic; validated by the CLI).
#[must_use]
pub fn texture_filter(settings: &RenderSettings) -> TextureFilter {
    settings
        .extra
        .get("texture_filter")
        .and_then(|v| TextureFilter::parse(v))
        .unwrap_or_default()
}

/// Object-from-world-relative transform of every batch object that has a solid texture
/// (identity otherwise; `global` gives an entity's world-from-object transform): world
/// positions inside the pipelines are relative to the origin.
pub fn object_frames(
    world: &WorldBatch,
    origin: &WorldOrigin,
    global: impl Fn(Entity) -> Option<Affine3A>,
) -> Vec<Affine3A> {
    world
        .objects
        .iter()
        .map(|o| {
            let solid = world.source_materials[o.material as usize]
                .textures
                .solid
                .is_some();
            match global(o.entity) {
                Some(mut m) if solid => {
                    m.translation -= Vec3A::from(origin.0);
                    m.inverse()
                }
                _ => Affine3A::IDENTITY,
            }
        })
        .collect()
}

/// The object each batch vertex belongs to.
fn vertex_objects(world: &WorldBatch) -> Vec<u32> {
    let mut out = vec![0u32; world.positions.len()];
    for (k, o) in world.objects.iter().enumerate() {
        out[o.vertices.start as usize..o.vertices.end as usize].fill(k as u32);
    }
    out
}

/// Viewing transform (textured Phong): attaches position, normal, both uv sets, the vertex
/// colour and the object-space point to every vertex.
pub fn attach_surface_detail(
    world: Res<WorldBatch>,
    origin: Res<WorldOrigin>,
    globals: Query<&GlobalTransform>,
    mut batch: ResMut<ViewBatch<DETAIL_ATTRIBUTES>>,
) {
    let frames = object_frames(&world, &origin, |e| globals.get(e).ok().map(|g| g.0));
    let objects = vertex_objects(&world);
    let w = &*world;
    let b = &mut *batch;
    b.clip.attrs.clear();
    par::extend_range(
        w.positions.len(),
        &mut b.clip.attrs,
        0..w.positions.len() as u32,
        |i| {
            let i = i as usize;
            let (p, n, t0, t1, c) = (
                w.positions[i],
                w.normals[i],
                w.uvs[i],
                w.uvs1[i],
                w.colors[i],
            );
            let q = frames[objects[i] as usize].transform_point3(p);
            [
                p.x, p.y, p.z, n.x, n.y, n.z, t0.x, t0.y, t1.x, t1.y, c.x, c.y, c.z, q.x, q.y, q.z,
            ]
        },
    );
}

/// Which uv sets (`[set 0, set 1]`) some map of the scene reads.
fn uv_sets_read(world: &WorldBatch) -> [bool; 2] {
    let mut read = [false; 2];
    for map in world
        .source_materials
        .iter()
        .flat_map(|m| m.textures.maps())
    {
        read[usize::from(map.tex_coord.min(1))] = true;
    }
    read
}

/// Whether some material has a solid texture (which reads the object-space point).
fn any_solid(world: &WorldBatch) -> bool {
    world
        .source_materials
        .iter()
        .any(|m| m.textures.solid.is_some())
}

/// The uv attributes whose screen-space derivatives the spans need: none for point sampling
/// (a nearest texel has no footprint) unless `per_pixel_bumps` and a bump or normal map
/// needs the footprint for its differences; else those of the sets some map reads (each
/// attribute's derivatives cost the span's interpolation two more planes).
fn footprint_derivatives(
    world: &WorldBatch,
    filter: TextureFilter,
    per_pixel_bumps: bool,
) -> Derivatives {
    let bumps = per_pixel_bumps
        && world
            .source_materials
            .iter()
            .any(|m| m.textures.bump_mapped());
    if filter == TextureFilter::Nearest && !bumps {
        return Derivatives::NONE;
    }
    match uv_sets_read(world) {
        [false, false] => Derivatives::NONE,
        [first, second] => {
            Derivatives::of(UV_SETS[usize::from(!first)].start..UV_SETS[usize::from(second)].end)
        }
    }
}

/// The attributes of the textured payloads that some material reads (the spans interpolate
/// no other): the lighting's (Gouraud's two parts, Phong's position and normal, `0..6` in
/// both), the uv sets the maps read, the vertex colour (Phong) unless every vertex is white,
/// and the object-space point only for solid textures. The derivatives' range
/// ([`footprint_derivatives`]) lies within these.
fn detail_interpolated(world: &WorldBatch, phong: bool) -> Interpolated {
    let [set0, set1] = uv_sets_read(world);
    let uvs = Interpolated::of(0..6)
        .with_if(set0, UV_SETS[0].clone())
        .with_if(set1, UV_SETS[1].clone());
    if phong {
        uvs.with_if(!world.colors_all_white, DETAIL_COLOR)
            .with_if(any_solid(world), DETAIL_OBJECT_POINT)
    } else {
        uvs.with_if(any_solid(world), COLOR_OBJECT_POINT)
    }
}

/// The footprints of both uv sets at every lane, the attributes starting at `at`; derivatives
/// scaled to one sample's share of the pixel (`1/sqrt(spp)` of its side).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
fn footprint_lanes<const N: usize>(span: &Span<N>, at: usize, scale: f32) -> [FootprintLanes; 2] {
    let mut sets = [FootprintLanes::default(); 2];
    for (set, k) in sets.iter_mut().zip([at, at + 2]) {
        for c in 0..2 {
            set.uv[c] = span.attrs[k + c];
            for l in 0..LANES {
                set.ddx[c][l] = scale * span.ddx[k + c][l];
                set.ddy[c][l] = scale * span.ddy[k + c][l];
            }
        }
    }
    sets
}

/// What the textured rasterize systems read and write.
#[derive(SystemParam)]
pub struct DetailInputs<'w, 's> {
    view: Res<'w, View>,
    settings: Res<'w, RenderSettings>,
    cue: Option<Res<'w, DepthCue>>,
    world: Res<'w, WorldBatch>,
    lights: Res<'w, SceneLights>,
    ambient: Option<Res<'w, Ambient>>,
    shadow_maps: Option<Res<'w, ShadowMaps>>,
    shadow_volumes: Option<Res<'w, ShadowVolumes>>,
    svbsp: Option<Res<'w, SvbspShadows>>,
    batch: Res<'w, ViewBatch<DETAIL_ATTRIBUTES>>,
    counts: ResMut<'w, RenderCounts>,
    target: RasterTarget<'w, 's>,
    /// Present when the scene is bump-mapped ([`super::bumped::build_tangent_frames`]).
    frames: Option<Res<'w, TangentFrames>>,
}

/// Rasterize (textured Phong): as [`super::phong::rasterize_phong`], with the material's maps
/// filtered over each pixel's footprint and folded into the coefficients before lighting, and
/// the interpolated normal perturbed per pixel by its bump or normal map (FvDFH 16.3.3). S_i
/// per sample as there: from the shadow maps, or from the shadow volumes the tile pass counts.
pub fn rasterize_phong_textured<const DEPTH_CUE: bool>(inputs: DetailInputs) {
    rasterize_phong_textured_with::<DEPTH_CUE>(inputs, Visibility::ZBuffer);
}

/// Rasterize (textured Phong, list priority): no depth test, later triangles overwrite earlier
/// ones (a BSP traversal's back-to-front order); otherwise as [`rasterize_phong_textured`].
pub fn rasterize_phong_textured_list_priority<const DEPTH_CUE: bool>(inputs: DetailInputs) {
    rasterize_phong_textured_with::<DEPTH_CUE>(inputs, Visibility::ListPriority);
}

fn rasterize_phong_textured_with<const DEPTH_CUE: bool>(
    mut inputs: DetailInputs,
    visibility: Visibility,
) {
    let Some(camera) = inputs.view.camera else {
        return;
    };
    let mut params =
        raster_params::<DEPTH_CUE>(&inputs.view, &inputs.settings, inputs.cue.as_deref());
    params.visibility = visibility;
    let filter = texture_filter(&inputs.settings);
    params.derivatives = footprint_derivatives(&inputs.world, filter, true);
    params.interpolated = detail_interpolated(&inputs.world, true);
    let colored = !inputs.world.colors_all_white;
    let scale = 1.0 / (params.spp as f32).sqrt();
    let ambient = inputs.ambient.map_or(Vec3::ZERO, |a| a.0);
    let (view, world, lights, batch, counts) = (
        &*inputs.view,
        &*inputs.world,
        &*inputs.lights,
        &*inputs.batch,
        &mut *inputs.counts,
    );
    let frames = inputs.frames.as_deref().filter(|f| f.is_built());
    record_texture_counts(world, counts);
    let shadows = ViewShadows::new(
        inputs.shadow_maps.as_deref(),
        inputs.shadow_volumes.as_deref(),
        view,
        counts,
    )
    .with_svbsp(inputs.svbsp.as_deref());
    let shadowing = shadows.shadowing;
    inputs.target.draw_spans(
        camera,
        batch,
        &params,
        counts,
        (
            // Inlined into the tile pass, in its AVX2 build too (the texture lookups with it).
            #[inline(always)]
            |span: &Span<DETAIL_ATTRIBUTES>, out: &mut [Vec3]| {
                let (model, textures) = surface(world, span.source);
                if span.back && !model.double_sided {
                    out.fill(Vec3::ZERO);
                    return;
                }
                let a = &span.attrs;
                let side = if span.back { -1.0 } else { 1.0 };
                // The coefficients at every lane, then the unit normals on the side seen.
                let mut models = [*model; LANES];
                let mut normal = [[0.0f32; LANES]; 3];
                let sets = footprint_lanes(span, UV_ATTRIBUTES.start, scale);
                let factors = modulation_lanes(
                    span.simd,
                    textures,
                    filter,
                    &sets,
                    (
                        colored.then_some(&[a[10], a[11], a[12]]),
                        &[a[13], a[14], a[15]],
                    ),
                    out.len(),
                );
                #[allow(clippy::needless_range_loop)] // lanes index several arrays alike
                for l in 0..out.len() {
                    models[l] = modulated_model(model, &factors.lane(l));
                    let mut n = Vec3::new(a[3][l], a[4][l], a[5][l])
                        .try_normalize()
                        .unwrap_or_else(|| unit_normal(world.face_normal(span.source)));
                    // Bump mapping: the front normal perturbed, then turned to the side seen.
                    if let Some(frames) = frames.filter(|_| textures.bump_mapped()) {
                        let position = Vec3::new(a[0][l], a[1][l], a[2][l]);
                        let frame = frames.at_point(world, span.source, position);
                        n = perturbed_normal(
                            textures.normal.as_ref(),
                            textures.bump.as_ref(),
                            filter,
                            &[sets[0].lane(l), sets[1].lane(l)],
                            n,
                            &frame,
                        );
                    }
                    let n = side * n;
                    (normal[0][l], normal[1][l], normal[2][l]) = (n.x, n.y, n.z);
                }
                // Without a specular term (and without shadows, or with S_i from the maps
                // alone) the area-light samples' sum runs across the lanes at once, as in
                // untextured Phong; k_d O_d (textured) multiplies it per lane.
                let maps = batched_area_maps(&shadowing, lights);
                let position = [a[0], a[1], a[2]];
                let area = match &lights.area_batch {
                    Some(batch) if !model.has_specular => match maps {
                        Some(maps) => Some(area_sum_shadowed(
                            batch,
                            maps,
                            lights,
                            (&position, &normal),
                            out.len(),
                            span.source,
                        )),
                        None if shadowing.is_none() => {
                            Some(batch.diffuse_sum_lanes(&position, &normal))
                        }
                        None => None,
                    },
                    _ => None,
                };
                for (l, o) in out.iter_mut().enumerate() {
                    let position = Vec3::new(a[0][l], a[1][l], a[2][l]);
                    let point = SurfacePoint {
                        position,
                        normal: Vec3::new(normal[0][l], normal[1][l], normal[2][l]),
                        to_eye: view.to_eye(position),
                    };
                    let m = &models[l];
                    *o = match &area {
                        Some(sum) => {
                            illuminate_unshadowed(m, &point, ambient, lights.punctual.iter())
                                + m.kd_od * Vec3::new(sum[0][l], sum[1][l], sum[2][l])
                        }
                        None => illuminate_scene_with_shadows(
                            m,
                            &point,
                            ambient,
                            lights,
                            &shadowing.at(span.shadowed[l]).on(span.source),
                        ),
                    };
                }
            },
            shadows.counter_faces(),
        ),
    );
}

/// The folded material and the maps of triangle `t`.
#[inline(always)]
fn surface(world: &WorldBatch, t: u32) -> (&LocalModel, &SurfaceTextures) {
    let object = &world.objects[world.triangle_object[t as usize] as usize];
    (
        &world.materials[object.material as usize],
        &world.source_materials[object.material as usize].textures,
    )
}

/// Counts the distinct textures of the scene and the bytes their texels take (every level).
pub fn record_texture_counts(world: &WorldBatch, counts: &mut RenderCounts) {
    let mut seen: Vec<*const crate::texture::Texture> = Vec::new();
    let mut bytes = 0;
    for m in &world.source_materials {
        for t in m.textures.textures() {
            let ptr = std::sync::Arc::as_ptr(t);
            if !seen.contains(&ptr) {
                seen.push(ptr);
                bytes += t.bytes();
            }
        }
    }
    counts.set("textures", seen.len() as u64);
    counts.set("texture_bytes", bytes);
}

/// The two parts of the illumination equation texture mapping treats apart at a vertex or
/// polygon lit before rasterization: what O_d multiplies (`I_a k_a O_d + sum f_att I_p k_d O_d
/// N.L`, with the vertex colour but without the texture) and the rest (the specular terms;
/// L_e is added per pixel, times its own map). S_i from `maps` where a light has one, as
/// [`illuminate_scene_shadowed`] gives it to untextured flat and Gouraud shading.
#[must_use]
#[inline]
pub fn split_illumination(
    model: &LocalModel,
    color: Vec3,
    point: &SurfacePoint,
    ambient: Vec3,
    (lights, maps): (&SceneLights, Option<&ShadowMaps>),
) -> (Vec3, Vec3) {
    let (base, diffuse) = split_models(model, color);
    if model.has_specular && !maps.is_some_and(ShadowMaps::is_active) && lights.area_batch.is_none()
    {
        // Unshadowed (no active map: `illuminate_scene` then) and no batched area samples: both
        // illuminations in one pass over the lights, each sum as `illuminate` forms it
        // (S_i = 1), so the same bits as two passes.
        let unlit = unlit_intensity(&diffuse, ambient);
        let (mut modulated, mut total) = (unlit, unlit);
        light_terms(&base, point, lights.iter(), |_, incident, reflected| {
            let n_dot_l = lambert(point.normal, incident.to_light);
            let s = Vec3::ONE * incident.attenuated_intensity;
            modulated += s * (base.kd_od * n_dot_l);
            total += s * reflected;
        });
        return (modulated, (total - modulated).max(Vec3::ZERO));
    }
    let modulated = illuminate_scene_shadowed(&diffuse, point, ambient, lights, maps);
    let rest = if model.has_specular {
        (illuminate_scene_shadowed(&base, point, ambient, lights, maps) - modulated).max(Vec3::ZERO)
    } else {
        Vec3::ZERO
    };
    (modulated, rest)
}

/// The models [`split_illumination`] lights with: `model` times the vertex colour without
/// L_e, and its diffuse part (no specular term).
fn split_models(model: &LocalModel, color: Vec3) -> (LocalModel, LocalModel) {
    let mut base = *model;
    base.kd_od *= color;
    base.ka_od *= color;
    base.emission = Vec3::ZERO;
    let diffuse = LocalModel {
        ks_os: Vec3::ZERO,
        has_specular: false,
        ..base
    };
    (base, diffuse)
}

/// Lighting (textured Gouraud): as [`super::gouraud::light_vertices`], each vertex's light
/// split by [`split_illumination`], with its uvs and object-space point attached. A bump or
/// normal map perturbs the vertex normal, the map filtered over the vertex's share of the mesh
/// ([`vertex_footprints`]): bumps smaller than the polygons are lost between the vertices.
#[allow(clippy::too_many_arguments)]
pub fn light_vertices_textured(
    view: Res<View>,
    settings: Res<RenderSettings>,
    world: Res<WorldBatch>,
    origin: Res<WorldOrigin>,
    globals: Query<&GlobalTransform>,
    lights: Res<SceneLights>,
    (ambient, shadow_maps): (Option<Res<Ambient>>, Option<Res<ShadowMaps>>),
    frames: Option<Res<TangentFrames>>,
    mut batch: ResMut<ViewBatch<COLOR_DETAIL_ATTRIBUTES>>,
    mut counts: ResMut<RenderCounts>,
) {
    let ambient = ambient.map_or(Vec3::ZERO, |a| a.0);
    let shadow_maps = shadow_maps.as_deref();
    let filter = texture_filter(&settings);
    let frames = frames.as_deref().filter(|f| f.is_built());
    let object_frame = object_frames(&world, &origin, |e| globals.get(e).ok().map(|g| g.0));
    let b = &mut *batch;
    let (view, world, lights) = (&*view, &*world, &*lights);
    let n = world.positions.len();
    b.clip.attrs.clear();
    b.clip.attrs.resize(2 * n, [0.0; COLOR_DETAIL_ATTRIBUTES]);
    let double_sided = |o: usize| world.materials[world.objects[o].material as usize].double_sided;
    let any_double_sided = b.visible_objects.iter().any(|&o| double_sided(o as usize));
    // The back side's colours only where a double-sided object shows a back-facing triangle
    // (as untextured Gouraud: each side costs its own split lighting).
    let mut needs_back = vec![false; world.objects.len()];
    if any_double_sided {
        for tri in b.clip.triangles.iter().filter(|t| t.back) {
            let o = world.triangle_object[tri.source as usize] as usize;
            needs_back[o] |= double_sided(o);
        }
    }
    let stage = crate::raster::stages::visible_len(&b.visible_objects, world, |o| o.vertices.len());
    let (front, back) = b.clip.attrs.split_at_mut(n);
    let mut lit = 0u64;
    for &o in &b.visible_objects {
        let object = &world.objects[o as usize];
        let model = &world.materials[object.material as usize];
        let textures = &world.source_materials[object.material as usize].textures;
        let bump = frames.filter(|_| textures.bump_mapped());
        let frame = object_frame[o as usize];
        let r = object.vertices.start as usize..object.vertices.end as usize;
        let shade = |i: usize, side: f32| {
            let p = world.positions[i];
            let normal = match bump {
                Some(f) => perturbed_normal(
                    textures.normal.as_ref(),
                    textures.bump.as_ref(),
                    filter,
                    &vertex_footprints(world, f, i),
                    world.normals[i],
                    &f.at_vertex(i),
                ),
                None => world.normals[i],
            };
            let point = SurfacePoint {
                position: p,
                normal: side * normal,
                to_eye: view.to_eye(p),
            };
            let (d, s) = split_illumination(
                model,
                world.colors[i],
                &point,
                ambient,
                (lights, shadow_maps),
            );
            let (t0, t1) = (world.uvs[i], world.uvs1[i]);
            let q = frame.transform_point3(p);
            [
                d.x, d.y, d.z, s.x, s.y, s.z, t0.x, t0.y, t1.x, t1.y, q.x, q.y, q.z,
            ]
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

/// Lighting (textured flat): as [`super::flat::light_polygons`], once per polygon at its
/// centroid with its true normal, the light split by [`split_illumination`]; each triangle
/// corner gets the polygon's two parts with its own uvs and object-space point. A bump or
/// normal map perturbs the polygon's normal once, at its centroid, the map filtered over the
/// triangle's extent in uv ([`polygon_bump_normal`]).
#[allow(clippy::too_many_arguments)]
pub fn light_polygons_textured(
    view: Res<View>,
    settings: Res<RenderSettings>,
    world: Res<WorldBatch>,
    origin: Res<WorldOrigin>,
    globals: Query<&GlobalTransform>,
    lights: Res<SceneLights>,
    (ambient, shadow_maps): (Option<Res<Ambient>>, Option<Res<ShadowMaps>>),
    polygons: Res<super::polygons::Polygons>,
    tangent_frames: Option<Res<TangentFrames>>,
    mut batch: ResMut<ViewBatch<COLOR_DETAIL_ATTRIBUTES>>,
    mut counts: ResMut<RenderCounts>,
) {
    let ambient = ambient.map_or(Vec3::ZERO, |a| a.0);
    let shadow_maps = shadow_maps.as_deref();
    let filter = texture_filter(&settings);
    let tangent_frames = tangent_frames.as_deref().filter(|f| f.is_built());
    let frames = object_frames(&world, &origin, |e| globals.get(e).ok().map(|g| g.0));
    let b = &mut *batch;
    let (view, world, lights, polygons) = (&*view, &*world, &*lights, &*polygons);
    b.clip.attrs.clear();
    let corners: Vec<[[f32; COLOR_DETAIL_ATTRIBUTES]; 3]> = b
        .clip
        .triangles
        .iter()
        .map(|tri| {
            let object = world.triangle_object[tri.source as usize] as usize;
            let model = &world.materials[world.objects[object].material as usize];
            let (d, s) = if tri.back && !model.double_sided {
                (Vec3::ZERO, Vec3::ZERO)
            } else {
                let polygon = polygons.of_triangle[tri.source as usize] as usize;
                let (centroid, mut n) = (polygons.centroid[polygon], polygons.normal[polygon]);
                let textures =
                    &world.source_materials[world.objects[object].material as usize].textures;
                if let Some(f) = tangent_frames.filter(|_| textures.bump_mapped()) {
                    n = polygon_bump_normal(world, f, textures, filter, tri.source, centroid, n);
                }
                let point = SurfacePoint {
                    position: centroid,
                    normal: if tri.back { -n } else { n },
                    to_eye: view.to_eye(centroid),
                };
                // The vertex colours' mean stands for the polygon's.
                let c = world.triangles[tri.source as usize]
                    .map(|v| world.colors[v as usize])
                    .iter()
                    .sum::<Vec3>()
                    / 3.0;
                split_illumination(model, c, &point, ambient, (lights, shadow_maps))
            };
            world.triangles[tri.source as usize].map(|v| {
                let v = v as usize;
                let (t0, t1) = (world.uvs[v], world.uvs1[v]);
                let q = frames[object].transform_point3(world.positions[v]);
                [
                    d.x, d.y, d.z, s.x, s.y, s.z, t0.x, t0.y, t1.x, t1.y, q.x, q.y, q.z,
                ]
            })
        })
        .collect();
    for (k, (tri, c)) in b.clip.triangles.iter_mut().zip(&corners).enumerate() {
        b.clip.attrs.extend_from_slice(c);
        tri.a = [3 * k as u32, 3 * k as u32 + 1, 3 * k as u32 + 2];
    }
    let mut lit = vec![false; polygons.centroid.len()];
    for t in &b.clip.triangles {
        lit[polygons.of_triangle[t.source as usize] as usize] = true;
    }
    counts.set("polygons_lit", lit.iter().filter(|l| **l).count() as u64);
}

/// Flat shading's bump: the unit normal `n` of the polygon through batch triangle `t`,
/// perturbed at its `centroid` (uvs from the triangle's parametrisation there), the map
/// filtered over the triangle's mean uv edge.
#[must_use]
pub fn polygon_bump_normal(
    world: &WorldBatch,
    frames: &TangentFrames,
    textures: &SurfaceTextures,
    filter: TextureFilter,
    t: u32,
    centroid: Vec3,
    n: Vec3,
) -> Vec3 {
    let v = world.triangles[t as usize].map(|i| i as usize);
    let w = super::bumped::barycentric(v.map(|i| world.positions[i]), centroid);
    let footprint = |uvs: &[Vec2]| {
        let uv = v.map(|i| uvs[i]);
        let extent =
            ((uv[1] - uv[0]).length() + (uv[2] - uv[1]).length() + (uv[0] - uv[2]).length()) / 3.0;
        Footprint {
            uv: uv[0] * w[0] + uv[1] * w[1] + uv[2] * w[2],
            ddx: Vec2::new(extent, 0.0),
            ddy: Vec2::new(0.0, extent),
        }
    };
    let sets = [footprint(&world.uvs), footprint(&world.uvs1)];
    perturbed_normal(
        textures.normal.as_ref(),
        textures.bump.as_ref(),
        filter,
        &sets,
        n,
        &frames.at(world, t, w),
    )
}

/// What the textured colour rasterize system reads and writes.
#[derive(SystemParam)]
pub struct ColorDetailInputs<'w, 's> {
    view: Res<'w, View>,
    settings: Res<'w, RenderSettings>,
    cue: Option<Res<'w, DepthCue>>,
    world: Res<'w, WorldBatch>,
    batch: Res<'w, ViewBatch<COLOR_DETAIL_ATTRIBUTES>>,
    counts: ResMut<'w, RenderCounts>,
    target: RasterTarget<'w, 's>,
}

/// Rasterize (textured Gouraud and flat): per pixel, the interpolated part O_d multiplies
/// times the filtered base colour (and solid) texture, plus the rest, plus L_e times the
/// emissive map. (glTF's occlusion map needs the ambient term apart: Phong only.)
pub fn rasterize_colors_textured<const DEPTH_CUE: bool>(mut inputs: ColorDetailInputs) {
    let Some(camera) = inputs.view.camera else {
        return;
    };
    let mut params =
        raster_params::<DEPTH_CUE>(&inputs.view, &inputs.settings, inputs.cue.as_deref());
    let filter = texture_filter(&inputs.settings);
    params.derivatives = footprint_derivatives(&inputs.world, filter, false);
    params.interpolated = detail_interpolated(&inputs.world, false);
    let scale = 1.0 / (params.spp as f32).sqrt();
    let (world, batch, counts) = (&*inputs.world, &*inputs.batch, &mut *inputs.counts);
    record_texture_counts(world, counts);
    inputs.target.draw_spans(
        camera,
        batch,
        &params,
        counts,
        (
            // Inlined into the tile pass, in its AVX2 build too (the texture lookups with it).
            #[inline(always)]
            |span: &Span<COLOR_DETAIL_ATTRIBUTES>, out: &mut [Vec3]| {
                let (model, textures) = surface(world, span.source);
                if span.back && !model.double_sided {
                    out.fill(Vec3::ZERO);
                    return;
                }
                let a = &span.attrs;
                let f = modulation_lanes(
                    span.simd,
                    textures,
                    filter,
                    &footprint_lanes(span, UV_ATTRIBUTES.start, scale),
                    (None, &[a[10], a[11], a[12]]),
                    out.len(),
                );
                // d O_d + s + L_e per channel across the lanes, then one colour a lane.
                let e = model.emission.to_array();
                let mut rgb = [[0.0f32; LANES]; 3];
                for c in 0..3 {
                    let lit = mul_add8(span.simd, &a[c], &f.od[c], &a[3 + c]);
                    rgb[c] = mul_add8(span.simd, &f.emission[c], &[e[c]; LANES], &lit);
                }
                store_lanes(&rgb, out);
            },
            None,
        ),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lighting::illuminate_scene;
    use crate::scene::{Material, SpecularModel};

    #[test]
    fn one_pass_split_gives_the_two_illuminations_bits() {
        // The one-pass split (unshadowed, no area batch) against what two passes give: the
        // part O_d multiplies and the rest, bit for bit, over normals turning past the
        // lights' horizons (N.L <= 0 drops a light from both parts).
        let lights = SceneLights {
            punctual: crate::shading::phong::tests::punctual(),
            area: Vec::new(),
            area_batch: None,
            emitters: Vec::new(),
        };
        let ambient = Vec3::splat(0.05);
        let color = Vec3::new(1.0, 0.8, 0.6);
        for specular in [SpecularModel::Phong, SpecularModel::Halfway] {
            let model = LocalModel::from_material(&Material {
                od: Vec3::new(0.7, 0.5, 0.3),
                ks: 0.4,
                n: 20.0,
                specular,
                ..Material::default()
            });
            assert!(model.has_specular);
            let (base, diffuse) = split_models(&model, color);
            for k in 0..200 {
                let a = k as f32 * 0.0314;
                let point = SurfacePoint {
                    position: Vec3::new(a.sin(), 0.1 * a, a.cos()),
                    normal: Vec3::new(a.cos(), a.sin(), 0.3 * (2.0 * a).sin()).normalize(),
                    to_eye: Vec3::new(0.2, 0.5, 1.0).normalize(),
                };
                let (d, s) = split_illumination(&model, color, &point, ambient, (&lights, None));
                let want_d = illuminate_scene(&diffuse, &point, ambient, &lights);
                let want_s =
                    (illuminate_scene(&base, &point, ambient, &lights) - want_d).max(Vec3::ZERO);
                assert_eq!(
                    d.to_array().map(f32::to_bits),
                    want_d.to_array().map(f32::to_bits)
                );
                assert_eq!(
                    s.to_array().map(f32::to_bits),
                    want_s.to_array().map(f32::to_bits)
                );
            }
        }
    }
}
