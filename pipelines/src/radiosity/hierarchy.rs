//! The element hierarchy of hierarchical radiosity (Hanrahan, Salzman and Aupperle 1991): every
//! input polygon is the root of a quadtree whose leaves are the mesh's elements.
//!
//! A quad's node is a rectangle of its element grid, cut in two along each axis that is not
//! much shorter than the other (so long thin faces split along their length first); its
//! outline is the four grid corners, a convex quad, so a link to it can use the analytic
//! point-to-polygon factor. A triangle's interior nodes are groups of its elements cut at the
//! median of their centres (outline only at the root and the leaves). The nodes of one
//! polygon are contiguous, every parent before its children, and the elements under a node are
//! a contiguous range of [`ElementHierarchy::order`], so a node's area-weighted point samples
//! come from one prefix sum.

use glam::Vec3;

use super::meshing::{Grid, NO_CORNER, PatchMesh};

/// No children.
pub const LEAF: u32 = u32::MAX;

/// One node: a piece of a polygon, the union of the elements under it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// The polygon (index into `PatchMesh::polygons`).
    pub polygon: u32,
    /// First of its elements in [`ElementHierarchy::order`].
    pub first: u32,
    /// Elements under it (1 for a leaf).
    pub count: u32,
    /// First child (children are contiguous), or [`LEAF`].
    pub children: u32,
    /// Number of children (0, 2 or 4).
    pub child_count: u8,
    /// Corners of its outline (0 when it has none: a triangle's interior group).
    pub corner_count: u8,
    /// Outline, counter-clockwise about `normal`.
    pub corners: [Vec3; 4],
    /// Area, m^2.
    pub area: f32,
    /// Centroid.
    pub centre: Vec3,
    /// Radius of a sphere about `centre` holding it.
    pub radius: f32,
    /// Unit normal (its polygon's).
    pub normal: Vec3,
}

impl Node {
    /// Whether it is a single element.
    #[must_use]
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.child_count == 0
    }

    /// Its children's indices.
    #[must_use]
    #[inline]
    pub fn child_range(&self) -> std::ops::Range<usize> {
        if self.is_leaf() {
            0..0
        } else {
            self.children as usize..self.children as usize + usize::from(self.child_count)
        }
    }
}

/// The quadtrees of every polygon of a [`PatchMesh`].
#[derive(Clone, Debug, Default)]
pub struct ElementHierarchy {
    /// All nodes; a polygon's are contiguous, its root first.
    pub nodes: Vec<Node>,
    /// The root of each polygon.
    pub roots: Vec<u32>,
    /// Elements in leaf order (a node's are `order[first..first + count]`).
    pub order: Vec<u32>,
    /// `prefix[i]` = the area of `order[..i]`, m^2 (f64: a sum of up to 10^5 small areas).
    pub prefix: Vec<f64>,
    /// The leaf node of each element.
    pub leaf_of_element: Vec<u32>,
}

impl ElementHierarchy {
    /// The hierarchy of `mesh`'s polygons down to its elements.
    #[must_use]
    pub fn new(mesh: &PatchMesh) -> Self {
        let mut h = Self {
            leaf_of_element: vec![0; mesh.element_count()],
            ..Self::default()
        };
        for (p, polygon) in mesh.polygons.iter().enumerate() {
            let first = polygon.first_element;
            match polygon.grid {
                Grid::Quad { nu, nv, .. } => {
                    let root = h.push(mesh, p as u32);
                    h.roots.push(root);
                    h.build_quad(mesh, root, p as u32, (nu, nv), [0, nu, 0, nv]);
                }
                Grid::Triangle { n, .. } => {
                    let elements: Vec<u32> = (first..first + n * n).collect();
                    let root = h.push(mesh, p as u32);
                    h.roots.push(root);
                    h.build_group(mesh, root, p as u32, elements);
                    // The whole triangle's outline.
                    let base = polygon.first_vertex;
                    let corner = |i: u32, j: u32| {
                        mesh.positions[(base + super::meshing::triangle_vertex(n, i, j)) as usize]
                    };
                    let node = &mut h.nodes[root as usize];
                    node.corners = [corner(0, 0), corner(n, 0), corner(0, n), Vec3::ZERO];
                    node.corner_count = 3;
                }
            }
        }
        h.prefix = Vec::with_capacity(h.order.len() + 1);
        let mut sum = 0.0f64;
        h.prefix.push(0.0);
        for &e in &h.order {
            sum += f64::from(mesh.element_area[e as usize]);
            h.prefix.push(sum);
        }
        h
    }

    /// Bytes it holds.
    #[must_use]
    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
            + (self.roots.len() + self.order.len() + self.leaf_of_element.len()) * 4
            + self.prefix.len() * 8
    }

    fn push(&mut self, mesh: &PatchMesh, polygon: u32) -> u32 {
        self.nodes.push(Node {
            polygon,
            first: self.order.len() as u32,
            count: 0,
            children: LEAF,
            child_count: 0,
            corner_count: 0,
            corners: [Vec3::ZERO; 4],
            area: 0.0,
            centre: Vec3::ZERO,
            radius: 0.0,
            normal: mesh.polygons[polygon as usize].normal,
        });
        self.nodes.len() as u32 - 1
    }

    /// A leaf: one element, its own outline.
    fn make_leaf(&mut self, mesh: &PatchMesh, node: u32, element: u32) {
        self.leaf_of_element[element as usize] = node;
        self.nodes[node as usize].first = self.order.len() as u32;
        self.order.push(element);
        let c = mesh.element_corners[element as usize];
        let count = if c[3] == NO_CORNER { 3 } else { 4 };
        let mut corners = [Vec3::ZERO; 4];
        for k in 0..count {
            corners[k] = mesh.positions[c[k] as usize];
        }
        let n = &mut self.nodes[node as usize];
        n.count = 1;
        n.corner_count = count as u8;
        n.corners = corners;
        n.area = mesh.element_area[element as usize];
        n.centre = mesh.element_centre[element as usize];
        n.radius = corners[..count]
            .iter()
            .map(|p| (*p - n.centre).length())
            .fold(0.0, f32::max);
    }

    /// Area, centroid and bounding radius from the children (already built).
    fn close(&mut self, node: u32) {
        let range = self.nodes[node as usize].child_range();
        let (mut area, mut weighted) = (0.0f64, glam::DVec3::ZERO);
        for c in range.clone() {
            let n = &self.nodes[c];
            area += f64::from(n.area);
            weighted += n.centre.as_dvec3() * f64::from(n.area);
        }
        let centre = if area > 0.0 {
            (weighted / area).as_vec3()
        } else {
            self.nodes[range.start].centre
        };
        let radius = range
            .clone()
            .map(|c| (self.nodes[c].centre - centre).length() + self.nodes[c].radius)
            .fold(0.0, f32::max);
        let first = self.nodes[range.start].first;
        let count = range.map(|c| self.nodes[c].count).sum();
        let n = &mut self.nodes[node as usize];
        (n.area, n.centre, n.radius, n.first, n.count) =
            (area as f32, centre, radius, first, count);
    }

    /// The element rectangle `[i0, i1) x [j0, j1)` of a quad polygon's grid.
    fn build_quad(
        &mut self,
        mesh: &PatchMesh,
        node: u32,
        polygon: u32,
        (nu, nv): (u32, u32),
        [i0, i1, j0, j1]: [u32; 4],
    ) {
        let poly = &mesh.polygons[polygon as usize];
        let vertex =
            |i: u32, j: u32| mesh.positions[(poly.first_vertex + j * (nu + 1) + i) as usize];
        let corners = [
            vertex(i0, j0),
            vertex(i1, j0),
            vertex(i1, j1),
            vertex(i0, j1),
        ];
        if i1 - i0 == 1 && j1 - j0 == 1 {
            self.make_leaf(mesh, node, poly.first_element + j0 * nu + i0);
            return;
        }
        // Cut an axis in two unless it is one element or under half the other's length.
        let (lu, lv) = (
            (corners[1] - corners[0]).length(),
            (corners[3] - corners[0]).length(),
        );
        let cut_u = i1 - i0 > 1 && (lu >= 0.5 * lv || j1 - j0 == 1);
        let cut_v = j1 - j0 > 1 && (lv >= 0.5 * lu || i1 - i0 == 1);
        let us: &[[u32; 2]] = &if cut_u {
            let m = (i0 + i1) / 2;
            vec![[i0, m], [m, i1]]
        } else {
            vec![[i0, i1]]
        };
        let vs: &[[u32; 2]] = &if cut_v {
            let m = (j0 + j1) / 2;
            vec![[j0, m], [m, j1]]
        } else {
            vec![[j0, j1]]
        };
        let first = self.nodes.len() as u32;
        let mut cells = Vec::with_capacity(4);
        for v in vs {
            for u in us {
                self.push(mesh, polygon);
                cells.push([u[0], u[1], v[0], v[1]]);
            }
        }
        {
            let n = &mut self.nodes[node as usize];
            n.children = first;
            n.child_count = cells.len() as u8;
            n.corners = corners;
            n.corner_count = 4;
        }
        for (k, cell) in cells.into_iter().enumerate() {
            self.build_quad(mesh, first + k as u32, polygon, (nu, nv), cell);
        }
        self.close(node);
    }

    /// A group of a triangle polygon's elements, cut at the median of their centres along the
    /// longer axis of their bounds, then each half the same way (four children).
    fn build_group(&mut self, mesh: &PatchMesh, node: u32, polygon: u32, mut elements: Vec<u32>) {
        if elements.len() == 1 {
            self.make_leaf(mesh, node, elements[0]);
            return;
        }
        let mut halves = vec![];
        for part in split_at_median(mesh, &mut elements) {
            if part.len() > 1 {
                let mut part = part.to_vec();
                for q in split_at_median(mesh, &mut part) {
                    halves.push(q.to_vec());
                }
            } else {
                halves.push(part.to_vec());
            }
        }
        let first = self.nodes.len() as u32;
        for _ in &halves {
            self.push(mesh, polygon);
        }
        {
            let n = &mut self.nodes[node as usize];
            n.children = first;
            n.child_count = halves.len() as u8;
        }
        for (k, part) in halves.into_iter().enumerate() {
            self.build_group(mesh, first + k as u32, polygon, part);
        }
        self.close(node);
    }

    /// A point of node `n` from three numbers in [0, 1): `u` picks the element by area (so
    /// stratified `u` stratify the node), `(v, w)` the point in it (area-uniform in a
    /// triangle, bilinear in a quad).
    #[must_use]
    pub fn point(&self, mesh: &PatchMesh, n: &Node, u: f32, v: f32, w: f32) -> Vec3 {
        let element = if n.count == 1 {
            self.order[n.first as usize]
        } else {
            let (lo, hi) = (n.first as usize, (n.first + n.count) as usize);
            let target = self.prefix[lo] + f64::from(u) * (self.prefix[hi] - self.prefix[lo]);
            // The first element whose running area passes the target.
            let k = self.prefix[lo + 1..=hi].partition_point(|&s| s < target);
            self.order[(lo + k).min(hi - 1)]
        };
        let c = mesh.element_corners[element as usize];
        let p = |k: usize| mesh.positions[c[k] as usize];
        if c[3] == NO_CORNER {
            let s = v.sqrt();
            p(0) * (1.0 - s) + p(1) * (s * (1.0 - w)) + p(2) * (s * w)
        } else {
            let bottom = p(0) + (p(1) - p(0)) * v;
            let top = p(3) + (p(2) - p(3)) * v;
            bottom + (top - bottom) * w
        }
    }

    /// Per node, the area-weighted mean of `element` (one value per element) over it.
    #[must_use]
    pub fn pull(&self, element: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0f32; self.nodes.len()];
        for i in (0..self.nodes.len()).rev() {
            let n = &self.nodes[i];
            out[i] = if n.is_leaf() {
                element[self.order[n.first as usize] as usize]
            } else {
                let sum: f64 = n
                    .child_range()
                    .map(|c| f64::from(out[c]) * f64::from(self.nodes[c].area))
                    .sum();
                (sum / f64::from(n.area).max(f64::MIN_POSITIVE)) as f32
            };
        }
        out
    }

    /// Checks the invariants: every element under exactly one leaf, children after their
    /// parent and inside its polygon, areas the sums of the children's. For tests.
    pub fn validate(&self, mesh: &PatchMesh) -> Result<(), String> {
        let mut seen = vec![false; mesh.element_count()];
        for &e in &self.order {
            if std::mem::replace(&mut seen[e as usize], true) {
                return Err(format!("element {e} under two leaves"));
            }
        }
        if seen.iter().any(|s| !s) {
            return Err("an element under no leaf".into());
        }
        for (i, n) in self.nodes.iter().enumerate() {
            let mut area = 0.0f64;
            for c in n.child_range() {
                let child = &self.nodes[c];
                if c <= i || child.polygon != n.polygon {
                    return Err(format!("node {i}: child {c} out of order or polygon"));
                }
                if child.first < n.first || child.first + child.count > n.first + n.count {
                    return Err(format!("node {i}: child {c}'s elements outside it"));
                }
                area += f64::from(child.area);
            }
            if !n.is_leaf() && (area - f64::from(n.area)).abs() > 1e-4 * area.max(1e-30) {
                return Err(format!("node {i}: area {} but children {area}", n.area));
            }
        }
        Ok(())
    }
}

/// Sorts `elements` by their centres along the longer axis of their bounds and returns the two
/// halves.
fn split_at_median<'a>(mesh: &PatchMesh, elements: &'a mut [u32]) -> [&'a [u32]; 2] {
    let (lo, hi) = elements
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &e| {
            let c = mesh.element_centre[e as usize];
            (lo.min(c), hi.max(c))
        });
    let d = hi - lo;
    let axis = if d.x >= d.y && d.x >= d.z {
        0
    } else if d.y >= d.z {
        1
    } else {
        2
    };
    elements.sort_by(|&a, &b| {
        mesh.element_centre[a as usize][axis]
            .total_cmp(&mesh.element_centre[b as usize][axis])
            .then(a.cmp(&b))
    });
    let (a, b) = elements.split_at(elements.len() / 2);
    [a, b]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::radiosity::meshing::mesh_surfaces;
    use crate::radiosity::meshing::tests::batch;

    #[test]
    fn every_element_is_under_one_leaf_and_samples_stay_on_their_node() {
        let quad = vec![
            [
                Vec3::ZERO,
                Vec3::new(3.0, 0.0, 0.0),
                Vec3::new(3.0, 1.0, 0.0),
            ],
            [
                Vec3::ZERO,
                Vec3::new(3.0, 1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
        ];
        let triangle = vec![[
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 2.0, 1.0),
            Vec3::new(2.0, 0.0, 1.0),
        ]];
        let mesh = mesh_surfaces(&batch(&[quad, triangle]), 0.25, 0.25);
        let h = ElementHierarchy::new(&mesh);
        h.validate(&mesh).expect("valid");
        assert_eq!(h.roots.len(), mesh.polygons.len());
        let total: f32 = mesh.element_area.iter().sum();
        let roots: f32 = h.roots.iter().map(|&r| h.nodes[r as usize].area).sum();
        assert!((roots / total - 1.0).abs() < 1e-5, "{roots} vs {total}");
        for n in &h.nodes {
            for k in 0..8 {
                let u = (k as f32 + 0.5) / 8.0;
                let p = h.point(&mesh, n, u, 0.3, 0.7);
                assert!(
                    (p - n.centre).length() <= n.radius * (1.0 + 1e-4) + 1e-6,
                    "sample {p} outside the node's sphere ({}, {})",
                    n.centre,
                    n.radius
                );
            }
        }
        // The 3 x 1 quad is cut along its length first: the root's children are 2 by 1.
        let root = &h.nodes[h.roots[0] as usize];
        assert_eq!(root.child_count, 2);
    }
}
