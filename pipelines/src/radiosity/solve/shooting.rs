//! Progressive refinement as Cohen, Chen, Wallace and Greenberg (1988) wrote it: no form-factor
//! matrix. Each shot computes the one row it needs (a hemicube over the shooting patch, or a
//! ray-cast column), sends the patch's unshot radiosity to every element and forgets the row,
//! so memory is O(elements) and the first image comes after one hemicube, not after n.
//!
//! Patches shoot, elements receive (substructuring): patch p with unshot power
//! `U_p = sum_{e in p} dB_e A_e` gives element e `dB_e += rho_e U_p F_pe / A_e`, with `F_pe` the
//! hemicube's patch-to-element factor (reciprocity: `A_p F_pe = A_e F_ep`), or
//! `dB_e += rho_e (U_p / A_p) F_ep` from the ray-cast column. Shooting keeps
//! `B = E + rho F (B - dB)`; with no matrix to measure `rho F dB`, the stopping figure is the
//! unshot fraction `sum U_p / sum A_e E_e`, which bounds it (row sums at most 1, rho at most 1).

use std::ops::Range;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::{Solution, Status, Step, Stopping, narrow, power};

/// Elements above which one shot's update runs in parallel.
const PARALLEL_SHOT: usize = 8192;

/// How a shot's factors come: `F_pe` for every element from patch p (a hemicube), or `F_ep`
/// (the column of the element-to-patch matrix, ray cast).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShotFactors {
    /// The row holds `F_pe`, patch to element: scale by `A_p / A_e` (reciprocity).
    FromPatch,
    /// The row holds `F_ep`, element to patch.
    ToPatch,
}

/// The system over elements grouped into patches, without form factors.
#[derive(Clone, Copy, Debug)]
pub struct ShootingSystem<'a> {
    /// `A_e`, m^2.
    pub element_area: &'a [f32],
    /// `rho_e`.
    pub element_reflectance: &'a [Vec3],
    /// `E_e`.
    pub element_emission: &'a [Vec3],
    /// The patch of each element.
    pub element_patch: &'a [u32],
    /// `A_p`, m^2.
    pub patch_area: &'a [f32],
}

/// What [`solve_shooting`] returns: the patch solution (area-weighted from the elements, for
/// the `Patch` components and the report) and the element radiosities it was made from.
#[derive(Clone, Debug, PartialEq)]
pub struct ShootingSolution {
    /// Per patch; `residual` is the unshot fraction.
    pub patches: Solution,
    /// `B_e`.
    pub element_radiosity: Vec<Vec3>,
    /// `dB_e`.
    pub element_unshot: Vec<Vec3>,
}

/// Area-weighted patch values from element values.
pub(crate) fn patch_mean(sys: &ShootingSystem, x: &[DVec3]) -> Vec<Vec3> {
    let mut out = vec![DVec3::ZERO; sys.patch_area.len()];
    for (e, &p) in sys.element_patch.iter().enumerate() {
        out[p as usize] += x[e] * f64::from(sys.element_area[e]);
    }
    out.iter()
        .zip(sys.patch_area)
        .map(|(v, &a)| (*v / f64::from(a).max(f64::MIN_POSITIVE)).as_vec3())
        .collect()
}

/// Shoots from `B = dB = E` until the unshot fraction is at most `stop.tolerance`, or a cap.
/// `row(p, out)` writes the factors of patch p's shot into `out` (one per element, zeroed),
/// as `factors` says. `observe` sees element radiosities at shot 0, at shots 1, 2, 4, ..., every
/// `record_every` shots (0: never) and at the end.
pub fn solve_shooting(
    sys: &ShootingSystem,
    factors: ShotFactors,
    stop: &Stopping,
    record_every: u64,
    row: &mut dyn FnMut(usize, &mut [f32]),
    observe: &mut dyn FnMut(&Step),
) -> ShootingSolution {
    let (ne, np) = (sys.element_area.len(), sys.patch_area.len());
    let mut b: Vec<DVec3> = sys.element_emission.iter().map(|e| e.as_dvec3()).collect();
    let mut db = b.clone();
    let emitted = power(sys.element_area, sys.element_emission);
    // The elements of each patch, contiguous: element_patch is sorted by patch in meshing,
    // but a permutation keeps this independent of that.
    let mut order: Vec<u32> = (0..ne as u32).collect();
    order.sort_by_key(|&e| sys.element_patch[e as usize]);
    let mut members: Vec<Range<usize>> = vec![0..0; np];
    let mut at = 0;
    for (p, m) in members.iter_mut().enumerate() {
        let start = at;
        while at < ne && sys.element_patch[order[at] as usize] as usize == p {
            at += 1;
        }
        *m = start..at;
    }
    // Unshot power per patch.
    let mut unshot = vec![DVec3::ZERO; np];
    for e in 0..ne {
        unshot[sys.element_patch[e] as usize] += db[e] * f64::from(sys.element_area[e]);
    }
    let fraction = |unshot: &[DVec3]| {
        if emitted > 0.0 {
            unshot.iter().map(|u| u.x + u.y + u.z).sum::<f64>() / emitted
        } else {
            0.0
        }
    };
    let finish =
        |b: &[DVec3], db: &[DVec3], k: u64, residual: f64, status: Status| ShootingSolution {
            patches: Solution {
                radiosity: patch_mean(sys, b),
                unshot: patch_mean(sys, db),
                iterations: k,
                residual,
                status,
            },
            element_radiosity: narrow(b),
            element_unshot: narrow(db),
        };
    if emitted <= 0.0 {
        return finish(&b, &db, 0, 0.0, Status::Converged);
    }
    let mut residual = fraction(&unshot);
    observe(&Step {
        iteration: 0,
        residual: Some(residual),
        unshot: residual,
        radiosity: &b,
        unshot_radiosity: &db,
    });
    let mut f = vec![0.0f32; ne];
    let mut next_record = 1u64;
    let mut last_observed = 0u64;
    let mut k = 0u64;
    let status = loop {
        if residual <= stop.tolerance {
            break Status::Converged;
        }
        if let Some(status) = stop.limit_reached(k) {
            break status;
        }
        // The patch with the most unshot power.
        let (shooter, most) = unshot.iter().map(|u| u.x + u.y + u.z).enumerate().fold(
            (0, f64::NEG_INFINITY),
            |best, (p, x)| {
                if x > best.1 { (p, x) } else { best }
            },
        );
        if !most.is_finite() {
            break Status::Diverged;
        }
        if most <= 0.0 {
            break Status::Converged;
        }
        let power_shot = unshot[shooter];
        unshot[shooter] = DVec3::ZERO;
        for &e in &order[members[shooter].clone()] {
            db[e as usize] = DVec3::ZERO;
        }
        f.iter_mut().for_each(|x| *x = 0.0);
        row(shooter, &mut f);
        // Received power rho_e U_p F_pe (or rho_e B_p A_e F_ep): what element e gains, times A_e.
        let a_p = f64::from(sys.patch_area[shooter]);
        let gain = |e: usize, fe: f32| -> DVec3 {
            let fe = f64::from(fe);
            let received = match factors {
                ShotFactors::FromPatch => power_shot * fe,
                ShotFactors::ToPatch => power_shot / a_p * fe * f64::from(sys.element_area[e]),
            };
            sys.element_reflectance[e].as_dvec3() * received
        };
        let update = |(e, ((be, dbe), fe)): (usize, ((&mut DVec3, &mut DVec3), &f32))| {
            if *fe > 0.0 {
                let d = gain(e, *fe) / f64::from(sys.element_area[e]).max(f64::MIN_POSITIVE);
                *be += d;
                *dbe += d;
            }
        };
        if ne >= PARALLEL_SHOT {
            b.par_iter_mut()
                .zip(db.par_iter_mut())
                .zip(f.par_iter())
                .enumerate()
                .for_each(update);
        } else {
            b.iter_mut()
                .zip(db.iter_mut())
                .zip(f.iter())
                .enumerate()
                .for_each(update);
        }
        // The receivers' patches gain the power, in element order (the same for any threads).
        for (e, &fe) in f.iter().enumerate() {
            if fe > 0.0 {
                unshot[sys.element_patch[e] as usize] += gain(e, fe);
            }
        }
        k += 1;
        residual = fraction(&unshot);
        let record = k == next_record || (record_every > 0 && k.is_multiple_of(record_every));
        if record {
            if k == next_record {
                next_record *= 2;
            }
            observe(&Step {
                iteration: k,
                residual: Some(residual),
                unshot: residual,
                radiosity: &b,
                unshot_radiosity: &db,
            });
            last_observed = k;
        }
    };
    // The last state, unless the loop just reported it.
    if k != 0 && last_observed != k {
        observe(&Step {
            iteration: k,
            residual: Some(residual),
            unshot: residual,
            radiosity: &b,
            unshot_radiosity: &db,
        });
    }
    finish(&b, &db, k, residual, status)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed unit cube of the solver tests, one element per face: shooting with the
    /// cube's rows converges to E / (1 - rho).
    #[test]
    fn shooting_the_cube_reaches_e_over_one_minus_rho() {
        let (opp, adj) = (0.199_824_9_f32, 0.200_043_78_f32);
        let factor = |i: usize, j: usize| {
            if i == j {
                0.0
            } else if i / 2 == j / 2 {
                opp
            } else {
                adj
            }
        };
        let area = [1.0f32; 6];
        let rho = [Vec3::splat(0.9); 6];
        let e = [Vec3::ONE; 6];
        let patch: Vec<u32> = (0..6).collect();
        let sys = ShootingSystem {
            element_area: &area,
            element_reflectance: &rho,
            element_emission: &e,
            element_patch: &patch,
            patch_area: &area,
        };
        let stop = Stopping {
            tolerance: 1e-7,
            max_iterations: 1_000_000,
            deadline: None,
        };
        for kind in [ShotFactors::FromPatch, ShotFactors::ToPatch] {
            let mut shots = 0;
            let s = solve_shooting(
                &sys,
                kind,
                &stop,
                0,
                &mut |p, out| {
                    shots += 1;
                    for (j, o) in out.iter_mut().enumerate() {
                        *o = factor(p, j);
                    }
                },
                &mut |_| {},
            );
            assert_eq!(s.patches.status, Status::Converged);
            assert_eq!(s.patches.iterations, shots);
            for b in &s.element_radiosity {
                // Row sums 0.99996: E / (1 - rho * sum) is what the rows give.
                let sum = f64::from(2.0 * adj + 2.0 * adj + opp);
                let exact = 1.0 / (1.0 - 0.9 * sum);
                assert!(
                    (f64::from(b.x) / exact - 1.0).abs() < 1e-5,
                    "{b} vs {exact}"
                );
            }
        }
    }
}
