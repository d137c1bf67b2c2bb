//! The shadow-volume BSP tree of Chin and Feiner (1989; FvDFH 16.4.3): per light, the
//! polygons are inserted front to back as the light sees them (a scene BSP tree gives that
//! order for any light), each one filtered down a BSP tree of planes through the light. A piece
//! that reaches an "out" (lit) cell is lit, and the cell is then split by the planes through
//! the light and the piece's edges, its inside becoming the piece's shadow; a piece that reaches
//! an "in" cell is shadowed. Cells carry a transmittance (per channel) instead of in/out, so
//! a transparent occluder's shadow lets `k_t O_t` of the light through, as the ray tracer's
//! shadow rays do.
//!
//! The result is view independent: per light, the shadowed fragments of every polygon, kept
//! while neither that light nor the geometry changes. Shading finds, at each sample, the
//! fragment of its source triangle that holds it (S_i its transmittance, 1 where none does).
//! The arithmetic is f64 with a tolerance relative to the scene's size; the planes through an
//! edge are computed from its endpoints in one canonical order, so the two polygons sharing
//! an edge share the plane bit for bit and no sliver of light opens between their shadows.

use std::ops::Range;

use bevy_ecs::prelude::*;
use glam::{DVec3, Vec3, Vec4};

use crate::lighting::{LightKind, LightSource};

/// Scenes with more polygons than this (after the scene tree's splits) take shadow maps
/// instead, with a warning: the shadow tree grows with every lit fragment's edges.
pub const MAX_SVBSP_POLYGONS: usize = 1 << 17;

/// Classification tolerance as a fraction of the scene's extent (f32 vertices, the scene
/// tree's split points among them, sit within about 1e-7 of it off their exact places).
pub const RELATIVE_TOLERANCE: f64 = 1e-6;

/// A plane through the light: `normal . (x - anchor)`, negative inside a shadow.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plane {
    normal: DVec3,
    anchor: DVec3,
}

impl Plane {
    #[inline]
    fn distance(&self, x: DVec3) -> f64 {
        self.normal.dot(x - self.anchor)
    }
}

/// A node of the shadow tree.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Node {
    /// Split by a plane through the light: `outside` in front of it, `inside` behind.
    Split {
        plane: Plane,
        outside: u32,
        inside: u32,
    },
    /// A cell, with the transmittance of the light reaching it (1: lit, 0: in shadow).
    Cell(DVec3),
}

/// One shadowed (or dimmed) fragment of a polygon, as shading tests it.
#[derive(Clone, Debug, PartialEq)]
pub struct Fragment {
    /// The world-batch triangle it is part of.
    pub source: u32,
    /// Light let through to it, per channel (0 behind an opaque occluder).
    pub transmittance: Vec3,
    /// Bounds of its corners.
    pub bounds: (Vec3, Vec3),
    /// Its edges as inward planes `m . p + w >= 0` in its own plane (indices into
    /// [`LightFragments::edges`]).
    pub edges: Range<u32>,
}

/// What one light's shadow tree made.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LightFragments {
    /// The light it was built for.
    pub light: Option<LightSource>,
    /// The fragments not fully lit, grouped by source triangle, darkest first within each.
    pub fragments: Vec<Fragment>,
    /// Per source triangle, where its fragments start in `fragments` (one more entry at the end).
    first: Vec<u32>,
    /// Edge planes of the fragments.
    edges: Vec<Vec4>,
    /// Lit fragments (not kept: a sample in no fragment is lit).
    pub lit: u64,
    /// Nodes of the shadow tree.
    pub nodes: u64,
    /// Inside tolerance of the edge tests, metres.
    pub tolerance: f32,
}

impl LightFragments {
    /// Light let through to point `p` of triangle `source` (1 where no fragment holds it). A
    /// point on an edge between two fragments takes the darker: no crack of light.
    #[must_use]
    #[inline]
    pub fn transmittance(&self, source: u32, p: Vec3) -> Vec3 {
        let s = source as usize;
        let (Some(&a), Some(&b)) = (self.first.get(s), self.first.get(s + 1)) else {
            return Vec3::ONE;
        };
        let eps = self.tolerance;
        for f in &self.fragments[a as usize..b as usize] {
            let (lo, hi) = f.bounds;
            if p.cmplt(lo - eps).any() || p.cmpgt(hi + eps).any() {
                continue;
            }
            let edges = &self.edges[f.edges.start as usize..f.edges.end as usize];
            if edges.iter().all(|e| e.truncate().dot(p) + e.w >= -eps) {
                return f.transmittance;
            }
        }
        Vec3::ONE
    }
}

/// Every light's fragments, by the light's index in [`crate::lighting::SceneLights::iter`]
/// (`None` for a light without shadows, or every light when the scene is over
/// [`MAX_SVBSP_POLYGONS`]: those take shadow maps).
#[derive(Resource, Clone, Debug, Default)]
pub struct SvbspShadows {
    /// Per light.
    pub lights: Vec<Option<LightFragments>>,
    /// The polygon count when it was over [`MAX_SVBSP_POLYGONS`].
    pub over_budget: Option<usize>,
}

impl SvbspShadows {
    /// Whether light `k` takes its S_i from here.
    #[must_use]
    #[inline]
    pub fn covers(&self, k: usize) -> bool {
        matches!(self.lights.get(k), Some(Some(_)))
    }

    /// Whether any light does.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.lights.iter().any(Option::is_some)
    }

    /// S_i of light `k` at point `p` of triangle `source`, per channel, if light `k` has a tree.
    #[must_use]
    #[inline]
    pub fn transmittance(&self, k: usize, source: u32, p: Vec3) -> Option<Vec3> {
        match self.lights.get(k) {
            Some(Some(f)) => Some(f.transmittance(source, p)),
            _ => None,
        }
    }
}

/// A polygon to insert: its corners, its source triangle, and what it lets through when it
/// occludes (`None`: it casts no shadow, as an area sample's own emitter).
pub struct Occluder<'a> {
    /// Corners, world space relative to the world origin.
    pub corners: &'a [Vec3],
    /// Source triangle.
    pub source: u32,
    /// `k_t O_t` (zero when opaque), or `None`.
    pub lets_through: Option<Vec3>,
}

/// Lexicographic order of two points, for computing a shared edge's plane one way only.
#[inline]
fn before(a: DVec3, b: DVec3) -> bool {
    (a.x, a.y, a.z) < (b.x, b.y, b.z)
}

/// The light's geometry: a point (point, Warn, area sample) or a direction of travel.
#[derive(Clone, Copy, Debug)]
enum Source {
    Point(DVec3),
    Direction(DVec3),
}

struct ShadowTree {
    nodes: Vec<Node>,
    source: Source,
    tolerance: f64,
}

impl ShadowTree {
    /// The plane through the light and edge (a, b), with `inner` behind it; `None` when the
    /// edge is too short or points at the light.
    fn edge_plane(&self, a: DVec3, b: DVec3, inner: DVec3) -> Option<Plane> {
        if (b - a).length() <= self.tolerance {
            return None;
        }
        let (p, q) = if before(a, b) { (a, b) } else { (b, a) };
        let n = match self.source {
            Source::Point(l) => {
                let (u, v) = (p - l, q - l);
                let n = u.cross(v);
                (n.length() > 1e-12 * u.length() * v.length()).then_some(n)?
            }
            Source::Direction(d) => {
                let n = (q - p).cross(d);
                (n.length() > 1e-12 * (q - p).length()).then_some(n)?
            }
        };
        let mut plane = Plane {
            normal: n.normalize(),
            anchor: p,
        };
        if plane.distance(inner) > 0.0 {
            plane.normal = -plane.normal;
        }
        Some(plane)
    }

    /// Whether the light sees `poly` edge on (it then hides nothing).
    fn edge_on(&self, poly: &[DVec3]) -> bool {
        let mut n = DVec3::ZERO;
        for k in 1..poly.len() - 1 {
            n += (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]);
        }
        let Some(n) = n.try_normalize() else {
            return true;
        };
        match self.source {
            Source::Point(l) => {
                let c = centroid(poly);
                n.dot(l - c).abs() <= self.tolerance.max(1e-9 * (l - c).length())
            }
            Source::Direction(d) => n.dot(d).abs() <= 1e-9,
        }
    }

    /// Replaces cell `node` (transmittance `t`) by the shadow of the lit piece `poly`: inside
    /// every plane through its edges, `t` times what the occluder `lets` through.
    fn grow(&mut self, node: u32, poly: &[DVec3], t: DVec3, lets: DVec3) {
        if self.edge_on(poly) {
            return;
        }
        let inner = centroid(poly);
        let planes: Vec<Plane> = (0..poly.len())
            .filter_map(|i| self.edge_plane(poly[i], poly[(i + 1) % poly.len()], inner))
            .collect();
        if planes.len() < 3 {
            return;
        }
        let mut at = node;
        for (k, plane) in planes.iter().enumerate() {
            let outside = self.nodes.len() as u32;
            self.nodes.push(Node::Cell(t));
            let inside = outside + 1;
            self.nodes
                .push(Node::Cell(if k + 1 == planes.len() { t * lets } else { t }));
            self.nodes[at as usize] = Node::Split {
                plane: *plane,
                outside,
                inside,
            };
            at = inside;
        }
    }
}

fn centroid(poly: &[DVec3]) -> DVec3 {
    poly.iter().sum::<DVec3>() / poly.len() as f64
}

/// `poly` split by `plane`: (the part outside, the part inside). Corners within `tol` of the
/// plane belong to both; a polygon wholly within `tol` of it goes inside (a sliver edge on to
/// the light is as dark as its neighbour). A crossing point is interpolated from the edge's
/// lexicographically first endpoint, so the two polygons sharing the edge get the same point.
fn split(poly: &[DVec3], plane: &Plane, tol: f64) -> (Option<Vec<DVec3>>, Option<Vec<DVec3>>) {
    let d: Vec<f64> = poly.iter().map(|p| plane.distance(*p)).collect();
    let side = |x: f64| {
        if x > tol {
            1
        } else if x < -tol {
            -1
        } else {
            0
        }
    };
    let s: Vec<i32> = d.iter().map(|x| side(*x)).collect();
    if s.iter().all(|&x| x >= 0) && s.iter().any(|&x| x > 0) {
        return (Some(poly.to_vec()), None);
    }
    if s.iter().all(|&x| x <= 0) {
        return (None, Some(poly.to_vec()));
    }
    let (mut out, mut inn) = (Vec::new(), Vec::new());
    let n = poly.len();
    for i in 0..n {
        let j = (i + 1) % n;
        if s[i] >= 0 {
            out.push(poly[i]);
        }
        if s[i] <= 0 {
            inn.push(poly[i]);
        }
        if s[i] * s[j] < 0 {
            let (a, b, da, db) = if before(poly[i], poly[j]) {
                (poly[i], poly[j], d[i], d[j])
            } else {
                (poly[j], poly[i], d[j], d[i])
            };
            let x = a + (b - a) * (da / (da - db));
            out.push(x);
            inn.push(x);
        }
    }
    (
        (out.len() >= 3).then_some(out),
        (inn.len() >= 3).then_some(inn),
    )
}

/// Builds `light`'s shadow tree over `polygons`, given front to back from the light, for a
/// scene of `triangles` source triangles and `extent` metres across.
#[must_use]
pub fn light_fragments<'a>(
    light: &LightSource,
    polygons: impl IntoIterator<Item = Occluder<'a>>,
    triangles: usize,
    extent: f64,
) -> LightFragments {
    let tolerance = (RELATIVE_TOLERANCE * extent).max(f64::from(f32::MIN_POSITIVE));
    let source = match light.kind {
        LightKind::Directional => Source::Direction(light.frame.z_axis.as_dvec3().normalize()),
        LightKind::Point | LightKind::Warn => Source::Point(light.position.as_dvec3()),
    };
    let mut tree = ShadowTree {
        nodes: vec![Node::Cell(DVec3::ONE)],
        source,
        tolerance,
    };
    // Shadowed pieces: (source, corners, transmittance).
    let mut dark: Vec<(u32, Vec<DVec3>, DVec3)> = Vec::new();
    let mut lit = 0u64;
    let mut stack: Vec<(u32, Vec<DVec3>)> = Vec::new();
    for polygon in polygons {
        stack.push((0, polygon.corners.iter().map(|c| c.as_dvec3()).collect()));
        while let Some((node, poly)) = stack.pop() {
            match tree.nodes[node as usize] {
                Node::Split {
                    plane,
                    outside,
                    inside,
                } => {
                    let (o, i) = split(&poly, &plane, tolerance);
                    if let Some(o) = o {
                        stack.push((outside, o));
                    }
                    if let Some(i) = i {
                        stack.push((inside, i));
                    }
                }
                Node::Cell(t) => {
                    if let Some(lets) = polygon.lets_through
                        && t.max_element() > 0.0
                    {
                        tree.grow(node, &poly, t, lets.as_dvec3());
                    }
                    if t == DVec3::ONE {
                        lit += 1;
                    } else {
                        dark.push((polygon.source, poly, t));
                    }
                }
            }
        }
    }
    // Grouped by source triangle, darkest first.
    dark.sort_by(|a, b| {
        (a.0, a.2.element_sum())
            .partial_cmp(&(b.0, b.2.element_sum()))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let mut out = LightFragments {
        light: Some(*light),
        lit,
        nodes: tree.nodes.len() as u64,
        tolerance: tolerance as f32,
        first: vec![0; triangles + 1],
        ..LightFragments::default()
    };
    for (source, poly, t) in dark {
        out.first[source as usize + 1] += 1;
        let start = out.edges.len() as u32;
        let inner = centroid(&poly);
        let mut n = DVec3::ZERO;
        for k in 1..poly.len() - 1 {
            n += (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]);
        }
        let n = n.normalize_or_zero();
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let Some(mut m) = n.cross(b - a).try_normalize() else {
                continue;
            };
            if m.dot(inner - a) < 0.0 {
                m = -m;
            }
            out.edges.push(m.as_vec3().extend(-m.dot(a) as f32));
        }
        let lo = poly.iter().fold(DVec3::INFINITY, |l, p| l.min(*p));
        let hi = poly.iter().fold(DVec3::NEG_INFINITY, |h, p| h.max(*p));
        out.fragments.push(Fragment {
            source,
            transmittance: t.as_vec3(),
            bounds: (lo.as_vec3(), hi.as_vec3()),
            edges: start..out.edges.len() as u32,
        });
    }
    for s in 0..triangles {
        out.first[s + 1] += out.first[s];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Attenuation, Flaps};
    use glam::Mat3;

    fn point_light(position: Vec3) -> LightSource {
        LightSource {
            kind: LightKind::Point,
            position,
            frame: Mat3::IDENTITY,
            intensity: Vec3::ONE,
            attenuation: Attenuation::InverseSquare,
            p: 0.0,
            cos_cone: None,
            smooth: None,
            flaps: Flaps::default(),
            one_sided: false,
            shadows: true,
            emitter: None,
        }
    }

    fn square(y: f32, half: f32) -> [Vec3; 4] {
        [
            Vec3::new(-half, y, -half),
            Vec3::new(-half, y, half),
            Vec3::new(half, y, half),
            Vec3::new(half, y, -half),
        ]
    }

    /// A square occluder halfway between a point light and a floor shadows a square of twice
    /// its size (similar triangles); a transparent one lets k_t O_t through; light outside
    /// reaches the floor unattenuated; the occluder itself is lit.
    #[test]
    fn a_square_casts_a_square_twice_its_size() {
        let light = point_light(Vec3::new(0.0, 2.0, 0.0));
        let occluder = square(1.0, 0.25);
        // Two triangles sharing a diagonal: no crack along it.
        let occ_a = [occluder[0], occluder[1], occluder[2]];
        let occ_b = [occluder[0], occluder[2], occluder[3]];
        let floor = square(0.0, 2.0);
        for lets in [Vec3::ZERO, Vec3::new(0.5, 0.25, 0.0)] {
            let polys = [
                Occluder {
                    corners: &occ_a,
                    source: 0,
                    lets_through: Some(lets),
                },
                Occluder {
                    corners: &occ_b,
                    source: 1,
                    lets_through: Some(lets),
                },
                Occluder {
                    corners: &floor,
                    source: 2,
                    lets_through: Some(Vec3::ZERO),
                },
            ];
            let f = light_fragments(&light, polys, 3, 4.0);
            assert_eq!(f.transmittance(0, Vec3::new(0.1, 1.0, 0.1)), Vec3::ONE);
            for p in [
                Vec3::ZERO,
                Vec3::new(0.49, 0.0, 0.49),
                Vec3::new(-0.49, 0.0, 0.2),
                // On the diagonal's shadow.
                Vec3::new(0.3, 0.0, 0.3),
            ] {
                assert_eq!(f.transmittance(2, p), lets, "{p}");
            }
            for p in [Vec3::new(0.51, 0.0, 0.0), Vec3::new(1.5, 0.0, -1.5)] {
                assert_eq!(f.transmittance(2, p), Vec3::ONE, "{p}");
            }
        }
    }

    /// The same at 1e-4 m and 1e6 m, the light 1e6 m away at the small scale too.
    #[test]
    fn scale_does_not_matter() {
        for (scale, light_height) in [(1e-4f32, 2.0f32), (1e6, 2.0), (1.0, 1e6)] {
            let light = point_light(Vec3::new(0.0, light_height * scale, 0.0));
            let occluder = square(1.0 * scale, 0.25 * scale);
            let floor = square(0.0, 2.0 * scale);
            let polys = [
                Occluder {
                    corners: &occluder,
                    source: 0,
                    lets_through: Some(Vec3::ZERO),
                },
                Occluder {
                    corners: &floor,
                    source: 1,
                    lets_through: Some(Vec3::ZERO),
                },
            ];
            let f = light_fragments(&light, polys, 2, 4.0 * f64::from(scale));
            // The shadow's half width: 0.5 under a light at 2, 0.25 under one far away.
            let half = if light_height > 10.0 { 0.25 } else { 0.5 };
            let inside = Vec3::new(0.98 * half * scale, 0.0, 0.0);
            let outside = Vec3::new(1.02 * half * scale, 0.0, 0.0);
            assert_eq!(f.transmittance(1, inside), Vec3::ZERO, "{scale}");
            assert_eq!(f.transmittance(1, outside), Vec3::ONE, "{scale}");
        }
    }
}
