//! The batch least-squares problem: the parameter vector and its decoding, the predicted
//! readings, the Jacobian from the variational equations, the Huber loss and the priors of the
//! extras, and the rate noise the fitted model leaves for the filter.
use super::model::{
    mag_scale_jacobian, mag_scale_matrix, propagate, sensitivities_along, Extras, InertiaModel,
    Model, Pass, Sens, N_DYN,
};
use crate::attitude::{
    attitude_matrix, quat_exp, quat_log, quat_mul, skew, AttitudeState, Inertia, Quat,
};
use crate::error::Result;
use crate::least_squares::{Normal, Problem, Settings};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, Vector3};

/// The batch least-squares problem over the first `window` samples.
pub(super) struct Batch<'a> {
    pub(super) pass: &'a Pass,
    pub(super) inertia: &'a InertiaModel,
    pub(super) q_ref: Quat,
    pub(super) window: usize,
    pub(super) extras: Extras,
    /// Measurement noise [nT], to weigh the priors of the extras against the residuals.
    pub(super) noise_nt: f64,
    /// Readings that may be used, per sample and axis (outliers excluded).
    pub(super) mask: &'a [[bool; 3]],
    /// Huber threshold [σ] of the per-axis loss; infinite for plain least squares.
    pub(super) huber_k: f64,
    /// First sample of each bias step (`extras.bias_steps` of them, ascending).
    pub(super) step_at: &'a [usize],
    /// The coupling used while `extras.coupling` is off (the calibration's, in the search).
    pub(super) coupling_fixed: Matrix3<f64>,
    /// The states of the last [`Problem::cost`], with the point, reference and window they
    /// are for: Levenberg–Marquardt linearises at the trial point it just accepted, and need
    /// not integrate the same motion again.
    pub(super) cost_states: Option<CostStates>,
}

/// The states of one trial point: `(x, q_ref, window, states)`.
pub(super) type CostStates = (DVector<f64>, Quat, usize, Vec<AttitudeState>);

/// A priori 1σ of the residual dipole [A·m²] and of the inertia-shape parameters: what is known
/// of a CubeSat before flight. The extras are estimated as a maximum a posteriori fit so that a
/// short window or a poor pass cannot send them wandering.
pub const DIPOLE_PRIOR_AM2: f64 = 0.02;
pub const INERTIA_PRIOR: f64 = 0.2;
/// A priori 1σ of each element of the torquer coupling `C` [nT per A·m²] (in
/// [`crate::priors`], which the calibration shares).
pub use crate::priors::COUPLING_PRIOR_NT_PER_AM2;
/// A priori 1σ of each element of the magnetometer's residual scale `D` (dimensionless): a few
/// per cent, what a ground calibration leaves or a wrong scalar correction puts in.
pub const MAG_SCALE_PRIOR: f64 = 0.03;
/// Prior 1σ of the bias drift [nT/h]: the seed's on-board sources, a few hundred nT over a
/// pass; the prior keeps a drift a short pass cannot see near zero.
pub const DRIFT_PRIOR_NT_PER_H: f64 = 3000.0;
/// Huber threshold of the robust loss, and the residual beyond which a reading is an outlier
/// and excluded from the final fit [σ].
pub const HUBER_K: f64 = 3.0;
pub const OUTLIER_SIGMA: f64 = 5.0;
/// A fit has converged once a step lowers χ² (the cost in units of the noise variance) by at
/// most this: the step moved the parameters by at most 0.03 of their σ (`Δχ² = |δ/σ|²`), and
/// near the minimum the steps shrink by a factor of 10 or more each. The relative test alone
/// (1e-8 of a χ² of 10⁴) asks for 10⁻⁴, one or two whole-pass iterations more for nothing the
/// σ can see. (At 0.01 one 1 Hz trust row moved by 0.3 nT, 0.01σ; at 0.001 none does.)
pub(super) const CHI2_TOLERANCE: f64 = 0.001;

/// Levenberg–Marquardt settings of the fits that matter (the search's first windows, the
/// whole pass, the refits) at the noise `noise_nt` [nT]: 40 iterations, a cost change of
/// 1e-8 of the cost or [`CHI2_TOLERANCE`] of χ², step 1e-9.
pub(super) fn fit_settings(noise_nt: f64) -> Settings {
    Settings {
        max_iterations: 40,
        cost_tolerance: 1e-8,
        cost_floor: CHI2_TOLERANCE * noise_nt * noise_nt,
        step_tolerance: 1e-9,
        initial_damping: INITIAL_DAMPING,
    }
}

/// The first Levenberg–Marquardt damping of the batch's fits, relative to `diag(JᵀJ)`. Each
/// fit starts from a good point (a start's first window, or the window before it grown): at
/// the usual 1e-4 the damping held back the weakly observed directions (the inertia, the
/// dipole), so that χ² fell by only about a third per iteration while μ shrank by three each
/// time; six whole-pass iterations where Gauss–Newton needs two. A step that fails still
/// raises μ as before.
pub(super) const INITIAL_DAMPING: f64 = 1e-7;

/// Decoded parameter vector.
pub(super) struct Params {
    pub(super) q0: Quat,
    pub(super) omega0_rad_s: Vector3<f64>,
    pub(super) bias_nt: Vector3<f64>,
    pub(super) dipole_am2: Vector3<f64>,
    pub(super) inertia_p: [f64; 6],
    pub(super) coupling: Matrix3<f64>,
    /// The symmetric residual scale `D` (zero when not estimated).
    pub(super) mag_scale: Matrix3<f64>,
    pub(super) bias_steps_nt: Vec<Vector3<f64>>,
    /// The bias drift `r` [nT/h] (zero when not estimated).
    pub(super) bias_drift_nt_per_h: Vector3<f64>,
}

impl Batch<'_> {
    pub(super) fn n_params(&self) -> usize {
        9 + self.extras.count()
    }

    pub(super) fn decode(&self, x: &DVector<f64>) -> Params {
        let mut i = 9;
        let mut dipole_am2 = Vector3::zeros();
        let mut inertia_p = [0.0; 6];
        if self.extras.residual_dipole {
            dipole_am2 = Vector3::new(x[i], x[i + 1], x[i + 2]);
            i += 3;
        }
        if self.extras.inertia {
            for (k, p) in inertia_p.iter_mut().take(5).enumerate() {
                *p = x[i + k];
            }
        }
        if self.extras.has_scale() {
            inertia_p[5] = x[self.extras.scale_at()];
        }
        let mut coupling = Matrix3::zeros();
        if self.extras.coupling {
            let c = self.extras.coupling_at();
            coupling = Matrix3::from_fn(|r, j| x[c + 3 * r + j]);
        }
        let mag_scale = if self.extras.mag_scale {
            let d = self.extras.mag_scale_at();
            mag_scale_matrix(&x.as_slice()[d..d + 6])
        } else {
            Matrix3::zeros()
        };
        let st = self.extras.steps_at();
        let bias_steps_nt = (0..self.extras.bias_steps)
            .map(|j| Vector3::new(x[st + 3 * j], x[st + 3 * j + 1], x[st + 3 * j + 2]))
            .collect();
        let bias_drift_nt_per_h = if self.extras.bias_drift {
            let d = self.extras.drift_at();
            Vector3::new(x[d], x[d + 1], x[d + 2])
        } else {
            Vector3::zeros()
        };
        Params {
            coupling,
            mag_scale,
            bias_steps_nt,
            bias_drift_nt_per_h,
            q0: quat_mul(&quat_exp(&Vector3::new(x[0], x[1], x[2])), &self.q_ref),
            omega0_rad_s: Vector3::new(x[3], x[4], x[5]),
            bias_nt: Vector3::new(x[6], x[7], x[8]),
            dipole_am2,
            inertia_p,
        }
    }

    fn model(&self, p: &Params) -> Result<Model> {
        Ok(Model {
            inertia: Inertia::new(self.inertia.tensor(&p.inertia_p))?,
            basis: self.inertia.basis,
            residual_dipole_am2: p.dipole_am2,
        })
    }

    /// Column of the full parameter vector for sensitivity column `c`, if estimated.
    pub(super) fn param_of_dyn(&self, c: usize) -> Option<usize> {
        match c {
            0..=5 => Some(c),
            6..=8 => self.extras.residual_dipole.then_some(9 + c - 6),
            9..=13 => self
                .extras
                .inertia
                .then_some(self.extras.inertia_at() + c - 9),
            _ => self.extras.has_scale().then_some(self.extras.scale_at()),
        }
    }

    /// The Jacobian block of sample k's predicted field: `∂(A·B_O + ΔB)/∂ξ`.
    fn jacobian_row(
        &self,
        k: usize,
        b_body_nt: &Vector3<f64>,
        s: &Sens,
        m_prev: &Vector3<f64>,
        mag_scale: &Matrix3<f64>,
    ) -> DMatrix<f64> {
        let n = self.n_params();
        let mut h = DMatrix::zeros(3, n);
        let bx = (Matrix3::identity() + mag_scale) * skew(b_body_nt);
        let st = bx * s.fixed_rows::<3>(0);
        for c in 0..N_DYN {
            if let Some(p) = self.param_of_dyn(c) {
                for r in 0..3 {
                    h[(r, p)] = st[(r, c)];
                }
            }
        }
        for r in 0..3 {
            h[(r, 6 + r)] = 1.0;
        }
        if self.extras.coupling {
            let c = self.extras.coupling_at();
            for r in 0..3 {
                for j in 0..3 {
                    h[(r, c + 3 * r + j)] = m_prev[j];
                }
            }
        }
        if self.extras.mag_scale {
            let d = self.extras.mag_scale_at();
            let g = mag_scale_jacobian(b_body_nt);
            for r in 0..3 {
                for j in 0..6 {
                    h[(r, d + j)] = g[(r, j)];
                }
            }
        }
        let st = self.extras.steps_at();
        for (j, _) in self.step_at.iter().enumerate().filter(|(_, at)| k >= **at) {
            for r in 0..3 {
                h[(r, st + 3 * j + r)] = 1.0;
            }
        }
        if self.extras.bias_drift {
            let d = self.extras.drift_at();
            let hours = self.pass.t_s[k] / 3600.0;
            for r in 0..3 {
                h[(r, d + r)] = hours;
            }
        }
        h
    }

    /// Per-axis weight and cost of a residual under the Huber loss.
    fn robust(&self, r: f64) -> (f64, f64) {
        let u = r.abs() / self.noise_nt;
        if u <= self.huber_k {
            (1.0, r * r)
        } else {
            let k = self.huber_k;
            (k / u, self.noise_nt.powi(2) * (2.0 * k * u - k * k))
        }
    }

    /// The model of sample k's reading.
    fn predicted(&self, p: &Params, state: &AttitudeState, k: usize) -> Vector3<f64> {
        (Matrix3::identity() + p.mag_scale)
            * attitude_matrix(&state.q)
            * self.pass.samples[k].b_orb_nt
            + p.bias_nt
            + if self.extras.coupling {
                p.coupling
            } else {
                self.coupling_fixed
            } * self.pass.dipole_during_am2(k)
            + self
                .step_at
                .iter()
                .zip(&p.bias_steps_nt)
                .filter(|(at, _)| k >= **at)
                .map(|(_, d)| d)
                .sum::<Vector3<f64>>()
            + p.bias_drift_nt_per_h * (self.pass.t_s[k] / 3600.0)
    }

    /// Prior weights `(σ_noise/σ_prior)²` of the parameters (zero for state and bias).
    fn prior_weight(&self, i: usize) -> f64 {
        if i < 9 {
            return 0.0;
        }
        if i >= self.extras.drift_at() {
            return (self.noise_nt / DRIFT_PRIOR_NT_PER_H).powi(2);
        }
        if i >= self.extras.steps_at() {
            return 0.0;
        }
        let prior = if i < self.extras.inertia_at() {
            DIPOLE_PRIOR_AM2
        } else if i < self.extras.coupling_at() {
            INERTIA_PRIOR
        } else if i < self.extras.mag_scale_at() {
            COUPLING_PRIOR_NT_PER_AM2
        } else {
            MAG_SCALE_PRIOR
        };
        (self.noise_nt / prior).powi(2)
    }

    fn prior_cost(&self, x: &DVector<f64>) -> f64 {
        (9..x.len())
            .map(|i| self.prior_weight(i) * x[i] * x[i])
            .sum()
    }

    /// Residuals of every reading at `x` [nT] (None where the sample has none), along the
    /// states of the last cost or linearisation where they are this point's.
    pub(super) fn residuals(&self, x: &DVector<f64>) -> Result<Vec<Option<Vector3<f64>>>> {
        let p = self.decode(x);
        let fresh;
        let states = match self.cached_states(x) {
            Some(states) => states,
            None => {
                fresh = self.trajectory(x, false)?.1;
                &fresh
            }
        };
        Ok((0..self.window)
            .map(|k| self.pass.mag_nt[k].map(|m| m - self.predicted(&p, &states[k], k)))
            .collect())
    }

    /// The states of the last cost or linearisation, where they are those of `x` (same
    /// point, reference attitude and window; the states depend on nothing else).
    fn cached_states(&self, x: &DVector<f64>) -> Option<&Vec<AttitudeState>> {
        self.cost_states
            .as_ref()
            .filter(|(at, q_ref, window, _)| {
                at == x && *q_ref == self.q_ref && *window == self.window
            })
            .map(|c| &c.3)
    }

    /// Takes the states of the last cost or linearisation where they are those of `x`.
    fn take_cached_states(&mut self, x: &DVector<f64>) -> Option<Vec<AttitudeState>> {
        self.cached_states(x)?;
        self.cost_states.take().map(|c| c.3)
    }

    /// RMS of the used residuals within [`OUTLIER_SIGMA`]·σ: the fit's noise level, which
    /// spikes cannot inflate.
    pub(super) fn inlier_rms(&self, x: &DVector<f64>) -> f64 {
        match self.residuals(x) {
            Ok(res) => self.inlier_rms_of(&res),
            Err(_) => f64::INFINITY,
        }
    }

    /// [`Batch::inlier_rms`] of residuals already computed.
    pub(super) fn inlier_rms_of(&self, res: &[Option<Vector3<f64>>]) -> f64 {
        let limit = OUTLIER_SIGMA * self.noise_nt;
        let (mut sum, mut n) = (0.0, 0usize);
        for (k, r) in res.iter().enumerate() {
            let Some(r) = r else { continue };
            for a in (0..3).filter(|a| self.mask[k][*a] && r[*a].abs() < limit) {
                sum += r[a] * r[a];
                n += 1;
            }
        }
        if n == 0 {
            f64::INFINITY
        } else {
            (sum / n as f64).sqrt()
        }
    }

    fn trajectory(
        &self,
        x: &DVector<f64>,
        sensitivities: bool,
    ) -> Result<(Params, Vec<AttitudeState>, Vec<Sens>)> {
        self.trajectory_with(x, sensitivities, None)
    }

    /// [`Batch::trajectory`], along `cached` states of this very point when given.
    fn trajectory_with(
        &self,
        x: &DVector<f64>,
        sensitivities: bool,
        cached: Option<Vec<AttitudeState>>,
    ) -> Result<(Params, Vec<AttitudeState>, Vec<Sens>)> {
        let p = self.decode(x);
        let model = self.model(&p)?;
        let x0 = AttitudeState {
            q: p.q0,
            omega_abs_rad_s: p.omega0_rad_s,
        };
        let (states, sens) = match cached {
            Some(states) => {
                let sens = sensitivities_along(self.pass, &model, &states, self.columns())?;
                (states, sens)
            }
            None => propagate(
                self.pass,
                &model,
                &x0,
                self.window,
                sensitivities,
                self.columns(),
            )?,
        };
        Ok((p, states, sens))
    }

    /// Sensitivity columns the propagation carries: only those the extras need.
    fn columns(&self) -> usize {
        if self.extras.has_scale() {
            N_DYN
        } else if self.extras.inertia {
            14
        } else if self.extras.residual_dipole {
            9
        } else {
            6
        }
    }
}

impl Batch<'_> {
    /// The normal equations at `x`, with the trajectory and sensitivities they came from.
    pub(super) fn linearize_with_trajectory(
        &mut self,
        x: &DVector<f64>,
    ) -> Result<(Normal, Params, Vec<AttitudeState>, Vec<Sens>)> {
        let cached = self.take_cached_states(x);
        let (p, states, sens) = self.trajectory_with(x, true, cached)?;
        let normal = self.normal_from(x, &p, &states, &sens);
        Ok((normal, p, states, sens))
    }

    fn normal_from(
        &self,
        x: &DVector<f64>,
        p: &Params,
        states: &[AttitudeState],
        sens: &[Sens],
    ) -> Normal {
        let n = self.n_params();
        let mut jtj = DMatrix::zeros(n, n);
        let mut jtr = DVector::zeros(n);
        let (mut cost, mut residuals) = (0.0, 0);
        for k in 0..self.window {
            let Some(meas) = self.pass.mag_nt[k] else {
                continue;
            };
            let b_body = attitude_matrix(&states[k].q) * self.pass.samples[k].b_orb_nt;
            let r = meas - self.predicted(p, &states[k], k);
            let h = self.jacobian_row(
                k,
                &b_body,
                &sens[k],
                &self.pass.dipole_during_am2(k),
                &p.mag_scale,
            );
            // r = meas − h(ξ): ∂r/∂ξ = −H; each axis weighted by its Huber weight (zero where
            // masked), accumulated in place as JᵀWJ and JᵀWr.
            let mut hw = h.clone();
            let mut rw = Vector3::zeros();
            for axis in 0..3 {
                let w = if self.mask[k][axis] {
                    let (w, c) = self.robust(r[axis]);
                    cost += c;
                    residuals += 1;
                    w
                } else {
                    0.0
                };
                hw.row_mut(axis).scale_mut(w);
                rw[axis] = r[axis];
            }
            jtj.gemm_tr(1.0, &hw, &h, 1.0);
            jtr.gemv_tr(-1.0, &hw, &rw, 1.0);
        }
        for i in 9..n {
            let w = self.prior_weight(i);
            jtj[(i, i)] += w;
            jtr[i] += w * x[i];
        }
        cost += self.prior_cost(x);
        Normal {
            cost,
            jtj,
            jtr,
            residuals,
        }
    }
}

impl Problem for Batch<'_> {
    fn linearize(&mut self, x: &DVector<f64>) -> Result<Normal> {
        let cached = self.take_cached_states(x);
        let (p, states, sens) = self.trajectory_with(x, true, cached)?;
        let normal = self.normal_from(x, &p, &states, &sens);
        // Kept for the residuals at the solution, which is the last point linearised.
        self.cost_states = Some((x.clone(), self.q_ref, self.window, states));
        Ok(normal)
    }

    fn cost(&mut self, x: &DVector<f64>) -> Result<f64> {
        let Ok((p, states, _)) = self.trajectory(x, false) else {
            return Ok(f64::INFINITY);
        };
        let data: f64 = (0..self.window)
            .filter_map(|k| {
                self.pass.mag_nt[k].map(|m| {
                    let r = m - self.predicted(&p, &states[k], k);
                    (0..3)
                        .filter(|a| self.mask[k][*a])
                        .map(|a| self.robust(r[a]).1)
                        .sum::<f64>()
                })
            })
            .sum();
        let cost = data + self.prior_cost(x);
        self.cost_states = Some((x.clone(), self.q_ref, self.window, states));
        Ok(cost)
    }

    fn retract(&self, x: &DVector<f64>, dx: &DVector<f64>) -> DVector<f64> {
        let mut out = x + dx;
        let q = quat_mul(
            &quat_exp(&Vector3::new(dx[0], dx[1], dx[2])),
            &quat_exp(&Vector3::new(x[0], x[1], x[2])),
        );
        let theta = quat_log(&q);
        out[0] = theta.x;
        out[1] = theta.y;
        out[2] = theta.z;
        out
    }
}

/// Every how many samples the torque uncertainty is evaluated along the pass.
const TORQUE_NOISE_STRIDE_SAMPLES: usize = 10;
/// The tumble rate below which the decorrelation time stops growing [rad/s].
const MIN_TUMBLE_RATE_RAD_S: f64 = 1e-3;
/// Bounds of the decorrelation time `τ = 1/|Ω_rel|` of the model's torque error [s].
const MIN_CORRELATION_TIME_S: f64 = 1.0;
const MAX_CORRELATION_TIME_S: f64 = 300.0;

/// The rate process noise that stands for what the batch's model leaves uncertain: the
/// residual dipole (its posterior covariance, or its prior where it was not estimated) and the
/// inertia shape (likewise). Their angular-acceleration error, `J⁻¹·[B×]·δm` and
/// `−J⁻¹·Ω×(δJ·Ω)`, is a constant-parameter error seen through the tumble, so it decorrelates
/// over `τ = 1/|Ω_rel|`; a first-order Gauss–Markov process of variance `σ²` and time constant
/// `τ` has the low-frequency density `2σ²τ`, which is what the filter gets per axis
/// (Maybeck, *Stochastic Models, Estimation and Control* I, §4.11; Gelb, *Applied Optimal
/// Estimation*, Table 3.9-1).
pub(super) fn torque_noise_density(
    pass: &Pass,
    inertia: &InertiaModel,
    j: &Inertia,
    states: &[AttitudeState],
    extras: Extras,
    covariance: &DMatrix<f64>,
) -> Vector3<f64> {
    let dipole_cov = if extras.residual_dipole {
        Matrix3::from_fn(|r, c| covariance[(9 + r, 9 + c)])
    } else {
        Matrix3::identity() * DIPOLE_PRIOR_AM2.powi(2)
    };
    // Shape (5) and scale (1): the posterior where estimated, else the prior.
    let mut inertia_cov = SMatrix::<f64, 6, 6>::identity() * INERTIA_PRIOR.powi(2);
    if extras.inertia {
        let at = extras.inertia_at();
        inertia_cov
            .fixed_view_mut::<5, 5>(0, 0)
            .copy_from(&SMatrix::<f64, 5, 5>::from_fn(|r, c| {
                covariance[(at + r, at + c)]
            }));
    }
    if extras.has_scale() {
        inertia_cov[(5, 5)] = covariance[(extras.scale_at(), extras.scale_at())];
    }
    let (mut acc, mut tau, mut n) = (Matrix3::zeros(), 0.0, 0usize);
    for k in (0..states.len()).step_by(TORQUE_NOISE_STRIDE_SAMPLES) {
        let s = &states[k];
        let e = &pass.samples[k];
        let b_t = attitude_matrix(&s.q) * e.b_orb_nt * 1e-9;
        let g_m = j.solve_matrix(&skew(&b_t));
        // ∂Ω̇/∂p = −J⁻¹(E·Ω̇ + Ω×(E·Ω)), with Ω̇ ≈ J⁻¹(m×B) where the torquers act.
        let omega = s.omega_abs_rad_s;
        let omega_dot = j.solve(&pass.dipole_am2[k].cross(&b_t));
        let mut g_j = SMatrix::<f64, 3, 6>::zeros();
        for (i, ei) in inertia.basis.iter().enumerate() {
            let forcing = if i == 5 {
                // The scale leaves torque-free and gravity-gradient motion unchanged.
                ei * omega_dot
            } else {
                ei * omega_dot + omega.cross(&(ei * omega))
            };
            g_j.set_column(i, &j.solve(&-forcing));
        }
        acc += g_m * dipole_cov * g_m.transpose() + g_j * inertia_cov * g_j.transpose();
        tau += 1.0
            / s.omega_rel_rad_s(e.w_orb_rad_s)
                .norm()
                .max(MIN_TUMBLE_RATE_RAD_S);
        n += 1;
    }
    let n = n.max(1) as f64;
    let tau = (tau / n).clamp(MIN_CORRELATION_TIME_S, MAX_CORRELATION_TIME_S);
    Vector3::from_fn(|i, _| 2.0 * acc[(i, i)] / n * tau)
}

/// The variational Jacobian against central differences of the residuals, and the Cramér–Rao
/// bound (`fisher_information`, what `bench accuracy --check` grades the batch against) from
/// the finite-difference Jacobian.
#[cfg(test)]
mod tests {
    use super::super::{fisher_information, InertiaModel};
    use super::*;
    use crate::sim::{simulate, Scenario};

    /// A 300-s tumble of `examples/tumble.json`, free or under the torquers (then the log has
    /// the dipole, for the coupling and the inertia scale), with the true initial state.
    fn pass(controlled: bool) -> (Scenario, Pass, AttitudeState) {
        pass_sampled(controlled, 1.0, 300.0)
    }

    /// [`pass`] over `duration_s`, read every `sample_s`.
    fn pass_sampled(
        controlled: bool,
        sample_s: f64,
        duration_s: f64,
    ) -> (Scenario, Pass, AttitudeState) {
        let mut sc: Scenario =
            serde_json::from_str(include_str!("../../../examples/tumble.json")).unwrap();
        sc.duration_s = duration_s;
        sc.sample_s = sample_s;
        if controlled {
            sc.k_omega = Some(2.32e4);
            sc.k_a = Some(13.4);
            sc.dipole_max_am2 = Some(0.1);
        }
        let sim = simulate(&sc).unwrap();
        let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
        assert_eq!(pass.has_dipole(), controlled);
        let t0 = &sim.truth[0];
        let truth = AttitudeState {
            q: Quat::from(t0.q),
            omega_abs_rad_s: Vector3::from(t0.omega_abs_dps).map(f64::to_radians),
        };
        (sc, pass, truth)
    }

    fn batch<'a>(
        pass: &'a Pass,
        inertia: &'a InertiaModel,
        q_ref: Quat,
        extras: Extras,
        mask: &'a [[bool; 3]],
        step_at: &'a [usize],
    ) -> Batch<'a> {
        Batch {
            pass,
            inertia,
            q_ref,
            window: pass.len(),
            extras,
            noise_nt: 300.0,
            mask,
            huber_k: f64::INFINITY,
            step_at,
            coupling_fixed: Matrix3::zeros(),
            cost_states: None,
        }
    }

    /// `∂(predicted field)/∂ξ` as `normal_from` uses it: the rows of `jacobian_row` stacked
    /// over the samples (3 per sample).
    fn analytic(b: &Batch, x: &DVector<f64>) -> DMatrix<f64> {
        let (p, states, sens) = b.trajectory(x, true).unwrap();
        let mut j = DMatrix::zeros(3 * b.window, b.n_params());
        for k in 0..b.window {
            let b_body = attitude_matrix(&states[k].q) * b.pass.samples[k].b_orb_nt;
            let h = b.jacobian_row(
                k,
                &b_body,
                &sens[k],
                &b.pass.dipole_during_am2(k),
                &p.mag_scale,
            );
            j.view_mut((3 * k, 0), (3, b.n_params())).copy_from(&h);
        }
        j
    }

    /// Central differences of the predicted field (`meas − residual`) along the problem's own
    /// retraction (the attitude perturbed on the left, as the sensitivities are).
    fn numeric(b: &Batch, x: &DVector<f64>) -> DMatrix<f64> {
        let e = &b.extras;
        let mut j = DMatrix::zeros(3 * b.window, b.n_params());
        for i in 0..b.n_params() {
            // Steps by kind: the terms linear in their parameter (bias, C, steps, drift) take
            // any step; the others one small against their scale (rad, rad/s, A·m², shapes).
            let linear = (6..9).contains(&i)
                || (e.coupling && (e.coupling_at()..e.mag_scale_at()).contains(&i))
                || i >= e.steps_at();
            let h = match i {
                3..=5 => 1e-6,
                _ if linear => 1.0,
                _ => 1e-5,
            };
            let mut d = DVector::zeros(b.n_params());
            d[i] = h;
            let plus = b.residuals(&b.retract(x, &d)).unwrap();
            let minus = b.residuals(&b.retract(x, &(-&d))).unwrap();
            for k in 0..b.window {
                let g = (minus[k].unwrap() - plus[k].unwrap()) / (2.0 * h);
                for r in 0..3 {
                    j[(3 * k + r, i)] = g[r];
                }
            }
        }
        j
    }

    /// The worst column error `|J_fd − J|/|J|` and its column.
    fn worst_column(fd: &DMatrix<f64>, j: &DMatrix<f64>) -> (usize, f64) {
        (0..j.ncols())
            .map(|c| (c, (fd.column(c) - j.column(c)).norm() / j.column(c).norm()))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a })
    }

    /// At a point off the truth (attitude 0.02 rad from `q_ref`, rate, bias and every extra
    /// off their true or nominal values): the 9 state-and-bias columns, the 17 with the
    /// residual dipole and the inertia shape, and every extra (inertia scale, the coupling
    /// `C`, the residual scale `D`, a bias step and a drift: 39 columns) agree with central
    /// differences to 5e-5 relative per column (measured worst: 1.4e-5 in every set, in the
    /// attitude column: the sensitivities' RK4 at one step per sample second); the 17 on a 30 s
    /// log of 30 min (2.8 rad between readings: 29 inner RK4 steps an interval, their states
    /// from RK4 of the motion) to 2e-4 (measured 6.5e-5). Fails on a sensitivity block scaled or signed wrong
    /// (∂/∂Ω₀ off by a step factor, a transposed `[B×]`), a Jacobian missing `(I + D)`, or a
    /// step column switched on a sample early.
    #[test]
    fn the_batch_jacobian_is_the_derivative_of_its_residuals() {
        let all = Extras {
            residual_dipole: true,
            inertia: true,
            inertia_scale: true,
            coupling: true,
            mag_scale: true,
            bias_steps: 1,
            bias_drift: true,
        };
        let some = Extras {
            residual_dipole: true,
            inertia: true,
            ..Extras::default()
        };
        for (controlled, extras, steps_at, n, sample_s, duration_s, bound) in [
            (false, Extras::default(), vec![], 9, 1.0, 300.0, 5e-5),
            (false, some, vec![], 17, 1.0, 300.0, 5e-5),
            (true, all, vec![150], 39, 1.0, 300.0, 5e-5),
            (false, some, vec![], 17, 30.0, 1800.0, 2e-4),
        ] {
            let (sc, pass, truth) = pass_sampled(controlled, sample_s, duration_s);
            let inertia = InertiaModel::new(Matrix3::from_fn(|i, j| sc.inertia_kgm2[i][j]));
            let mask = vec![[true; 3]; pass.len()];
            let b = batch(&pass, &inertia, truth.q, extras, &mask, &steps_at);
            assert_eq!(b.n_params(), n);
            let e = &b.extras;
            let x = DVector::from_fn(n, |i, _| {
                let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                let size = match i {
                    0..=2 => return [0.02, -0.015, 0.01][i],
                    3..=5 => return truth.omega_abs_rad_s[i - 3] + [0.002, -0.003, 0.001][i - 3],
                    6..=8 => return sc.mag_bias_nt[i - 6] + 150.0,
                    9..=11 => 0.004,                 // residual dipole [A·m²]
                    _ if i >= e.steps_at() => 300.0, // step [nT], drift [nT/h]
                    _ if e.coupling && i >= e.coupling_at() && i < e.mag_scale_at() => 2000.0,
                    _ => 0.02, // inertia shape and scale, D
                };
                sign * size * (1.0 + 0.1 * (i % 5) as f64)
            });
            let j = analytic(&b, &x);
            let fd = numeric(&b, &x);
            let (c, err) = worst_column(&fd, &j);
            eprintln!("{n} parameters, {sample_s} s: worst column {c}, relative error {err:.2e}");
            assert!(
                err < bound,
                "{n} parameters: column {c} off by {err:.2e} relative"
            );
        }
    }

    /// Linearising right after `cost` at the same point reuses its states and gives the very
    /// normal equations of a fresh linearisation; after a cost at another rate, or with the
    /// reference moved, it integrates the motion again (and gives the fresh result there too).
    #[test]
    fn a_linearisation_after_the_cost_at_its_point_is_a_fresh_one() {
        let (sc, pass, truth) = pass(false);
        let inertia = InertiaModel::new(Matrix3::from_fn(|i, j| sc.inertia_kgm2[i][j]));
        let mask = vec![[true; 3]; pass.len()];
        let problem = || batch(&pass, &inertia, truth.q, Extras::default(), &mask, &[]);
        let x0 = DVector::from_fn(9, |i, _| match i {
            0..=2 => 0.01,
            3..=5 => truth.omega_abs_rad_s[i - 3],
            _ => sc.mag_bias_nt[i - 6],
        });
        let mut x1 = x0.clone();
        x1[3] += 1e-3;
        let fresh = |x: &DVector<f64>| problem().linearize(x).unwrap();
        let same = |a: &Normal, b: &Normal| a.jtj == b.jtj && a.jtr == b.jtr && a.cost == b.cost;
        let mut b = problem();
        b.cost(&x1).unwrap();
        assert!(b.cost_states.is_some());
        assert!(
            same(&b.linearize(&x1).unwrap(), &fresh(&x1)),
            "after its own cost"
        );
        assert!(
            b.cached_states(&x1).is_some() && b.cached_states(&x0).is_none(),
            "the states are kept for their point only"
        );
        let res = b.residuals(&x1).unwrap();
        assert!(
            res == problem().residuals(&x1).unwrap(),
            "residuals along the kept states"
        );
        b.cost(&x1).unwrap();
        assert!(
            same(&b.linearize(&x0).unwrap(), &fresh(&x0)),
            "after another point's cost"
        );
        b.cost(&x0).unwrap();
        let q_moved = quat_mul(&quat_exp(&Vector3::new(0.0, 0.05, 0.0)), &truth.q);
        let mut moved = Batch {
            q_ref: q_moved,
            ..b
        };
        let fresh_moved = batch(&pass, &inertia, q_moved, Extras::default(), &mask, &[])
            .linearize(&x0)
            .unwrap();
        assert!(
            same(&moved.linearize(&x0).unwrap(), &fresh_moved),
            "after a cost about another reference"
        );
    }

    /// The Cramér–Rao bound of the nine state-and-bias parameters from `fisher_information`
    /// equals the one from the finite-difference Jacobian, `σ²·(J_fdᵀJ_fd)⁻¹`, on every
    /// diagonal element. Fails when the information the CRB check uses is not the
    /// residuals' (a scaled sensitivity block moves the "CRB" and σ together, and the ratio
    /// `error / CRB` would hide it).
    #[test]
    fn the_cramer_rao_bound_is_that_of_the_finite_difference_jacobian() {
        let (sc, pass, truth) = pass(false);
        let nominal = Matrix3::from_fn(|i, j| sc.inertia_kgm2[i][j]);
        let bias = Vector3::from(sc.mag_bias_nt);
        let sigma = sc.mag_noise_nt;
        let info = fisher_information(
            &pass,
            &nominal,
            &truth.q,
            &truth.omega_abs_rad_s,
            &bias,
            sigma,
        )
        .unwrap();
        let inertia = InertiaModel::new(nominal);
        let b = batch(
            &pass,
            &inertia,
            truth.q,
            Extras::default(),
            &pass.mag_inlier,
            &[],
        );
        let x = DVector::from_fn(9, |i, _| match i {
            3..=5 => truth.omega_abs_rad_s[i - 3],
            6..=8 => bias[i - 6],
            _ => 0.0,
        });
        let fd = numeric(&b, &x);
        let crb = |m: DMatrix<f64>| {
            let inv = m.try_inverse().unwrap();
            DVector::from_fn(9, |i, _| inv[(i, i)].sqrt())
        };
        let (from_code, from_fd) = (crb(info), crb(fd.transpose() * &fd / (sigma * sigma)));
        let rel = (0..9)
            .map(|i| (from_code[i] / from_fd[i] - 1.0).abs())
            .fold(0.0, f64::max);
        // Measured: 2.7e-5 (the sensitivities' RK4, one step per sample second).
        eprintln!("CRB σ vs finite differences: worst relative {rel:.2e}");
        assert!(rel < 1e-4, "{rel:.2e}: {from_code:?} vs {from_fd:?}");
    }
}
