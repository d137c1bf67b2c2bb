//! Jacobi iteration (FvDFH 16.13.1): every patch gathers from the previous iterate,
//! `B^(k+1) = E + rho F B^(k)`; rows in parallel.

use glam::DVec3;

use super::{DivergenceWatch, RadiosityEquation, Solution, Status, Step, Stopping, narrow, widen};

/// Solves by Jacobi iteration from `B = E`, calling `observe` after every sweep.
pub fn solve_jacobi(
    eq: &RadiosityEquation,
    stop: &Stopping,
    observe: &mut dyn FnMut(&Step),
) -> Solution {
    let n = eq.len();
    if eq.emission_norm() == 0.0 {
        return Solution::black(n);
    }
    let mut b = widen(eq.emission);
    let zeros = vec![DVec3::ZERO; n];
    let (mut scratch, mut r) = (Vec::new(), Vec::new());
    let mut watch = DivergenceWatch::default();
    let mut k = 0;
    loop {
        // Residual of the current iterate; the Jacobi step adds exactly it.
        let (residual, unshot) = eq.residual(&b, &mut scratch, &mut r);
        observe(&Step {
            iteration: k,
            residual: Some(residual),
            unshot,
            radiosity: &b,
            unshot_radiosity: &zeros,
        });
        let status = if residual <= stop.tolerance {
            Some(Status::Converged)
        } else if watch.diverged(residual) {
            Some(Status::Diverged)
        } else if k >= stop.max_iterations {
            Some(Status::IterationCap)
        } else if stop
            .deadline
            .is_some_and(|d| std::time::Instant::now() >= d)
        {
            Some(Status::TimeBudget)
        } else {
            None
        };
        if let Some(status) = status {
            return Solution {
                radiosity: narrow(&b),
                unshot: narrow(&zeros),
                iterations: k,
                residual,
                status,
            };
        }
        // Gather: B <- E + rho F B.
        for (bi, ri) in b.iter_mut().zip(&r) {
            *bi += *ri;
        }
        k += 1;
    }
}

#[cfg(test)]
mod tests {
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
