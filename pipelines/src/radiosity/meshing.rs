//! Meshing (FvDFH 16.13.1, 16.13.4): every surface cut into patches of a target size, and each
//! patch into elements (Cohen et al. 1986's substructuring: patches shoot and gather, elements
//! receive), with no T-vertex cracks where surfaces share an edge.
//!
//! The world's triangles are first merged back into the polygons they were cut from (two
//! coplanar triangles forming a convex quad become a quad). A quad is cut into a `nu x nv` grid
//! of elements, a triangle into `n^2` similar triangles. The counts are chosen per *edge
//! class*: a quad's opposite edges must share a count, a triangle's three edges too, and an edge
//! two polygons share is one edge; a union-find over those constraints gives each class the
//! count its longest member needs. So both sides of every shared edge are cut at the same
//! points, and those points are computed from the edge's canonical end, bit for bit equal on
//! both sides (no cracks in the display, no T-vertices).
//!
//! Before the cut, every polygon is split along its D0 discontinuities ([`discontinuity`]):
//! the lines where another surface touches or passes through it (a box standing on the floor),
//! so no element straddles a contact line; then every piece takes into its edges the corners
//! other pieces left there (T-junctions of the input and of the cuts) and is cut by diagonals
//! into quads and triangles, so shared edges stay shared edges.

use std::collections::HashMap;

use foley_engine::batch::WorldBatch;
use glam::Vec3;

use super::discontinuity::{
    Outline, contact_segments, cut_along, decompose, edge_contacts, with_points_on_edges,
};

/// Marks an absent fourth corner (triangular elements and patches).
pub const NO_CORNER: u32 = u32::MAX;

/// Most segments along one edge (guards against absurd settings).
pub const MAX_SEGMENTS: u32 = 4096;

/// Two triangles are one polygon's when their unit normals' dot product is above this.
const COPLANAR_COS: f32 = 1.0 - 1e-5;

/// How a polygon was cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Grid {
    /// A convex quad `c0 c1 c2 c3` (counter-clockwise) cut into `nu` (along c0 -> c1) by `nv`
    /// (along c0 -> c3) elements; `mu x mv` elements per patch.
    Quad {
        /// Elements along u.
        nu: u32,
        /// Elements along v.
        nv: u32,
        /// Elements per patch along u.
        mu: u32,
        /// Elements per patch along v.
        mv: u32,
    },
    /// A triangle cut into `n^2` triangles, `m^2` per patch.
    Triangle {
        /// Segments per edge.
        n: u32,
        /// Element segments per patch segment.
        m: u32,
    },
}

/// A polygon of the scene (before subdivision) and where its pieces are.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    /// The `WorldBatch` object it belongs to.
    pub object: u32,
    /// A world triangle of it (material, sidedness).
    pub source: u32,
    /// Unit normal (of the side this polygon's patches emit and receive on).
    pub normal: Vec3,
    /// The surface is double-sided: it is meshed twice, once per side (the second copy has
    /// the opposite winding and normal), and each copy is seen only from its front, so each
    /// side has its own radiosity. One-sided surfaces are meshed once, black from behind.
    pub double_sided: bool,
    /// The cut.
    pub grid: Grid,
    /// Its first display vertex (its vertex grid is contiguous from there).
    pub first_vertex: u32,
    /// Its first element.
    pub first_element: u32,
    /// Centroid of its outline.
    pub centre: Vec3,
    /// D0 segments along its edges (where another surface touches it): vertex radiosities are
    /// not averaged across them.
    pub contacts: Vec<[Vec3; 2]>,
}

impl Polygon {
    /// Whether a D0 line lies between this polygon and `other` (same plane) around point `p`:
    /// the contact segments through `p` of either are rays from `p` (one from a segment's end,
    /// two through its inside), and every way round `p` from this polygon's centre to the
    /// other's crosses one. So the pieces on either side of a box's edge are apart, while the
    /// three outside a box's corner stay together.
    #[must_use]
    pub fn separated_from(&self, other: &Polygon, p: Vec3) -> bool {
        if self.contacts.is_empty() && other.contacts.is_empty() {
            return false;
        }
        let e1 = self.normal.any_orthonormal_vector();
        let e2 = self.normal.cross(e1);
        let angle = |v: Vec3| v.dot(e2).atan2(v.dot(e1)).rem_euclid(std::f32::consts::TAU);
        let mut rays = Vec::new();
        for s in self.contacts.iter().chain(&other.contacts) {
            let (d, len) = (s[1] - s[0], s[0].distance(s[1]));
            let tol = 1e-4 * len;
            let t = (p - s[0]).dot(d) / (len * len);
            if (s[0] + d * t).distance(p) > tol || !(-1e-4..=1.0 + 1e-4).contains(&t) {
                continue;
            }
            if t * len > tol {
                rays.push(angle(-d));
            }
            if (1.0 - t) * len > tol {
                rays.push(angle(d));
            }
        }
        let (a, b) = (angle(self.centre - p), angle(other.centre - p));
        let tau = std::f32::consts::TAU;
        // Whether a ray lies strictly inside the counter-clockwise turn from x to y.
        let crossed = |x: f32, y: f32| {
            let span = (y - x).rem_euclid(tau);
            rays.iter().any(|r| {
                let t = (r - x).rem_euclid(tau);
                t > 1e-4 && t < span - 1e-4
            })
        };
        crossed(a, b) && crossed(b, a)
    }
}

/// The meshed scene in structure-of-arrays form: display vertices and triangles, elements and
/// patches. Positions are relative to `WorldOrigin`, like the world batch's.
#[derive(Clone, Debug, Default)]
pub struct PatchMesh {
    /// Display vertex positions.
    pub positions: Vec<Vec3>,
    /// Polygon of each display vertex.
    pub vertex_polygon: Vec<u32>,
    /// Display triangles (counter-clockwise from the front), two per quad element, one per
    /// triangular element.
    pub triangles: Vec<[u32; 3]>,
    /// Element of each display triangle.
    pub triangle_element: Vec<u32>,
    /// Element area A_e, m^2.
    pub element_area: Vec<f32>,
    /// Element centroid.
    pub element_centre: Vec<Vec3>,
    /// Element corners (display vertices; the fourth is [`NO_CORNER`] for triangles).
    pub element_corners: Vec<[u32; 4]>,
    /// Patch of each element.
    pub element_patch: Vec<u32>,
    /// Patch area A_i, m^2 (the sum of its elements').
    pub patch_area: Vec<f32>,
    /// Patch centroid.
    pub patch_centre: Vec<Vec3>,
    /// Patch unit normal.
    pub patch_normal: Vec<Vec3>,
    /// Patch outline, counter-clockwise (three or four corners; a triangle repeats none).
    pub patch_corners: Vec<[Vec3; 4]>,
    /// Corners in `patch_corners` (3 or 4).
    pub patch_corner_count: Vec<u8>,
    /// Polygon of each patch.
    pub patch_polygon: Vec<u32>,
    /// The polygons.
    pub polygons: Vec<Polygon>,
    /// World triangles dropped as degenerate (no area).
    pub degenerate: u64,
    /// Input polygons split along D0 contact lines.
    pub split_polygons: u64,
    /// D0 contact segments found.
    pub contact_segments: u64,
    /// What adaptive subdivision split ([`super::subdivision`]); empty for the uniform cut,
    /// whose elements and vertices are in their polygons' grid order (`Polygon::grid`).
    pub refinement: super::subdivision::Refinement,
}

impl PatchMesh {
    /// Number of patches.
    #[must_use]
    pub fn patch_count(&self) -> usize {
        self.patch_area.len()
    }

    /// Number of elements.
    #[must_use]
    pub fn element_count(&self) -> usize {
        self.element_area.len()
    }

    /// Number of elements of the uniform cut: [`Self::element_count`] before adaptive
    /// subdivision, the elements it split from after.
    #[must_use]
    pub fn uniform_element_count(&self) -> usize {
        if self.refinement.is_empty() {
            self.element_count()
        } else {
            self.refinement.meshed
        }
    }

    /// The corners of element `e` (the fourth zero for a triangle), and whether it is one.
    #[must_use]
    pub fn element_outline(&self, e: usize) -> ([Vec3; 4], bool) {
        let corners = self.element_corners[e].map(|v| {
            if v == NO_CORNER {
                Vec3::ZERO
            } else {
                self.positions[v as usize]
            }
        });
        (corners, self.element_corners[e][3] == NO_CORNER)
    }

    /// The unit normal of element `e` (its polygon's).
    #[must_use]
    #[inline]
    pub fn element_normal(&self, e: usize) -> Vec3 {
        self.patch_normal[self.element_patch[e] as usize]
    }

    /// The object (index into `WorldBatch::objects`) of patch `p`.
    #[must_use]
    #[inline]
    pub fn patch_object(&self, p: usize) -> u32 {
        self.polygons[self.patch_polygon[p] as usize].object
    }

    /// Checks the mesh's invariants: indices in range, areas positive and finite, patch areas the
    /// sums of their elements'. For tests.
    pub fn validate(&self) -> Result<(), String> {
        let nv = self.positions.len() as u32;
        if self.triangles.iter().flatten().any(|&v| v >= nv) {
            return Err("display triangle vertex out of range".into());
        }
        let np = self.patch_count() as u32;
        if self.element_patch.iter().any(|&p| p >= np) {
            return Err("element patch out of range".into());
        }
        if !self.element_area.iter().all(|a| *a > 0.0 && a.is_finite()) {
            return Err("element area not positive".into());
        }
        let mut sum = vec![0.0f64; self.patch_count()];
        for (e, &p) in self.element_patch.iter().enumerate() {
            sum[p as usize] += f64::from(self.element_area[e]);
        }
        for (p, s) in sum.iter().enumerate() {
            let a = f64::from(self.patch_area[p]);
            if (a - s).abs() > 1e-4 * a.max(1e-30) {
                return Err(format!("patch {p}: area {a} but its elements sum to {s}"));
            }
        }
        Ok(())
    }
}

/// Quantised position: shared corners are found by it.
type Key = [i64; 3];

struct Quantiser {
    inv: f64,
}

impl Quantiser {
    fn key(&self, p: Vec3) -> Key {
        [p.x, p.y, p.z].map(|c| (f64::from(c) * self.inv).round() as i64)
    }
}

/// Canonical points and the union-find over edge classes.
struct Edges {
    quantiser: Quantiser,
    /// First-seen position of each quantised point (shared corners snap to it).
    points: HashMap<Key, Vec3>,
    /// Edge id by its two corner keys (smaller first).
    ids: HashMap<(Key, Key), u32>,
    parent: Vec<u32>,
    /// Longest length in each class (valid at roots).
    length: Vec<f32>,
}

impl Edges {
    fn point(&mut self, p: Vec3) -> (Key, Vec3) {
        let k = self.quantiser.key(p);
        (k, *self.points.entry(k).or_insert(p))
    }

    fn edge(&mut self, a: Key, b: Key, length: f32) -> u32 {
        let key = if a <= b { (a, b) } else { (b, a) };
        let next = self.parent.len() as u32;
        let id = *self.ids.entry(key).or_insert(next);
        if id == next {
            self.parent.push(id);
            self.length.push(length);
        }
        let r = self.find(id);
        self.length[r as usize] = self.length[r as usize].max(length);
        id
    }

    fn find(&mut self, mut i: u32) -> u32 {
        while self.parent[i as usize] != i {
            let p = self.parent[self.parent[i as usize] as usize];
            self.parent[i as usize] = p;
            i = p;
        }
        i
    }

    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi as usize] = lo;
            self.length[lo as usize] = self.length[lo as usize].max(self.length[hi as usize]);
        }
    }
}

/// The point `k` of `n` along the edge from `a` to `b`, computed from the edge's canonical
/// (smaller-key) end so both polygons sharing it get the same bits.
fn edge_point(a: (Key, Vec3), b: (Key, Vec3), k: u32, n: u32) -> Vec3 {
    let (from, to, k) = if a.0 <= b.0 { (a, b, k) } else { (b, a, n - k) };
    if k == 0 {
        return from.1;
    }
    if k == n {
        return to.1;
    }
    from.1 + (to.1 - from.1) * (k as f32 / n as f32)
}

/// A polygon before subdivision: corner points and its edges' ids.
struct RawPolygon {
    object: u32,
    source: u32,
    normal: Vec3,
    double_sided: bool,
    corners: Vec<(Key, Vec3)>,
    edges: Vec<u32>,
    contacts: Vec<[Vec3; 2]>,
}

/// Segments for an edge class of longest length `length` cut to `size`, within range.
fn segments(length: f32, size: f32) -> u32 {
    let s = (length / size).ceil();
    if s.is_finite() {
        (s as u32).clamp(1, MAX_SEGMENTS)
    } else {
        1
    }
}

/// Cuts every surface of `world` into patches of at most `patch_size` metres along an edge,
/// and each patch into elements of at most `element_size` (>= patch_size means one element
/// per patch). Degenerate triangles are dropped (counted in `degenerate`).
#[must_use]
pub fn mesh_surfaces(world: &WorldBatch, patch_size: f32, element_size: f32) -> PatchMesh {
    let (lo, hi) = world
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let extent = if lo.x <= hi.x {
        (hi - lo).max_element().max(1e-30)
    } else {
        1.0
    };
    // Corners closer than a millionth of the scene are one corner.
    let quantum = f64::from(extent) * 1e-6;
    let mut edges = Edges {
        quantiser: Quantiser { inv: 1.0 / quantum },
        points: HashMap::new(),
        ids: HashMap::new(),
        parent: Vec::new(),
        length: Vec::new(),
    };
    let mut mesh = PatchMesh::default();
    let raw = merge_polygons(world, &mut edges, extent, &mut mesh.degenerate);
    // A parallel surface this close hides a part of another with an edge sharper than an
    // element: the outline is cut like a contact.
    let gap = 0.5 * patch_size.min(element_size);
    let mut raw = split_at_contacts(raw, &mut edges, (extent, gap), &mut mesh);
    // Edge ids once the corners are final.
    for p in &mut raw {
        let m = p.corners.len();
        p.edges = (0..m)
            .map(|i| {
                let (a, b) = (p.corners[i], p.corners[(i + 1) % m]);
                edges.edge(a.0, b.0, (b.1 - a.1).length())
            })
            .collect();
    }
    // Opposite edges of a quad, and all edges of a triangle, share a count.
    for p in &raw {
        if p.edges.len() == 4 {
            edges.union(p.edges[0], p.edges[2]);
            edges.union(p.edges[1], p.edges[3]);
        } else {
            edges.union(p.edges[0], p.edges[1]);
            edges.union(p.edges[0], p.edges[2]);
        }
    }
    let element_size = element_size.min(patch_size);
    let counts = |edges: &mut Edges, e: u32| {
        let r = edges.find(e);
        let length = edges.length[r as usize];
        let patches = segments(length, patch_size);
        let per_patch = segments(length / patches as f32, element_size);
        (patches * per_patch, per_patch)
    };
    for p in &raw {
        if p.corners.len() == 4 {
            let (nu, mu) = counts(&mut edges, p.edges[0]);
            let (nv, mv) = counts(&mut edges, p.edges[1]);
            cut_quad(&mut mesh, p, Grid::Quad { nu, nv, mu, mv });
        } else {
            let (n, m) = counts(&mut edges, p.edges[0]);
            cut_triangle(&mut mesh, p, n, m);
        }
    }
    mesh
}

/// Merges the world's triangles into polygons: a triangle and its coplanar neighbour across
/// its longest edge (same object) become one quad when the quad is convex.
fn merge_polygons(
    world: &WorldBatch,
    edges: &mut Edges,
    extent: f32,
    degenerate: &mut u64,
) -> Vec<RawPolygon> {
    let mut out = Vec::new();
    let min_area2 = (extent * 1e-6).powi(2);
    for (o, object) in world.objects.iter().enumerate() {
        // Detail polygons are not patches: they change their base's elements' rho and E.
        if object.detail.priority > 0 {
            continue;
        }
        let tris: Vec<u32> = object.triangles.clone().collect();
        let corners: Vec<[(Key, Vec3); 3]> = tris
            .iter()
            .map(|&t| world.triangles[t as usize].map(|v| edges.point(world.positions[v as usize])))
            .collect();
        let normals: Vec<Vec3> = corners
            .iter()
            .map(|c| (c[1].1 - c[0].1).cross(c[2].1 - c[0].1))
            .collect();
        // Twice the area below (a millionth of the scene)^2 is no area.
        let alive: Vec<bool> = normals
            .iter()
            .zip(&corners)
            .map(|(n, c)| {
                n.is_finite()
                    && n.length() > min_area2
                    && c[0].0 != c[1].0
                    && c[1].0 != c[2].0
                    && c[2].0 != c[0].0
            })
            .collect();
        *degenerate += alive.iter().filter(|a| !**a).count() as u64;
        // Directed edge (a, b) -> local triangle.
        let mut directed: HashMap<(Key, Key), usize> = HashMap::new();
        for (k, c) in corners.iter().enumerate() {
            if alive[k] {
                for i in 0..3 {
                    directed.insert((c[i].0, c[(i + 1) % 3].0), k);
                }
            }
        }
        let mut used = vec![false; tris.len()];
        for k in 0..tris.len() {
            if used[k] || !alive[k] {
                continue;
            }
            used[k] = true;
            let c = corners[k];
            let n = normals[k].normalize();
            // The longest edge is the diagonal a neighbour would share.
            let i = (0..3)
                .max_by(|&a, &b| {
                    let la = (c[(a + 1) % 3].1 - c[a].1).length_squared();
                    let lb = (c[(b + 1) % 3].1 - c[b].1).length_squared();
                    la.total_cmp(&lb).then(b.cmp(&a))
                })
                .unwrap_or(0);
            let (a, b) = (c[i], c[(i + 1) % 3]);
            let partner = directed
                .get(&(b.0, a.0))
                .copied()
                .filter(|&j| !used[j] && normals[j].normalize().dot(n) > COPLANAR_COS);
            let quad = partner.and_then(|j| {
                let q = *corners[j].iter().find(|p| p.0 != a.0 && p.0 != b.0)?;
                let quad = [b, c[(i + 2) % 3], a, q];
                convex(&quad.map(|p| p.1), n).then_some((j, quad))
            });
            let polygon_corners: Vec<(Key, Vec3)> = match quad {
                Some((j, quad)) => {
                    used[j] = true;
                    quad.to_vec()
                }
                None => c.to_vec(),
            };
            // A double-sided surface's back copy is made after the contact cuts
            // (`split_at_contacts`), from the front's pieces.
            let double_sided = world.source_materials[object.material as usize].double_sided;
            out.push(RawPolygon {
                object: o as u32,
                source: tris[k],
                normal: n,
                double_sided,
                corners: polygon_corners,
                edges: Vec::new(),
                contacts: Vec::new(),
            });
        }
    }
    out
}

/// Splits every polygon along the lines where other surfaces touch or pierce it, then gives
/// every piece the corners other pieces left on its edges and cuts it by diagonals into quads
/// and triangles (module notes). Pieces' corners are snapped through `edges`' quantiser, so a
/// point two pieces share has one position.
fn split_at_contacts(
    raw: Vec<RawPolygon>,
    edges: &mut Edges,
    (extent, gap): (f32, f32),
    mesh: &mut PatchMesh,
) -> Vec<RawPolygon> {
    // Ten quanta: points closer than this to a plane or line are on it.
    let tol = extent * 1e-5;
    let min_area2 = 2.0 * (extent * 1e-6).powi(2);
    let corners: Vec<Vec<Vec3>> = raw
        .iter()
        .map(|p| p.corners.iter().map(|c| c.1).collect())
        .collect();
    let outlines: Vec<Outline<'_>> = raw
        .iter()
        .zip(&corners)
        .map(|(p, c)| Outline {
            corners: c,
            normal: p.normal,
            double_sided: p.double_sided,
        })
        .collect();
    let contacts = contact_segments(&outlines, tol, gap);
    // Cut along the contact lines, corners snapped.
    let mut pieces: Vec<(usize, Vec<Vec3>, Vec<[Vec3; 2]>)> = Vec::with_capacity(raw.len());
    for (i, p) in raw.iter().enumerate() {
        if contacts[i].is_empty() {
            pieces.push((i, corners[i].clone(), Vec::new()));
            continue;
        }
        mesh.contact_segments += contacts[i].len() as u64;
        let cut = cut_along(&corners[i], p.normal, &contacts[i], tol);
        mesh.split_polygons += u64::from(cut.len() > 1);
        for piece in cut {
            let mut c: Vec<Vec3> = piece.corners.iter().map(|x| edges.point(*x).1).collect();
            c.dedup();
            while c.len() > 1 && c.first() == c.last() {
                c.pop();
            }
            pieces.push((i, c, piece.contacts));
        }
    }
    // Every corner, sorted by x, for the T-vertex search.
    let mut points: Vec<(Vec3, Vec3)> = pieces
        .iter()
        .flat_map(|p| p.1.iter().map(|c| (*c, raw[p.0].normal)))
        .collect();
    points.sort_by(|a, b| a.0.x.total_cmp(&b.0.x));
    points.dedup();
    let mut out = Vec::with_capacity(pieces.len());
    for (i, c, piece_contacts) in pieces {
        let p = &raw[i];
        let full = with_points_on_edges(&c, p.normal, &points, tol);
        // Untouched polygons stay as merged; cut or T-split ones are cut by diagonals.
        let parts = if full.len() == c.len() && contacts[i].is_empty() {
            vec![c]
        } else {
            decompose(&full, p.normal, min_area2)
        };
        for part in parts {
            let contacts = edge_contacts(&part, &piece_contacts, tol);
            let corners: Vec<(Key, Vec3)> = part.iter().map(|x| edges.point(*x)).collect();
            let back = p.double_sided.then(|| {
                // The back side: the same corners the other way round (same edges, so the
                // same cuts), facing the other way.
                let mut back = corners.clone();
                back[1..].reverse();
                RawPolygon {
                    normal: -p.normal,
                    corners: back,
                    edges: Vec::new(),
                    contacts: contacts.clone(),
                    ..*p
                }
            });
            out.push(RawPolygon {
                object: p.object,
                source: p.source,
                normal: p.normal,
                double_sided: p.double_sided,
                corners,
                edges: Vec::new(),
                contacts,
            });
            out.extend(back);
        }
    }
    out
}

/// Whether a quad is strictly convex, counter-clockwise about `n`.
fn convex(q: &[Vec3; 4], n: Vec3) -> bool {
    (0..4).all(|i| {
        let (a, b, c) = (q[i], q[(i + 1) % 4], q[(i + 2) % 4]);
        (b - a).cross(c - b).dot(n) > 0.0
    })
}

pub(super) fn triangle_area(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    0.5 * (b - a).cross(c - a).length()
}

/// Adds an element (a quad as two display triangles, or one triangle) of patch `patch`.
fn push_element(mesh: &mut PatchMesh, corners: [u32; 4], patch: u32) {
    let (area, centre) = add_element(mesh, corners, patch);
    // Patch area and centroid accumulate; the centroid is divided at the end.
    mesh.patch_area[patch as usize] += area;
    mesh.patch_centre[patch as usize] += centre * area;
}

/// Adds an element of patch `patch` without adding to the patch's area (a split element's
/// pieces: the patch keeps its own); returns its area and centroid.
pub(super) fn add_element(mesh: &mut PatchMesh, corners: [u32; 4], patch: u32) -> (f32, Vec3) {
    let e = mesh.element_area.len() as u32;
    let p = |i: u32| mesh.positions[i as usize];
    let (area, centre, tris): (f32, Vec3, &[[u32; 3]]) = if corners[3] == NO_CORNER {
        let [a, b, c, _] = corners;
        (
            triangle_area(p(a), p(b), p(c)),
            (p(a) + p(b) + p(c)) / 3.0,
            &[[a, b, c]],
        )
    } else {
        let [a, b, c, d] = corners;
        let (a1, a2) = (
            triangle_area(p(a), p(b), p(c)),
            triangle_area(p(a), p(c), p(d)),
        );
        let c1 = (p(a) + p(b) + p(c)) / 3.0;
        let c2 = (p(a) + p(c) + p(d)) / 3.0;
        let centre = if a1 + a2 > 0.0 {
            (c1 * a1 + c2 * a2) / (a1 + a2)
        } else {
            c1
        };
        (a1 + a2, centre, &[[a, b, c], [a, c, d]])
    };
    for t in tris {
        mesh.triangles.push(*t);
        mesh.triangle_element.push(e);
    }
    mesh.element_area.push(area);
    mesh.element_centre.push(centre);
    mesh.element_corners.push(corners);
    mesh.element_patch.push(patch);
    (area, centre)
}

fn push_patch(mesh: &mut PatchMesh, polygon: u32, normal: Vec3, corners: &[Vec3]) -> u32 {
    let mut c = [Vec3::ZERO; 4];
    c[..corners.len()].copy_from_slice(corners);
    mesh.patch_area.push(0.0);
    mesh.patch_centre.push(Vec3::ZERO);
    mesh.patch_normal.push(normal);
    mesh.patch_corners.push(c);
    mesh.patch_corner_count.push(corners.len() as u8);
    mesh.patch_polygon.push(polygon);
    mesh.patch_area.len() as u32 - 1
}

fn finish_patches(mesh: &mut PatchMesh, first: usize) {
    for p in first..mesh.patch_area.len() {
        let a = mesh.patch_area[p];
        mesh.patch_centre[p] = if a > 0.0 {
            mesh.patch_centre[p] / a
        } else {
            Vec3::ZERO
        };
    }
}

fn start_polygon(mesh: &mut PatchMesh, p: &RawPolygon, grid: Grid) -> u32 {
    let index = mesh.polygons.len() as u32;
    mesh.polygons.push(Polygon {
        object: p.object,
        source: p.source,
        normal: p.normal,
        double_sided: p.double_sided,
        grid,
        first_vertex: mesh.positions.len() as u32,
        first_element: mesh.element_area.len() as u32,
        centre: p.corners.iter().map(|c| c.1).sum::<Vec3>() / p.corners.len() as f32,
        contacts: p.contacts.clone(),
    });
    index
}

/// A quad into an `nu x nv` grid of elements, `mu x mv` per patch.
fn cut_quad(mesh: &mut PatchMesh, p: &RawPolygon, grid: Grid) {
    let Grid::Quad { nu, nv, mu, mv } = grid else {
        return;
    };
    let polygon = start_polygon(mesh, p, grid);
    let base = mesh.positions.len() as u32;
    let c = &p.corners;
    let bilinear = |u: f32, v: f32| {
        let bottom = c[0].1 + (c[1].1 - c[0].1) * u;
        let top = c[3].1 + (c[2].1 - c[3].1) * u;
        bottom + (top - bottom) * v
    };
    for j in 0..=nv {
        for i in 0..=nu {
            // Boundary points from their edge (shared bits), interior ones bilinear.
            let point = if j == 0 {
                edge_point(c[0], c[1], i, nu)
            } else if i == nu {
                edge_point(c[1], c[2], j, nv)
            } else if j == nv {
                edge_point(c[2], c[3], nu - i, nu)
            } else if i == 0 {
                edge_point(c[3], c[0], nv - j, nv)
            } else {
                bilinear(i as f32 / nu as f32, j as f32 / nv as f32)
            };
            mesh.positions.push(point);
            mesh.vertex_polygon.push(polygon);
        }
    }
    let vertex = |i: u32, j: u32| base + j * (nu + 1) + i;
    let first_patch = mesh.patch_area.len();
    let (pu, pv) = (nu / mu, nv / mv);
    for pj in 0..pv {
        for pi in 0..pu {
            let corners = [
                vertex(pi * mu, pj * mv),
                vertex((pi + 1) * mu, pj * mv),
                vertex((pi + 1) * mu, (pj + 1) * mv),
                vertex(pi * mu, (pj + 1) * mv),
            ]
            .map(|v| mesh.positions[v as usize]);
            push_patch(mesh, polygon, p.normal, &corners);
        }
    }
    for j in 0..nv {
        for i in 0..nu {
            let patch = first_patch as u32 + (j / mv) * pu + i / mu;
            let corners = [
                vertex(i, j),
                vertex(i + 1, j),
                vertex(i + 1, j + 1),
                vertex(i, j + 1),
            ];
            push_element(mesh, corners, patch);
        }
    }
    finish_patches(mesh, first_patch);
}

/// Index of vertex (i, j), `i + j <= n`, in a triangle's vertex grid (rows of constant j).
#[must_use]
#[inline]
pub fn triangle_vertex(n: u32, i: u32, j: u32) -> u32 {
    j * (n + 1) - j * j.saturating_sub(1) / 2 + i
}

/// A triangle into `n^2` similar triangles, `m^2` per patch.
fn cut_triangle(mesh: &mut PatchMesh, p: &RawPolygon, n: u32, m: u32) {
    let polygon = start_polygon(mesh, p, Grid::Triangle { n, m });
    let base = mesh.positions.len() as u32;
    let c = &p.corners;
    for j in 0..=n {
        for i in 0..=n - j {
            let point = if j == 0 {
                edge_point(c[0], c[1], i, n)
            } else if i + j == n {
                edge_point(c[1], c[2], j, n)
            } else if i == 0 {
                edge_point(c[2], c[0], n - j, n)
            } else {
                c[0].1
                    + (c[1].1 - c[0].1) * (i as f32 / n as f32)
                    + (c[2].1 - c[0].1) * (j as f32 / n as f32)
            };
            mesh.positions.push(point);
            mesh.vertex_polygon.push(polygon);
        }
    }
    let vertex = |i: u32, j: u32| base + triangle_vertex(n, i, j);
    let np = n / m;
    let first_patch = mesh.patch_area.len() as u32;
    // Coarse triangles: upward (I, J) for I + J <= np - 1, downward for I + J <= np - 2.
    let mut up = vec![u32::MAX; (np * np) as usize];
    let mut down = vec![u32::MAX; (np * np) as usize];
    for cj in 0..np {
        for ci in 0..np - cj {
            let corners = [
                vertex(ci * m, cj * m),
                vertex((ci + 1) * m, cj * m),
                vertex(ci * m, (cj + 1) * m),
            ]
            .map(|v| mesh.positions[v as usize]);
            up[(cj * np + ci) as usize] = push_patch(mesh, polygon, p.normal, &corners);
            if ci + cj + 2 <= np {
                let corners = [
                    vertex((ci + 1) * m, cj * m),
                    vertex((ci + 1) * m, (cj + 1) * m),
                    vertex(ci * m, (cj + 1) * m),
                ]
                .map(|v| mesh.positions[v as usize]);
                down[(cj * np + ci) as usize] = push_patch(mesh, polygon, p.normal, &corners);
            }
        }
    }
    for j in 0..n {
        for i in 0..n - j {
            let (ci, cj, a, b) = (i / m, j / m, i % m, j % m);
            let cell = (cj * np + ci) as usize;
            // An element's patch is the coarse triangle holding its centroid.
            let up_patch = if a + b < m { up[cell] } else { down[cell] };
            push_element(
                mesh,
                [vertex(i, j), vertex(i + 1, j), vertex(i, j + 1), NO_CORNER],
                up_patch,
            );
            if i + j + 2 <= n {
                let down_patch = if a + b + 2 <= m { up[cell] } else { down[cell] };
                push_element(
                    mesh,
                    [
                        vertex(i + 1, j),
                        vertex(i + 1, j + 1),
                        vertex(i, j + 1),
                        NO_CORNER,
                    ],
                    down_patch,
                );
            }
        }
    }
    finish_patches(mesh, first_patch as usize);
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use foley_engine::batch::BatchObject;
    use foley_engine::lighting::LocalModel;
    use foley_engine::scene::Material;

    /// A world batch of loose triangles, one object per entry of `objects` (triangle lists).
    pub(crate) fn batch(objects: &[Vec<[Vec3; 3]>]) -> WorldBatch {
        let mut b = WorldBatch::default();
        for (o, tris) in objects.iter().enumerate() {
            let v0 = b.positions.len() as u32;
            let t0 = b.triangles.len() as u32;
            for t in tris {
                let base = b.positions.len() as u32;
                let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
                for p in t {
                    b.positions.push(*p);
                    b.normals.push(n);
                    b.uvs.push(glam::Vec2::ZERO);
                }
                b.triangles.push([base, base + 1, base + 2]);
                b.triangle_object.push(o as u32);
            }
            let m = Material::default();
            b.materials.push(LocalModel::from_material(&m));
            b.source_materials.push(m);
            b.objects.push(BatchObject {
                entity: bevy_ecs::entity::Entity::PLACEHOLDER,
                material: o as u32,
                vertices: v0..b.positions.len() as u32,
                triangles: t0..b.triangles.len() as u32,
                bounds: (Vec3::splat(-10.0), Vec3::splat(10.0)),
                detail: foley_engine::scene::DetailRank::NONE,
            });
        }
        b
    }

    fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> Vec<[Vec3; 3]> {
        vec![[a, b, c], [a, c, d]]
    }

    #[test]
    fn quads_become_grids_with_areas_summing() {
        let w = batch(&[quad(
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )]);
        let m = mesh_surfaces(&w, 0.5, 0.25);
        m.validate().unwrap();
        assert_eq!(m.polygons.len(), 1);
        assert_eq!(m.patch_count(), 4 * 2);
        assert_eq!(m.element_count(), 8 * 4);
        let total: f32 = m.patch_area.iter().sum();
        assert!((total - 2.0).abs() < 1e-5);
        assert!(m.patch_normal.iter().all(|n| (n.z - 1.0).abs() < 1e-6));
    }

    #[test]
    fn triangles_cut_into_similar_triangles() {
        let w = batch(&[vec![[Vec3::ZERO, Vec3::X, Vec3::Y]]]);
        let m = mesh_surfaces(&w, 0.5, 0.25);
        m.validate().unwrap();
        // Longest edge sqrt(2) -> 3 patch segments, 2 elements each: 9 patches, 36 elements.
        assert_eq!(m.patch_count(), 9);
        assert_eq!(m.element_count(), 36);
        let total: f32 = m.patch_area.iter().sum();
        assert!((total - 0.5).abs() < 1e-5);
        for p in 0..9 {
            assert!((m.patch_area[p] - 0.5 / 9.0).abs() < 1e-5, "{p}");
        }
    }

    #[test]
    fn shared_edges_are_cut_at_the_same_points() {
        // An L: a 2 x 1 floor and a 1 x 1 wall sharing the edge x in [0, 1]... and a triangle
        // sharing the floor's far edge: every point on a shared edge must exist on both sides.
        let floor = quad(
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, -2.0),
            Vec3::new(0.0, 0.0, -2.0),
        );
        let wall = quad(
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -2.0),
            Vec3::new(0.0, 1.0, -2.0),
        );
        let tri = vec![[
            Vec3::new(1.0, 0.0, -2.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(3.0, 0.0, -1.0),
        ]];
        let w = batch(&[floor, wall, tri]);
        let m = mesh_surfaces(&w, 0.3, 0.3);
        m.validate().unwrap();
        // Every display vertex lying on another polygon's edge is one of its vertices.
        let on_segment = |p: Vec3, a: Vec3, b: Vec3| {
            let t = (p - a).dot(b - a) / (b - a).length_squared();
            t > 1e-6 && t < 1.0 - 1e-6 && (a + (b - a) * t - p).length() < 1e-6
        };
        for (t, tri) in m.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (
                    m.positions[tri[k] as usize],
                    m.positions[tri[(k + 1) % 3] as usize],
                );
                for (v, p) in m.positions.iter().enumerate() {
                    assert!(
                        !on_segment(*p, a, b),
                        "T-vertex: vertex {v} at {p} inside edge of triangle {t}"
                    );
                }
            }
        }
    }

    /// A 2 x 2 plane y = 0 (two triangles) and a box of side 0.6, 0.5 high, turned 20 degrees
    /// about y, its bottom at `bottom` (on the plane at 0, through it below), faces outward.
    /// Returns the batch and the box's footprint on the plane (counter-clockwise from above).
    fn box_on_plane(bottom: f32) -> (WorldBatch, [Vec3; 4]) {
        let plane = quad(
            Vec3::new(-1.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(-1.0, 0.0, -1.0),
        );
        let (sin, cos) = 20f32.to_radians().sin_cos();
        let foot = [(-0.3, 0.3), (0.3, 0.3), (0.3, -0.3), (-0.3, -0.3)]
            .map(|(x, z)| Vec3::new(0.1 + x * cos + z * sin, 0.0, -0.2 - x * sin + z * cos));
        let at = |p: Vec3, y: f32| Vec3::new(p.x, y, p.z);
        let mut faces = Vec::new();
        for i in 0..4 {
            let (a, b) = (foot[i], foot[(i + 1) % 4]);
            faces.extend(quad(at(a, bottom), at(b, bottom), at(b, 0.5), at(a, 0.5)));
        }
        let [f0, f1, f2, f3] = foot;
        faces.extend(quad(at(f0, 0.5), at(f1, 0.5), at(f2, 0.5), at(f3, 0.5)));
        faces.extend(quad(
            at(f3, bottom),
            at(f2, bottom),
            at(f1, bottom),
            at(f0, bottom),
        ));
        (batch(&[plane, faces]), foot)
    }

    /// The corners of element `e`.
    fn element_outline(m: &PatchMesh, e: usize) -> Vec<Vec3> {
        m.element_corners[e]
            .iter()
            .filter(|&&c| c != NO_CORNER)
            .map(|&c| m.positions[c as usize])
            .collect()
    }

    fn inside_footprint(foot: &[Vec3; 4], p: Vec3) -> bool {
        (0..4).all(|i| {
            let (a, b) = (foot[i], foot[(i + 1) % 4]);
            Vec3::Y.cross(b - a).dot(p - a) > 0.0
        })
    }

    /// Asserts that the elements `plane` of the 2 x 2 plane y = 0 keep its area, that none
    /// straddles an edge of `foot`, and that every corner of `foot` is an element corner.
    fn assert_plane_cut_at(m: &PatchMesh, plane: &[usize], foot: &[Vec3; 4], label: &str) {
        // The plane's area is kept.
        let area: f32 = plane.iter().map(|&e| m.element_area[e]).sum();
        assert!((area - 4.0).abs() < 1e-4, "{label}: plane area {area}");
        for i in 0..4 {
            let (a, b) = (foot[i], foot[(i + 1) % 4]);
            let len = a.distance(b);
            let u = (b - a) / len;
            let normal = Vec3::Y.cross(u);
            for &e in plane {
                let c = element_outline(m, e);
                let side: Vec<f32> = c.iter().map(|p| normal.dot(*p - a)).collect();
                // Where the footprint edge's line crosses the element, along the edge.
                let mut along = Vec::new();
                for k in 0..c.len() {
                    let l = (k + 1) % c.len();
                    if side[k] * side[l] < 0.0 && side[k].abs().min(side[l].abs()) > 1e-5 {
                        let t = side[k] / (side[k] - side[l]);
                        along.push(u.dot(c[k] + (c[l] - c[k]) * t - a));
                    }
                }
                if let (Some(lo), Some(hi)) = (
                    along.iter().copied().reduce(f32::min),
                    along.iter().copied().reduce(f32::max),
                ) {
                    assert!(
                        hi <= 1e-4 || lo >= len - 1e-4,
                        "{label}: element {e} straddles footprint edge {i} over [{lo}, {hi}]"
                    );
                }
            }
        }
        // Every footprint corner is a corner of the plane's elements.
        for &f in foot {
            assert!(
                plane
                    .iter()
                    .any(|&e| element_outline(m, e).iter().any(|p| p.distance(f) < 1e-5)),
                "{label}: footprint corner {f} is no element corner"
            );
        }
    }

    #[test]
    fn no_element_of_a_plane_straddles_the_footprint_of_a_box_on_it_or_through_it() {
        for bottom in [0.0, -0.05] {
            let (w, foot) = box_on_plane(bottom);
            let m = mesh_surfaces(&w, 0.25, 0.25);
            m.validate().unwrap();
            assert!(m.contact_segments >= 4, "{bottom}: {}", m.contact_segments);
            let plane: Vec<usize> = (0..m.element_count())
                .filter(|&e| m.element_normal(e).y > 0.99 && m.element_centre[e].y.abs() < 1e-4)
                .collect();
            assert_plane_cut_at(&m, &plane, &foot, &format!("bottom {bottom}"));
            // No T-vertex between surfaces facing the same way (where a crack or a jump in
            // the interpolated radiosity would show): every such display vertex on a
            // triangle's edge is its end.
            let on_segment = |p: Vec3, a: Vec3, b: Vec3| {
                let t = (p - a).dot(b - a) / (b - a).length_squared();
                t > 1e-4 && t < 1.0 - 1e-4 && (a + (b - a) * t - p).length() < 1e-5
            };
            let facing = |v: u32| m.polygons[m.vertex_polygon[v as usize] as usize].normal;
            for tri in &m.triangles {
                let n = facing(tri[0]);
                for k in 0..3 {
                    let (a, b) = (
                        m.positions[tri[k] as usize],
                        m.positions[tri[(k + 1) % 3] as usize],
                    );
                    let (lo, hi) = (a.min(b) - Vec3::splat(1e-5), a.max(b) + Vec3::splat(1e-5));
                    for (v, p) in m.positions.iter().enumerate() {
                        if p.cmpge(lo).all() && p.cmple(hi).all() && facing(v as u32).dot(n) > 0.999
                        {
                            assert!(!on_segment(*p, a, b), "{bottom}: T-vertex at {p}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn vertex_radiosities_are_not_averaged_across_a_contact_line() {
        use crate::radiosity::vertex_radiosity::{vertex_neighbourhood, vertex_radiosities};
        let (w, foot) = box_on_plane(0.0);
        let m = mesh_surfaces(&w, 0.25, 0.25);
        let around = vertex_neighbourhood(&m, 0.5);
        // The plane lit outside the footprint (1), dark under the box (0), the box 0.5.
        let on_plane = |e: usize| m.element_normal(e).y > 0.99 && m.element_centre[e].y < 1e-4;
        let eb: Vec<Vec3> = (0..m.element_count())
            .map(|e| {
                Vec3::splat(if !on_plane(e) {
                    0.5
                } else if inside_footprint(&foot, m.element_centre[e]) {
                    0.0
                } else {
                    1.0
                })
            })
            .collect();
        let vb = vertex_radiosities(&m, &around, &eb);
        let mut on_contact = 0;
        for (v, b) in vb.iter().enumerate() {
            let polygon = &m.polygons[m.vertex_polygon[v] as usize];
            if polygon.normal.y < 0.99 || polygon.centre.y.abs() > 1e-4 {
                continue;
            }
            let want = if inside_footprint(&foot, polygon.centre) {
                0.0
            } else {
                1.0
            };
            let p = m.positions[v];
            on_contact += usize::from((0..4).any(|i| {
                let (a, c) = (foot[i], foot[(i + 1) % 4]);
                Vec3::Y.cross(c - a).normalize().dot(p - a).abs() < 1e-5
            }));
            assert!(
                (b.x - want).abs() < 1e-5,
                "vertex {v} at {p}: {} not {want}",
                b.x
            );
        }
        assert!(
            on_contact > 8,
            "{on_contact} plane vertices on the contact lines"
        );
    }

    #[test]
    fn a_panel_hovering_just_above_a_plane_cuts_it_at_its_outline_and_a_far_one_does_not() {
        // A 0.6 m panel turned 20 degrees, one-sided, facing the plane (a lamp under a
        // ceiling) or away, at `height` above the 2 x 2 plane y = 0; elements 0.25 m, so the
        // gap below which it cuts is 0.125 m.
        let (sin, cos) = 20f32.to_radians().sin_cos();
        let foot = [(-0.3, 0.3), (0.3, 0.3), (0.3, -0.3), (-0.3, -0.3)]
            .map(|(x, z)| Vec3::new(0.1 + x * cos + z * sin, 0.0, -0.2 - x * sin + z * cos));
        let plane = quad(
            Vec3::new(-1.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(-1.0, 0.0, -1.0),
        );
        for (height, down, cut) in [
            (0.01, true, true),
            (0.01, false, true),
            (0.1, true, true),
            (0.2, true, false),
            (-0.01, true, false),
        ] {
            let [a, b, c, d] = foot.map(|p| p + Vec3::Y * height);
            let panel = if down {
                quad(d, c, b, a)
            } else {
                quad(a, b, c, d)
            };
            let w = batch(&[plane.clone(), panel]);
            let m = mesh_surfaces(&w, 0.25, 0.25);
            m.validate().unwrap();
            let label = format!("height {height}, facing down {down}");
            let on_plane: Vec<usize> = (0..m.element_count())
                .filter(|&e| m.element_normal(e).y > 0.99 && m.element_centre[e].y.abs() < 1e-4)
                .collect();
            if cut {
                assert_eq!(m.contact_segments, 4, "{label}");
                assert_plane_cut_at(&m, &on_plane, &foot, &label);
                // The panel itself is not cut (the plane lies behind it or beyond its edges).
                let panel = m.element_count() - on_plane.len();
                assert_eq!(panel, 9, "{label}: the panel's elements");
            } else {
                assert_eq!(m.contact_segments, 0, "{label}");
                assert_eq!(on_plane.len(), 64, "{label}: the plane's 8 x 8 grid");
            }
        }
    }

    #[test]
    fn degenerate_triangles_are_dropped() {
        let w = batch(&[vec![
            [Vec3::ZERO, Vec3::X, Vec3::X * 2.0],
            [Vec3::ZERO, Vec3::ZERO, Vec3::Y],
            [Vec3::ZERO, Vec3::X, Vec3::Y],
        ]]);
        let m = mesh_surfaces(&w, 1.0, 1.0);
        assert_eq!(m.degenerate, 2);
        assert_eq!(m.patch_count(), 2 * 2);
        m.validate().unwrap();
    }

    #[test]
    fn triangle_vertex_index_counts_rows() {
        let n = 4;
        let mut k = 0;
        for j in 0..=n {
            for i in 0..=n - j {
                assert_eq!(triangle_vertex(n, i, j), k);
                k += 1;
            }
        }
    }
}
