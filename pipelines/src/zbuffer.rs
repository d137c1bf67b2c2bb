//! The z-buffer pipelines (FvDFH 16.13): flat, Gouraud and Phong shading over one stage list.
//!
//! 1. Traverse database.
//! 2. Modeling transform.
//! 3. Trivial accept/reject.
//! 4. Lighting (flat: per polygon; Gouraud: per vertex in world coordinates; Phong: none here).
//! 5. Viewing transform.
//! 6. Clip.
//! 7. Divide by w and map to the viewport.
//! 8. Rasterize (z-buffer, interpolation, Phong's per-pixel lighting, depth cue).
//! 9. Display.

use bevy_ecs::schedule::ScheduleLabel;
use bevy_ecs::schedule::common_conditions::resource_changed;
use foley_engine::batch::{WorldBatch, choose_world_origin, transform_to_world};
use foley_engine::bezier::{tessellate_bezier_for_view, tessellate_bezier_to_tolerance};
use foley_engine::displacement::displace_surfaces;
use foley_engine::display::overflow::apply_overflow_control;
use foley_engine::features::SceneFeatures;
use foley_engine::lighting::{collect_lights, sources::sample_area_lights};
use foley_engine::raster::stages::{
    clip_triangles, divide_and_map_to_viewport, reject_outside_view_volume, transform_to_clip,
};
use foley_engine::recipe::{Recipe, Variant::DepthCued};
use foley_engine::scene::{propagate_transforms, select_view};
use foley_engine::shading::bumped::build_tangent_frames;
use foley_engine::shading::flat::light_polygons;
use foley_engine::shading::gouraud::light_vertices;
use foley_engine::shading::phong::{PHONG_ATTRIBUTES, attach_normals, rasterize_phong};
use foley_engine::shading::polygons::merge_coplanar_triangles;
use foley_engine::shading::rasterize_colors;
use foley_engine::shading::textured::{
    COLOR_DETAIL_ATTRIBUTES, DETAIL_ATTRIBUTES, attach_surface_detail, light_polygons_textured,
    light_vertices_textured, rasterize_colors_textured, rasterize_phong_textured,
};
use foley_engine::shadow::{ShadowMethod, build_shadow_maps, build_shadow_volumes};
use foley_engine::stage::StageSystems::*;

/// Shading frequency of a z-buffer pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shading {
    /// Once per polygon.
    Flat,
    /// At vertices, colours interpolated.
    Gouraud,
    /// Normals interpolated, lighting per pixel.
    Phong,
}

/// Schedule label of `zbuffer-flat`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct ZBufferFlat;
/// Schedule label of `zbuffer-gouraud`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct ZBufferGouraud;
/// Schedule label of `zbuffer-phong`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct ZBufferPhong;

/// The recipe of a z-buffer pipeline for a scene with `features`.
#[must_use]
pub fn recipe(shading: Shading, features: &SceneFeatures) -> Recipe {
    let mut r = match shading {
        Shading::Flat => Recipe::new(ZBufferFlat),
        Shading::Gouraud => Recipe::new(ZBufferGouraud),
        Shading::Phong => Recipe::new(ZBufferPhong),
    };
    add_traverse_database(&mut r, features);
    add_tessellation(&mut r, features, true);
    // 2. Modeling transform: primitives to world coordinates (cached while geometry is still).
    r.add(ModelingTransform, transform_to_world);
    add_tangent_frames(&mut r, features.bump_mapped, "no bump-mapped material");
    let textured = features.textured;
    match shading {
        Shading::Flat | Shading::Gouraud => {
            // 3. Trivial accept/reject, before lighting is spent (the payload carries the
            // texture coordinates when the scene is textured).
            if textured {
                r.add(
                    TrivialAcceptReject,
                    reject_outside_view_volume::<COLOR_DETAIL_ATTRIBUTES>,
                );
            } else {
                r.add(TrivialAcceptReject, reject_outside_view_volume::<3>);
            }
            // 4. Lighting in world coordinates, after the shadow maps it reads; textured, the
            // part the texture modulates is kept apart from the rest.
            add_shadows(
                &mut r,
                features,
                Err(
                    "flat and Gouraud shading light before rasterization, where no per-pixel counter exists yet: shadows=volume uses the maps",
                ),
            );
            let untextured = "no textured material";
            let split = "textured: the modulated part is kept apart";
            if shading == Shading::Flat {
                r.add(Lighting, merge_coplanar_triangles);
                r.add_if(textured, Lighting, light_polygons_textured, untextured);
                r.add_if(!textured, Lighting, light_polygons, split);
                let why = "flat shading lights once per polygon";
                r.leave_out(light_vertices, why);
                r.leave_out(light_vertices_textured, why);
            } else {
                r.add_if(textured, Lighting, light_vertices_textured, untextured);
                r.add_if(!textured, Lighting, light_vertices, split);
                r.leave_out(
                    merge_coplanar_triangles,
                    "Gouraud shading lights each vertex, not merged polygons",
                );
                let why = "Gouraud shading lights at vertices";
                r.leave_out(light_polygons, why);
                r.leave_out(light_polygons_textured, why);
            }
            // 5-7. Viewing transform, clip, divide by w. 8. Rasterize: z-buffer, colour
            // interpolation (and the texture per pixel).
            if textured {
                const N: usize = COLOR_DETAIL_ATTRIBUTES;
                add_clip_and_viewport::<N>(&mut r);
                r.add_depth_cued(
                    features.depth_cue,
                    Rasterize,
                    rasterize_colors_textured::<false>,
                    rasterize_colors_textured::<true>,
                );
                let why = "textured: rasterize_colors_textured samples the maps per pixel";
                r.leave_out(rasterize_colors::<false>, why);
                r.leave_out_variant(rasterize_colors::<true>, DepthCued, why);
            } else {
                add_clip_and_viewport::<3>(&mut r);
                r.add_depth_cued(
                    features.depth_cue,
                    Rasterize,
                    rasterize_colors::<false>,
                    rasterize_colors::<true>,
                );
                r.leave_out(rasterize_colors_textured::<false>, untextured);
                r.leave_out_variant(rasterize_colors_textured::<true>, DepthCued, untextured);
            }
            let why = "only Phong shading interpolates normals";
            r.leave_out(attach_normals, why);
            r.leave_out(attach_surface_detail, why);
            let why = "lighting is done before rasterization";
            r.leave_out(rasterize_phong::<false>, why);
            r.leave_out_variant(rasterize_phong::<true>, DepthCued, why);
            r.leave_out(rasterize_phong_textured::<false>, why);
            r.leave_out_variant(rasterize_phong_textured::<true>, DepthCued, why);
        }
        Shading::Phong => {
            // 4. Lighting happens per pixel; the shadow volumes and maps it reads (textured
            // or not) are built here.
            add_shadows(&mut r, features, Ok(()));
            let why = "Phong shading lights per pixel in rasterize";
            r.leave_out(merge_coplanar_triangles, why);
            r.leave_out(light_polygons, why);
            r.leave_out(light_vertices, why);
            r.leave_out(light_polygons_textured, why);
            r.leave_out(light_vertices_textured, why);
            if textured {
                const N: usize = DETAIL_ATTRIBUTES;
                r.add(TrivialAcceptReject, reject_outside_view_volume::<N>);
                r.add(ViewingTransform, attach_surface_detail);
                r.leave_out(
                    attach_normals,
                    "textured: attach_surface_detail attaches normals with the texture coordinates",
                );
                add_clip_and_viewport::<N>(&mut r);
                // 8. Rasterize: z-buffer, interpolation, texture filtering and the equation
                // per pixel.
                r.add_depth_cued(
                    features.depth_cue,
                    Rasterize,
                    rasterize_phong_textured::<false>,
                    rasterize_phong_textured::<true>,
                );
                let why = "textured: rasterize_phong_textured samples the maps per pixel";
                r.leave_out(rasterize_phong::<false>, why);
                r.leave_out_variant(rasterize_phong::<true>, DepthCued, why);
            } else {
                const N: usize = PHONG_ATTRIBUTES;
                r.add(TrivialAcceptReject, reject_outside_view_volume::<N>);
                r.add(ViewingTransform, attach_normals);
                r.leave_out(attach_surface_detail, "no textured material");
                add_clip_and_viewport::<N>(&mut r);
                // 8. Rasterize: z-buffer, normal interpolation, the equation per pixel.
                r.add_depth_cued(
                    features.depth_cue,
                    Rasterize,
                    rasterize_phong::<false>,
                    rasterize_phong::<true>,
                );
                let why = "no textured material";
                r.leave_out(rasterize_phong_textured::<false>, why);
                r.leave_out_variant(rasterize_phong_textured::<true>, DepthCued, why);
            }
            let why = "Phong shading interpolates normals, not colours";
            r.leave_out(rasterize_colors::<false>, why);
            r.leave_out_variant(rasterize_colors::<true>, DepthCued, why);
            r.leave_out(rasterize_colors_textured::<false>, why);
            r.leave_out_variant(rasterize_colors_textured::<true>, DepthCued, why);
        }
    }
    // 9. Display: overflow control.
    r.add(Display, apply_overflow_control);
    r
}

/// Stages 5-7 over the world batch with a payload of `N` floats: viewing transform, clip,
/// divide by w and map to the viewport (after any step that attaches the payload).
fn add_clip_and_viewport<const N: usize>(r: &mut Recipe) {
    r.add(ViewingTransform, transform_to_clip::<N>);
    r.add(Clip, clip_triangles::<N>);
    r.add(DivideAndViewport, divide_and_map_to_viewport::<N>);
}

/// The shadow systems, before anything is lit: with `--set shadows=volume` and a rasterizer
/// that counts them (`counted` is `Ok`, else the reason it cannot), the shadow volumes of
/// every shadow-casting light (Crow 1977); then the two-pass z-buffer's first pass (Williams
/// 1978), a depth map per shadow-casting light the volumes do not take. Each is left out
/// with its reason: no light asks for shadows, `--set shadows=off`, or not `volume`.
pub fn add_shadows(r: &mut Recipe, features: &SceneFeatures, counted: Result<(), &str>) {
    let off = if features.shadows {
        "--set shadows=off: every S_i is 1"
    } else {
        "no light asks for shadows"
    };
    let volumes = match counted {
        _ if !features.shadows || features.shadow_method() == ShadowMethod::Off => off,
        _ if features.shadow_method() == ShadowMethod::Map => "--set shadows=map",
        _ if features.shadow_method() == ShadowMethod::Svbsp => "--set shadows=svbsp",
        Err(why) => why,
        Ok(()) => "",
    };
    r.add_if(
        features.shadow_volumes() && counted.is_ok(),
        Lighting,
        build_shadow_volumes,
        volumes,
    );
    // After the volumes: a map only for the lights they do not take.
    r.add_if(features.shadow_maps(), Lighting, build_shadow_maps, off);
}

/// The uv frames bump and normal maps perturb the normal in, after the batch they read and
/// rebuilt only when it changed; left out for `reason` unless `wanted`. Shared by the z-buffer,
/// BSP and ray-tracing recipes.
pub fn add_tangent_frames(r: &mut Recipe, wanted: bool, reason: &'static str) {
    if wanted {
        r.add_run_if(
            ModelingTransform,
            build_tangent_frames,
            resource_changed::<WorldBatch>,
        );
    } else {
        r.leave_out(build_tangent_frames, reason);
    }
}

/// Stage 1's curved surfaces, after the view is known and before the modeling transform reads
/// the meshes: tessellated by projected size when `per_view` (the z-buffer pipelines), else
/// once to a world tolerance (the pipelines whose first pass is view independent), then
/// displacement-mapped. Each left out when the scene has no Bezier surface or no displacement.
pub fn add_tessellation(r: &mut Recipe, features: &SceneFeatures, per_view: bool) {
    add_curved_surfaces(r, features, per_view);
    r.add_if(
        features.displaced > 0,
        TraverseDatabase,
        displace_surfaces,
        "no displacement map in the scene",
    );
}

fn add_curved_surfaces(r: &mut Recipe, features: &SceneFeatures, per_view: bool) {
    let none = "no Bezier surface in the scene";
    let wanted = features.bezier_surfaces > 0;
    if per_view {
        r.add_if(wanted, TraverseDatabase, tessellate_bezier_for_view, none);
        r.leave_out(
            tessellate_bezier_to_tolerance,
            "the z-buffer tessellates per view, by projected size",
        );
    } else {
        r.add_if(
            wanted,
            TraverseDatabase,
            tessellate_bezier_to_tolerance,
            none,
        );
        r.leave_out(
            tessellate_bezier_for_view,
            "the first pass is view independent: tessellated once to a world tolerance",
        );
    }
}

/// Stage 1, traverse database, shared by every local pipeline: walk the hierarchy (composite
/// transforms), centre the world origin, then the view and the lights the scene has.
pub fn add_traverse_database(r: &mut Recipe, features: &SceneFeatures) {
    r.add(TraverseDatabase, propagate_transforms);
    r.add(TraverseDatabase, choose_world_origin);
    r.add(TraverseDatabase, select_view);
    r.add_if(
        features.punctual_lights() > 0,
        TraverseDatabase,
        collect_lights,
        "no point, directional or Warn light in the scene",
    );
    r.add_if(
        features.area_lights > 0,
        TraverseDatabase,
        sample_area_lights,
        "no emissive surface to sample as an area light",
    );
}
