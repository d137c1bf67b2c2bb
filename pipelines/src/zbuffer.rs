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
use foley_engine::batch::{choose_world_origin, transform_to_world};
use foley_engine::display::overflow::apply_overflow_control;
use foley_engine::features::SceneFeatures;
use foley_engine::lighting::{collect_lights, sources::sample_area_lights};
use foley_engine::raster::stages::{
    clip_triangles, divide_and_map_to_viewport, reject_outside_view_volume, transform_to_clip,
};
use foley_engine::recipe::Recipe;
use foley_engine::scene::{propagate_transforms, select_view};
use foley_engine::shading::flat::light_polygons;
use foley_engine::shading::gouraud::light_vertices;
use foley_engine::shading::phong::{PHONG_ATTRIBUTES, attach_normals, rasterize_phong};
use foley_engine::shading::polygons::merge_coplanar_triangles;
use foley_engine::shading::rasterize_colors;
use foley_engine::shadow::build_shadow_maps;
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
    // 2. Modeling transform: primitives to world coordinates (cached while geometry is still).
    r.add(ModelingTransform, "transform_to_world", transform_to_world);
    match shading {
        Shading::Flat | Shading::Gouraud => {
            // 3. Trivial accept/reject, before lighting is spent.
            r.add(
                TrivialAcceptReject,
                "reject_outside_view_volume",
                reject_outside_view_volume::<3>,
            );
            // 4. Lighting in world coordinates, after the shadow maps it reads.
            add_shadow_maps(&mut r, features);
            if shading == Shading::Flat {
                r.add(
                    Lighting,
                    "merge_coplanar_triangles",
                    merge_coplanar_triangles,
                );
                r.add(Lighting, "light_polygons", light_polygons);
                r.leave_out("light_vertices", "flat shading lights once per polygon");
            } else {
                r.add(Lighting, "light_vertices", light_vertices);
                r.leave_out("light_polygons", "Gouraud shading lights at vertices");
            }
            // 5-7. Viewing transform, clip, divide by w.
            r.add(
                ViewingTransform,
                "transform_to_clip",
                transform_to_clip::<3>,
            );
            r.add(Clip, "clip_triangles", clip_triangles::<3>);
            r.add(
                DivideAndViewport,
                "divide_and_map_to_viewport",
                divide_and_map_to_viewport::<3>,
            );
            // 8. Rasterize: z-buffer and colour interpolation.
            add_depth_cued(
                &mut r,
                features,
                ("rasterize_colors", rasterize_colors::<false>),
                ("rasterize_colors_depth_cued", rasterize_colors::<true>),
            );
            r.leave_out("attach_normals", "only Phong shading interpolates normals");
            r.leave_out("rasterize_phong", "lighting is done before rasterization");
        }
        Shading::Phong => {
            const N: usize = PHONG_ATTRIBUTES;
            r.add(
                TrivialAcceptReject,
                "reject_outside_view_volume",
                reject_outside_view_volume::<N>,
            );
            r.leave_out(
                "light_vertices",
                "Phong shading lights per pixel in rasterize",
            );
            // 4. Lighting: only the shadow maps, read per pixel in rasterize.
            add_shadow_maps(&mut r, features);
            r.add(ViewingTransform, "attach_normals", attach_normals);
            r.add(
                ViewingTransform,
                "transform_to_clip",
                transform_to_clip::<N>,
            );
            r.add(Clip, "clip_triangles", clip_triangles::<N>);
            r.add(
                DivideAndViewport,
                "divide_and_map_to_viewport",
                divide_and_map_to_viewport::<N>,
            );
            // 8. Rasterize: z-buffer, normal interpolation, the equation per pixel.
            add_depth_cued(
                &mut r,
                features,
                ("rasterize_phong", rasterize_phong::<false>),
                ("rasterize_phong_depth_cued", rasterize_phong::<true>),
            );
            r.leave_out(
                "light_polygons",
                "Phong shading lights per pixel in rasterize",
            );
            r.leave_out(
                "rasterize_colors",
                "Phong shading interpolates normals, not colours",
            );
        }
    }
    // 9. Display: overflow control.
    r.add(Display, "apply_overflow_control", apply_overflow_control);
    r
}

/// Stage 1, traverse database, shared by every local pipeline: walk the hierarchy (composite
/// transforms), centre the world origin, then the view and the lights the scene has.
pub fn add_traverse_database(r: &mut Recipe, features: &SceneFeatures) {
    r.add(
        TraverseDatabase,
        "propagate_transforms",
        propagate_transforms,
    );
    r.add(TraverseDatabase, "choose_world_origin", choose_world_origin);
    r.add(TraverseDatabase, "select_view", select_view);
    r.add_if(
        features.punctual_lights() > 0,
        TraverseDatabase,
        "collect_lights",
        collect_lights,
        "no point, directional or Warn light in the scene",
    );
    r.add_if(
        features.area_lights > 0,
        TraverseDatabase,
        "sample_area_lights",
        sample_area_lights,
        "no emissive surface to sample as an area light",
    );
}

/// Stage 4, lighting: the shadow maps (Williams 1978) when a light asks for shadows and the
/// method is `map`, before any system that shades.
pub fn add_shadow_maps(r: &mut Recipe, features: &SceneFeatures) {
    let reason = if features.shadows {
        "--set shadows=off: every S_i is 1"
    } else {
        "no light asks for shadows"
    };
    r.add_if(
        features.shadow_maps(),
        Lighting,
        "build_shadow_maps",
        build_shadow_maps,
        reason,
    );
}

/// Adds the plain or the depth-cued variant of a rasterize system, as the scene needs; each is
/// given with its stable (function) name.
fn add_depth_cued<M1, M2>(
    r: &mut Recipe,
    features: &SceneFeatures,
    (name, plain): (
        &'static str,
        impl bevy_ecs::schedule::IntoScheduleConfigs<bevy_ecs::system::ScheduleSystem, M1>,
    ),
    (cued_name, cued): (
        &'static str,
        impl bevy_ecs::schedule::IntoScheduleConfigs<bevy_ecs::system::ScheduleSystem, M2>,
    ),
) {
    if features.depth_cue {
        r.add(Rasterize, cued_name, cued);
        r.leave_out(
            name,
            "the scene has a depth cue: the depth-cued variant runs",
        );
    } else {
        r.add(Rasterize, name, plain);
        r.leave_out(cued_name, "no depth_cue in the scene");
    }
}
