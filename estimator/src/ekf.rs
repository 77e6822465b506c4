//! The seed's extended Kalman filter over `[q, Ω, ΔB]` (optionally with the gyro and `Δω`) and a
//! Rauch–Tung–Striebel smoother for ground processing.
//!
//! Multiplicative attitude error `q = δq(δθ) ⊗ q̂`, error state `[δθ, δΩ, δΔB (, δΔω)]`:
//! `F = [[−[Ω×], I, 0], [J⁻¹(M_θ), J⁻¹([JΩ×] − [Ω×]J), 0], [0, 0, 0]]`,
//! `H = [[B_B×], 0, I]` for the magnetometer, `H = [0, I, 0, I]` for the gyro
//! (Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*, §6.2
//! and §7.2; Rauch, Tung & Striebel, AIAA J. 3(8), 1965). The bias is a random walk; a step in it
//! (an onboard source switching) is caught by the innovation test and reopens its covariance.
use crate::attitude::{
    attitude_matrix, canonical, quat_exp, quat_mul, rotation_between, skew, torque_jacobians,
    AttitudeState, Inertia, Quat,
};
use crate::environment::{EnvSample, Environment};
use crate::error::{Error, Result};
use crate::integrate::{Extrapolation, Tolerance};
use crate::reconstruction::Pass;
use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3};
use std::collections::VecDeque;

/// Filter tuning. Spectral densities are per second.
#[derive(Debug, Clone, Copy)]
pub struct Tuning {
    pub mag_noise_nt: f64,
    pub gyro_noise_dps: f64,
    /// Rate random walk [rad/s/√s]: covers unmodelled torques (inertia, residual dipole).
    pub rate_walk: f64,
    /// Attitude random walk [rad/√s].
    pub attitude_walk: f64,
    /// Magnetometer-bias random walk [nT/√s].
    pub bias_walk_nt: f64,
    /// Gyro-bias random walk [rad/s/√s].
    pub gyro_bias_walk: f64,
    /// Innovation test: mean normalised innovation over `step_window` samples above this reopens
    /// the bias covariance to `step_sigma_nt`.
    pub step_threshold: f64,
    pub step_window: usize,
    pub step_sigma_nt: f64,
    /// Innovation gate per magnetometer axis [σ]: a reading further than this from the
    /// prediction is an outlier and not used, unless the same axis is gated
    /// `persistent_gate` times in a row, which is a bias step, not a spike.
    pub gate_sigma: f64,
    pub persistent_gate: usize,
    /// Mean-shift test: `T = Σ_axes n·ū²` of the normalised innovations `ν_i/√S_ii` over
    /// `step_window` samples, χ²(3) for a white sequence; above this it is a bias step (a
    /// constant offset in body axes, which an attitude error seen through the tumble is not).
    /// It finds steps too small for the mean-NIS test when the attitude σ is a few tenths of
    /// a degree.
    pub shift_threshold: f64,
}

/// Magnetometer noise of SiriusSat-1 (the seed) [nT, 1σ per axis].
const DEFAULT_MAG_NOISE_NT: f64 = 300.0;
/// Angular velocity sensor noise of SiriusSat-1 (the seed) [deg/s, 1σ per axis].
const DEFAULT_GYRO_NOISE_DPS: f64 = 0.1;
/// Rate random walk [rad/s/√s]: small, the model noise comes from the batch.
const DEFAULT_RATE_WALK_RAD_S_SQRT_S: f64 = 1e-6;
/// Attitude random walk [rad/√s].
const DEFAULT_ATTITUDE_WALK_RAD_SQRT_S: f64 = 1e-6;
/// Magnetometer-bias random walk [nT/√s]: a slow drift, 30 nT over an hour.
const DEFAULT_BIAS_WALK_NT_SQRT_S: f64 = 0.5;
/// Gyro-bias random walk [rad/s/√s].
const DEFAULT_GYRO_BIAS_WALK_RAD_S_SQRT_S: f64 = 1e-7;
/// Mean NIS per axis over the window above which the bias has stepped (≈ 1 for a white
/// sequence) [σ²].
const STEP_NIS_THRESHOLD_SIGMA2: f64 = 3.0;
/// Samples of the bias-step tests' sliding window (30 s at 1 Hz).
const STEP_WINDOW_SAMPLES: usize = 30;
/// 1σ the bias covariance is reopened to at a detected step [nT].
const STEP_REOPEN_SIGMA_NT: f64 = 1500.0;
/// Innovation gate per magnetometer axis [σ].
const GATE_SIGMA: f64 = 5.0;
/// The same axis gated this many times in a row is a bias step, not a spike [samples].
const PERSISTENT_GATE_SAMPLES: usize = 3;
/// Mean-shift statistic above which the bias has stepped: χ²(3) exceeds 35 with probability
/// 1.1e-7.
const SHIFT_THRESHOLD_CHI2: f64 = 35.0;
/// Integration accuracy of the filter's propagation.
const FILTER_TOLERANCE: Tolerance = Tolerance {
    abs: 1e-10,
    rel: 1e-10,
};
/// The transition matrix is expanded to second order over substeps at most this long [s].
const MAX_TRANSITION_SUBSTEP_S: f64 = 1.0;
/// The step tests wait until the attitude σ is below this [deg] (before, an innovation excess
/// is the attitude transient).
const SETTLED_ATTITUDE_SIGMA_DEG: f64 = 1.0;
/// After a reopening the window tests wait this many windows before they may fire again.
const REOPEN_HOLDOFF_WINDOWS: usize = 3;

impl Default for Tuning {
    fn default() -> Self {
        Self {
            mag_noise_nt: DEFAULT_MAG_NOISE_NT,
            gyro_noise_dps: DEFAULT_GYRO_NOISE_DPS,
            rate_walk: DEFAULT_RATE_WALK_RAD_S_SQRT_S,
            attitude_walk: DEFAULT_ATTITUDE_WALK_RAD_SQRT_S,
            bias_walk_nt: DEFAULT_BIAS_WALK_NT_SQRT_S,
            gyro_bias_walk: DEFAULT_GYRO_BIAS_WALK_RAD_S_SQRT_S,
            step_threshold: STEP_NIS_THRESHOLD_SIGMA2,
            step_window: STEP_WINDOW_SAMPLES,
            step_sigma_nt: STEP_REOPEN_SIGMA_NT,
            gate_sigma: GATE_SIGMA,
            persistent_gate: PERSISTENT_GATE_SAMPLES,
            shift_threshold: SHIFT_THRESHOLD_CHI2,
        }
    }
}

/// The dynamics and sensor model the filter runs on: the batch's calibrated model, and what
/// remains uncertain in it.
#[derive(Debug, Clone)]
pub struct FilterModel {
    pub inertia: Inertia,
    /// The satellite's own constant dipole, added to the commanded one [A·m²].
    pub residual_dipole_am2: Vector3<f64>,
    /// `C` of the torquers' field on the magnetometer, `B_meas += C·m_prev` [nT per A·m²].
    pub coupling_nt_per_am2: Matrix3<f64>,
    /// The magnetometer's residual scale `D`, `B_meas = (I + D)·A·B_O + …` (the batch's; zero
    /// where it was not estimated).
    pub mag_scale: Matrix3<f64>,
    /// Extra rate random-walk density per body axis [rad²/s³], the white-noise equivalent of
    /// the torque uncertainty left by the batch's model (see
    /// [`crate::reconstruction::BatchResult::torque_noise_density`]).
    pub model_rate_density: Vector3<f64>,
}

impl FilterModel {
    /// The nominal model: no residual dipole, no coupling, no extra model noise.
    pub fn nominal(inertia: Inertia) -> Self {
        Self {
            inertia,
            residual_dipole_am2: Vector3::zeros(),
            coupling_nt_per_am2: Matrix3::zeros(),
            mag_scale: Matrix3::zeros(),
            model_rate_density: Vector3::zeros(),
        }
    }
}

/// The filter's starting point.
#[derive(Debug, Clone, Copy)]
pub struct Initial {
    pub q: Quat,
    pub omega_abs_rad_s: Vector3<f64>,
    pub mag_bias_nt: Vector3<f64>,
    pub gyro_bias_rad_s: Vector3<f64>,
    pub attitude_sigma_rad: f64,
    pub rate_sigma_rad_s: f64,
    pub bias_sigma_nt: f64,
    pub gyro_bias_sigma_rad_s: f64,
}

/// One estimate with its covariance diagonal blocks.
#[derive(Debug, Clone, Copy)]
pub struct Estimate {
    pub q: Quat,
    pub omega_abs_rad_s: Vector3<f64>,
    pub mag_bias_nt: Vector3<f64>,
    pub gyro_bias_rad_s: Vector3<f64>,
    /// 1σ per axis.
    pub attitude_sigma_rad: Vector3<f64>,
    pub mag_bias_sigma_nt: Vector3<f64>,
    pub gyro_bias_sigma_rad_s: Vector3<f64>,
}

/// Filtered and smoothed series, one entry per sample.
#[derive(Debug, Clone)]
pub struct Output {
    pub filtered: Vec<Estimate>,
    pub smoothed: Vec<Estimate>,
    /// Samples at which a bias step was detected.
    pub steps_detected: Vec<usize>,
    /// The evidence of each: the mean-shift statistic `T` at the detection.
    pub step_scores: Vec<f64>,
    /// Magnetometer readings rejected by the innovation gate: (sample, axis).
    pub outliers: Vec<(usize, usize)>,
    /// Mean normalised innovation squared per used magnetometer axis (≈ 1 when the filter's
    /// covariance is honest).
    pub mean_nis: f64,
}

#[derive(Clone, Copy)]
struct Nominal {
    q: Quat,
    omega: Vector3<f64>,
    bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
}

impl Nominal {
    fn apply<const N: usize>(&self, dx: &SVector<f64, N>) -> Self {
        let d = |i: usize| Vector3::new(dx[i], dx[i + 1], dx[i + 2]);
        Self {
            q: quat_mul(&quat_exp(&d(0)), &self.q).normalize(),
            omega: self.omega + d(3),
            bias: self.bias + d(6),
            gyro_bias: if N > 9 {
                self.gyro_bias + d(9)
            } else {
                self.gyro_bias
            },
        }
    }

    fn minus<const N: usize>(&self, other: &Self) -> SVector<f64, N> {
        let mut v = SVector::<f64, N>::zeros();
        let parts = [
            rotation_between(&other.q, &self.q),
            self.omega - other.omega,
            self.bias - other.bias,
            self.gyro_bias - other.gyro_bias,
        ];
        for (b, p) in parts.iter().enumerate().take(N / 3) {
            v.fixed_rows_mut::<3>(3 * b).copy_from(p);
        }
        v
    }

    fn estimate<const N: usize>(&self, p: &SMatrix<f64, N, N>) -> Estimate {
        let sd = |i: usize| {
            Vector3::new(
                p[(i, i)].max(0.0).sqrt(),
                p[(i + 1, i + 1)].max(0.0).sqrt(),
                p[(i + 2, i + 2)].max(0.0).sqrt(),
            )
        };
        Estimate {
            q: canonical(&self.q),
            omega_abs_rad_s: self.omega,
            mag_bias_nt: self.bias,
            gyro_bias_rad_s: self.gyro_bias,
            attitude_sigma_rad: sd(0),
            mag_bias_sigma_nt: sd(6),
            gyro_bias_sigma_rad_s: if N > 9 { sd(9) } else { Vector3::zeros() },
        }
    }
}

/// The error-state dynamics matrix at a nominal state: its only non-zero block, the 6×6 of
/// `[δθ, δΩ]` (the biases are constant in the model, so their rows and columns of `F` are
/// zero and `Φ = diag(A, I)`).
fn dynamics_matrix(
    inertia: &Inertia,
    env: &EnvSample,
    dipole: &Vector3<f64>,
    x: &Nominal,
) -> Matrix6<f64> {
    let a = attitude_matrix(&x.q);
    let b_t = a * env.b_orb_nt * 1e-9;
    let e3: Vector3<f64> = a.column(2).into();
    let (m_theta, m_omega) =
        torque_jacobians(&inertia.j_kgm2, &x.omega, dipole, &b_t, &e3, env.r_km);
    let mut f = Matrix6::<f64>::zeros();
    f.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&x.omega)));
    f.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    f.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&inertia.solve_matrix(&m_theta));
    f.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&inertia.solve_matrix(&m_omega));
    f
}

/// `Φ·M` for `Φ = diag(A, I)`: only the first six rows change (36·N products, not N³).
fn phi_times<const N: usize>(a: &Matrix6<f64>, m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let mut out = *m;
    let top = a * m.fixed_view::<6, N>(0, 0);
    out.fixed_view_mut::<6, N>(0, 0).copy_from(&top);
    out
}

/// `Φ·P·Φᵀ` for `Φ = diag(A, I)`, symmetric by construction.
fn phi_p_phi_t<const N: usize>(a: &Matrix6<f64>, p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let mut out = phi_times(a, p);
    let left = out.fixed_view::<N, 6>(0, 0) * a.transpose();
    out.fixed_view_mut::<N, 6>(0, 0).copy_from(&left);
    out
}

/// The nominal state propagated from `t0` to `t1` through the full motion, and the error-state
/// transition over the interval, `Φ = diag(A, I)` returned as its block
/// `A = Π (I + F̄_i·h + (F̄_i·h)²/2)` over substeps of at most
/// [`MAX_TRANSITION_SUBSTEP_S`], with `F̄_i` the mean of [`dynamics_matrix`] at the nominal
/// states that begin and end substep `i` (trapezoidal, second order in `h`, for `Φ̇ = F·Φ`;
/// Markley & Crassidis §6.2). Over a gap of many seconds each substep is linearised where the
/// satellite then is, not at either end of the gap.
fn transition<E: Environment>(
    ode: &mut Extrapolation,
    inertia: &Inertia,
    env: &E,
    dipole_am2: &Vector3<f64>,
    x: &Nominal,
    t0: f64,
    t1: f64,
) -> Result<(Nominal, Matrix6<f64>)> {
    let subs = ((t1 - t0) / MAX_TRANSITION_SUBSTEP_S).ceil().max(1.0) as usize;
    let h = (t1 - t0) / subs as f64;
    let mut phi = Matrix6::<f64>::identity();
    let mut xi = *x;
    let mut f_start = dynamics_matrix(inertia, &env.at(t0)?, dipole_am2, &xi);
    let mut motion = crate::attitude::motion(inertia, env, dipole_am2);
    for i in 0..subs {
        let ta = t0 + i as f64 * h;
        let tb = if i + 1 == subs { t1 } else { ta + h };
        let y = ode.integrate(
            &mut motion,
            ta,
            tb,
            &AttitudeState {
                q: xi.q,
                omega_abs_rad_s: xi.omega,
            }
            .to_vector(),
        )?;
        let s = AttitudeState::from_vector(&y);
        xi = Nominal {
            q: s.q.normalize(),
            omega: s.omega_abs_rad_s,
            ..xi
        };
        let f_end = dynamics_matrix(inertia, &env.at(tb)?, dipole_am2, &xi);
        let fm = (f_start + f_end) * (0.5 * h);
        phi = (Matrix6::<f64>::identity() + fm + fm * fm * 0.5) * phi;
        f_start = f_end;
    }
    Ok((xi, phi))
}

struct Step<const N: usize> {
    filtered: Nominal,
    p: SMatrix<f64, N, N>,
    /// Prediction to the next sample and its covariance, with the transition's block `A`.
    predicted: Option<(Nominal, SMatrix<f64, N, N>, Matrix6<f64>)>,
}

/// One magnetometer reading against the prediction: `ν = z − ((I + D)·A·B_O + ΔB + C·m)`,
/// `H = [(I + D)·[B_B×], 0, I (, 0)]`, and the prior innovation variance `s_i = h_i·P·h_iᵀ + r`
/// of each axis.
struct MagInnovation<const N: usize> {
    k: usize,
    nu: Vector3<f64>,
    h: SMatrix<f64, 3, N>,
    s_ii: [f64; 3],
    /// The axes the pass holds as inliers.
    used: Vec<usize>,
}

/// The bias-step test on the magnetometer innovations (Markley & Crassidis §6.2.3 for the
/// normalised innovation squared): over the last `step_window` samples, the mean NIS (each
/// capped at the gate, so that a spike cannot trigger it alone) beyond `step_threshold`, or the
/// windowed shift `Σ_i (Σ u_i)²/n` of the normalised innovations `u_i = ν_i/√s_i` beyond
/// `shift_threshold`; or the same axis gated `persistent_gate` samples in a row.
#[derive(Default)]
struct StepDetector {
    nis_window: VecDeque<f64>,
    shift_window: VecDeque<[Option<f64>; 3]>,
    steps_detected: Vec<usize>,
    step_scores: Vec<f64>,
    last_reopen: Option<usize>,
    gated_in_a_row: [usize; 3],
}

impl StepDetector {
    /// Feeds one reading; on a step, returns the first sample of its evidence (where the filter
    /// is to replay from) and forgets the windows. `attitude_sigma_rad` is `√tr P_θθ` before the
    /// update: a step is told apart from the attitude transient only once it is below 1°.
    fn test<const N: usize>(
        &mut self,
        inn: &MagInnovation<N>,
        attitude_sigma_rad: f64,
        tuning: &Tuning,
    ) -> Option<usize> {
        let (k, gate2) = (inn.k, tuning.gate_sigma.powi(2));
        let nis = inn
            .used
            .iter()
            .map(|&i| (inn.nu[i].powi(2) / inn.s_ii[i]).min(gate2))
            .sum::<f64>()
            / inn.used.len().max(1) as f64;
        self.nis_window.push_back(nis);
        if self.nis_window.len() > tuning.step_window {
            self.nis_window.pop_front();
        }
        let mut u = [None; 3];
        for &i in &inn.used {
            let g = tuning.gate_sigma;
            u[i] = Some((inn.nu[i] / inn.s_ii[i].sqrt()).clamp(-g, g));
        }
        self.shift_window.push_back(u);
        if self.shift_window.len() > tuning.step_window {
            self.shift_window.pop_front();
        }
        let shift: f64 = (0..3)
            .map(|i| {
                let (sum, n) = self
                    .shift_window
                    .iter()
                    .filter_map(|w| w[i])
                    .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
                if n == 0 {
                    0.0
                } else {
                    sum * sum / n as f64
                }
            })
            .sum();
        let mean_nis = self.nis_window.iter().sum::<f64>() / self.nis_window.len() as f64;
        // Not again right after a reopening.
        let settled = attitude_sigma_rad < SETTLED_ATTITUDE_SIGMA_DEG.to_radians()
            && self
                .last_reopen
                .is_none_or(|r| k > r + REOPEN_HOLDOFF_WINDOWS * tuning.step_window);
        let windowed_step = self.nis_window.len() == tuning.step_window
            && (mean_nis > tuning.step_threshold || shift > tuning.shift_threshold)
            && settled;
        // The same axis gated several samples in a row is a step too large for the window
        // test to wait for (a spike is a single sample).
        let persistent = inn.used.iter().any(|&i| {
            self.gated_in_a_row[i] + 1 >= tuning.persistent_gate
                && inn.nu[i].powi(2) / inn.s_ii[i] > gate2
        }) && self.last_reopen.is_none_or(|r| k > r + tuning.step_window);
        if !(windowed_step || persistent) {
            return None;
        }
        // The step began before the test could see it: the first sample of the evidence is the
        // window's, or the first gated reading.
        let lookback = if windowed_step {
            tuning.step_window - 1
        } else {
            tuning.persistent_gate - 1
        };
        let onset = k
            .saturating_sub(lookback)
            .max(self.last_reopen.map_or(1, |r| r + 1))
            .max(1);
        self.steps_detected.push(k);
        self.step_scores.push(shift);
        self.last_reopen = Some(k);
        self.nis_window.clear();
        self.shift_window.clear();
        self.gated_in_a_row = [0; 3];
        Some(onset)
    }
}

/// The filter between samples: its state, the per-sample results kept for the smoother, the
/// step test and the readings it gated.
struct Filter<'a, const N: usize> {
    model: &'a FilterModel,
    tuning: &'a Tuning,
    x: Nominal,
    p: SMatrix<f64, N, N>,
    /// The process noise's spectral densities `diag Q` per second.
    q_density: SVector<f64, N>,
    r_mag: f64,
    r_gyro: f64,
    ode: Extrapolation,
    steps: Vec<Step<N>>,
    detector: StepDetector,
    outliers: Vec<(usize, usize)>,
    nis_log: Vec<(usize, f64)>,
    /// Where a detected step is replayed from: its bias covariance is reopened as process
    /// noise of the interval ending at that sample.
    reopen_at: Option<usize>,
    /// Whether the predictions are kept for the smoother.
    smoothing: bool,
}

impl<'a, const N: usize> Filter<'a, N> {
    /// `P₀ = diag(σ²)` from `initial` and `Q = diag(q²) + model rate density` from `tuning`.
    fn new(
        model: &'a FilterModel,
        initial: &Initial,
        tuning: &'a Tuning,
        samples: usize,
        smoothing: bool,
    ) -> Self {
        let mut p = SMatrix::<f64, N, N>::zeros();
        let sig = [
            initial.attitude_sigma_rad,
            initial.rate_sigma_rad_s,
            initial.bias_sigma_nt,
            initial.gyro_bias_sigma_rad_s,
        ];
        for i in 0..N {
            p[(i, i)] = sig[i / 3].powi(2);
        }
        let mut q_density = SVector::<f64, N>::zeros();
        let dens = [
            tuning.attitude_walk,
            tuning.rate_walk,
            tuning.bias_walk_nt,
            tuning.gyro_bias_walk,
        ];
        for i in 0..N {
            q_density[i] = dens[i / 3].powi(2);
        }
        for i in 0..3 {
            q_density[3 + i] += model.model_rate_density[i];
        }
        Self {
            model,
            tuning,
            x: Nominal {
                q: initial.q.normalize(),
                omega: initial.omega_abs_rad_s,
                bias: initial.mag_bias_nt,
                gyro_bias: initial.gyro_bias_rad_s,
            },
            p,
            q_density,
            r_mag: tuning.mag_noise_nt.powi(2),
            r_gyro: tuning.gyro_noise_dps.to_radians().powi(2),
            ode: Extrapolation::new(FILTER_TOLERANCE),
            steps: Vec::with_capacity(samples),
            detector: StepDetector::default(),
            outliers: Vec::new(),
            nis_log: Vec::new(),
            reopen_at: None,
            smoothing,
        }
    }

    /// Prediction from sample `k − 1` to `k`: `x⁻ = f(x)`, `P⁻ = Φ·P·Φᵀ + Q·Δt` (plus the
    /// step's `σ²` on the bias where a step is replayed from), kept with `Φ` for the smoother.
    fn predict(&mut self, pass: &Pass, k: usize) -> Result<()> {
        let (t0, t1) = (pass.t_s[k - 1], pass.t_s[k]);
        let m = pass.dipole_am2[k - 1] + self.model.residual_dipole_am2;
        let (x_next, phi) = transition(
            &mut self.ode,
            &self.model.inertia,
            &pass.env,
            &m,
            &self.x,
            t0,
            t1,
        )?;
        let qd = SMatrix::<f64, N, N>::from_diagonal(&(self.q_density * (t1 - t0)));
        let mut p_pred = phi_p_phi_t(&phi, &self.p) + qd;
        if self.reopen_at == Some(k) {
            for i in 6..9 {
                p_pred[(i, i)] += self.tuning.step_sigma_nt.powi(2);
            }
            self.reopen_at = None;
        }
        if let Some(last) = self.steps.last_mut().filter(|_| self.smoothing) {
            last.predicted = Some((x_next, p_pred, phi));
        }
        self.x = x_next;
        self.p = p_pred;
        Ok(())
    }

    /// The magnetometer reading `z` of sample `k` against the prediction.
    fn mag_innovation(&self, pass: &Pass, k: usize, z: &Vector3<f64>) -> MagInnovation<N> {
        let model = self.model;
        let m_prev = pass.dipole_during_am2(k);
        let b_body = attitude_matrix(&self.x.q) * pass.samples[k].b_orb_nt;
        let scale = Matrix3::identity() + model.mag_scale;
        let nu = z - (scale * b_body + self.x.bias + model.coupling_nt_per_am2 * m_prev);
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(scale * skew(&b_body)));
        h.fixed_view_mut::<3, 3>(0, 6)
            .copy_from(&Matrix3::identity());
        let s_ii = std::array::from_fn(|i| {
            (h.row(i) * self.p * h.row(i).transpose())[(0, 0)] + self.r_mag
        });
        MagInnovation {
            k,
            nu,
            h,
            s_ii,
            used: (0..3).filter(|i| pass.mag_inlier[k][*i]).collect(),
        }
    }

    /// Goes back to `onset` after a step: the filter has since put part of the step into the
    /// attitude, so it replays from there with the bias covariance reopened as process noise
    /// of that interval (so that the smoother sees it too).
    fn rewind(&mut self, onset: usize) {
        self.steps.truncate(onset);
        let back = self.steps.last_mut().expect("onset ≥ 1 leaves a sample");
        back.predicted = None;
        self.x = back.filtered;
        self.p = back.p;
        self.outliers.retain(|(j, _)| *j < onset);
        self.nis_log.retain(|(j, _)| *j < onset);
        self.reopen_at = Some(onset);
    }

    /// Magnetometer update, one axis at a time (R is diagonal, so this equals the vector
    /// update) so that a spike on one axis is gated (`ν²/s > gate²`) without losing the other
    /// two. A scalar update with the optimal gain: `P − P·hᵀ·h·P / s` is the Joseph form
    /// exactly, symmetric by construction, at O(N²) instead of O(N³); the noise `r ≥ σ²` keeps
    /// `s` well away from zero.
    fn update_mag(&mut self, inn: &MagInnovation<N>) -> Result<()> {
        let (k, gate2) = (inn.k, self.tuning.gate_sigma.powi(2));
        let mut dx = SVector::<f64, N>::zeros();
        for &i in &inn.used {
            let hi = inn.h.row(i).clone_owned();
            let si = (hi * self.p * hi.transpose())[(0, 0)] + self.r_mag;
            if !(si.is_finite() && si > 0.0) {
                return Err(Error::NotObservable {
                    what: "EKF innovation",
                    reason: format!("variance not positive at sample {k}"),
                });
            }
            let nu = inn.nu[i] - (hi * dx)[(0, 0)];
            if nu * nu / si > gate2 {
                self.detector.gated_in_a_row[i] += 1;
                self.outliers.push((k, i));
                continue;
            }
            self.detector.gated_in_a_row[i] = 0;
            self.nis_log.push((k, nu * nu / si));
            let ph: SVector<f64, N> = self.p * hi.transpose();
            dx += ph * (nu / si);
            self.p -= ph * ph.transpose() / si;
        }
        self.x = self.x.apply(&dx);
        Ok(())
    }

    /// Gyro update `ν = ω_meas − (Ω + Δω)`, `H = [0, I, 0, I]`, one axis at a time as the
    /// magnetometer's (R = r·I is diagonal, so this equals the vector update with the optimal
    /// gain): `hᵢ·x = δΩᵢ + δΔωᵢ`, so `P·hᵢᵀ` is the sum of two columns of `P`.
    fn update_gyro(&mut self, g_dps: &Vector3<f64>) {
        let innovation = g_dps.map(f64::to_radians) - (self.x.omega + self.x.gyro_bias);
        let mut dx = SVector::<f64, N>::zeros();
        for i in 0..3 {
            let (w, b) = (3 + i, 9 + i);
            let ph: SVector<f64, N> = self.p.column(w) + self.p.column(b);
            let si = ph[w] + ph[b] + self.r_gyro;
            if !(si.is_finite() && si > 0.0) {
                continue;
            }
            let nu = innovation[i] - (dx[w] + dx[b]);
            dx += ph * (nu / si);
            self.p -= ph * ph.transpose() / si;
        }
        self.x = self.x.apply(&dx);
    }
}

/// Rauch–Tung–Striebel, backwards, in the error state: `C = P_k·Φᵀ·P⁻¹_{k+1}`,
/// `x̂ˢ_k = x̂_k ⊕ C·(x̂ˢ_{k+1} ⊖ x⁻_{k+1})`, `Pˢ_k = P_k + C·(Pˢ_{k+1} − P⁻_{k+1})·Cᵀ`.
fn smooth<const N: usize>(steps: &[Step<N>], filtered: &[Estimate]) -> Result<Vec<Estimate>> {
    let mut smoothed = vec![filtered[filtered.len() - 1]; filtered.len()];
    let mut xs = steps[steps.len() - 1].filtered;
    let mut ps = steps[steps.len() - 1].p;
    for k in (0..steps.len() - 1).rev() {
        let st = &steps[k];
        let Some((x_pred, p_pred, phi)) = &st.predicted else {
            continue;
        };
        // C = P_k Φᵀ P_pred⁻¹ = (P_pred⁻¹ Φ P_k)ᵀ.
        let Some(chol) = p_pred.cholesky() else {
            return Err(Error::NotObservable {
                what: "smoother",
                reason: format!("predicted covariance singular at sample {k}"),
            });
        };
        let c = chol.solve(&phi_times(phi, &st.p)).transpose();
        let dx: SVector<f64, N> = c * xs.minus::<N>(x_pred);
        xs = st.filtered.apply(&dx);
        ps = st.p + c * (ps - p_pred) * c.transpose();
        smoothed[k] = xs.estimate(&ps);
    }
    Ok(smoothed)
}

/// The attitude's 1σ [rad] from the error-state covariance: `√(P₀₀ + P₁₁ + P₂₂)`, the root of
/// the trace of its rotation-vector block (rows 0–2 of `[δθ, δΩ, δΔB, …]`), what the step
/// detector waits on before it trusts the innovations: the usual scalar attitude uncertainty,
/// the root of the trace of the error angles' covariance (what the smoother and the bench
/// report as `attitude_sigma_rad`).
fn attitude_sigma_rad<const N: usize>(p: &SMatrix<f64, N, N>) -> f64 {
    (p[(0, 0)] + p[(1, 1)] + p[(2, 2)]).sqrt()
}

/// The filter over the pass (predict, step test, magnetometer and gyro updates per sample; a
/// detected step replays from its onset), then, with `smoothing`, the smoother.
fn run<const N: usize>(
    pass: &Pass,
    model: &FilterModel,
    initial: &Initial,
    tuning: &Tuning,
    smoothing: bool,
) -> Result<Output> {
    let mut f = Filter::<N>::new(model, initial, tuning, pass.len(), smoothing);
    let mut k = 0;
    while k < pass.len() {
        if k > 0 {
            f.predict(pass, k)?;
        }
        if let Some(z) = pass.mag_nt[k] {
            let inn = f.mag_innovation(pass, k, &z);
            let attitude_sigma = attitude_sigma_rad(&f.p);
            if let Some(onset) = f.detector.test(&inn, attitude_sigma, tuning) {
                f.rewind(onset);
                k = onset;
                continue;
            }
            f.update_mag(&inn)?;
        }
        if N > 9 {
            if let Some(g) = pass.gyro_dps[k] {
                f.update_gyro(&g);
            }
        }
        f.steps.push(Step {
            filtered: f.x,
            p: f.p,
            predicted: None,
        });
        k += 1;
    }
    let filtered: Vec<Estimate> = f.steps.iter().map(|s| s.filtered.estimate(&s.p)).collect();
    let smoothed = if smoothing {
        smooth(&f.steps, &filtered)?
    } else {
        Vec::new()
    };
    let nis_log = &f.nis_log;
    Ok(Output {
        filtered,
        smoothed,
        steps_detected: f.detector.steps_detected,
        step_scores: f.detector.step_scores,
        outliers: f.outliers,
        mean_nis: nis_log.iter().map(|(_, v)| v).sum::<f64>() / nis_log.len().max(1) as f64,
    })
}

/// The magnetometer-only filter and smoother, state `[q, Ω, ΔB]` (9 error states).
pub fn filter_magnetometer(
    pass: &Pass,
    model: &FilterModel,
    initial: &Initial,
    tuning: &Tuning,
) -> Result<Output> {
    run::<9>(pass, model, initial, tuning, true)
}

/// The variant that also uses the gyro, state `[q, Ω, ΔB, Δω]` (12 error states), and its
/// smoother.
pub fn filter_with_gyro(
    pass: &Pass,
    model: &FilterModel,
    initial: &Initial,
    tuning: &Tuning,
) -> Result<Output> {
    gyro_variant(pass, model, initial, tuning, true)
}

/// [`filter_with_gyro`]'s forward filter alone (`smoothed` is empty): what the chain reads of
/// the gyro variant is its final estimate and the steps it found, and the smoother of 12
/// states costs as much as the filter.
pub fn filter_with_gyro_forward(
    pass: &Pass,
    model: &FilterModel,
    initial: &Initial,
    tuning: &Tuning,
) -> Result<Output> {
    gyro_variant(pass, model, initial, tuning, false)
}

fn gyro_variant(
    pass: &Pass,
    model: &FilterModel,
    initial: &Initial,
    tuning: &Tuning,
    smoothing: bool,
) -> Result<Output> {
    if pass.gyro_dps.iter().all(Option::is_none) {
        return Err(Error::NotObservable {
            what: "gyro bias",
            reason: "the pass has no gyro readings".into(),
        });
    }
    run::<12>(pass, model, initial, tuning, smoothing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::motion;

    /// One field and orbit at every time: the dynamics alone decide the error's growth.
    struct Fixed(EnvSample);
    impl Environment for Fixed {
        fn at(&self, _t_s: f64) -> Result<EnvSample> {
            Ok(self.0)
        }
    }

    /// A SiriusSat-like body with products of inertia, tumbling under a dipole in a fixed field.
    fn case() -> (Inertia, Fixed, Vector3<f64>, Nominal) {
        let inertia = Inertia::new(Matrix3::new(
            0.0069, 0.0002, -0.0001, 0.0002, 0.0061, 0.0003, -0.0001, 0.0003, 0.0029,
        ))
        .unwrap();
        let env = Fixed(EnvSample {
            b_orb_nt: Vector3::new(21_000.0, -14_000.0, 33_000.0),
            w_orb_rad_s: 0.00113,
            r_km: 6_900.0,
        });
        let x = Nominal {
            q: quat_exp(&Vector3::new(0.4, -1.1, 0.7)),
            omega: Vector3::new(0.05, -0.09, 0.13),
            bias: Vector3::new(100.0, -50.0, 20.0),
            gyro_bias: Vector3::new(1e-3, -2e-3, 5e-4),
        };
        (inertia, env, Vector3::new(0.12, -0.08, 0.15), x)
    }

    /// `n` carried from `t0` to `t1` through the full motion, integrated to 1e-14.
    fn propagate(
        inertia: &Inertia,
        env: &Fixed,
        dipole: &Vector3<f64>,
        n: &Nominal,
        (t0, t1): (f64, f64),
    ) -> Nominal {
        let mut ode = Extrapolation::new(Tolerance {
            abs: 1e-14,
            rel: 1e-14,
        });
        let start = AttitudeState {
            q: n.q,
            omega_abs_rad_s: n.omega,
        };
        let y = ode
            .integrate(
                &mut motion(inertia, env, dipole),
                t0,
                t1,
                &start.to_vector(),
            )
            .unwrap();
        let s = AttitudeState::from_vector(&y);
        Nominal {
            q: s.q.normalize(),
            omega: s.omega_abs_rad_s,
            ..*n
        }
    }

    /// The error `δx` on one attitude (1e-4 rad) or rate (1e-5 rad/s) axis.
    fn nudge<const N: usize>(axis: usize) -> SVector<f64, N> {
        let mut dx = SVector::<f64, N>::zeros();
        dx[axis] = if axis < 3 { 1e-4 } else { 1e-5 };
        dx
    }

    /// `F` of the error state is the derivative of the model it linearises: a small error
    /// `δx` (attitude, rate; biases constant) propagated through the full nonlinear motion
    /// (magnetic torque, gravity gradient, gyroscopic term) for `h` grows by `F·δx·h` to first
    /// order (to 0.5 %; measured 0.03–0.13 %, the O(h·|F|) of the difference itself). Checks
    /// `dynamics_matrix`, `torque_jacobians`, `Nominal::apply` and `::minus` together.
    #[test]
    fn the_attitude_sigma_is_the_root_of_the_trace_of_the_rotation_block_only() {
        // Anisotropic (1, 4, 9 rad²), with cross terms and a large rest that must not count:
        // √14, where a sum with a sign wrong (√6, √−4) or a product (√13, √9.25) differs.
        let mut p = SMatrix::<f64, 12, 12>::from_diagonal_element(100.0);
        p[(0, 0)] = 1.0;
        p[(1, 1)] = 4.0;
        p[(2, 2)] = 9.0;
        p[(0, 1)] = 0.5;
        p[(1, 0)] = 0.5;
        p[(2, 3)] = 7.0;
        assert!((attitude_sigma_rad(&p) - 14f64.sqrt()).abs() < 1e-12);
        let p9 = SMatrix::<f64, 9, 9>::from_diagonal(&SVector::<f64, 9>::from_fn(|i, _| {
            [0.25, 0.01, 1e-4, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0][i]
        }));
        assert!((attitude_sigma_rad(&p9) - 0.2601f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn the_error_dynamics_are_the_derivative_of_the_motion() {
        let (inertia, env, dipole, x) = case();
        let f = dynamics_matrix(&inertia, &env.0, &dipole, &x);
        let h = 0.01;
        let x1 = propagate(&inertia, &env, &dipole, &x, (0.0, h));
        for axis in 0..6 {
            let dx = nudge::<12>(axis);
            let moved = propagate(&inertia, &env, &dipole, &x.apply(&dx), (0.0, h));
            let growth = (moved.minus::<12>(&x1) - dx) / h;
            let want = f * dx.fixed_rows::<6>(0);
            let moving = growth.fixed_rows::<6>(0).into_owned();
            assert!(
                (moving - want).norm() < 0.005 * want.norm() + 1e-12,
                "error axis {axis}: {moving:?} vs F·δx {want:?}"
            );
            assert!(growth.rows(6, 6).norm() == 0.0, "biases move: {growth:?}");
        }
    }

    /// The gyro update, one axis at a time, is the vector Kalman update: `K = P·Hᵀ·S⁻¹`,
    /// `S = H·P·Hᵀ + r·I`, `δx = K·ν`, `P⁺ = (I − K·H)·P` with `H = [0, I, 0, I]`, on a
    /// covariance whose rate and gyro-bias axes are correlated with each other and with the
    /// rest (where a wrong sequential correction of the later axes' innovations shows).
    #[test]
    fn the_gyro_update_one_axis_at_a_time_is_the_vector_update() {
        let (inertia, _, _, x) = case();
        let model = FilterModel::nominal(inertia);
        let tuning = Tuning {
            gyro_noise_dps: 0.05,
            ..Tuning::default()
        };
        let initial = Initial {
            q: x.q,
            omega_abs_rad_s: x.omega,
            mag_bias_nt: x.bias,
            gyro_bias_rad_s: x.gyro_bias,
            attitude_sigma_rad: 0.1,
            rate_sigma_rad_s: 0.01,
            bias_sigma_nt: 100.0,
            gyro_bias_sigma_rad_s: 0.01,
        };
        let mut f = Filter::<12>::new(&model, &initial, &tuning, 1, false);
        // Correlated, with each block at its own scale (rad, rad/s, nT, rad/s).
        let scale = [0.05, 0.01, 100.0, 0.01];
        let l = SMatrix::<f64, 12, 12>::from_fn(|i, j| {
            let v = ((i * 7 + j * 11) % 13) as f64 / 13.0 - 0.4 + if i == j { 1.0 } else { 0.0 };
            v * scale[i / 3] * 0.5
        });
        let p0 = l * l.transpose();
        f.p = p0;
        let g_dps = Vector3::new(3.1, -5.2, 7.3);
        f.update_gyro(&g_dps);

        let mut h = SMatrix::<f64, 3, 12>::zeros();
        h.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
        h.fixed_view_mut::<3, 3>(0, 9).fill_with_identity();
        let r = tuning.gyro_noise_dps.to_radians().powi(2);
        let s = h * p0 * h.transpose() + Matrix3::identity() * r;
        let k = s.cholesky().unwrap().solve(&(h * p0)).transpose();
        let nu = g_dps.map(f64::to_radians) - (x.omega + x.gyro_bias);
        let want_x = x.apply(&(k * nu));
        let want_p = (SMatrix::<f64, 12, 12>::identity() - k * h) * p0;
        let close = |a: &Vector3<f64>, b: &Vector3<f64>| (a - b).amax() <= 1e-12 * b.amax();
        assert!(
            close(&f.x.omega, &want_x.omega),
            "{} {}",
            f.x.omega,
            want_x.omega
        );
        assert!(close(&f.x.gyro_bias, &want_x.gyro_bias));
        assert!(close(&f.x.bias, &want_x.bias));
        assert!(crate::attitude::attitude_error_rad(&f.x.q, &want_x.q) < 1e-12);
        for i in 0..12 {
            for j in 0..12 {
                let unit = (p0[(i, i)] * p0[(j, j)]).sqrt();
                assert!(
                    (f.p[(i, j)] - want_p[(i, j)]).abs() <= 1e-9 * unit,
                    "P[{i},{j}] {} against {}",
                    f.p[(i, j)],
                    want_p[(i, j)]
                );
            }
        }
    }

    /// The block products equal the full `Φ·P` and `Φ·P·Φᵀ` with `Φ = diag(A, I)`.
    #[test]
    fn the_block_products_are_the_full_ones() {
        let a = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.4);
        let l = SMatrix::<f64, 12, 12>::from_fn(|i, j| ((i * 5 + j * 13) % 17) as f64 - 8.0);
        let p = l * l.transpose();
        let mut phi = SMatrix::<f64, 12, 12>::identity();
        phi.fixed_view_mut::<6, 6>(0, 0).copy_from(&a);
        let scale = p.amax();
        assert!((phi_times(&a, &p) - phi * p).amax() < 1e-12 * scale);
        assert!((phi_p_phi_t(&a, &p) - phi * p * phi.transpose()).amax() < 1e-12 * scale);
    }

    /// Over a gap of 20 s (beacons are seconds apart), the transition follows the satellite:
    /// a small error propagated through the nonlinear motion ends where `Φ·δx` says, to 3 %
    /// (measured 0.1–1.5 %; linearising each substep at its start instead misses by 5 %), while
    /// the body turns through 3 rad, and the nominal state is the motion's own.
    #[test]
    fn the_transition_over_a_gap_follows_the_motion() {
        let (inertia, env, dipole, x) = case();
        let gap = (3.0, 23.0);
        let mut ode = Extrapolation::new(FILTER_TOLERANCE);
        let (x1, a) = transition(&mut ode, &inertia, &env, &dipole, &x, gap.0, gap.1).unwrap();
        let phi = phi_times(&a, &SMatrix::<f64, 9, 9>::identity());
        let truth = propagate(&inertia, &env, &dipole, &x, gap);
        let off = x1.minus::<9>(&truth);
        assert!(off.norm() < 1e-7, "nominal {off:?}");
        for axis in 0..6 {
            let dx = nudge::<9>(axis) * 0.1;
            let got = propagate(&inertia, &env, &dipole, &x.apply(&dx), gap).minus::<9>(&truth);
            let want = phi * dx;
            assert!(
                (got - want).norm() < 0.03 * got.norm(),
                "axis {axis}: propagated {got:?} vs Φ·δx {want:?}"
            );
        }
    }
}
