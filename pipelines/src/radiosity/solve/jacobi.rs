//! Jacobi iteration (FvDFH 16.13.1): every patch gathers from the previous iterate,
//! `B^(k+1) = E + rho F B^(k)`; rows in parallel.

use super::{RadiosityEquation, Solution, Step, Stopping, iterate_sweeps};

/// Solves by Jacobi iteration from `B = E`, calling `observe` after every sweep.
pub fn solve_jacobi(
    eq: &RadiosityEquation,
    stop: &Stopping,
    observe: &mut dyn FnMut(&Step),
) -> Solution {
    // The residual of the current iterate is exactly what the Jacobi step adds:
    // B <- E + rho F B = B + r.
    iterate_sweeps(eq, stop, observe, |b, r| {
        for (bi, ri) in b.iter_mut().zip(r) {
            *bi += *ri;
        }
    })
}

#[cfg(test)]
mod tests {
    use super::super::Status;
    use super::super::tests::cube;
    use super::*;

    #[test]
    fn closed_cube_reaches_e_over_one_minus_rho() {
        let (f, a, rho, e) = cube(0.9, 1.0);
        let eq = RadiosityEquation {
            form_factors: &f,
            area: &a,
            reflectance: &rho,
            emission: &e,
        };
        let stop = Stopping {
            tolerance: 1e-6,
            max_iterations: 10_000,
            deadline: None,
        };
        let s = solve_jacobi(&eq, &stop, &mut |_| {});
        assert_eq!(s.status, Status::Converged);
        for b in &s.radiosity {
            assert!((b.x - 10.0).abs() < 1e-3 * 10.0, "{b}");
        }
    }
}
