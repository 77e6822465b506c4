//! A Levenberg–Marquardt solver on accumulated normal equations, for problems whose residuals
//! are many (3 per telemetry sample) and parameters few. Accumulating `JᵀJ` and `Jᵀr` sample by
//! sample keeps memory flat; the damped system is solved by Cholesky, never inverted.
//!
//! Reference: Marquardt (1963), *An algorithm for least-squares estimation of nonlinear
//! parameters*, SIAM J. Appl. Math. 11(2); Nielsen (1999) for the damping update
//! `μ ← μ·max(1/3, 1 − (2ρ − 1)³)`, `ν = 2`.
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// One linearisation of the problem at a parameter vector.
#[derive(Debug, Clone)]
pub struct Normal {
    /// `Σ r²` (weighted).
    pub cost: f64,
    pub jtj: DMatrix<f64>,
    pub jtr: DVector<f64>,
    /// Number of scalar residuals.
    pub residuals: usize,
}

/// A least-squares problem `min Σ r(x)²`, on a manifold through [`Problem::retract`].
pub trait Problem {
    /// Residuals' cost, `JᵀJ` and `Jᵀr` at `x`.
    fn linearize(&mut self, x: &DVector<f64>) -> Result<Normal>;
    /// Only the cost at `x` (for trial steps).
    fn cost(&mut self, x: &DVector<f64>) -> Result<f64>;
    /// `x ⊕ dx`; plain addition by default.
    fn retract(&self, x: &DVector<f64>, dx: &DVector<f64>) -> DVector<f64> {
        x + dx
    }
}

/// Why the iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The relative cost decrease fell below the tolerance.
    CostConverged,
    /// The step became negligible against the parameters.
    StepConverged,
    /// The gradient vanished.
    GradientConverged,
    /// The iteration limit was reached.
    MaxIterations,
    /// No step reduced the cost however strongly damped.
    NoDescent,
}

impl Termination {
    /// Whether `x` is a minimum. `NoDescent` counts: after 30 damping increases the step is a
    /// vanishing steepest-descent step, which lowers the cost at any non-stationary point, so
    /// failing to is a minimum to the cost's numerical precision (a refit started at the
    /// solution, or the propagation's own tolerance, ends this way).
    pub fn converged(self) -> bool {
        matches!(
            self,
            Self::CostConverged | Self::StepConverged | Self::GradientConverged | Self::NoDescent
        )
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::CostConverged => "cost_converged",
            Self::StepConverged => "step_converged",
            Self::GradientConverged => "gradient_converged",
            Self::MaxIterations => "max_iterations",
            Self::NoDescent => "no_descent",
        }
    }
}

/// The solution and the linearisation at it (for covariances).
#[derive(Debug, Clone)]
pub struct Solution {
    pub x: DVector<f64>,
    pub normal: Normal,
    pub iterations: usize,
    pub termination: Termination,
}

/// Solver settings.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    pub max_iterations: usize,
    /// Converged when a step lowers the cost by at most this fraction of it…
    pub cost_tolerance: f64,
    /// …or by at most this much in the cost's own units (0: the relative test alone).
    pub cost_floor: f64,
    pub step_tolerance: f64,
    /// The damping `μ` of the first step, relative to `diag(JᵀJ)`.
    pub initial_damping: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            cost_tolerance: 1e-10,
            cost_floor: 0.0,
            step_tolerance: 1e-10,
            initial_damping: 1e-4,
        }
    }
}

/// Solves `(JᵀJ + μ·diag(JᵀJ))·dx = −Jᵀr` by Cholesky.
fn damped_step(n: &Normal, mu: f64) -> Option<DVector<f64>> {
    let mut a = n.jtj.clone();
    for i in 0..a.nrows() {
        a[(i, i)] += mu * n.jtj[(i, i)].max(1e-12);
    }
    a.cholesky().map(|c| -c.solve(&n.jtr))
}

/// Levenberg–Marquardt from `x0`.
pub fn solve<P: Problem>(
    problem: &mut P,
    x0: DVector<f64>,
    settings: &Settings,
) -> Result<Solution> {
    let mut x = x0;
    let mut normal = problem.linearize(&x)?;
    let mut mu = settings.initial_damping;
    let mut nu = 2.0;
    for iteration in 1..=settings.max_iterations {
        let grad = normal.jtr.amax();
        if grad <= 1e-14 * normal.cost.max(1e-300) {
            return Ok(Solution {
                x,
                normal,
                iterations: iteration - 1,
                termination: Termination::GradientConverged,
            });
        }
        let mut accepted = false;
        for _ in 0..30 {
            let Some(dx) = damped_step(&normal, mu) else {
                mu *= nu;
                nu *= 2.0;
                continue;
            };
            let trial = problem.retract(&x, &dx);
            let cost = problem.cost(&trial)?;
            // Predicted decrease of the quadratic model: −(2 dxᵀJᵀr + dxᵀJᵀJdx).
            let predicted = -(2.0 * dx.dot(&normal.jtr) + dx.dot(&(&normal.jtj * &dx)));
            let rho = (normal.cost - cost) / predicted.max(1e-300);
            if cost.is_finite() && cost < normal.cost {
                let step_small =
                    dx.norm() <= settings.step_tolerance * (x.norm() + settings.step_tolerance);
                let cost_small = (normal.cost - cost)
                    <= (settings.cost_tolerance * normal.cost).max(settings.cost_floor);
                x = trial;
                normal = problem.linearize(&x)?;
                mu *= (1.0 / 3.0f64).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                accepted = true;
                if cost_small {
                    return Ok(Solution {
                        x,
                        normal,
                        iterations: iteration,
                        termination: Termination::CostConverged,
                    });
                }
                if step_small {
                    return Ok(Solution {
                        x,
                        normal,
                        iterations: iteration,
                        termination: Termination::StepConverged,
                    });
                }
                break;
            }
            mu *= nu;
            nu *= 2.0;
        }
        if !accepted {
            return Ok(Solution {
                x,
                normal,
                iterations: iteration,
                termination: Termination::NoDescent,
            });
        }
    }
    Ok(Solution {
        x,
        normal,
        iterations: settings.max_iterations,
        termination: Termination::MaxIterations,
    })
}

/// Covariance `σ²·(JᵀJ)⁻¹` [parameter units²], as the solution of `JᵀJ·P = σ²·I`. `None` when
/// the information matrix is singular (a parameter is not observable).
pub fn covariance(jtj: &DMatrix<f64>, sigma2: f64) -> Option<DMatrix<f64>> {
    let n = jtj.nrows();
    jtj.clone()
        .cholesky()
        .map(|c| c.solve(&(DMatrix::identity(n, n) * sigma2)))
}

/// The error for a solver that did not converge, carrying its figures.
pub fn not_converged(solution: &Solution, rms: f64) -> Error {
    Error::NotConverged {
        iterations: solution.iterations,
        rms_nt: rms,
        termination: solution.termination.as_str(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: r = [10(x2 − x1²), 1 − x1].
    struct Rosenbrock;
    impl Problem for Rosenbrock {
        fn linearize(&mut self, x: &DVector<f64>) -> Result<Normal> {
            let r = DVector::from_vec(vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]]);
            let j = DMatrix::from_row_slice(2, 2, &[-20.0 * x[0], 10.0, -1.0, 0.0]);
            Ok(Normal {
                cost: r.norm_squared(),
                jtj: j.transpose() * &j,
                jtr: j.transpose() * r,
                residuals: 2,
            })
        }
        fn cost(&mut self, x: &DVector<f64>) -> Result<f64> {
            Ok(self.linearize(x)?.cost)
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let s = solve(
            &mut Rosenbrock,
            DVector::from_vec(vec![-1.2, 1.0]),
            &Settings::default(),
        )
        .unwrap();
        assert!(s.termination.converged(), "{:?}", s.termination);
        assert!(
            (s.x[0] - 1.0).abs() < 1e-6 && (s.x[1] - 1.0).abs() < 1e-6,
            "{}",
            s.x
        );
    }
}
