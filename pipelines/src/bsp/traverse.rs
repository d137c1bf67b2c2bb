//! Second pass of the list-priority pipeline (FvDFH 15.5.2): the tree traversed from the eye.
//! At each node the half-space of the eye is nearer than the node's own polygons, which are
//! nearer than the half-space away from it; with the eye in the plane either order is right.
//! The traversal runs front to back, so that a [`CoverageMask`] of the opaque polygons met so
//! far finds the polygons and subtrees wholly hidden behind them (Gordon and Chen 1991); the
//! polygons left are then listed back to front, the painter's order. Subtrees whose bounds are
//! outside the view volume are skipped.

use foley_engine::raster::ViewTriangle;
use foley_engine::scene::View;
use glam::{Vec2, Vec3, Vec4};
use rayon::prelude::*;

use super::coverage::{CoverageMask, to_screen};
use super::{BspTree, NO_NODE, Plane};

/// Signed distance of the eye from `plane`; for an orthographic view, whose eye is at infinity
/// against the view direction, its sign only.
#[must_use]
#[inline]
pub fn eye_side(view: &View, plane: &Plane) -> f32 {
    if view.orthographic {
        -plane.normal.dot(view.forward)
    } else {
        plane.distance(view.eye)
    }
}

/// Where an axis-aligned box is against the view volume.
#[derive(Clone, Copy, Debug, PartialEq)]
enum BoxClass {
    Outside,
    /// Inside or straddling (whether wholly inside), with its screen rectangle when every
    /// corner is in front of the eye.
    Visible(bool, Option<(Vec2, Vec2)>),
}

fn classify_box(view: &View, (lo, hi): (Vec3, Vec3)) -> BoxClass {
    let (mut all, mut any) = (0xffu8, 0u8);
    let (mut s_lo, mut s_hi) = (Vec2::INFINITY, Vec2::NEG_INFINITY);
    let mut in_front = true;
    // The corners in clip space: one corner plus the edges' images (the map is linear).
    let m = view.clip_from_world;
    let origin = m * lo.extend(1.0);
    let d = hi - lo;
    let (ex, ey, ez) = (m.x_axis * d.x, m.y_axis * d.y, m.z_axis * d.z);
    for i in 0..8 {
        let mut c = origin;
        if i & 1 != 0 {
            c += ex;
        }
        if i & 2 != 0 {
            c += ey;
        }
        if i & 4 != 0 {
            c += ez;
        }
        let code = box_outcode(c);
        all &= code;
        any |= code;
        in_front &= c.w > 0.0;
        let s = to_screen(c, view.width, view.height);
        (s_lo, s_hi) = (s_lo.min(s), s_hi.max(s));
    }
    if all != 0 {
        BoxClass::Outside
    } else {
        let rect = (in_front && s_lo.is_finite() && s_hi.is_finite()).then_some((s_lo, s_hi));
        BoxClass::Visible(any == 0, rect)
    }
}

/// [`foley_engine::raster::outcode`] of a clip-space point by two vector compares (the six
/// planes' bits in another order: only "all" and "any" are read).
#[inline]
fn box_outcode(c: Vec4) -> u8 {
    let plus = Vec4::new(c.w + c.x, c.w + c.y, c.z, 1.0);
    let minus = Vec4::new(c.w - c.x, c.w - c.y, c.w - c.z, 1.0);
    (plus.cmplt(Vec4::ZERO).bitmask() | (minus.cmplt(Vec4::ZERO).bitmask() << 3)) as u8
}

/// A vertex on the screen, and where it is against the eye and the depth range.
#[derive(Clone, Copy, Debug)]
struct Projected {
    screen: Vec2,
    /// In front of the eye (w > 0): the screen position is meaningful.
    in_front: bool,
    /// Between the near and far planes: no clipping in depth moves the polygon's edges here.
    in_depth: bool,
}

impl Projected {
    #[inline]
    fn new(view: &View, p: Vec3) -> Self {
        let clip: Vec4 = view.clip_from_world * p.extend(1.0);
        let screen = to_screen(clip, view.width, view.height);
        Self {
            screen,
            in_front: clip.w > 0.0 && screen.is_finite(),
            in_depth: clip.z >= 0.0 && clip.z <= clip.w,
        }
    }
}

/// Polygons smaller than this on the screen are not marked in the coverage mask, pixels^2:
/// they cover a pixel or two, at the cost of a larger one.
pub const MIN_MARKED_AREA: f32 = 4.0;

/// Whether a convex screen polygon is large enough to mark ([`MIN_MARKED_AREA`]).
#[inline]
fn covers_pixels(screen: &[Vec2]) -> bool {
    let mut twice_area = 0.0;
    for k in 1..screen.len() - 1 {
        twice_area += (screen[k] - screen[0]).perp_dot(screen[k + 1] - screen[0]);
    }
    twice_area.abs() >= 2.0 * MIN_MARKED_AREA
}

/// What the traversal did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounts {
    /// Nodes visited.
    pub nodes_visited: u64,
    /// Subtrees skipped as outside the view volume.
    pub subtrees_rejected: u64,
    /// Subtrees skipped as hidden behind opaque polygons nearer the eye.
    pub subtrees_hidden: u64,
    /// Polygons of visited nodes left out as hidden.
    pub polygons_hidden: u64,
}

/// Appends the tree's polygons to `out` back to front from `view`'s eye, each fanned into
/// triangles over the tree's vertex indices, `source` the world-batch triangle, `back` the side
/// the eye sees of it. Polygons and subtrees hidden behind nearer polygons whose source
/// triangle `occludes` (is opaque where it covers) are left out; `spp` is the rasterizer's
/// samples per pixel (a pixel counts as covered only when all its samples are).
pub fn order_polygons(
    tree: &BspTree,
    view: &View,
    spp: u32,
    occludes: impl Fn(u32) -> bool,
    out: &mut Vec<ViewTriangle>,
) -> TraversalCounts {
    enum Step {
        /// A subtree, and whether an ancestor's bounds are already wholly inside the volume.
        Visit(u32, bool),
        List(u32),
    }
    let mut counts = TraversalCounts::default();
    if tree.nodes.is_empty() || view.width == 0 || view.height == 0 {
        return counts;
    }
    let mut mask = CoverageMask::new(view.width, view.height, spp);
    // Every vertex projected once (in parallel; a traversal visits most of them).
    let projected: Vec<Projected> = tree
        .positions
        .par_iter()
        .map(|p| Projected::new(view, *p))
        .collect();
    // The polygons kept, front to back.
    let mut kept: Vec<u32> = Vec::with_capacity(tree.polygons.len());
    let mut screen: Vec<Vec2> = Vec::new();
    let mut stack = vec![Step::Visit(0, false)];
    while let Some(step) = stack.pop() {
        match step {
            Step::Visit(i, inside) => {
                let node = &tree.nodes[i as usize];
                // Trivial reject, and trivial accept of everything below a box wholly inside.
                // A leaf's polygons are tested one by one anyway (and clipped): no box test.
                let leaf = node.front == NO_NODE && node.back == NO_NODE;
                let class = if leaf {
                    BoxClass::Visible(inside, None)
                } else {
                    classify_box(view, node.bounds)
                };
                let (inside, rect) = match class {
                    BoxClass::Outside => {
                        counts.subtrees_rejected += 1;
                        continue;
                    }
                    BoxClass::Visible(wholly, rect) => (inside || wholly, rect),
                };
                // Hidden: the subtree's screen rectangle is covered already.
                if let Some((lo, hi)) = rect
                    && mask.pixels_of(lo, hi).is_none_or(|r| mask.covers(r))
                {
                    counts.subtrees_hidden += 1;
                    continue;
                }
                counts.nodes_visited += 1;
                let (near, far) = if eye_side(view, &node.plane) >= 0.0 {
                    (node.front, node.back)
                } else {
                    (node.back, node.front)
                };
                // Near side first, then the node's polygons, then the far side (a stack: the
                // last pushed runs first).
                if far != NO_NODE {
                    stack.push(Step::Visit(far, inside));
                }
                stack.push(Step::List(i));
                if near != NO_NODE {
                    stack.push(Step::Visit(near, inside));
                }
            }
            Step::List(i) => {
                let node = &tree.nodes[i as usize];
                // Coplanar polygons paint in list order: front to back is its reverse.
                for pi in node.polygons.clone().rev() {
                    let p = &tree.polygons[pi as usize];
                    let corners = tree.polygon_corners(p);
                    // A polygon with a corner outside the near and far planes may be clipped,
                    // so it covers nothing for sure.
                    screen.clear();
                    let (mut in_front, mut in_depth) = (true, true);
                    let (mut lo, mut hi) = (Vec2::INFINITY, Vec2::NEG_INFINITY);
                    for &c in corners {
                        let v = projected[c as usize];
                        in_front &= v.in_front;
                        in_depth &= v.in_depth;
                        (lo, hi) = (lo.min(v.screen), hi.max(v.screen));
                        screen.push(v.screen);
                    }
                    if in_front && mask.pixels_of(lo, hi).is_none_or(|r| mask.covers(r)) {
                        counts.polygons_hidden += 1;
                        continue;
                    }
                    if in_front && in_depth && occludes(p.source) && covers_pixels(&screen) {
                        mask.mark(&screen);
                    }
                    kept.push(pi);
                }
            }
        }
    }
    // The painter's order: back to front.
    for &pi in kept.iter().rev() {
        let p = &tree.polygons[pi as usize];
        let corners = tree.polygon_corners(p);
        let back = !view.sees_front(tree.positions[corners[0] as usize], p.normal);
        for k in 1..corners.len() - 1 {
            let v = [corners[0], corners[k], corners[k + 1]];
            out.push(ViewTriangle {
                door: 0,
                detail: foley_engine::scene::DetailRank::NONE,
                v,
                a: v,
                source: p.source,
                back,
            });
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bsp::build::build_tree;
    use crate::bsp::scenes::soup;
    use foley_engine::batch::WorldBatch;
    use foley_engine::raster::clip::clip_triangles_in_order;
    use foley_engine::raster::{
        ClipBatch, DepthFromClip, RasterParams, Visibility, map_to_viewport, rasterize,
    };

    /// The source triangle seen at every sample, painted in `triangles`' order.
    fn ids(tree: &BspTree, view: &View, spp: u32, triangles: Vec<ViewTriangle>) -> Vec<Vec3> {
        let mut batch = ClipBatch::<0> {
            clip: tree
                .positions
                .iter()
                .map(|p| view.clip_from_world * p.extend(1.0))
                .collect(),
            attrs: vec![[]; tree.positions.len()],
            triangles,
        };
        clip_triangles_in_order(&mut batch, &mut Vec::new());
        let mut screen = Vec::new();
        let (w, h) = (view.width, view.height);
        map_to_viewport(&batch.clip, w, h, DepthFromClip::Perspective, &mut screen);
        let params = RasterParams {
            width: w,
            height: h,
            spp,
            seed: 5,
            affine: false,
            depth_cue: None,
            derivatives: foley_engine::raster::Derivatives::NONE,
            interpolated: foley_engine::raster::Interpolated::ALL,
            visibility: Visibility::ListPriority,
        };
        let mut color = vec![Vec3::ZERO; (w * h) as usize];
        let shade = |f: &foley_engine::raster::Fragment<0>| {
            Vec3::new(f.source as f32, f32::from(u8::from(f.back)), 1.0)
        };
        rasterize(
            &screen,
            &batch.attrs,
            &batch.triangles,
            &params,
            shade,
            &mut color,
        );
        color
    }

    #[test]
    fn leaving_out_hidden_polygons_changes_no_sample() {
        let mesh = soup(1500, 3);
        let world = WorldBatch {
            triangles: mesh
                .indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect(),
            triangle_object: vec![0; mesh.indices.len() / 3],
            positions: mesh.positions,
            normals: mesh.normals,
            uvs: mesh.uvs,
            ..WorldBatch::default()
        };
        let tree = build_tree(&world);
        for (eye, spp) in [
            (Vec3::new(0.3, 0.4, 3.5), 1),
            (Vec3::new(-2.5, 1.0, 1.5), 4),
        ] {
            let (w, h) = (120, 100);
            let view_from_world = glam::camera::rh::view::look_at_mat4(eye, Vec3::ZERO, Vec3::Y);
            let view = View {
                width: w,
                height: h,
                clip_from_world: glam::camera::rh::proj::directx::perspective_infinite_reverse(
                    0.8, 1.2, 0.05,
                ) * view_from_world,
                eye,
                forward: -eye.normalize(),
                ..View::default()
            };
            let (mut culled, mut all) = (Vec::new(), Vec::new());
            let c = order_polygons(&tree, &view, spp, |_| true, &mut culled);
            order_polygons(&tree, &view, spp, |_| false, &mut all);
            assert!(
                c.polygons_hidden > 0 && c.subtrees_hidden > 0 && culled.len() < all.len(),
                "{c:?}: {} of {} triangles kept",
                culled.len(),
                all.len()
            );
            assert!(ids(&tree, &view, spp, culled) == ids(&tree, &view, spp, all));
        }
    }
}
