//! Second pass of the list-priority pipeline (FvDFH 15.5.2): the tree traversed back to front
//! from the eye. At each node the half-space away from the eye is painted first, then the
//! node's own polygons, then the half-space of the eye; with the eye in the plane either
//! order is right. Subtrees whose bounds are outside the view volume are skipped.

use foley_engine::raster::{ViewTriangle, outcode};
use foley_engine::scene::View;
use glam::Vec3;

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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BoxClass {
    Outside,
    Inside,
    Straddling,
}

fn classify_box(view: &View, (lo, hi): (Vec3, Vec3)) -> BoxClass {
    let (mut all, mut any) = (0xffu8, 0u8);
    for i in 0..8 {
        let corner = Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let code = outcode(view.clip_from_world * corner.extend(1.0));
        all &= code;
        any |= code;
    }
    if all != 0 {
        BoxClass::Outside
    } else if any == 0 {
        BoxClass::Inside
    } else {
        BoxClass::Straddling
    }
}

/// What the traversal did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TraversalCounts {
    /// Nodes visited.
    pub nodes_visited: u64,
    /// Subtrees skipped as outside the view volume.
    pub subtrees_rejected: u64,
}

/// Appends the tree's polygons to `out` back to front from `view`'s eye, each fanned into
/// triangles over the tree's vertex indices, `source` the world-batch triangle, `back` the side
/// the eye sees of it.
pub fn order_polygons(tree: &BspTree, view: &View, out: &mut Vec<ViewTriangle>) -> TraversalCounts {
    enum Step {
        /// A subtree, and whether an ancestor's bounds are already wholly inside the volume.
        Visit(u32, bool),
        Paint(u32),
    }
    let mut counts = TraversalCounts::default();
    if tree.nodes.is_empty() {
        return counts;
    }
    let mut stack = vec![Step::Visit(0, false)];
    while let Some(step) = stack.pop() {
        match step {
            Step::Visit(i, inside) => {
                let node = &tree.nodes[i as usize];
                // Trivial reject, and trivial accept of everything below a box wholly inside.
                let inside = inside || {
                    match classify_box(view, node.bounds) {
                        BoxClass::Outside => {
                            counts.subtrees_rejected += 1;
                            continue;
                        }
                        BoxClass::Inside => true,
                        BoxClass::Straddling => false,
                    }
                };
                counts.nodes_visited += 1;
                let (near, far) = if eye_side(view, &node.plane) >= 0.0 {
                    (node.front, node.back)
                } else {
                    (node.back, node.front)
                };
                // Far side first, then the node's polygons, then the near side (a stack: the
                // last pushed runs first).
                if near != NO_NODE {
                    stack.push(Step::Visit(near, inside));
                }
                stack.push(Step::Paint(i));
                if far != NO_NODE {
                    stack.push(Step::Visit(far, inside));
                }
            }
            Step::Paint(i) => {
                let node = &tree.nodes[i as usize];
                for p in &tree.polygons[node.polygons.start as usize..node.polygons.end as usize] {
                    let corners = tree.polygon_corners(p);
                    let back = !view.sees_front(tree.positions[corners[0] as usize], p.normal);
                    for k in 1..corners.len() - 1 {
                        let v = [corners[0], corners[k], corners[k + 1]];
                        out.push(ViewTriangle {
                            door: 0,
                            v,
                            a: v,
                            source: p.source,
                            back,
                        });
                    }
                }
            }
        }
    }
    counts
}
