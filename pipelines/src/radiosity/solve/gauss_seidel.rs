//! Gauss-Seidel iteration (FvDFH 16.13.1): patch i gathers using the radiosities already updated
//! in this sweep, `B_i = (E_i + rho_i sum_{j != i} F_ij B_j) / (1 - rho_i F_ii)`. Sequential by
//! nature within a sweep; the residual after it is measured with the rows in parallel.

use glam::DVec3;

use super::{RadiosityEquation, Solution, Step, Stopping, dot_row, iterate_sweeps};

/// Solves by Gauss-Seidel from `B = E`, calling `observe` after every sweep.
pub fn solve_gauss_seidel(
    eq: &RadiosityEquation,
    stop: &Stopping,
    observe: &mut dyn FnMut(&Step),
) -> Solution {
    let f = eq.form_factors;
    // One sweep, in place.
    iterate_sweeps(eq, stop, observe, |b, _| {
        for i in 0..b.len() {
            let row = f.row(i);
            let fii = f64::from(row[i]);
            let rho = eq.reflectance[i].as_dvec3();
            let gathered = dot_row(row, b) - fii * b[i];
            b[i] = (eq.emission[i].as_dvec3() + rho * gathered) / (DVec3::ONE - rho * fii);
        }
    })
}

#[cfg(test)]
mod tests {
    use super::super::tests::cube;
    use super::super::{Status, solve_jacobi};
    use super::*;

    #[test]
    fn fewer_sweeps_than_jacobi_on_the_cube() {
        let (f, a, rho, e) = cube(0.9, 1.0);
        let eq = RadiosityEquation {
            form_factors: &f,
            area: &a,
            reflectance: &rho,
            emission: &e,
        };
        let stop = Stopping {
            tolerance: 1e-4,
            max_iterations: 10_000,
            deadline: None,
        };
        let gs = solve_gauss_seidel(&eq, &stop, &mut |_| {});
        let j = solve_jacobi(&eq, &stop, &mut |_| {});
        assert_eq!(gs.status, Status::Converged);
        assert!(
            gs.iterations < j.iterations,
            "{} vs {}",
            gs.iterations,
            j.iterations
        );
        for b in &gs.radiosity {
            assert!((b.x - 10.0).abs() < 1e-2, "{b}");
        }
    }
}
