//! Progressive refinement (Cohen, Chen, Wallace and Greenberg 1988; FvDFH 16.13.3): instead of
//! gathering, shoot the unshot radiosity of the patch with the most unshot power `dB_i A_i`:
//! every patch j receives `dRad = rho_j dB_i F_ji` (the column of the gathering matrix), adds it
//! to `B_j` and `dB_j`, and `dB_i` becomes 0. Intermediate solutions are displayed with the
//! ambient term.
//!
//! Shooting keeps `B = E + rho F (B - dB)`, so the residual is `rho F dB`; it is measured every
//! `n / 4` shots (a matrix-vector product) and at the observer's steps.

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::{
    DivergenceWatch, RadiosityEquation, Solution, Status, Step, Stopping, narrow, norm, power,
    widen,
};

/// Patches above which one shot's column update runs in parallel.
const PARALLEL_SHOT: usize = 8192;

/// The ambient term of Cohen et al. 1988: the unshot power spread uniformly, with the
/// interreflection factor `R = 1 / (1 - rho_avg)`, per channel. Add `rho_i * ambient` to `B_i`
/// when displaying an intermediate solution.
#[must_use]
pub fn ambient_term(area: &[f32], reflectance: &[Vec3], unshot: &[DVec3]) -> DVec3 {
    let total: f64 = area.iter().map(|&a| f64::from(a)).sum();
    if total <= 0.0 {
        return DVec3::ZERO;
    }
    let (mut rho, mut db) = (DVec3::ZERO, DVec3::ZERO);
    for i in 0..area.len() {
        let a = f64::from(area[i]);
        rho += reflectance[i].as_dvec3() * a;
        db += unshot[i] * a;
    }
    let rho_avg = rho / total;
    let r = (DVec3::ONE - rho_avg).max(DVec3::splat(1e-6)).recip();
    db / total * r
}

/// Solves by progressive refinement from `B = dB = E`. `observe` is called at shot 0, at shots
/// 1, 2, 4, 8, ... and at the end; `record_every` adds a call every that many shots (0: none).
pub fn solve_progressive(
    eq: &RadiosityEquation,
    stop: &Stopping,
    record_every: u64,
    observe: &mut dyn FnMut(&Step),
) -> Solution {
    let n = eq.len();
    if eq.emission_norm() == 0.0 {
        return Solution::black(n);
    }
    let f = eq.form_factors;
    let mut b = widen(eq.emission);
    let mut db = widen(eq.emission);
    let emitted = eq.emitted_power();
    let check_every = (n as u64 / 4).max(1);
    let mut scratch = Vec::new();
    let mut watch = DivergenceWatch::default();
    let measure = |db: &[DVec3], scratch: &mut Vec<DVec3>| {
        // r = rho F dB.
        eq.gather(db, scratch);
        for (s, rho) in scratch.iter_mut().zip(eq.reflectance) {
            *s *= rho.as_dvec3();
        }
        norm(scratch) / eq.emission_norm()
    };
    let unshot_of = |db: &[DVec3]| power(eq.area, db) / emitted;
    let mut residual = measure(&db, &mut scratch);
    observe(&Step {
        iteration: 0,
        residual: Some(residual),
        unshot: unshot_of(&db),
        radiosity: &b,
        unshot_radiosity: &db,
    });
    let mut next_record = 1u64;
    let mut last_observed = Some(0u64);
    let mut k = 0u64;
    let status = loop {
        if residual <= stop.tolerance {
            break Status::Converged;
        }
        if let Some(status) = stop.limit_reached(k) {
            break status;
        }
        // Choose the patch with the most unshot power dB_i A_i.
        let mut shooter = 0;
        let mut most = f64::NEG_INFINITY;
        for (i, (d, a)) in db.iter().zip(eq.area).enumerate() {
            let p = (d.x + d.y + d.z) * f64::from(*a);
            if p > most {
                most = p;
                shooter = i;
            }
        }
        if !most.is_finite() {
            break Status::Diverged;
        }
        if most <= 0.0 {
            // Nothing left to shoot: the residual rho F dB is 0.
            break Status::Converged;
        }
        // Shoot: dRad_j = rho_j dB_i F_ji to every patch j.
        let shot = db[shooter];
        db[shooter] = DVec3::ZERO;
        let cols = f.cols;
        let receive = |j: usize, bj: &mut DVec3, dbj: &mut DVec3| {
            let d = eq.reflectance[j].as_dvec3() * shot * f64::from(f.data[j * cols + shooter]);
            *bj += d;
            *dbj += d;
        };
        if n >= PARALLEL_SHOT {
            b.par_iter_mut()
                .zip(db.par_iter_mut())
                .enumerate()
                .for_each(|(j, (bj, dbj))| receive(j, bj, dbj));
        } else {
            for (j, (bj, dbj)) in b.iter_mut().zip(db.iter_mut()).enumerate() {
                receive(j, bj, dbj);
            }
        }
        k += 1;
        let record = k == next_record || (record_every > 0 && k.is_multiple_of(record_every));
        let check = k.is_multiple_of(check_every);
        if record || check {
            residual = measure(&db, &mut scratch);
            if watch.diverged(residual) {
                break Status::Diverged;
            }
        }
        if record {
            if k == next_record {
                next_record *= 2;
            }
            observe(&Step {
                iteration: k,
                residual: Some(residual),
                unshot: unshot_of(&db),
                radiosity: &b,
                unshot_radiosity: &db,
            });
            last_observed = Some(k);
        }
    };
    residual = measure(&db, &mut scratch);
    // The last state, unless the loop just reported it.
    if last_observed != Some(k) {
        observe(&Step {
            iteration: k,
            residual: Some(residual),
            unshot: unshot_of(&db),
            radiosity: &b,
            unshot_radiosity: &db,
        });
    }
    Solution {
        radiosity: narrow(&b),
        unshot: narrow(&db),
        iterations: k,
        residual,
        status,
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::cube;
    use super::*;

    #[test]
    fn shooting_converges_on_the_cube_and_the_ambient_term_fills_the_gap() {
        let (f, a, rho, e) = cube(0.5, 1.0);
        let eq = RadiosityEquation {
            form_factors: &f,
            area: &a,
            reflectance: &rho,
            emission: &e,
        };
        let stop = Stopping {
            tolerance: 1e-6,
            max_iterations: 100_000,
            deadline: None,
        };
        let s = solve_progressive(&eq, &stop, 0, &mut |_| {});
        assert_eq!(s.status, Status::Converged);
        for b in &s.radiosity {
            assert!((b.x - 2.0).abs() < 1e-4, "{b}");
        }
        // At the start, B = E = 1 and the ambient term makes up the rest: 1 + 0.5 * 2 = 2.
        let amb = ambient_term(&a, &rho, &widen(&e));
        assert!((1.0 + 0.5 * amb.x - 2.0).abs() < 1e-5, "{amb}");
    }
}
