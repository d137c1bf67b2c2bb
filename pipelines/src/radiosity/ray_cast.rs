//! Ray-cast form factors (Wallace, Elmquist and Haines 1989; FvDFH 16.13.2): from points on
//! each receiving element to each source patch, the analytic point-to-polygon factor where the
//! pair is unoccluded, times the fraction of visibility rays that get through.
//!
//! With `samples` points per element, sample k at `x_k` contributes
//! `F_dA(x_k)-P_j * H(x_k, y_k)`, `y_k` a point on the source, and `F_ej` is their mean. One
//! sample is the element's centre; more are stratified (a Hammersley set) over the element. The
//! error against an exact patch-to-patch factor falls as the samples grow.

use glam::Vec3;
use rayon::prelude::*;

use super::form_factor::point_to_polygon;
use super::matrix::FormFactorMatrix;
use super::meshing::PatchMesh;

/// Radical inverse in base 2 (van der Corput).
#[inline]
fn radical_inverse(mut k: u32) -> f32 {
    k = k.reverse_bits();
    k as f32 * (1.0 / 4_294_967_296.0)
}

/// Sample `k` of `n` in the unit square (a shifted Hammersley set: stratified in u, n = 1 is
/// the centre).
#[inline]
pub(crate) fn unit_sample(k: u32, n: u32) -> (f32, f32) {
    let u = (k as f32 + 0.5) / n as f32;
    let v = (radical_inverse(k) + 0.5 / n as f32).fract();
    (u, v)
}

/// A point of a quad (bilinear) or triangle (`d` unused) at unit-square coordinates.
#[inline]
pub(crate) fn point_on(c: &[Vec3; 4], triangle: bool, (u, v): (f32, f32)) -> Vec3 {
    if triangle {
        // Square to triangle, area-uniform.
        let s = u.sqrt();
        c[0] * (1.0 - s) + c[1] * (s * (1.0 - v)) + c[2] * (s * v)
    } else {
        let bottom = c[0] + (c[1] - c[0]) * u;
        let top = c[3] + (c[2] - c[3]) * u;
        bottom + (top - bottom) * v
    }
}

/// Source point `k` of `samples` on patch `j` (its centre for one sample), the same for every
/// receiver.
#[inline]
fn source_point(mesh: &PatchMesh, j: usize, k: u32, samples: u32) -> Vec3 {
    if samples == 1 {
        mesh.patch_centre[j]
    } else {
        let tri = mesh.patch_corner_count[j] == 3;
        point_on(&mesh.patch_corners[j], tri, unit_sample(k, samples))
    }
}

/// The `samples` receiving points of element `e` (its centre for one).
fn receiving_points(mesh: &PatchMesh, e: usize, samples: u32) -> Vec<Vec3> {
    let (corners, tri) = mesh.element_outline(e);
    (0..samples)
        .map(|k| {
            if samples == 1 {
                mesh.element_centre[e]
            } else {
                point_on(&corners, tri, unit_sample(k, samples))
            }
        })
        .collect()
}

/// `F_ej` from element `e` (its `receivers`, normal `n_e`) to patch `j`: the mean over the
/// receiving points of the analytic point-to-polygon factor where the ray to a source point
/// is clear.
#[allow(clippy::too_many_arguments)]
fn element_to_patch<V>(
    mesh: &PatchMesh,
    e: usize,
    n_e: Vec3,
    receivers: &[Vec3],
    j: usize,
    samples: u32,
    offset: f32,
    unoccluded: &V,
) -> f32
where
    V: Fn(Vec3, Vec3) -> bool + Sync,
{
    if j == mesh.element_patch[e] as usize {
        return 0.0;
    }
    let n_j = mesh.patch_normal[j];
    let polygon = &mesh.patch_corners[j][..mesh.patch_corner_count[j] as usize];
    // The whole source below the receiver's horizon, or facing away: nothing.
    if polygon
        .iter()
        .all(|c| (*c - mesh.element_centre[e]).dot(n_e) <= 0.0)
    {
        return 0.0;
    }
    let mut sum = 0.0f32;
    for (k, x) in receivers.iter().enumerate() {
        // One-sided sources: the receiver must be in front of the source's plane.
        if (*x - polygon[0]).dot(n_j) <= 0.0 {
            continue;
        }
        let analytic = point_to_polygon(*x, n_e, polygon);
        if analytic <= 0.0 {
            continue;
        }
        // Decorrelate which source point each receiver sample aims at.
        let y = source_point(mesh, j, ((k + e) % samples as usize) as u32, samples);
        if unoccluded(*x + n_e * offset, y + n_j * offset) {
            sum += analytic;
        }
    }
    sum / samples as f32
}

/// The element-to-patch form factors `F_ej` of `mesh` by ray casting with `samples` points per
/// element (>= 1), rows in parallel. `unoccluded(a, b)` says whether the segment from a to b is
/// clear; its ends are lifted off their surfaces by `offset` metres along the normals.
#[must_use]
pub fn ray_cast_form_factors<V>(
    mesh: &PatchMesh,
    samples: u32,
    offset: f32,
    unoccluded: &V,
) -> FormFactorMatrix
where
    V: Fn(Vec3, Vec3) -> bool + Sync,
{
    let samples = samples.max(1);
    let (ne, np) = (mesh.element_count(), mesh.patch_count());
    let mut f = FormFactorMatrix::zeros(ne, np);
    f.data
        .par_chunks_mut(np.max(1))
        .enumerate()
        .for_each(|(e, row)| {
            let n_e = mesh.element_normal(e);
            let receivers = receiving_points(mesh, e, samples);
            for (j, out) in row.iter_mut().enumerate() {
                *out = element_to_patch(mesh, e, n_e, &receivers, j, samples, offset, unoccluded);
            }
        });
    f
}

/// One row of the ray-cast matrix, `F_ej` from element `e` to every patch, into `row` (one
/// entry per patch): the values [`ray_cast_form_factors`] would hold for `e`.
pub fn ray_cast_row<V>(
    mesh: &PatchMesh,
    e: usize,
    samples: u32,
    offset: f32,
    unoccluded: &V,
    row: &mut [f32],
) where
    V: Fn(Vec3, Vec3) -> bool + Sync,
{
    let samples = samples.max(1);
    let n_e = mesh.element_normal(e);
    let receivers = receiving_points(mesh, e, samples);
    for (j, out) in row.iter_mut().enumerate() {
        *out = element_to_patch(mesh, e, n_e, &receivers, j, samples, offset, unoccluded);
    }
}

/// One column of the ray-cast matrix, `F_ej` for every element `e` and the one patch `j`, into
/// `column` (one entry per element), elements in parallel: what progressive refinement needs
/// to shoot patch j without the matrix (the values [`ray_cast_form_factors`] would hold).
pub fn ray_cast_column<V>(
    mesh: &PatchMesh,
    j: usize,
    samples: u32,
    offset: f32,
    unoccluded: &V,
    column: &mut [f32],
) where
    V: Fn(Vec3, Vec3) -> bool + Sync,
{
    let samples = samples.max(1);
    column.par_iter_mut().enumerate().for_each(|(e, out)| {
        let n_e = mesh.element_normal(e);
        let polygon = &mesh.patch_corners[j][..mesh.patch_corner_count[j] as usize];
        // Cheap rejections before the receiving points are made.
        let below = polygon
            .iter()
            .all(|c| (*c - mesh.element_centre[e]).dot(n_e) <= 0.0);
        let behind =
            (mesh.element_centre[e] - polygon[0]).dot(mesh.patch_normal[j]) <= 0.0 && samples == 1;
        *out = if below || behind || j == mesh.element_patch[e] as usize {
            0.0
        } else {
            let receivers = receiving_points(mesh, e, samples);
            element_to_patch(mesh, e, n_e, &receivers, j, samples, offset, unoccluded)
        };
    });
}
