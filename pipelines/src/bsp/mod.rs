//! The BSP tree of the list-priority pipeline (Fuchs, Kedem and Naylor 1980; FvDFH 15.5.2):
//! built once from the world batch, view independent, and traversed back to front per view.
//!
//! The tree owns the "new database" the second pass reads: every polygon after the splits, as
//! convex polygons over its own vertex arrays (positions relative to the world origin, unit
//! normals, texture coordinates), each remembering the world-batch triangle it came from, so
//! shading reads that triangle's material and side.

pub mod build;
pub mod coverage;
pub mod recipe;
pub mod scenes;
pub mod svbsp;
pub mod traverse;

use std::ops::Range;

use bevy_ecs::prelude::*;
use foley_engine::batch::WorldBatch;
use glam::{DVec3, Vec2, Vec3};

/// "No child": the link of an empty half-space.
pub const NO_NODE: u32 = u32::MAX;

/// A plane `normal . p + offset = 0`, `normal` unit; the signed distance is positive in front.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal, pointing to the front half-space.
    pub normal: Vec3,
    /// Offset, metres.
    pub offset: f32,
}

impl Plane {
    /// Signed distance of `p` from the plane, metres (positive in front).
    #[must_use]
    #[inline]
    pub fn distance(&self, p: Vec3) -> f32 {
        self.normal.dot(p) + self.offset
    }
}

/// One node: its splitting plane, the polygons lying in it, and the two half-spaces.
#[derive(Clone, Debug, PartialEq)]
pub struct BspNode {
    /// The splitting plane.
    pub plane: Plane,
    /// The polygons coplanar with the plane (indices into [`BspTree::polygons`]).
    pub polygons: Range<u32>,
    /// The subtree in front of the plane, or [`NO_NODE`].
    pub front: u32,
    /// The subtree behind the plane, or [`NO_NODE`].
    pub back: u32,
    /// Bounds (min, max) of every polygon of the subtree.
    pub bounds: (Vec3, Vec3),
}

/// A convex polygon of the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct BspPolygon {
    /// Its corners, counter-clockwise from the front of the source triangle (indices into
    /// [`BspTree::corners`]).
    pub corners: Range<u32>,
    /// The world-batch triangle it is (a fragment of).
    pub source: u32,
    /// The source triangle's unit face normal (its front side).
    pub normal: Vec3,
}

/// What the last build did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BspStats {
    /// Nodes.
    pub nodes: u64,
    /// Longest root-to-node path, in nodes.
    pub depth: u64,
    /// Polygons split in two.
    pub splits: u64,
    /// Polygons in the tree (fragments included).
    pub polygons: u64,
    /// Input triangles of zero area, left out.
    pub degenerate: u64,
    /// Build time, microseconds.
    pub build_microseconds: u64,
}

/// The tree (a resource rebuilt when the [`WorldBatch`] changed).
#[derive(Resource, Clone, Debug, Default)]
pub struct BspTree {
    /// Nodes; the root is node 0 (the tree is empty when there are none). Children come after
    /// their parent.
    pub nodes: Vec<BspNode>,
    /// Polygons, grouped by node.
    pub polygons: Vec<BspPolygon>,
    /// Corner lists of the polygons (indices into the vertex arrays).
    pub corners: Vec<u32>,
    /// Vertex positions, world space relative to the world origin.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals (renormalised where a split made the vertex).
    pub normals: Vec<Vec3>,
    /// Vertex texture coordinates.
    pub uvs: Vec<Vec2>,
    /// Classification tolerance, metres (scaled to the scene's extent).
    pub tolerance: f32,
    /// What the build did.
    pub stats: BspStats,
}

/// A broken invariant of a [`BspTree`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BspError {
    /// A polygon is not in its node's plane.
    #[error(
        "node {node}: polygon {polygon} is {distance} m off the node's plane (tolerance {tolerance})"
    )]
    NotCoplanar {
        /// Node.
        node: u32,
        /// Polygon.
        polygon: u32,
        /// Worst distance, metres.
        distance: f32,
        /// Tolerance, metres.
        tolerance: f32,
    },
    /// A polygon is on the wrong side of an ancestor's plane.
    #[error(
        "polygon {polygon} of node {node} is {distance} m on the wrong side of node {ancestor}'s plane (tolerance {tolerance})"
    )]
    WrongSide {
        /// Node holding the polygon.
        node: u32,
        /// Polygon.
        polygon: u32,
        /// Ancestor whose plane is violated.
        ancestor: u32,
        /// Distance on the wrong side, metres.
        distance: f32,
        /// Tolerance, metres.
        tolerance: f32,
    },
    /// A polygon has fewer than 3 corners, a bad index or a non-finite or non-unit attribute.
    #[error("polygon {polygon}: {what}")]
    Malformed {
        /// Polygon.
        polygon: u32,
        /// What is wrong.
        what: String,
    },
    /// The fragments of a source triangle do not add up to its area.
    #[error("triangle {triangle}: fragments cover {fragments} m^2 of its {input} m^2")]
    AreaMismatch {
        /// Source triangle (or `u32::MAX` for the whole scene).
        triangle: u32,
        /// Area of the input, m^2.
        input: f64,
        /// Area of the fragments, m^2.
        fragments: f64,
    },
}

/// The half-spaces of a path from the root: (ancestor node, its plane, +1 front / -1 back).
type HalfSpaces = Vec<(u32, Plane, f32)>;

/// Area of the convex polygon `corners` over `positions`, m^2 (f64: sums of many slivers).
#[must_use]
pub fn polygon_area(positions: &[Vec3], corners: &[u32]) -> f64 {
    let p = |i: usize| positions[corners[i] as usize].as_dvec3();
    let mut sum = DVec3::ZERO;
    for k in 1..corners.len().saturating_sub(1) {
        sum += (p(k) - p(0)).cross(p(k + 1) - p(0));
    }
    0.5 * sum.length()
}

impl BspTree {
    /// The corners of polygon `p`.
    #[must_use]
    #[inline]
    pub fn polygon_corners(&self, p: &BspPolygon) -> &[u32] {
        &self.corners[p.corners.start as usize..p.corners.end as usize]
    }

    /// Checks the tree against the batch it was built from: every polygon lies in its node's
    /// plane and on the correct side of every ancestor's plane (within twice the tolerance),
    /// attributes are finite with unit normals, and the fragments of every source triangle add
    /// up to its area (relative 1e-4 plus a few f32 ulps of the scene's extent along each
    /// fragment's edges, and relative 1e-5 over the scene).
    pub fn validate(&self, world: &WorldBatch) -> Result<(), BspError> {
        let tol = 2.0 * self.tolerance;
        let n_vertices = self.positions.len();
        for (i, p) in self.polygons.iter().enumerate() {
            let bad = |what: String| BspError::Malformed {
                polygon: i as u32,
                what,
            };
            let corners = self.polygon_corners(p);
            if corners.len() < 3 {
                return Err(bad(format!("{} corners", corners.len())));
            }
            if p.source as usize >= world.triangles.len() {
                return Err(bad(format!("source {} out of range", p.source)));
            }
            for &c in corners {
                let c = c as usize;
                if c >= n_vertices {
                    return Err(bad(format!("corner {c} out of range")));
                }
                let (pos, n) = (self.positions[c], self.normals[c]);
                if !pos.is_finite() || !self.uvs[c].is_finite() {
                    return Err(bad(format!("vertex {c} not finite")));
                }
                if n != Vec3::ZERO && (n.length() - 1.0).abs() > 1e-4 {
                    return Err(bad(format!(
                        "normal of vertex {c} has length {}",
                        n.length()
                    )));
                }
            }
        }
        // Walk the tree with the half-spaces of the path: (ancestor, plane, side +1 / -1).
        let mut stack: Vec<(u32, HalfSpaces)> = Vec::new();
        if !self.nodes.is_empty() {
            stack.push((0, Vec::new()));
        }
        while let Some((node, path)) = stack.pop() {
            let n = &self.nodes[node as usize];
            for pi in n.polygons.clone() {
                let corners = self.polygon_corners(&self.polygons[pi as usize]);
                let worst = corners
                    .iter()
                    .map(|&c| n.plane.distance(self.positions[c as usize]).abs())
                    .fold(0.0f32, f32::max);
                if worst > tol {
                    return Err(BspError::NotCoplanar {
                        node,
                        polygon: pi,
                        distance: worst,
                        tolerance: tol,
                    });
                }
                for &(ancestor, plane, side) in &path {
                    let wrong = corners
                        .iter()
                        .map(|&c| -side * plane.distance(self.positions[c as usize]))
                        .fold(f32::NEG_INFINITY, f32::max);
                    if wrong > tol {
                        return Err(BspError::WrongSide {
                            node,
                            polygon: pi,
                            ancestor,
                            distance: wrong,
                            tolerance: tol,
                        });
                    }
                }
            }
            for (child, side) in [(n.front, 1.0), (n.back, -1.0)] {
                if child != NO_NODE {
                    let mut p = path.clone();
                    p.push((node, n.plane, side));
                    stack.push((child, p));
                }
            }
        }
        // Area: per source triangle and over the scene. Each fragment's edges may sit a few
        // f32 ulps of the scene's extent off the exact cut: that much area per unit of
        // perimeter, per fragment, on top of the relative slack.
        let mut fragments = vec![(0.0f64, 0u32); world.triangles.len()];
        for p in &self.polygons {
            let f = &mut fragments[p.source as usize];
            f.0 += polygon_area(&self.positions, self.polygon_corners(p));
            f.1 += 1;
        }
        let extent = f64::from(self.tolerance) / f64::from(build::RELATIVE_TOLERANCE);
        let ulps = 4.0 * f64::from(f32::EPSILON) * extent;
        let (mut total_in, mut total_out) = (0.0f64, 0.0f64);
        for (t, tri) in world.triangles.iter().enumerate() {
            let input = polygon_area(&world.positions, tri);
            let (area, count) = fragments[t];
            total_in += input;
            total_out += area;
            let p = |i: usize| world.positions[tri[i] as usize].as_dvec3();
            let perimeter =
                (p(1) - p(0)).length() + (p(2) - p(1)).length() + (p(0) - p(2)).length();
            // Zero-area triangles are left out of the tree: they may have no fragments.
            let slack = 1e-4 * input
                + f64::from(count) * perimeter * ulps
                + 1e-12 * f64::from(self.tolerance / 1e-5).powi(2);
            if (area - input).abs() > slack {
                return Err(BspError::AreaMismatch {
                    triangle: t as u32,
                    input,
                    fragments: area,
                });
            }
        }
        if (total_out - total_in).abs() > 1e-5 * total_in {
            return Err(BspError::AreaMismatch {
                triangle: u32::MAX,
                input: total_in,
                fragments: total_out,
            });
        }
        Ok(())
    }
}
