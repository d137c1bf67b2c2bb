//! Vertex radiosities for Gouraud display (FvDFH 16.13.1, fig. 16.67): at a vertex inside a
//! surface, the average of the elements around it (`B_e = (B_1 + B_2 + B_3 + B_4) / 4`); at a
//! vertex on a surface's boundary, the chapter's extrapolation from the nearest interior vertex,
//! `B_b = B_1 + B_2 - B_e` on an edge and `B_a = 2 B_1 - B_e` at a corner, clamped at 0.
//!
//! "Around" never crosses a crease: elements of another object, or whose normal turns by more
//! than the crease angle, are another surface. A polygon's boundary that continues smoothly into
//! a neighbour polygon (the facets of a sphere) is not a surface boundary: the average runs over
//! both sides; a D0 line where another surface touches the polygon (`discontinuity`) is a
//! boundary. Triangle grids (`n^2` similar triangles) extrapolate the same way from their
//! elements: with `U(i, j)` the upward element at grid cell (i, j) and `D(i, j)` the downward one,
//! an edge vertex takes `B_b = B_U + B_U' - B_D` (the two upward elements on the edge and the
//! downward one between them), a corner `B_a = 2 B_U - B_D` (its element and the downward one
//! diagonally inward); both are exact for radiosity linear over the surface, as the chapter's
//! rules are on quads.

use std::collections::HashMap;

use glam::Vec3;

use super::meshing::{Grid, NO_CORNER, PatchMesh};

/// The display mesh's vertex-to-element incidence, built once per meshing.
#[derive(Clone, Debug, Default)]
pub struct VertexNeighbourhood {
    /// Per display vertex, the elements averaged there (`start..end` into `elements`).
    pub range: Vec<(u32, u32)>,
    /// Element lists.
    pub elements: Vec<u32>,
    /// Whether the vertex is inside its surface (the elements close a full turn around it).
    pub interior: Vec<bool>,
}

/// Finds each vertex's elements within `crease_angle` radians of its polygon's normal, across
/// polygons of the same object meeting at the same point.
#[must_use]
pub fn vertex_neighbourhood(mesh: &PatchMesh, crease_angle: f32) -> VertexNeighbourhood {
    let nv = mesh.positions.len();
    // Elements at each display vertex (its own polygon), with the corner angle there.
    let mut at: Vec<Vec<(u32, f32)>> = vec![Vec::new(); nv];
    for (e, corners) in mesh.element_corners.iter().enumerate() {
        let m = if corners[3] == NO_CORNER { 3 } else { 4 };
        for k in 0..m {
            let v = corners[k] as usize;
            let p = mesh.positions[v];
            let a = mesh.positions[corners[(k + m - 1) % m] as usize] - p;
            let b = mesh.positions[corners[(k + 1) % m] as usize] - p;
            at[v].push((e as u32, a.angle_between(b)));
        }
    }
    // Vertices at the same point (bitwise: shared edges are cut at the same bits).
    let mut same: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
    for (v, p) in mesh.positions.iter().enumerate() {
        same.entry(p.to_array().map(f32::to_bits))
            .or_default()
            .push(v as u32);
    }
    let cos_crease = crease_angle.cos();
    let mut out = VertexNeighbourhood {
        range: Vec::with_capacity(nv),
        elements: Vec::new(),
        interior: Vec::with_capacity(nv),
    };
    for (v, p) in mesh.positions.iter().enumerate() {
        let polygon = &mesh.polygons[mesh.vertex_polygon[v] as usize];
        let start = out.elements.len() as u32;
        let mut turn = 0.0f32;
        for &w in &same[&p.to_array().map(f32::to_bits)] {
            let other = &mesh.polygons[mesh.vertex_polygon[w as usize] as usize];
            // Never across a crease, nor across a D0 line where another surface stands.
            let smooth = other.object == polygon.object
                && other.normal.dot(polygon.normal) >= cos_crease
                && !polygon.separated_from(other, *p);
            if smooth {
                for &(e, angle) in &at[w as usize] {
                    out.elements.push(e);
                    turn += angle;
                }
            }
        }
        out.range.push((start, out.elements.len() as u32));
        // A full turn (less a little for curvature and rounding) means inside the surface.
        out.interior.push(turn > std::f32::consts::TAU - 0.3);
    }
    out
}

/// Radiosity at every display vertex from the element radiosities `element_b`. A mesh whose
/// elements were split ([`super::subdivision`]) has no grids left: its vertices take the
/// leaves' rule ([`super::subdivision::leaf_vertex_radiosities`]).
#[must_use]
pub fn vertex_radiosities(
    mesh: &PatchMesh,
    around: &VertexNeighbourhood,
    element_b: &[Vec3],
) -> Vec<Vec3> {
    if !mesh.refinement.is_empty() {
        return super::subdivision::leaf_vertex_radiosities(mesh, around, element_b);
    }
    uniform_vertex_radiosities(mesh, mesh.positions.len(), around, element_b)
}

/// The chapter's rules on the uniform cut: its first `vertices` vertices, `element_b` per
/// element of its grids (`around` the cut's neighbourhood).
pub(super) fn uniform_vertex_radiosities(
    mesh: &PatchMesh,
    vertices: usize,
    around: &VertexNeighbourhood,
    element_b: &[Vec3],
) -> Vec<Vec3> {
    let average = |v: usize| {
        let (s, e) = around.range[v];
        if s == e {
            return Vec3::ZERO;
        }
        let sum: Vec3 = around.elements[s as usize..e as usize]
            .iter()
            .map(|&k| element_b[k as usize])
            .sum();
        sum / (e - s) as f32
    };
    let mut b: Vec<Vec3> = (0..vertices).map(average).collect();
    // Boundary vertices of quad grids: extrapolate from the interior vertex inward.
    for polygon in &mesh.polygons {
        let (nu, nv) = match polygon.grid {
            Grid::Quad { nu, nv, .. } => (nu, nv),
            Grid::Triangle { n, .. } => {
                extrapolate_triangle(polygon, n, around, element_b, &mut b);
                continue;
            }
        };
        if nu < 2 || nv < 2 {
            continue;
        }
        let vertex = |i: u32, j: u32| (polygon.first_vertex + j * (nu + 1) + i) as usize;
        let element = |i: u32, j: u32| element_b[(polygon.first_element + j * nu + i) as usize];
        for j in 0..=nv {
            for i in 0..=nu {
                let v = vertex(i, j);
                if around.interior[v] || (i > 0 && i < nu && j > 0 && j < nv) {
                    continue;
                }
                // The element column/row touching the vertex, and the interior vertex inward.
                let (ei, ii) = inward(i, nu);
                let (ej, jj) = inward(j, nv);
                let on_u_edge = i > 0 && i < nu;
                let on_v_edge = j > 0 && j < nv;
                let be = b[vertex(ii, jj)];
                let value = if on_u_edge {
                    // B_b = B_1 + B_2 - B_e, the two elements either side along u.
                    element(i - 1, ej) + element(i, ej) - be
                } else if on_v_edge {
                    element(ei, j - 1) + element(ei, j) - be
                } else {
                    // A corner: B_a = 2 B_1 - B_e.
                    2.0 * element(ei, ej) - be
                };
                b[v] = value;
            }
        }
    }
    for x in &mut b {
        *x = x.max(Vec3::ZERO);
        if !x.is_finite() {
            *x = Vec3::ZERO;
        }
    }
    b
}

/// A triangle grid's boundary vertices (those not inside their surface), extrapolated from the
/// elements: edges `B_U + B_U' - B_D`, corners `2 B_U - B_D` (see the module notes).
fn extrapolate_triangle(
    polygon: &super::meshing::Polygon,
    n: u32,
    around: &VertexNeighbourhood,
    element_b: &[Vec3],
    b: &mut [Vec3],
) {
    if n < 2 {
        return;
    }
    // Elements in `cut_triangle`'s order: row j holds U(0, j), D(0, j), U(1, j), ... U(n-j-1, j).
    let row = |j: u32| 2 * n * j - j * j;
    let up = |i: u32, j: u32| element_b[(polygon.first_element + row(j) + 2 * i) as usize];
    let down = |i: u32, j: u32| element_b[(polygon.first_element + row(j) + 2 * i + 1) as usize];
    let vertex =
        |i: u32, j: u32| (polygon.first_vertex + super::meshing::triangle_vertex(n, i, j)) as usize;
    let mut set = |i: u32, j: u32, value: Vec3| {
        let v = vertex(i, j);
        if !around.interior[v] {
            b[v] = value;
        }
    };
    // Corners.
    set(0, 0, 2.0 * up(0, 0) - down(0, 0));
    set(n, 0, 2.0 * up(n - 1, 0) - down(n - 2, 0));
    set(0, n, 2.0 * up(0, n - 1) - down(0, n - 2));
    for k in 1..n {
        // j = 0, i = 0, and the hypotenuse i + j = n.
        set(k, 0, up(k - 1, 0) + up(k, 0) - down(k - 1, 0));
        set(0, k, up(0, k - 1) + up(0, k) - down(0, k - 1));
        set(
            k,
            n - k,
            up(k - 1, n - k) + up(k, n - k - 1) - down(k - 1, n - k - 1),
        );
    }
}

/// For a grid coordinate on the boundary (0 or n), the element index touching it and the
/// vertex index one step inside; inside coordinates map to themselves.
#[inline]
fn inward(i: u32, n: u32) -> (u32, u32) {
    if i == 0 {
        (0, 1)
    } else if i == n {
        (n - 1, n - 1)
    } else {
        (i, i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::radiosity::meshing::mesh_surfaces;
    use crate::radiosity::meshing::tests::batch;

    #[test]
    fn linear_radiosity_is_reproduced_at_boundaries_and_clamped() {
        let w = batch(&[vec![
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
            ],
            [
                Vec3::ZERO,
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
        ]]);
        let m = mesh_surfaces(&w, 0.25, 0.25);
        let around = vertex_neighbourhood(&m, 0.5);
        // B = 1 + 2x at element centres: the chapter's rules give it exactly at every vertex.
        let eb: Vec<Vec3> = m
            .element_centre
            .iter()
            .map(|c| Vec3::splat(1.0 + 2.0 * c.x))
            .collect();
        let vb = vertex_radiosities(&m, &around, &eb);
        for (v, p) in m.positions.iter().enumerate() {
            assert!((vb[v].x - (1.0 + 2.0 * p.x)).abs() < 1e-5, "{p}: {}", vb[v]);
        }
        // A steep fall extrapolates below zero at the edge: clamped.
        let eb: Vec<Vec3> = m
            .element_centre
            .iter()
            .map(|c| Vec3::splat(0.1 - 0.4 * c.x.min(0.125)))
            .collect();
        let vb = vertex_radiosities(&m, &around, &eb);
        assert!(vb.iter().all(|b| b.min_element() >= 0.0));
    }

    #[test]
    fn triangle_grids_extrapolate_linear_radiosity_at_their_boundary() {
        // A lone triangle cut into 5^2 elements: B = 1 + 2x + 3y at element centroids is
        // reproduced at every vertex, boundary ones included (averaging there would be off).
        let w = batch(&[vec![[
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.2, 0.9, 0.0),
        ]]]);
        let m = mesh_surfaces(&w, 0.3, 0.3);
        assert!(matches!(m.polygons[0].grid, Grid::Triangle { n: 5, .. }));
        let around = vertex_neighbourhood(&m, 0.5);
        let f = |p: Vec3| 1.0 + 2.0 * p.x + 3.0 * p.y;
        let eb: Vec<Vec3> = m
            .element_centre
            .iter()
            .map(|c| Vec3::splat(f(*c)))
            .collect();
        let vb = vertex_radiosities(&m, &around, &eb);
        for (v, p) in m.positions.iter().enumerate() {
            assert!(
                (vb[v].x - f(*p)).abs() < 1e-4,
                "{p}: {} vs {}",
                vb[v],
                f(*p)
            );
        }
    }

    #[test]
    fn never_averaged_across_a_crease() {
        let floor = vec![
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, -1.0),
            ],
            [
                Vec3::ZERO,
                Vec3::new(1.0, 0.0, -1.0),
                Vec3::new(0.0, 0.0, -1.0),
            ],
        ];
        let wall = vec![
            [
                Vec3::new(0.0, 0.0, -1.0),
                Vec3::new(1.0, 0.0, -1.0),
                Vec3::new(1.0, 1.0, -1.0),
            ],
            [
                Vec3::new(0.0, 0.0, -1.0),
                Vec3::new(1.0, 1.0, -1.0),
                Vec3::new(0.0, 1.0, -1.0),
            ],
        ];
        let w = batch(&[[floor, wall].concat()]);
        let m = mesh_surfaces(&w, 0.5, 0.5);
        let around = vertex_neighbourhood(&m, 0.5);
        // Floor elements 1, wall elements 5: every floor vertex stays 1, every wall vertex 5.
        let eb: Vec<Vec3> = (0..m.element_count())
            .map(|e| {
                Vec3::splat(if m.element_normal(e).y > 0.5 {
                    1.0
                } else {
                    5.0
                })
            })
            .collect();
        let vb = vertex_radiosities(&m, &around, &eb);
        for (v, b) in vb.iter().enumerate() {
            let n = m.polygons[m.vertex_polygon[v] as usize].normal;
            let want = if n.y > 0.5 { 1.0 } else { 5.0 };
            assert!((b.x - want).abs() < 1e-5, "vertex {v}: {b}");
        }
    }
}
