//! Batch reconstruction of the attitude motion over a pass (the seed's `Φ(ξ)`), with the
//! magnetometer bias, optional model-error parameters, and the gyro bias that follows from it.
//!
//! Unknowns `ξ = [δθ₀, Ω₀, ΔB, m_res?, p_J?]`: the initial attitude (a rotation vector on the
//! left of a reference, `q₀ = δq(δθ₀) ⊗ q_ref`), the initial absolute rate, the bias, and where
//! asked the residual dipole and five inertia-shape parameters. The cost is the full vector
//! residual `Σ |B_meas,k − (A_k·B_O,k + ΔB)|²`: unlike the unit-vector form of the seed it keeps
//! the bias observable in the same problem and weights each sample by its true noise (the
//! magnetometer's error is additive in nT, not in direction). The Jacobian comes from the
//! variational equations integrated with the motion (exact to integration accuracy).
//!
//! No initial guess is needed: the bias starts from scalar calibration, the rate from the gyro
//! (or from the field's rotation, `Ḃ_B ≈ B_B × ω`), and the attitude from a search over the one
//! rotation that a single field vector leaves free, the angle about `B`. Each start is fitted on
//! a short window; the best is carried to the full pass by growing the window.
//!
//! The module is split by concern: `model` holds the pass and the motion model with its
//! variational equations, `problem` the least-squares problem (residuals, Jacobian, Huber loss,
//! priors), `search` the global search and the window growth; this file the public face and the
//! final stages over the whole pass.
mod inertia_guess;
mod model;
mod problem;
mod rate_grid;
mod search;
mod starts;

pub use crate::attitude::{quat_exp, quat_log, rotation_between};
pub use model::{Extras, InertiaModel, Pass, MAG_SCALE_NAMES, N_DYN};
pub use problem::{
    COUPLING_PRIOR_NT_PER_AM2, DIPOLE_PRIOR_AM2, HUBER_K, INERTIA_PRIOR, OUTLIER_SIGMA,
};

use crate::attitude::{canonical, AttitudeState, Inertia, Quat};
use crate::calibration::Calibration;
use crate::error::{Error, Result};
use crate::least_squares::{covariance, solve, Problem, Settings, Termination};
use model::{names, resize_extras};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use problem::{fit_settings, torque_noise_density, Batch};

/// Fewer magnetometer samples than this are not a pass to reconstruct.
const MIN_USABLE_SAMPLES: usize = 30;
/// Attitude starts of the global search by default (30° apart about the first field vector).
const DEFAULT_ATTITUDE_STARTS: usize = 12;
/// The longest first window of the search by default [s].
const DEFAULT_FIRST_WINDOW_S: usize = 120;
/// The σ the outlier screen scales by is the fit's inlier RMS, but at most this many times the
/// calibration's noise (a poor fit must not widen the screen without bound).
const MAX_SCREEN_NOISE_RATIO: f64 = 2.0;
/// A refined bias step is searched from this many samples before the given one to this many
/// after (90 s and 30 s at 1 Hz: a filter finds a step late, rarely early).
const STEP_REFINE_BEFORE_SAMPLES: usize = 90;
const STEP_REFINE_AFTER_SAMPLES: usize = 30;
/// Fits of the bias-step refit: the first at the given times, the second at the refined ones.
const REFIT_ROUNDS: usize = 2;
/// The gyro bias needs this many gyro readings.
const MIN_GYRO_SAMPLES: usize = 10;

/// Settings of the batch reconstruction.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// Attitude starts of the global search (angles about the first field vector).
    pub attitude_starts: usize,
    /// The longest first window of the search [s] (it spans 1.5 turns of the tumble, at least
    /// 40 s and 15 samples).
    pub first_window: usize,
    /// Model-error parameters to try; kept only where observable.
    pub extras: Extras,
    /// Samples from which the magnetometer bias is known to have stepped (ascending): each
    /// step's three parameters join the fit once the window has
    /// `STEP_JOINS_AFTER_SAMPLES` (30) samples past it.
    pub bias_steps_at: Vec<usize>,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self {
            attitude_starts: DEFAULT_ATTITUDE_STARTS,
            first_window: DEFAULT_FIRST_WINDOW_S,
            extras: Extras::default(),
            bias_steps_at: Vec::new(),
        }
    }
}

/// What the batch reconstruction found.
#[derive(Debug, Clone)]
pub struct BatchResult {
    pub converged: bool,
    pub termination: Termination,
    pub iterations: usize,
    pub q0: Quat,
    pub omega0_abs_rad_s: Vector3<f64>,
    pub mag_bias_nt: Vector3<f64>,
    pub residual_dipole_am2: Option<Vector3<f64>>,
    pub inertia_kgm2: Option<Matrix3<f64>>,
    /// Estimated parameters, in order: `att_x…`, `omega_x…`, `bias_x…`, then the extras.
    pub parameter_names: Vec<String>,
    pub covariance: DMatrix<f64>,
    pub residual_rms_nt: f64,
    /// RMS over the pass of the attitude 1σ (√trace of each sample's attitude covariance) [rad].
    pub attitude_sigma_rad: f64,
    pub states: Vec<AttitudeState>,
    /// Per sample 1σ of the attitude [rad] and of Ω [rad/s] (root of the covariance trace).
    pub attitude_sigma_series_rad: Vec<f64>,
    /// Covariance of Ω at each sample [rad²/s²].
    pub omega_covariance: Vec<Matrix3<f64>>,
    /// `∂Ω_k/∂ξ` mean over the samples with a gyro reading (for the gyro-bias σ).
    omega_sensitivity_mean: DMatrix<f64>,
    pub extras: Extras,
    /// `C` of the torquers' field on the magnetometer [nT per A·m²], where estimated.
    pub coupling_nt_per_am2: Option<Matrix3<f64>>,
    /// The magnetometer's residual scale `D` (symmetric) of `B_meas = (I + D)·A·B_O + …` on
    /// top of the calibration's correction, where estimated.
    pub mag_scale: Option<Matrix3<f64>>,
    /// Readings excluded as outliers: (sample, axis).
    pub outliers: Vec<(usize, usize)>,
    /// White-noise equivalent of the torque uncertainty this model leaves, per body axis, as a
    /// rate random-walk density [rad²/s³] (see [`torque_noise_density`]).
    pub torque_noise_density: Vector3<f64>,
    /// The bias at the end of the pass (after the last step) and its covariance [nT, nT²].
    pub final_mag_bias_nt: Vector3<f64>,
    pub final_mag_bias_covariance: Matrix3<f64>,
    pub bias_steps: Vec<BiasStepEstimate>,
    /// The bias drift, where the batch was fitted with one.
    pub bias_drift: Option<BiasDriftEstimate>,
    solution: DVector<f64>,
    noise_nt: f64,
    /// The coupling the model holds when it does not estimate one (the calibration's).
    pub coupling_fixed: Matrix3<f64>,
    /// The inertia the inertia parameters are relative to (the gyro's estimate, or nominal).
    pub search_inertia_kgm2: Matrix3<f64>,
}

/// Batch reconstruction with global search: the maximum a posteriori `ξ` of
/// `Σ_k ρ(B_meas,k − ((I + D)·A(q_k)·B_O,k + ΔB + C·m_k + Σ δ_j))` plus the extras' priors, `ρ` the
/// Huber loss, with the motion from Euler's equations (`CONVENTIONS.md`, Dynamics) and no
/// initial guess; then the outlier screen and the plain least-squares fit on the inliers
/// (the seed's `Φ(ξ)` in vector form; Markley & Crassidis §7.2 for the variational
/// equations). `calibration` provides the starting bias.
pub fn reconstruct(
    pass: &Pass,
    nominal_inertia: &Matrix3<f64>,
    calibration: &Calibration,
    options: &BatchOptions,
) -> Result<BatchResult> {
    let usable = pass.mag_nt.iter().filter(|m| m.is_some()).count();
    if usable < MIN_USABLE_SAMPLES {
        return Err(Error::TooFewSamples {
            usable,
            total: pass.len(),
            needed: MIN_USABLE_SAMPLES,
        });
    }
    let found = search::search(pass, nominal_inertia, calibration, options)?;
    finish(
        &Context {
            pass,
            inertia: &found.inertia,
            noise_nt: found.noise_nt,
            settings: fit_settings(found.noise_nt),
            coupling_fixed: found.coupling_fixed,
            converged: found.full_fit,
        },
        found.mask,
        found.q_ref,
        found.x,
        found.extras,
        &found.steps_at[..found.extras.bias_steps],
    )
}

/// What every fit over the whole pass shares.
struct Context<'a> {
    pass: &'a Pass,
    inertia: &'a InertiaModel,
    noise_nt: f64,
    settings: Settings,
    coupling_fixed: Matrix3<f64>,
    /// How the robust fit over the whole pass ended, when it did.
    converged: Option<(Termination, usize)>,
}

impl Context<'_> {
    /// The problem over the whole pass with the loss `huber_k` (infinite: plain least squares).
    fn batch<'b>(
        &'b self,
        q_ref: Quat,
        mask: &'b [[bool; 3]],
        extras: Extras,
        step_at: &'b [usize],
        huber_k: f64,
    ) -> Batch<'b> {
        Batch {
            pass: self.pass,
            inertia: self.inertia,
            q_ref,
            window: self.pass.len(),
            extras,
            noise_nt: self.noise_nt,
            mask,
            huber_k,
            step_at,
            coupling_fixed: self.coupling_fixed,
            cost_states: None,
        }
    }
}

/// Each sample's attitude 1σ [rad] (the root of the trace of its attitude block), its rate
/// covariance, and the mean sensitivity of the rate to the parameters over the samples with a
/// gyro reading: `P_k = M_k·C·M_kᵀ`, `M_k` the state's sensitivity `∂x_k/∂p` (6 × n) and `C`
/// the parameters' covariance (the covariance carried to each state to first order).
fn state_uncertainties(
    problem: &Batch,
    pass: &model::Pass,
    sens: &[model::Sens],
    cov: &DMatrix<f64>,
) -> (Vec<f64>, Vec<Matrix3<f64>>, DMatrix<f64>) {
    let n = problem.n_params();
    let mut att_sigma = Vec::with_capacity(sens.len());
    let mut omega_cov = Vec::with_capacity(sens.len());
    let mut mean_sens = DMatrix::zeros(3, n);
    let mut gyro_count = 0;
    for (k, s) in sens.iter().enumerate() {
        let mut m = DMatrix::zeros(6, n);
        for c in 0..N_DYN {
            if let Some(pi) = problem.param_of_dyn(c) {
                for r in 0..6 {
                    m[(r, pi)] = s[(r, c)];
                }
            }
        }
        let pk = &m * cov * m.transpose();
        att_sigma.push((pk[(0, 0)] + pk[(1, 1)] + pk[(2, 2)]).max(0.0).sqrt());
        omega_cov.push(Matrix3::from_fn(|i, j| pk[(3 + i, 3 + j)]));
        if pass.gyro_dps[k].is_some() {
            mean_sens += m.rows(3, 3);
            gyro_count += 1;
        }
    }
    if gyro_count > 0 {
        mean_sens /= gyro_count as f64;
    }
    (att_sigma, omega_cov, mean_sens)
}

/// The 3 × n selector `S` of the bias at the end of the pass, `ΔB + Σ δ_j + r·T` (`T` =
/// `end_h` hours), so that its covariance is `S·C·Sᵀ`.
fn end_bias_selector(extras: Extras, n: usize, end_h: f64) -> DMatrix<f64> {
    let st = extras.steps_at();
    let mut sel = DMatrix::zeros(3, n);
    for r in 0..3 {
        sel[(r, 6 + r)] = 1.0;
        for j in 0..extras.bias_steps {
            sel[(r, st + 3 * j + r)] = 1.0;
        }
        if extras.bias_drift {
            sel[(r, extras.drift_at() + r)] = end_h;
        }
    }
    sel
}

/// The last stages over the whole pass: outlier screening, the plain least-squares fit on the
/// inliers, covariances and series.
fn finish(
    ctx: &Context,
    mut mask: Vec<[bool; 3]>,
    mut q_ref: Quat,
    mut x: DVector<f64>,
    extras: Extras,
    step_at: &[usize],
) -> Result<BatchResult> {
    let (pass, inertia, noise_nt, settings) = (ctx.pass, ctx.inertia, ctx.noise_nt, ctx.settings);
    // Outliers: readings beyond OUTLIER_SIGMA·σ of the robust fit are excluded, and the
    // final fit is plain least squares on the rest, so that its covariance is the Gaussian one.
    let mut outliers = Vec::new();
    let mut robust = ctx.batch(q_ref, &mask, extras, step_at, HUBER_K);
    // The states at `x` once, for the screen and (where no refit moves `x`) the final
    // linearisation: they depend on neither the mask nor the loss.
    robust.cost(&x)?;
    let residuals = robust.residuals(&x)?;
    let sigma_fit = robust
        .inlier_rms_of(&residuals)
        .min(noise_nt * MAX_SCREEN_NOISE_RATIO);
    let states_at_x = robust.cost_states.take();
    // Every reading is judged again against the final model, axis by axis, including those
    // set aside upstream (a scalar test cannot tell which axis was hit).
    let searched = mask.clone();
    for (k, r) in residuals.iter().enumerate() {
        let Some(r) = r else { continue };
        for a in 0..3 {
            mask[k][a] = r[a].abs() <= OUTLIER_SIGMA * sigma_fit;
            if !mask[k][a] {
                outliers.push((k, a));
            }
        }
    }
    let plain = |q_ref: Quat| ctx.batch(q_ref, &mask, extras, step_at, f64::INFINITY);
    // Plain least squares on the inliers. Where the screen changed nothing the robust
    // solution is already it (Huber only reweights the few readings beyond 3σ, well inside
    // the noise of the estimate), so the refit is skipped.
    let (termination, iterations) = if let Some(fit) = ctx.converged.filter(|_| mask == searched) {
        fit
    } else {
        let mut problem = plain(q_ref);
        let sol = solve(&mut problem, x.clone(), &settings)?;
        q_ref = problem.decode(&sol.x).q0;
        x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
        (sol.termination, sol.iterations)
    };
    // Final linearisation at the solution for covariances and series.
    let mut problem = plain(q_ref);
    problem.cost_states = states_at_x;
    let (normal, p, states, sens) = problem.linearize_with_trajectory(&x)?;
    let n = problem.n_params();
    let dof = (normal.residuals as f64 - n as f64).max(1.0);
    let sigma2 = normal.cost / dof;
    let cov = covariance(&normal.jtj, sigma2).ok_or(Error::NotObservable {
        what: "attitude motion",
        reason: "the information matrix of the batch is singular".into(),
    })?;
    let (att_sigma, omega_cov, mean_sens) = state_uncertainties(&problem, pass, &sens, &cov);
    let attitude_sigma_rad =
        (att_sigma.iter().map(|s| s * s).sum::<f64>() / att_sigma.len() as f64).sqrt();
    let final_inertia = Inertia::new(inertia.tensor(&p.inertia_p))?;
    let torque_noise_density =
        torque_noise_density(pass, inertia, &final_inertia, &states, extras, &cov);
    let st = extras.steps_at();
    let bias_steps = step_at
        .iter()
        .zip(&p.bias_steps_nt)
        .enumerate()
        .map(|(j, (at, d))| BiasStepEstimate {
            at_sample: *at,
            delta_nt: *d,
            delta_sigma_nt: Vector3::from_fn(|r, _| {
                cov[(st + 3 * j + r, st + 3 * j + r)].max(0.0).sqrt()
            }),
        })
        .collect();
    // The bias at the end of the pass, `ΔB + Σ δ_j + r·T`, with its covariance.
    let end_h = pass.t_s.last().copied().unwrap_or(0.0) / 3600.0;
    let sel = end_bias_selector(extras, n, end_h);
    let final_cov = &sel * &cov * sel.transpose();
    let drift = extras.bias_drift.then(|| {
        let d = extras.drift_at();
        BiasDriftEstimate {
            rate_nt_per_h: p.bias_drift_nt_per_h,
            covariance: Matrix3::from_fn(|r, c| cov[(d + r, d + c)]),
            sample_hours: pass.t_s.iter().map(|t| t / 3600.0).collect(),
        }
    });

    Ok(BatchResult {
        converged: termination.converged(),
        termination,
        iterations,
        q0: canonical(&p.q0),
        omega0_abs_rad_s: p.omega0_rad_s,
        mag_bias_nt: p.bias_nt,
        residual_dipole_am2: extras.residual_dipole.then_some(p.dipole_am2),
        inertia_kgm2: extras.inertia.then(|| inertia.tensor(&p.inertia_p)),
        parameter_names: names(extras),
        covariance: cov,
        residual_rms_nt: (normal.cost / normal.residuals.max(1) as f64).sqrt(),
        attitude_sigma_rad,
        states,
        attitude_sigma_series_rad: att_sigma,
        omega_covariance: omega_cov,
        omega_sensitivity_mean: mean_sens,
        extras,
        coupling_nt_per_am2: extras.coupling.then_some(p.coupling),
        mag_scale: extras.mag_scale.then_some(p.mag_scale),
        outliers,
        torque_noise_density,
        final_mag_bias_nt: p.bias_nt
            + p.bias_steps_nt.iter().sum::<Vector3<f64>>()
            + p.bias_drift_nt_per_h * end_h,
        final_mag_bias_covariance: Matrix3::from_fn(|r, c| final_cov[(r, c)]),
        bias_steps,
        bias_drift: drift,
        solution: x,
        noise_nt,
        coupling_fixed: ctx.coupling_fixed,
        search_inertia_kgm2: inertia.nominal,
    })
}

/// Refits a batch result with bias steps at the given samples (for instance where a filter
/// found them): the bias becomes piecewise constant, `ΔB + Σ_{t ≥ t_j} δ_j`. Each step's time
/// is then refined to the sample that minimises the cost (within 90 s before and 30 s after
/// the given one), and the fit repeated once at the refined times.
pub fn refit_with_bias_steps(
    pass: &Pass,
    previous: &BatchResult,
    steps_at: &[usize],
) -> Result<BatchResult> {
    // The previous solution's inertia parameters are relative to its own reference.
    let inertia = InertiaModel::new(previous.search_inertia_kgm2);
    let mut at: Vec<usize> = steps_at
        .iter()
        .copied()
        .filter(|k| *k > 0 && *k < pass.len())
        .collect();
    at.sort_unstable();
    at.dedup();
    let base = Extras {
        bias_steps: 0,
        ..previous.extras
    };
    let extras = Extras {
        bias_steps: at.len(),
        ..base
    };
    let mut x = if previous.extras == extras {
        previous.solution.clone()
    } else {
        resize_extras(
            &resize_extras(&previous.solution, previous.extras, base),
            base,
            extras,
        )
    };
    let settings = fit_settings(previous.noise_nt);
    let mask = pass.mag_inlier.clone();
    let mut q_ref = previous.q0;
    let mut last_fit = None;
    for round in 0..REFIT_ROUNDS {
        let mut problem = Batch {
            pass,
            inertia: &inertia,
            q_ref,
            window: pass.len(),
            extras,
            noise_nt: previous.noise_nt,
            mask: &mask,
            huber_k: HUBER_K,
            step_at: &at,
            coupling_fixed: previous.coupling_fixed,
            cost_states: None,
        };
        let sol = solve(&mut problem, x.clone(), &settings)?;
        last_fit = Some((sol.termination, sol.iterations));
        q_ref = problem.decode(&sol.x).q0;
        x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
        if round + 1 == REFIT_ROUNDS {
            break;
        }
        // Moving step j from t_j to t changes only the samples between them by ∓δ_j.
        let problem = Batch { q_ref, ..problem };
        let res = problem.residuals(&x)?;
        let deltas = problem.decode(&x).bias_steps_nt;
        let limit = OUTLIER_SIGMA * previous.noise_nt;
        let cost_of = |r: &Vector3<f64>, k: usize| {
            (0..3)
                .filter(|a| mask[k][*a])
                .map(|a| r[a].abs().min(limit).powi(2))
                .sum::<f64>()
        };
        let mut moved = false;
        for j in 0..at.len() {
            let lo = if j == 0 { 1 } else { at[j - 1] + 1 };
            let hi = if j + 1 < at.len() {
                at[j + 1] - 1
            } else {
                pass.len() - 1
            };
            let (from, to) = (
                at[j].saturating_sub(STEP_REFINE_BEFORE_SAMPLES).max(lo),
                (at[j] + STEP_REFINE_AFTER_SAMPLES).min(hi),
            );
            let d = deltas[j];
            let change = |t: usize| -> f64 {
                let (a, b, sign) = if t < at[j] {
                    (t, at[j], -1.0)
                } else {
                    (at[j], t, 1.0)
                };
                (a..b)
                    .filter_map(|k| res[k].map(|r| cost_of(&(r + d * sign), k) - cost_of(&r, k)))
                    .sum()
            };
            let best = (from..=to)
                .map(|t| (t, change(t)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(at[j], |(t, _)| t);
            if best != at[j] {
                at[j] = best;
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
    finish(
        &Context {
            pass,
            inertia: &inertia,
            noise_nt: previous.noise_nt,
            settings,
            coupling_fixed: previous.coupling_fixed,
            converged: last_fit,
        },
        mask,
        q_ref,
        x,
        extras,
        &at,
    )
}

impl BatchResult {
    /// The bias at sample `k`: `ΔB` plus the steps at or before it, plus the drift `r·t_k`
    /// [nT].
    pub fn bias_at_nt(&self, k: usize) -> Vector3<f64> {
        self.mag_bias_nt
            + self
                .bias_steps
                .iter()
                .filter(|s| k >= s.at_sample)
                .map(|s| s.delta_nt)
                .sum::<Vector3<f64>>()
            + self.bias_drift.as_ref().map_or_else(Vector3::zeros, |d| {
                d.rate_nt_per_h * d.sample_hours.get(k).copied().unwrap_or(0.0)
            })
    }
}

/// The bias drift the batch estimated: `ΔB(t) = ΔB + r·t`, `t` from the first sample.
#[derive(Debug, Clone)]
pub struct BiasDriftEstimate {
    pub rate_nt_per_h: Vector3<f64>,
    /// Covariance of `r` [nT²/h²].
    pub covariance: Matrix3<f64>,
    /// Each sample's time from the first [h].
    pub sample_hours: Vec<f64>,
}

impl BiasDriftEstimate {
    /// `χ² = rᵀ·Σ_r⁻¹·r`, three degrees of freedom where the drift is zero (∞ where `Σ_r` is
    /// singular, which the prior prevents).
    pub fn chi2(&self) -> f64 {
        self.covariance.cholesky().map_or(f64::INFINITY, |c| {
            self.rate_nt_per_h.dot(&c.solve(&self.rate_nt_per_h))
        })
    }

    /// Whether the pass observes the drift: each axis's posterior σ below half its prior σ.
    pub fn observable(&self) -> bool {
        (0..3).all(|i| {
            self.covariance[(i, i)].max(0.0).sqrt()
                < OBSERVABLE_DRIFT_PRIOR_FRACTION * problem::DRIFT_PRIOR_NT_PER_H
        })
    }
}

/// A drift is kept where its posterior σ is below this fraction of the prior (the rule of the
/// other extras).
const OBSERVABLE_DRIFT_PRIOR_FRACTION: f64 = 0.5;

/// Refits a batch result with a linear bias drift, `ΔB(t) = ΔB + Σ_{t ≥ t_j} δ_j + r·t`, from
/// its solution (the drift from zero), over the whole pass: the robust fit, the outlier screen
/// and the plain least-squares fit of [`reconstruct`]. The caller decides from
/// [`BiasDriftEstimate::chi2`] and [`BiasDriftEstimate::observable`] whether to keep it.
pub fn refit_with_drift(pass: &Pass, previous: &BatchResult) -> Result<BatchResult> {
    let inertia = InertiaModel::new(previous.search_inertia_kgm2);
    let extras = Extras {
        bias_drift: true,
        ..previous.extras
    };
    let mut x = resize_extras(&previous.solution, previous.extras, extras);
    let at: Vec<usize> = previous.bias_steps.iter().map(|s| s.at_sample).collect();
    let mask = pass.mag_inlier.clone();
    let mut problem = Batch {
        pass,
        inertia: &inertia,
        q_ref: previous.q0,
        window: pass.len(),
        extras,
        noise_nt: previous.noise_nt,
        mask: &mask,
        huber_k: HUBER_K,
        step_at: &at,
        coupling_fixed: previous.coupling_fixed,
        cost_states: None,
    };
    let sol = solve(&mut problem, x.clone(), &fit_settings(previous.noise_nt))?;
    let q_ref = problem.decode(&sol.x).q0;
    x = sol.x.clone();
    x.rows_mut(0, 3).fill(0.0);
    finish(
        &Context {
            pass,
            inertia: &inertia,
            noise_nt: previous.noise_nt,
            settings: fit_settings(previous.noise_nt),
            coupling_fixed: previous.coupling_fixed,
            converged: Some((sol.termination, sol.iterations)),
        },
        mask,
        q_ref,
        x,
        extras,
        &at,
    )
}

/// A bias step the batch estimated.
#[derive(Debug, Clone)]
pub struct BiasStepEstimate {
    pub at_sample: usize,
    pub delta_nt: Vector3<f64>,
    pub delta_sigma_nt: Vector3<f64>,
}

/// Gyro bias `Δω = mean_k(ω_meas,k − Ω_k)` [deg/s] with its 1σ: the scatter's `s/√N` combined
/// with the uncertainty of the reconstructed rate averaged over the same samples.
pub fn gyro_bias(pass: &Pass, batch: &BatchResult) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let diffs: Vec<Vector3<f64>> = pass
        .gyro_dps
        .iter()
        .zip(&batch.states)
        .filter_map(|(g, s)| g.map(|g| g - s.omega_abs_rad_s.map(f64::to_degrees)))
        .collect();
    let n = diffs.len();
    if n < MIN_GYRO_SAMPLES {
        return None;
    }
    let mean = diffs.iter().sum::<Vector3<f64>>() / n as f64;
    let var = diffs
        .iter()
        .map(|d| (d - mean).component_mul(&(d - mean)))
        .sum::<Vector3<f64>>()
        / (n as f64 - 1.0);
    let m = &batch.omega_sensitivity_mean;
    let rate_cov = m * &batch.covariance * m.transpose();
    let deg2 = (180.0 / std::f64::consts::PI).powi(2);
    let sigma = Vector3::from_fn(|i, _| (var[i] / n as f64 + rate_cov[(i, i)] * deg2).sqrt());
    Some((mean, sigma))
}

/// Fisher information `JᵀJ/σ²` of the nine state-and-bias parameters evaluated at the given
/// (true) values: its inverse is the Cramér–Rao bound of the exact-model batch estimate.
pub fn fisher_information(
    pass: &Pass,
    nominal_inertia: &Matrix3<f64>,
    q0: &Quat,
    omega0_abs_rad_s: &Vector3<f64>,
    bias_nt: &Vector3<f64>,
    sigma_nt: f64,
) -> Result<DMatrix<f64>> {
    let inertia = InertiaModel::new(*nominal_inertia);
    let mut problem = Batch {
        pass,
        inertia: &inertia,
        q_ref: *q0,
        window: pass.len(),
        extras: Extras::default(),
        noise_nt: sigma_nt,
        mask: &pass.mag_inlier,
        huber_k: f64::INFINITY,
        step_at: &[],
        coupling_fixed: Matrix3::zeros(),
        cost_states: None,
    };
    let x = DVector::from_vec(vec![
        0.0,
        0.0,
        0.0,
        omega0_abs_rad_s.x,
        omega0_abs_rad_s.y,
        omega0_abs_rad_s.z,
        bias_nt.x,
        bias_nt.y,
        bias_nt.z,
    ]);
    Ok(problem.linearize(&x)?.jtj / (sigma_nt * sigma_nt))
}
