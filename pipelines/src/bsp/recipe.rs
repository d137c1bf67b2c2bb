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
use foley_engine::batch::{WorldBatch, WorldOrigin, transform_to_world};
use foley_engine::display::overflow::apply_overflow_control;
use foley_engine::features::SceneFeatures;
use foley_engine::raster::painter::Coverage;
use foley_engine::raster::stages::{
    ViewBatch, clip_triangles, clip_triangles_in_painter_order, divide_and_map_to_viewport,
    reject_outside_view_volume, transform_to_clip,
};
use foley_engine::recipe::{Recipe, Variant::DepthCued};
use foley_engine::report::RenderCounts;
use foley_engine::scene::{GlobalTransform, RenderSettings, View};
use foley_engine::shading::gouraud::light_vertices;
use foley_engine::shading::phong::{
    PHONG_ATTRIBUTES, attach_normals, rasterize_phong, rasterize_phong_composited,
    rasterize_phong_list_priority, triangle_coverage,
};
use foley_engine::shading::textured::{
    DETAIL_ATTRIBUTES, object_frames, rasterize_phong_textured_list_priority,
};
use foley_engine::shadow::ShadowMethod;
use foley_engine::stage::StageSystems::*;
use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::BspTree;
use super::build::build_tree;
use super::svbsp::build_svbsp;
use super::traverse::order_polygons;

/// Schedule label of `bsp-phong`.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct BspPhong;

/// First pass: (re)builds the [`BspTree`] when the world batch changed since this system last
/// ran (bevy's change detection: `transform_to_world` marks it changed only when it rebuilt it;
/// on a schedule's first run everything counts as changed), and reports `bsp_rebuilt` (0 or 1)
/// and the tree's size, depth, splits and build time. It runs every frame (no run condition) so
/// the counts describe this run.
pub fn build_bsp_tree(
    world: Res<WorldBatch>,
    mut tree: ResMut<BspTree>,
    mut counts: ResMut<RenderCounts>,
) {
    let stale = world.is_changed();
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
pub fn order_back_to_front<const N: usize>(
    view: Res<View>,
    settings: Res<RenderSettings>,
    world: Res<WorldBatch>,
    tree: Res<BspTree>,
    mut batch: ResMut<ViewBatch<N>>,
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

/// Viewing transform (textured Phong over the tree): position, normal, the uvs (the tree keeps
/// set 0, which stands for set 1 too), the vertex colour and the object-space point of every
/// tree vertex.
pub fn attach_tree_detail(
    tree: Res<BspTree>,
    world: Res<WorldBatch>,
    origin: Res<WorldOrigin>,
    globals: Query<&GlobalTransform>,
    mut batch: ResMut<ViewBatch<DETAIL_ATTRIBUTES>>,
) {
    let frames = object_frames(&world, &origin, |e| globals.get(e).ok().map(|g| g.0));
    let mut object = vec![0u32; tree.positions.len()];
    // COLOR_0 at each tree vertex from its polygon's source triangle (split vertices lie on
    // it; a shared vertex gets the same colour from every triangle holding it).
    let mut colour = vec![Vec3::ONE; tree.positions.len()];
    for p in &tree.polygons {
        let o = world.triangle_object[p.source as usize];
        for &c in &tree.corners[p.corners.start as usize..p.corners.end as usize] {
            object[c as usize] = o;
            colour[c as usize] = world.color_at(p.source, tree.positions[c as usize]);
        }
    }
    let b = &mut *batch;
    b.clip.attrs.clear();
    b.clip
        .attrs
        .par_extend((0..tree.positions.len()).into_par_iter().map(|i| {
            let (p, n, t, c) = (tree.positions[i], tree.normals[i], tree.uvs[i], colour[i]);
            let q = frames[object[i] as usize].transform_point3(p);
            [
                p.x, p.y, p.z, n.x, n.y, n.z, t.x, t.y, t.x, t.y, c.x, c.y, c.z, q.x, q.y, q.z,
            ]
        }));
}

/// Viewing transform: every tree vertex to clip space.
pub fn transform_tree_to_clip<const N: usize>(
    view: Res<View>,
    tree: Res<BspTree>,
    mut batch: ResMut<ViewBatch<N>>,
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

/// The recipe of `bsp-phong` for a scene with `features`. An opaque textured scene carries the
/// uvs in the payload and filters the maps per pixel (a transparent textured scene keeps the
/// untextured compositing path).
#[must_use]
pub fn recipe(features: &SceneFeatures) -> Recipe {
    // Chin and Feiner's shadow trees unless `--set shadows=` says otherwise.
    let features = &features.with_default_shadows(ShadowMethod::Svbsp);
    const N: usize = PHONG_ATTRIBUTES;
    const D: usize = DETAIL_ATTRIBUTES;
    let textured = features.textured && !features.transparent;
    let mut r = Recipe::new(BspPhong);
    // 1. Traverse database, as in the z-buffer pipelines.
    crate::zbuffer::add_traverse_database(&mut r, features);
    crate::zbuffer::add_tessellation(&mut r, features, false);
    // 2. Modeling transform, then the first pass: the tree over the world-space polygons.
    r.add(ModelingTransform, transform_to_world);
    // Textured opaque scenes only: the compositing path has no surface detail.
    crate::zbuffer::add_tangent_frames(
        &mut r,
        textured && features.bump_mapped,
        "no bump-mapped opaque material",
    );
    r.add(ModelingTransform, build_bsp_tree);
    // 3. Trivial accept/reject: back-to-front traversal from the eye.
    if textured {
        r.add(TrivialAcceptReject, order_back_to_front::<D>);
    } else {
        r.add(TrivialAcceptReject, order_back_to_front::<N>);
    }
    r.leave_out(
        reject_outside_view_volume::<N>,
        "the BSP traversal rejects subtrees outside the view volume",
    );
    r.leave_out(
        light_vertices,
        "Phong shading lights per pixel in rasterize",
    );
    // The shadow volumes (opaque, textured or not: the tile pass counts them) and maps, read
    // per pixel when the painter shades.
    let volumes = if features.transparent {
        Err("transparent: rasterize_phong_composited paints without the tile pass's counters")
    } else {
        Ok(())
    };
    // Chin and Feiner's shadow trees first: the maps then draw only the lights they do not take.
    let no_svbsp = match features.shadow_method() {
        _ if !features.shadows => "no light asks for shadows",
        ShadowMethod::Off => "--set shadows=off: every S_i is 1",
        ShadowMethod::Map => "--set shadows=map",
        ShadowMethod::Volume => "--set shadows=volume",
        ShadowMethod::Svbsp => "",
    };
    r.add_if(features.svbsp(), Lighting, build_svbsp, no_svbsp);
    crate::zbuffer::add_shadows(&mut r, features, volumes);
    // 5. Viewing transform over the tree's vertices (split vertices included).
    if textured {
        r.add(ViewingTransform, attach_tree_detail);
        r.leave_out(
            attach_tree_normals,
            "textured: attach_tree_detail attaches normals with the texture coordinates",
        );
        r.add(ViewingTransform, transform_tree_to_clip::<D>);
    } else {
        r.add(ViewingTransform, attach_tree_normals);
        r.leave_out(attach_tree_detail, "no textured opaque scene");
        r.add(ViewingTransform, transform_tree_to_clip::<N>);
    }
    let why = "the tree's vertices, not the world batch's, are drawn";
    r.leave_out(attach_normals, why);
    r.leave_out(transform_to_clip::<N>, why);
    // 6-7. Clip in painting order, divide by w.
    if textured {
        r.add(Clip, clip_triangles_in_painter_order::<D>);
    } else {
        r.add(Clip, clip_triangles_in_painter_order::<N>);
    }
    r.leave_out(
        clip_triangles::<N>,
        "it reorders triangles; list priority paints in submission order",
    );
    if textured {
        r.add(DivideAndViewport, divide_and_map_to_viewport::<D>);
    } else {
        r.add(DivideAndViewport, divide_and_map_to_viewport::<N>);
    }
    // 8. Rasterize in list priority, no z-buffer: plain, textured, or compositing transparent
    //    surfaces over what was painted behind them.
    let opaque = "no transparent material (k_t > 0): the last surface painted is the visible one";
    let composited = "a transparent material: samples are composited in painter order";
    let plain = "textured: rasterize_phong_textured_list_priority samples the maps per pixel";
    let untextured = "no textured opaque scene";
    if features.transparent {
        r.add_depth_cued(
            features.depth_cue,
            Rasterize,
            rasterize_phong_composited::<false>,
            rasterize_phong_composited::<true>,
        );
        r.leave_out(rasterize_phong_list_priority::<false>, composited);
        r.leave_out_variant(rasterize_phong_list_priority::<true>, DepthCued, composited);
    } else if textured {
        r.add_depth_cued(
            features.depth_cue,
            Rasterize,
            rasterize_phong_textured_list_priority::<false>,
            rasterize_phong_textured_list_priority::<true>,
        );
        r.leave_out(rasterize_phong_list_priority::<false>, plain);
        r.leave_out_variant(rasterize_phong_list_priority::<true>, DepthCued, plain);
    } else {
        r.add_depth_cued(
            features.depth_cue,
            Rasterize,
            rasterize_phong_list_priority::<false>,
            rasterize_phong_list_priority::<true>,
        );
    }
    if !features.transparent {
        r.leave_out(rasterize_phong_composited::<false>, opaque);
        r.leave_out_variant(rasterize_phong_composited::<true>, DepthCued, opaque);
    }
    if !textured {
        let why = if features.transparent {
            composited
        } else {
            untextured
        };
        r.leave_out(rasterize_phong_textured_list_priority::<false>, why);
        r.leave_out_variant(
            rasterize_phong_textured_list_priority::<true>,
            DepthCued,
            why,
        );
    }
    let why = "list priority: painted back to front, no z-buffer";
    r.leave_out(rasterize_phong::<false>, why);
    r.leave_out_variant(rasterize_phong::<true>, DepthCued, why);
    // 9. Display: overflow control.
    r.add(Display, apply_overflow_control);
    r
}
