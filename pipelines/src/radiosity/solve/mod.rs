//! Solving the radiosity equation `B_i = E_i + rho_i sum_j F_ij B_j` (FvDFH eq. 16.67): the
//! gathering iterations (Jacobi, Gauss-Seidel) on the whole system, and progressive refinement,
//! which shoots instead (Cohen et al. 1988).
//!
//! Every solver starts from `B = E`, measures the relative residual
//! `||E + rho F B - B||_2 / ||E||_2`, stops below a tolerance or at an iteration cap or time
//! budget, and stops early, saying so, when the iteration diverges (row sums above 1 with rho
//! near 1). A scene with no emission has `B = 0`, returned at once.

pub mod gauss_seidel;
pub mod hierarchical;
pub mod jacobi;
pub mod progressive;
pub mod shooting;

use std::time::Instant;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use super::matrix::FormFactorMatrix;

pub use gauss_seidel::solve_gauss_seidel;
pub use hierarchical::{HierarchicalSystem, solve_hierarchical};
pub use jacobi::solve_jacobi;
pub use progressive::solve_progressive;
pub use shooting::{ShootingSystem, ShotFactors, solve_shooting};

/// The system, over patches: square `F`, and per patch area, rho and E.
#[derive(Clone, Copy, Debug)]
pub struct RadiosityEquation<'a> {
    /// `F_ij`, n x n.
    pub form_factors: &'a FormFactorMatrix,
    /// `A_i`, m^2.
    pub area: &'a [f32],
    /// `rho_i`, each channel in [0, 1).
    pub reflectance: &'a [Vec3],
    /// `E_i`, W/m^2.
    pub emission: &'a [Vec3],
}

impl RadiosityEquation<'_> {
    /// Number of patches.
    #[must_use]
    pub fn len(&self) -> usize {
        self.area.len()
    }

    /// Whether there are no patches.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.area.is_empty()
    }

    /// `||E||_2` over all channels.
    #[must_use]
    pub fn emission_norm(&self) -> f64 {
        norm(self.emission)
    }

    /// Emitted power `sum A_i E_i` (channel sum), W.
    #[must_use]
    pub fn emitted_power(&self) -> f64 {
        power(self.area, self.emission)
    }

    /// `(F x)_i` for every i, rows in parallel.
    pub fn gather(&self, x: &[DVec3], out: &mut Vec<DVec3>) {
        let f = self.form_factors;
        out.clear();
        out.par_extend(
            (0..self.len())
                .into_par_iter()
                .map(|i| dot_row(f.row(i), x)),
        );
    }

    /// The residual `r = E + rho F B - B` (written to `r`), its relative norm
    /// `||r|| / ||E||` and the unshot fraction `sum A_i |r_i| / sum A_i E_i`.
    pub fn residual(
        &self,
        b: &[DVec3],
        scratch: &mut Vec<DVec3>,
        r: &mut Vec<DVec3>,
    ) -> (f64, f64) {
        self.gather(b, scratch);
        r.clear();
        r.extend((0..self.len()).map(|i| {
            self.emission[i].as_dvec3() + self.reflectance[i].as_dvec3() * scratch[i] - b[i]
        }));
        let abs: Vec<DVec3> = r.iter().map(|x| x.abs()).collect();
        (
            relative(norm(r), self.emission_norm()),
            relative(power(self.area, &abs), self.emitted_power()),
        )
    }
}

/// `sum_j row_j x_j` in f64, in order (the same bits for any thread count). The solvers keep
/// B in f64: with rho near 1, B is ~1/(1 - rho) times E and an f32 residual would be noise.
#[inline]
pub fn dot_row(row: &[f32], x: &[DVec3]) -> DVec3 {
    let mut acc = DVec3::ZERO;
    for (&f, b) in row.iter().zip(x) {
        acc += f64::from(f) * *b;
    }
    acc
}

/// `sum_j row_j x_j` in f32 (display-side gathers).
#[inline]
pub fn dot_row_f32(row: &[f32], x: &[Vec3]) -> Vec3 {
    let mut acc = Vec3::ZERO;
    for (&f, b) in row.iter().zip(x) {
        acc += f * *b;
    }
    acc
}

/// L2 norm over every channel.
#[must_use]
pub fn norm<V: Copy + Into<DVec3>>(x: &[V]) -> f64 {
    x.iter()
        .map(|v| (*v).into().length_squared())
        .sum::<f64>()
        .sqrt()
}

/// `sum A_i (x_i.r + x_i.g + x_i.b)`.
#[must_use]
pub fn power<V: Copy + Into<DVec3>>(area: &[f32], x: &[V]) -> f64 {
    area.iter()
        .zip(x)
        .map(|(a, v)| {
            let v: DVec3 = (*v).into();
            f64::from(*a) * (v.x + v.y + v.z)
        })
        .sum()
}

/// f64 copies of f32 colours.
#[must_use]
pub fn widen(x: &[Vec3]) -> Vec<DVec3> {
    x.iter().map(|v| v.as_dvec3()).collect()
}

/// f32 copies of f64 colours.
#[must_use]
pub fn narrow(x: &[DVec3]) -> Vec<Vec3> {
    x.iter().map(|v| v.as_vec3()).collect()
}

fn relative(x: f64, of: f64) -> f64 {
    if of > 0.0 { x / of } else { 0.0 }
}

/// When to stop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stopping {
    /// Relative residual to reach.
    pub tolerance: f64,
    /// Most iterations (sweeps; shots for progressive refinement).
    pub max_iterations: u64,
    /// Stop refining at this instant (a time budget).
    pub deadline: Option<Instant>,
}

impl Stopping {
    /// The iteration cap or the time budget, whichever `k` iterations done have reached.
    #[must_use]
    pub fn limit_reached(&self, k: u64) -> Option<Status> {
        if k >= self.max_iterations {
            Some(Status::IterationCap)
        } else if self.deadline.is_some_and(|d| Instant::now() >= d) {
            Some(Status::TimeBudget)
        } else {
            None
        }
    }

    /// A gathering iteration's verdict after `k` iterations at `residual`: converged below the
    /// tolerance, diverged as `watch` judges it, else the iteration cap or the time budget.
    pub fn gathering_status(
        &self,
        residual: f64,
        watch: &mut DivergenceWatch,
        k: u64,
    ) -> Option<Status> {
        if residual <= self.tolerance {
            Some(Status::Converged)
        } else if watch.diverged(residual) {
            Some(Status::Diverged)
        } else {
            self.limit_reached(k)
        }
    }
}

/// The gathering solvers' loop (Jacobi, Gauss-Seidel): from `B = E`, measure the residual,
/// report the step, stop when converged, diverged or at a limit, else apply `sweep` to `B`
/// (given the residual vector `E + rho F B - B` of the current iterate) and repeat.
pub(crate) fn iterate_sweeps(
    eq: &RadiosityEquation,
    stop: &Stopping,
    observe: &mut dyn FnMut(&Step),
    mut sweep: impl FnMut(&mut [DVec3], &[DVec3]),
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
        let (residual, unshot) = eq.residual(&b, &mut scratch, &mut r);
        observe(&Step {
            iteration: k,
            residual: Some(residual),
            unshot,
            radiosity: &b,
            unshot_radiosity: &zeros,
        });
        let status = stop.gathering_status(residual, &mut watch, k);
        if let Some(status) = status {
            return Solution {
                radiosity: narrow(&b),
                unshot: narrow(&zeros),
                iterations: k,
                residual,
                status,
            };
        }
        sweep(&mut b, &r);
        k += 1;
    }
}

/// Why a solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The residual fell below the tolerance.
    Converged,
    /// The iteration cap came first.
    IterationCap,
    /// The time budget ran out.
    TimeBudget,
    /// The residual grew without bound (a row sum above 1 with rho near 1, or bad input).
    Diverged,
}

impl Status {
    /// A stable name for reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::IterationCap => "iteration_cap",
            Self::TimeBudget => "time_budget",
            Self::Diverged => "diverged",
        }
    }
}

/// A solver's intermediate state, for observers (convergence history, preview images).
#[derive(Clone, Copy, Debug)]
pub struct Step<'a> {
    /// Iteration (sweep or shot) just finished; 0 is the start, `B = E`.
    pub iteration: u64,
    /// Relative residual, where it was measured at this step.
    pub residual: Option<f64>,
    /// Unshot energy fraction.
    pub unshot: f64,
    /// Current radiosities.
    pub radiosity: &'a [DVec3],
    /// Current unshot radiosities (zero for gathering solvers).
    pub unshot_radiosity: &'a [DVec3],
}

/// What a solver returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// `B_i`.
    pub radiosity: Vec<Vec3>,
    /// `dB_i` (progressive refinement's unshot radiosity; zero otherwise).
    pub unshot: Vec<Vec3>,
    /// Iterations done.
    pub iterations: u64,
    /// Final relative residual.
    pub residual: f64,
    /// Why it stopped.
    pub status: Status,
}

impl Solution {
    /// The no-emission answer: black, converged at once.
    #[must_use]
    pub fn black(n: usize) -> Self {
        Self {
            radiosity: vec![Vec3::ZERO; n],
            unshot: vec![Vec3::ZERO; n],
            iterations: 0,
            residual: 0.0,
            status: Status::Converged,
        }
    }
}

/// Watches a residual history for divergence: non-finite, a thousandfold growth over the first,
/// or growth for `STREAK` iterations in a row while above the first.
#[derive(Clone, Debug, Default)]
pub struct DivergenceWatch {
    first: Option<f64>,
    last: f64,
    streak: u32,
}

impl DivergenceWatch {
    const STREAK: u32 = 8;

    /// Feeds the next residual; true when the iteration diverges.
    pub fn diverged(&mut self, residual: f64) -> bool {
        if !residual.is_finite() {
            return true;
        }
        let first = *self.first.get_or_insert(residual);
        self.streak = if residual > self.last * (1.0 + 1e-9) && residual > first {
            self.streak + 1
        } else {
            0
        };
        self.last = residual;
        residual > 1e3 * first.max(f64::MIN_POSITIVE) || self.streak >= Self::STREAK
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The closed unit cube of analytic.json: 6 faces, F opposite and adjacent.
    pub(crate) fn cube(rho: f32, e: f32) -> (FormFactorMatrix, Vec<f32>, Vec<Vec3>, Vec<Vec3>) {
        let (opp, adj) = (0.199_824_9_f32, 0.200_043_78_f32);
        let mut f = FormFactorMatrix::zeros(6, 6);
        for i in 0..6 {
            for j in 0..6 {
                f.data[i * 6 + j] = if i == j {
                    0.0
                } else if i / 2 == j / 2 {
                    opp
                } else {
                    adj
                };
            }
        }
        (
            f,
            vec![1.0; 6],
            vec![Vec3::splat(rho); 6],
            vec![Vec3::splat(e); 6],
        )
    }

    #[test]
    fn divergence_is_caught_and_convergence_is_not() {
        let mut w = DivergenceWatch::default();
        assert!((0..100).all(|k| !w.diverged(0.9f64.powi(k))));
        let mut w = DivergenceWatch::default();
        assert!((0..100).any(|k| w.diverged(1.01f64.powi(k))));
        let mut w = DivergenceWatch::default();
        assert!(w.diverged(f64::NAN));
    }
}
