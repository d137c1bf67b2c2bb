//! The list-priority pipeline `bsp-phong` (FvDFH 15.5.2, 16.13): a BSP tree built once, then per
//! view painted back to front with no z-buffer, Phong shading each pixel.
//!
//! 1. Traverse database.
//! 2. Modeling transform, then the first pass: the BSP tree (rebuilt only when geometry changed).
//! 3. Trivial accept/reject: the tree traversed back to front from the eye, subtrees outside the
//!    view volume skipped.
//! 4. Lighting: none here (Phong shading lights per pixel).
//! 5. Viewing transform: the tree's vertices, with position and normal attached, to clip space.
//! 6. Clip, keeping the painting order.
//! 7. Divide by w and map to the viewport.
//! 8. Rasterize in list priority: later triangles overwrite (or, for transparent surfaces,
//!    composite over) earlier ones, the equation per pixel.
//! 9. Display.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use foley_engine::batch::{WorldBatch, transform_to_world};
use foley_engine::display::overflow::apply_overflow_control;
use foley_engine::features::SceneFeatures;
use foley_engine::raster::painter::Coverage;
use foley_engine::raster::stages::{
    ViewBatch, clip_triangles_in_painter_order, divide_and_map_to_viewport,
};
use foley_engine::recipe::Recipe;
use foley_engine::report::RenderCounts;
use foley_engine::scene::{RenderSettings, View};
use foley_engine::shading::phong::{
    PHONG_ATTRIBUTES, rasterize_phong_composited, rasterize_phong_list_priority, triangle_coverage,
};
use foley_engine::stage::StageSystems::*;
use glam::Vec4;
use rayon::prelude::*;

use super::BspTree;
use super::build::build_tree;
use super::traverse::order_polygons;

/// Schedule label of `bsp-phong`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct BspPhong;

/// First pass: (re)builds the [`BspTree`] when the world batch changed (its generation), and
/// reports `bsp_rebuilt` (0 or 1) and the tree's size, depth, splits and build time.
pub fn build_bsp_tree(
    world: Res<WorldBatch>,
    mut tree: ResMut<BspTree>,
    mut counts: ResMut<RenderCounts>,
) {
    let stale = tree.generation == 0 || tree.generation != world.generation;
    counts.set("bsp_rebuilt", stale as u64);
    if stale {
        *tree = build_tree(&world);
        debug_assert_eq!(tree.validate(&world), Ok(()), "BSP tree invariants");
    }
    let s = tree.stats;
    counts.set("bsp_nodes", s.nodes);
    counts.set("bsp_depth", s.depth);
    counts.set("bsp_splits", s.splits);
    counts.set("bsp_polygons", s.polygons);
    counts.set("bsp_degenerate", s.degenerate);
    counts.set("bsp_build_microseconds", s.build_microseconds);
}

/// Trivial accept/reject (second pass): the tree's polygons, back to front from the eye, into
/// the view batch with the side the eye sees; subtrees outside the view volume, and polygons
/// and subtrees hidden behind nearer opaque polygons, are dropped.
pub fn order_back_to_front(
    view: Res<View>,
    settings: Res<RenderSettings>,
    world: Res<WorldBatch>,
    tree: Res<BspTree>,
    mut batch: ResMut<ViewBatch<PHONG_ATTRIBUTES>>,
    mut counts: ResMut<RenderCounts>,
) {
    let b = &mut *batch;
    if !b.begin_view(&view, &world, &mut counts) {
        return;
    }
    // Screen-door and transparent surfaces let what is behind them show.
    let occludes =
        |t: u32| world.triangle_door(t) == 0 && triangle_coverage(&world, t) == Coverage::Opaque;
    let c = order_polygons(&tree, &view, settings.spp, occludes, &mut b.clip.triangles);
    for t in &mut b.clip.triangles {
        t.door = world.triangle_door(t.source);
    }
    counts.set("bsp_nodes_visited", c.nodes_visited);
    counts.set("bsp_subtrees_rejected", c.subtrees_rejected);
    counts.set("bsp_subtrees_hidden", c.subtrees_hidden);
    counts.set("bsp_polygons_hidden", c.polygons_hidden);
    counts.set("triangles_accepted", b.clip.triangles.len() as u64);
}

/// Viewing transform (Phong over the tree): world position and normal of every tree vertex
/// attached as the interpolated attributes.
pub fn attach_tree_normals(tree: Res<BspTree>, mut batch: ResMut<ViewBatch<PHONG_ATTRIBUTES>>) {
    let b = &mut *batch;
    b.clip.attrs.clear();
    b.clip.attrs.par_extend(
        tree.positions
            .par_iter()
            .zip(&tree.normals)
            .map(|(p, n)| [p.x, p.y, p.z, n.x, n.y, n.z]),
    );
}

/// Viewing transform: every tree vertex to clip space.
pub fn transform_tree_to_clip(
    view: Res<View>,
    tree: Res<BspTree>,
    mut batch: ResMut<ViewBatch<PHONG_ATTRIBUTES>>,
) {
    let b = &mut *batch;
    let clip_from_world = view.clip_from_world;
    b.clip.clip.clear();
    b.clip.clip.par_extend(
        tree.positions
            .par_iter()
            .map(|p| clip_from_world * p.extend(1.0)),
    );
    debug_assert!(b.clip.clip.iter().all(|c: &Vec4| !c.is_nan()));
}

/// The recipe of `bsp-phong` for a scene with `features`.
#[must_use]
pub fn recipe(features: &SceneFeatures) -> Recipe {
    const N: usize = PHONG_ATTRIBUTES;
    let mut r = Recipe::new(BspPhong);
    // 1. Traverse database, as in the z-buffer pipelines.
    crate::zbuffer::add_traverse_database(&mut r, features);
    // 2. Modeling transform, then the first pass: the tree over the world-space polygons.
    r.add(ModelingTransform, "transform_to_world", transform_to_world);
    r.add(ModelingTransform, "build_bsp_tree", build_bsp_tree);
    // 3. Trivial accept/reject: back-to-front traversal from the eye.
    r.add(
        TrivialAcceptReject,
        "order_back_to_front",
        order_back_to_front,
    );
    r.leave_out(
        "reject_outside_view_volume",
        "the BSP traversal rejects subtrees outside the view volume",
    );
    r.leave_out(
        "light_vertices",
        "Phong shading lights per pixel in rasterize",
    );
    // 5. Viewing transform over the tree's vertices (split vertices included).
    // The shadow maps, read per pixel when the painter shades.
    crate::zbuffer::add_shadow_maps(&mut r, features);
    r.add(ViewingTransform, "attach_tree_normals", attach_tree_normals);
    r.add(
        ViewingTransform,
        "transform_tree_to_clip",
        transform_tree_to_clip,
    );
    r.leave_out(
        "attach_normals",
        "the tree's vertices, not the world batch's, are drawn",
    );
    r.leave_out(
        "transform_to_clip",
        "the tree's vertices, not the world batch's, are drawn",
    );
    // 6-7. Clip in painting order, divide by w.
    r.add(
        Clip,
        "clip_triangles_in_painter_order",
        clip_triangles_in_painter_order::<N>,
    );
    r.leave_out(
        "clip_triangles",
        "it reorders triangles; list priority paints in submission order",
    );
    r.add(
        DivideAndViewport,
        "divide_and_map_to_viewport",
        divide_and_map_to_viewport::<N>,
    );
    // 8. Rasterize in list priority, no z-buffer: plain, or compositing transparent surfaces
    //    over what was painted behind them.
    let (name, cued_name, other, other_cued, why_other) = if features.transparent {
        (
            "rasterize_phong_composited",
            "rasterize_phong_composited_depth_cued",
            "rasterize_phong_list_priority",
            "rasterize_phong_list_priority_depth_cued",
            "a transparent material: samples are composited in painter order",
        )
    } else {
        (
            "rasterize_phong_list_priority",
            "rasterize_phong_list_priority_depth_cued",
            "rasterize_phong_composited",
            "rasterize_phong_composited_depth_cued",
            "no transparent material (k_t > 0): the last surface painted is the visible one",
        )
    };
    match (features.transparent, features.depth_cue) {
        (false, false) => r.add(Rasterize, name, rasterize_phong_list_priority::<false>),
        (false, true) => r.add(Rasterize, cued_name, rasterize_phong_list_priority::<true>),
        (true, false) => r.add(Rasterize, name, rasterize_phong_composited::<false>),
        (true, true) => r.add(Rasterize, cued_name, rasterize_phong_composited::<true>),
    };
    if features.depth_cue {
        r.leave_out(
            name,
            "the scene has a depth cue: the depth-cued variant runs",
        );
    } else {
        r.leave_out(cued_name, "no depth_cue in the scene");
    }
    r.leave_out(other, why_other);
    r.leave_out(other_cued, why_other);
    r.leave_out(
        "rasterize_phong",
        "list priority: painted back to front, no z-buffer",
    );
    // 9. Display: overflow control.
    r.add(Display, "apply_overflow_control", apply_overflow_control);
    r
}
