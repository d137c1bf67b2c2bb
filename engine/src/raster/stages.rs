//! The per-view stages every z-buffer-style pipeline shares, as systems generic over the
//! interpolated payload `[f32; N]`: trivial accept/reject, viewing transform, clip, divide by w.

use bevy_ecs::prelude::*;
use glam::{Vec3, Vec4};

use super::clip::{
    ClipBatch, ViewTriangle, clip_triangles_in_batch, clip_triangles_in_order, outcode,
};
use super::viewport::{ScreenVertex, map_to_viewport};
use crate::batch::WorldBatch;
use crate::par;
use crate::report::RenderCounts;
use crate::scene::View;

/// Per-view working set of a pipeline with payload `[f32; N]`; allocations are reused.
#[derive(Resource, Debug)]
pub struct ViewBatch<const N: usize> {
    /// Clip-space vertices (the batch's, then those clipping made), attributes and triangles.
    pub clip: ClipBatch<N>,
    /// Objects that survived trivial reject (indices into `WorldBatch::objects`).
    pub visible_objects: Vec<u32>,
    /// Vertices after the divide by w.
    pub screen: Vec<ScreenVertex>,
    scratch: Vec<ViewTriangle>,
}

impl<const N: usize> ViewBatch<N> {
    /// Starts a view's triangle list: empties it, counts the triangles in, and says whether
    /// there is a camera to draw for.
    pub fn begin_view(
        &mut self,
        view: &View,
        world: &WorldBatch,
        counts: &mut RenderCounts,
    ) -> bool {
        self.visible_objects.clear();
        self.clip.triangles.clear();
        counts.set("triangles_in", world.triangles.len() as u64);
        view.camera.is_some()
    }
}

impl<const N: usize> Default for ViewBatch<N> {
    fn default() -> Self {
        Self {
            clip: ClipBatch::default(),
            visible_objects: Vec::new(),
            screen: Vec::new(),
            scratch: Vec::new(),
        }
    }
}

/// Whether an axis-aligned box is wholly outside one plane of the view volume.
#[must_use]
pub fn box_outside_view_volume(view: &View, (lo, hi): (Vec3, Vec3)) -> bool {
    let mut all = 0xffu8;
    for i in 0..8 {
        let corner = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        all &= outcode(view.clip_from_world * corner.extend(1.0));
    }
    all != 0
}

/// Trivial accept/reject: objects whose bounds are wholly outside the view volume are dropped
/// before lighting; the triangles of the rest are listed with the side the eye sees.
pub fn reject_outside_view_volume<const N: usize>(
    view: Res<View>,
    world: Res<WorldBatch>,
    mut batch: ResMut<ViewBatch<N>>,
    mut counts: ResMut<RenderCounts>,
) {
    let b = &mut *batch;
    if !b.begin_view(&view, &world, &mut counts) {
        return;
    }
    for (i, object) in world.objects.iter().enumerate() {
        if !box_outside_view_volume(&view, object.bounds) {
            b.visible_objects.push(i as u32);
        }
    }
    counts.set(
        "objects_rejected",
        (world.objects.len() - b.visible_objects.len()) as u64,
    );
    let stage = visible_len(&b.visible_objects, &world, |o| o.triangles.len());
    for &o in &b.visible_objects {
        let range = world.objects[o as usize].triangles.clone();
        let door = world.object_door(o);
        let detail = world.objects[o as usize].detail;
        let (view, world) = (&*view, &*world);
        par::extend_range(stage, &mut b.clip.triangles, range, |t| {
            let v = world.triangles[t as usize];
            let back = !view.sees_front(world.positions[v[0] as usize], world.face_normal(t));
            ViewTriangle {
                door,
                detail,
                v,
                a: v,
                source: t,
                back,
            }
        });
    }
    counts.set("triangles_accepted", b.clip.triangles.len() as u64);
}

/// The elements (`len` of each) of the visible objects together: one stage's size, so it is
/// parallel or serial as a whole ([`par`]).
pub fn visible_len(
    visible: &[u32],
    world: &WorldBatch,
    len: impl Fn(&crate::batch::BatchObject) -> usize,
) -> usize {
    visible
        .iter()
        .map(|&o| len(&world.objects[o as usize]))
        .sum()
}

/// Viewing transform: the accepted objects' vertices to clip space.
pub fn transform_to_clip<const N: usize>(
    view: Res<View>,
    world: Res<WorldBatch>,
    mut batch: ResMut<ViewBatch<N>>,
) {
    let b = &mut *batch;
    b.clip.clip.clear();
    b.clip.clip.resize(world.positions.len(), Vec4::ZERO);
    let clip_from_world = view.clip_from_world;
    let stage = visible_len(&b.visible_objects, &world, |o| o.vertices.len());
    for &o in &b.visible_objects {
        let r = world.objects[o as usize].vertices.clone();
        let r = r.start as usize..r.end as usize;
        par::zip_for_each(
            stage,
            &mut b.clip.clip[r.clone()],
            &world.positions[r],
            |c, p| {
                *c = clip_from_world * p.extend(1.0);
            },
        );
    }
}

/// Clip: every triangle against the six planes of the view volume.
pub fn clip_triangles<const N: usize>(
    mut batch: ResMut<ViewBatch<N>>,
    mut counts: ResMut<RenderCounts>,
) {
    let b = &mut *batch;
    let c = clip_triangles_in_batch(&mut b.clip, &mut b.scratch);
    counts.set("triangles_inside", c.inside);
    counts.set("triangles_clipped", c.clipped);
    counts.set("triangles_clip_rejected", c.rejected);
    counts.set("triangles_drawn", c.emitted);
}

/// Clip (list priority): like [`clip_triangles`], keeping the submission order, which is the
/// painting order of a list-priority pipeline.
pub fn clip_triangles_in_painter_order<const N: usize>(
    mut batch: ResMut<ViewBatch<N>>,
    mut counts: ResMut<RenderCounts>,
) {
    let b = &mut *batch;
    let c = clip_triangles_in_order(&mut b.clip, &mut b.scratch);
    counts.set("triangles_inside", c.inside);
    counts.set("triangles_clipped", c.clipped);
    counts.set("triangles_clip_rejected", c.rejected);
    counts.set("triangles_drawn", c.emitted);
}

/// Divide by w and map to the viewport.
pub fn divide_and_map_to_viewport<const N: usize>(
    view: Res<View>,
    mut batch: ResMut<ViewBatch<N>>,
) {
    let b = &mut *batch;
    map_to_viewport(
        &b.clip.clip,
        view.width,
        view.height,
        view.depth_from_clip,
        &mut b.screen,
    );
}
