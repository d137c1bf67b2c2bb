//! The share of each element's hemisphere that sees some surface, `sum_j F_ej`, by casting
//! rays: the ambient term's input ([`super::ambient`]) when no matrix is kept.
//!
//! `sum_j F_ej` is the element's mean, over its area, of the cosine-weighted fraction of
//! directions that meet a surface; so rays from stratified points of the element, in
//! cosine-distributed stratified directions, estimate it without bias. A hemicube per element
//! gave the same sum at the cost of a whole form-factor matrix (n hemicubes before the first
//! shot of progressive refinement: about 15 minutes at 10^5 elements on 2 cores); the rays
//! cost a few seconds there. A ray that meets the back of a one-sided surface is blocked too:
//! the environment does not shine through it.

use glam::Vec3;
use rayon::prelude::*;

use super::meshing::PatchMesh;
use super::ray_cast::{point_on, unit_sample};
use foley_engine::raster::sampling::{hash64, unit};

/// Rays per element: 16 x 16 direction strata, about 1% of the hemisphere's error where a
/// horizon crosses it (64 left about 2.5%), none where the sky is wholly open or closed. The
/// same count everywhere: stopping early where a first few rays agreed would miss small
/// openings and small occluders (a bias towards 0 or 1).
pub const OPENING_RAYS: u32 = 256;

/// `sum_j F_ej` for every element of `mesh` ([`OPENING_RAYS`] each), elements in parallel.
/// `blocked(origin, direction)` says whether a ray meets any surface; origins are lifted
/// `offset` metres off the element.
#[must_use]
pub fn seen_by_rays<B>(mesh: &PatchMesh, offset: f32, blocked: &B) -> Vec<f32>
where
    B: Fn(Vec3, Vec3) -> bool + Sync,
{
    (0..mesh.element_count())
        .into_par_iter()
        .map(|e| share_blocked(mesh, e, OPENING_RAYS, offset, blocked) as f32 / OPENING_RAYS as f32)
        .collect()
}

/// How many of `rays` (a square number: a grid of direction strata) from element `e` are
/// blocked.
fn share_blocked<B>(mesh: &PatchMesh, e: usize, rays: u32, offset: f32, blocked: &B) -> u32
where
    B: Fn(Vec3, Vec3) -> bool + Sync,
{
    let side = (rays as f32).sqrt().round() as u32;
    debug_assert_eq!(side * side, rays);
    let n = mesh.element_normal(e);
    let (tx, ty) = n.any_orthonormal_pair();
    let (corners, tri) = mesh.element_outline(e);
    let seed = hash64(e as u64 ^ 0x6f70_656e_696e_6773);
    let mut hits = 0u32;
    for k in 0..rays {
        let h = hash64(seed ^ u64::from(k));
        let (ju, jv) = (unit(h), unit(hash64(h)));
        // Direction strata on a grid, positions from a stride through the element's own
        // Hammersley set, so the two do not line up.
        let u = ((k % side) as f32 + ju) / side as f32;
        let v = ((k / side) as f32 + jv) / side as f32;
        let at = point_on(&corners, tri, unit_sample((k * 37 + 11) % rays, rays));
        // Cosine-distributed (Malley): a uniform point of the disk, lifted.
        let (r, phi) = (u.sqrt(), std::f32::consts::TAU * v);
        let up = (1.0 - u).max(0.0).sqrt();
        let d = tx * (r * phi.cos()) + ty * (r * phi.sin()) + n * up;
        if blocked(at + n * offset, d) {
            hits += 1;
        }
    }
    hits
}
