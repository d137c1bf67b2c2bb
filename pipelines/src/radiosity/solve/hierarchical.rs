//! Solving over the links of hierarchical radiosity (Hanrahan, Salzman and Aupperle 1991):
//! Jacobi sweeps of gather and push-pull.
//!
//! A sweep gathers, for every node, `G_p = sum_links F_pq B_q` (the irradiance its links bring,
//! over pi); pushes each node's gathered light down to its leaves (a leaf receives the sum over
//! itself and its ancestors); sets `B_e = E_e + rho_e G_e` at the leaves (each element its own
//! rho and E); and pulls the radiosities up as area-weighted means. The residual of the
//! iterate is the sweep's change `||B' - B||_2 / ||E||_2` over the elements, the same figure the
//! matrix solvers stop at.

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::shooting::{ShootingSolution, ShootingSystem, patch_mean};
use super::{DivergenceWatch, Solution, Status, Step, Stopping, narrow, norm};
use crate::radiosity::hierarchy::ElementHierarchy;
use crate::radiosity::links::Links;

/// The hierarchical system: the hierarchy, its links and the elements' rho and E.
#[derive(Clone, Copy, Debug)]
pub struct HierarchicalSystem<'a> {
    /// The quadtrees.
    pub hierarchy: &'a ElementHierarchy,
    /// Their links, grouped by receiver.
    pub links: &'a Links,
    /// The elements grouped into patches (for the patch means the report shows).
    pub elements: ShootingSystem<'a>,
}

/// One sweep's push-pull from the nodes' gathered light `gathered` into the leaves' new
/// radiosities `out` (per element) and the nodes' `b` (pulled up).
fn push_pull(
    sys: &HierarchicalSystem,
    gathered: &[DVec3],
    down: &mut [DVec3],
    b: &mut [DVec3],
    out: &mut [DVec3],
) {
    let h = sys.hierarchy;
    // Push: parents come before their children.
    down.copy_from_slice(gathered);
    for i in 0..h.nodes.len() {
        let d = down[i];
        for c in h.nodes[i].child_range() {
            down[c] += d;
        }
    }
    // The leaves: B_e = E_e + rho_e G_e.
    let e = &sys.elements;
    for (element, o) in out.iter_mut().enumerate() {
        let leaf = h.leaf_of_element[element] as usize;
        *o = e.element_emission[element].as_dvec3()
            + e.element_reflectance[element].as_dvec3() * down[leaf];
        b[leaf] = *o;
    }
    // Pull: area-weighted means, children first.
    for i in (0..h.nodes.len()).rev() {
        let n = &h.nodes[i];
        if !n.is_leaf() {
            let mut sum = DVec3::ZERO;
            for c in n.child_range() {
                sum += b[c] * f64::from(h.nodes[c].area);
            }
            b[i] = sum / f64::from(n.area).max(f64::MIN_POSITIVE);
        }
    }
}

/// `G_p = sum F_pq B_q` for every node with links, receivers in parallel.
fn gather(links: &Links, b: &[DVec3], gathered: &mut [DVec3]) {
    gathered.iter_mut().for_each(|g| *g = DVec3::ZERO);
    let sums: Vec<DVec3> = links
        .groups
        .par_iter()
        .map(|&(_, start, end)| {
            links.links[start as usize..end as usize]
                .iter()
                .fold(DVec3::ZERO, |acc, l| {
                    acc + f64::from(l.form_factor) * b[l.source as usize]
                })
        })
        .collect();
    for (&(r, _, _), s) in links.groups.iter().zip(sums) {
        gathered[r as usize] = s;
    }
}

/// Jacobi sweeps from `B = E` until the relative residual is at most `stop.tolerance`, a limit,
/// or divergence. `observe` sees the element radiosities before each sweep.
pub fn solve_hierarchical(
    sys: &HierarchicalSystem,
    stop: &Stopping,
    observe: &mut dyn FnMut(&Step),
) -> ShootingSolution {
    let h = sys.hierarchy;
    let ne = sys.elements.element_area.len();
    let emission: Vec<DVec3> = sys
        .elements
        .element_emission
        .iter()
        .map(|e| e.as_dvec3())
        .collect();
    let e_norm = norm(&emission);
    let zeros = vec![DVec3::ZERO; ne];
    let finish = |b: &[DVec3], k: u64, residual: f64, status: Status| ShootingSolution {
        patches: Solution {
            radiosity: patch_mean(&sys.elements, b),
            unshot: vec![Vec3::ZERO; sys.elements.patch_area.len()],
            iterations: k,
            residual,
            status,
        },
        element_radiosity: narrow(b),
        element_unshot: vec![Vec3::ZERO; ne],
    };
    if e_norm == 0.0 {
        return finish(&emission, 0, 0.0, Status::Converged);
    }
    // B = E at the leaves, pulled up.
    let mut b_node = vec![DVec3::ZERO; h.nodes.len()];
    let (mut gathered, mut down) = (b_node.clone(), b_node.clone());
    let mut current = emission.clone();
    push_pull(sys, &b_node.clone(), &mut down, &mut b_node, &mut current);
    let mut next = zeros.clone();
    let mut watch = DivergenceWatch::default();
    let mut k = 0u64;
    loop {
        gather(sys.links, &b_node, &mut gathered);
        let mut b_next = b_node.clone();
        push_pull(sys, &gathered, &mut down, &mut b_next, &mut next);
        let change: Vec<DVec3> = next.iter().zip(&current).map(|(a, b)| *a - *b).collect();
        let residual = norm(&change) / e_norm;
        observe(&Step {
            iteration: k,
            residual: Some(residual),
            unshot: residual,
            radiosity: &current,
            unshot_radiosity: &zeros,
        });
        let status = stop.gathering_status(residual, &mut watch, k);
        if let Some(status) = status {
            return finish(&current, k, residual, status);
        }
        std::mem::swap(&mut current, &mut next);
        b_node = b_next;
        k += 1;
    }
}
