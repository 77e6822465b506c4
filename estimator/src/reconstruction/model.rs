//! The pass model of the batch: the pass prepared for estimation, the inertia model, the
//! model-error parameters (`Extras`) and their layout in the parameter vector, and the
//! propagation of the motion with its variational equations.
use crate::attitude::{
    attitude_matrix, skew, state_derivative, torque_jacobians, AttitudeState, Inertia, Quat,
};
use crate::environment::{EnvSample, Environment, SampledEnvironment, DEFAULT_TABLE_STEP_S};
use crate::error::{Error, Result};
use crate::integrate::{Extrapolation, Tolerance};
use crate::orbit::{Tle, MU_KM3_S2};
use crate::telemetry::Telemetry;
use crate::time::{seconds_between, Epoch};
use nalgebra::{DVector, Matrix3, SMatrix, SVector, Vector3};

/// Sensitivity columns carried through the variational equations: δθ₀, δΩ₀, residual dipole,
/// five inertia-shape parameters and the inertia scale.
pub const N_DYN: usize = 15;
pub(super) type Sens = SMatrix<f64, 6, N_DYN>;

/// A pass prepared for estimation: times from the first sample and the model environment.
#[derive(Debug, Clone)]
pub struct Pass {
    pub start: Epoch,
    pub t_s: Vec<f64>,
    pub mag_nt: Vec<Option<Vector3<f64>>>,
    pub gyro_dps: Vec<Option<Vector3<f64>>>,
    /// Dipole applied from sample k to k+1 [A·m²] (zero where not reported).
    pub dipole_am2: Vec<Vector3<f64>>,
    pub env: SampledEnvironment,
    pub samples: Vec<EnvSample>,
    /// Per sample and axis: whether the magnetometer reading may be used (false for readings
    /// rejected as outliers upstream).
    pub mag_inlier: Vec<[bool; 3]>,
}

fn vec3(v: &[Option<f64>; 3]) -> Option<Vector3<f64>> {
    Some(Vector3::new(v[0]?, v[1]?, v[2]?))
}

impl Pass {
    /// Builds the environment along the pass from its TLE (SGP4 + IGRF-14, tabulated).
    pub fn new(telemetry: &Telemetry, tle: &Tle) -> Result<Self> {
        let first = telemetry.samples.first().ok_or(Error::TooFewSamples {
            usable: 0,
            total: 0,
            needed: 2,
        })?;
        let start = first.time;
        let t_s: Vec<f64> = telemetry
            .samples
            .iter()
            .map(|s| seconds_between(&start, &s.time))
            .collect();
        let duration = *t_s.last().unwrap_or(&0.0);
        let full = crate::environment::OrbitEnvironment::new(tle.clone(), start)?;
        let env = SampledEnvironment::new(&full, duration, DEFAULT_TABLE_STEP_S)?;
        let samples = t_s.iter().map(|t| env.at(*t)).collect::<Result<Vec<_>>>()?;
        Ok(Self {
            start,
            mag_inlier: vec![[true; 3]; telemetry.samples.len()],
            mag_nt: telemetry.samples.iter().map(|s| vec3(&s.mag_nt)).collect(),
            gyro_dps: telemetry
                .samples
                .iter()
                .map(|s| vec3(&s.gyro_dps))
                .collect(),
            dipole_am2: telemetry
                .samples
                .iter()
                .map(|s| vec3(&s.dipole_am2).unwrap_or_else(Vector3::zeros))
                .collect(),
            t_s,
            env,
            samples,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// The dipole that flowed while sample `k` was read: the previous row's (the new dipole
    /// is applied after the reading); zero for the first sample.
    pub fn dipole_during_am2(&self, k: usize) -> Vector3<f64> {
        if k == 0 {
            Vector3::zeros()
        } else {
            self.dipole_am2[k - 1]
        }
    }

    /// Whether the telemetry reports a dipole anywhere in the pass.
    pub fn has_dipole(&self) -> bool {
        self.dipole_am2.iter().any(|m| m.norm() > 0.0)
    }

    /// Whether the pass has no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The same pass with the magnetometer readings corrected for a scale/non-orthogonality
    /// matrix: `(I + D)⁻¹·B_meas`, so that the bias estimated afterwards is `(I + D)⁻¹·ΔB`.
    pub fn with_scale_correction(&self, d: &Matrix3<f64>) -> Result<Self> {
        let lu = (Matrix3::identity() + d).lu();
        let mut out = self.clone();
        for m in out.mag_nt.iter_mut().flatten() {
            *m = lu.solve(m).ok_or(Error::NotObservable {
                what: "scale factors",
                reason: "I + D is singular".into(),
            })?;
        }
        Ok(out)
    }

    /// Measured field vectors paired with the model magnitude, for scalar calibration.
    pub fn calibration_pairs(&self) -> (Vec<Vector3<f64>>, Vec<f64>) {
        self.mag_nt
            .iter()
            .zip(&self.samples)
            .filter_map(|(m, e)| m.map(|m| (m, e.b_orb_nt.norm())))
            .unzip()
    }

    /// Sample indices of [`Pass::calibration_pairs`] and the dipole during each of them.
    pub fn calibration_samples(&self) -> (Vec<usize>, Vec<Vector3<f64>>) {
        (0..self.len())
            .filter(|k| self.mag_nt[*k].is_some())
            .map(|k| (k, self.dipole_during_am2(k)))
            .unzip()
    }
}

/// Nominal inertia and an orthonormal basis of the shapes that change its ratios:
/// `J(p) = J_nom + |J_nom|_F·Σ pᵢ·Eᵢ`, `Eᵢ ⟂ J_nom`, plus the overall scale `E₆ = J_nom`. The
/// scale is not observable from torque-free and gravity-gradient motion (both are invariant
/// under it), only where the torquers act: it is estimated only on passes with a dipole.
#[derive(Debug, Clone)]
pub struct InertiaModel {
    pub nominal: Matrix3<f64>,
    pub(super) basis: [Matrix3<f64>; 6],
}

impl InertiaModel {
    /// The basis `Eᵢ` by Gram–Schmidt of the six symmetric unit shapes against `J_nom`
    /// (Frobenius inner product), scaled by `|J_nom|_F`.
    pub fn new(nominal: Matrix3<f64>) -> Self {
        let dot = |a: &Matrix3<f64>, b: &Matrix3<f64>| a.component_mul(b).sum();
        let norm = nominal.norm();
        let r = std::f64::consts::FRAC_1_SQRT_2;
        let candidates = [
            Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            Matrix3::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0),
            Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
            Matrix3::new(0.0, r, 0.0, r, 0.0, 0.0, 0.0, 0.0, 0.0),
            Matrix3::new(0.0, 0.0, r, 0.0, 0.0, 0.0, r, 0.0, 0.0),
            Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, r, 0.0, r, 0.0),
        ];
        let mut ortho: Vec<Matrix3<f64>> = vec![nominal / norm];
        for c in candidates {
            let mut v = c;
            for o in &ortho {
                v -= o * dot(o, &v);
            }
            if v.norm() > 1e-6 && ortho.len() < 6 {
                ortho.push(v / v.norm());
            }
        }
        let basis = [
            ortho[1] * norm,
            ortho[2] * norm,
            ortho[3] * norm,
            ortho[4] * norm,
            ortho[5] * norm,
            nominal,
        ];
        Self { nominal, basis }
    }

    /// `J(p) = J_nom + Σ pᵢ·Eᵢ` [kg·m²].
    pub fn tensor(&self, p: &[f64; 6]) -> Matrix3<f64> {
        self.nominal
            + self
                .basis
                .iter()
                .zip(p)
                .map(|(e, pi)| e * *pi)
                .sum::<Matrix3<f64>>()
    }
}

/// The model parameters a propagation uses.
#[derive(Debug, Clone)]
pub(super) struct Model {
    pub(super) inertia: Inertia,
    pub(super) basis: [Matrix3<f64>; 6],
    pub(super) residual_dipole_am2: Vector3<f64>,
}

/// The variational equations of the motion, `Ṡ = F·S + G` for the sensitivities
/// `S = ∂[δθ, δΩ]/∂[δθ₀, δΩ₀, m_res, p_J]` (6×C), at one state:
/// `δθ̇ = −[Ω×]δθ + δΩ`, `J·δΩ̇ = ([m×][B×] + M_gg,θ)·δθ + ([JΩ×] − [Ω×]J)·δΩ + …` with the
/// gravity-gradient term `3μ/r³·([e₃×]J − [(Je₃)×])[e₃×]` (Markley & Crassidis §7.2 for the
/// multiplicative error kinematics), and the parameters' forcing in `G`: `−J⁻¹[B×]` for the
/// residual dipole (columns 6..9) and `−J⁻¹(Eᵢ·Ω̇ + Ω×Eᵢ·Ω − 3μ/r³·e₃×Eᵢ·e₃)` for the inertia
/// (columns 9..14). `F` and `G` are returned; `G`'s first six columns are zero.
///
/// Generic over the number of sensitivity columns `C` (6: state only; 9: with the dipole; 14:
/// with the inertia), so that a fit without extras does not pay for their columns.
fn variational<const C: usize>(
    model: &Model,
    env: &EnvSample,
    dipole_am2: &Vector3<f64>,
    x: &SVector<f64, 7>,
) -> (SMatrix<f64, 6, 6>, SMatrix<f64, 6, C>) {
    let j = &model.inertia.j_kgm2;
    let q = Quat::new(x[0], x[1], x[2], x[3]);
    let omega = Vector3::new(x[4], x[5], x[6]);
    let a = attitude_matrix(&q);
    let b_body_t = a * env.b_orb_nt * 1e-9;
    let e3: Vector3<f64> = a.column(2).into();
    let m = dipole_am2 + model.residual_dipole_am2;
    let gg = 3.0 * MU_KM3_S2 / (env.r_km * env.r_km * env.r_km);
    let torque = m.cross(&b_body_t) + e3.cross(&(j * e3)) * gg;
    let omega_dot = model.inertia.solve(&(torque - omega.cross(&(j * omega))));
    let (f_wt, f_ww) = torque_jacobians(j, &omega, &m, &b_body_t, &e3, env.r_km);
    let mut f = SMatrix::<f64, 6, 6>::zeros();
    f.fixed_view_mut::<3, 3>(0, 0).copy_from(&-skew(&omega));
    f.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
    f.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&model.inertia.solve_matrix(&f_wt));
    f.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&model.inertia.solve_matrix(&f_ww));
    let mut g = SMatrix::<f64, 6, C>::zeros();
    let neg_b = -skew(&b_body_t);
    for c in (0..3).filter(|_| C > 6) {
        let col = model.inertia.solve(&neg_b.column(c).into());
        g.fixed_view_mut::<3, 1>(3, 6 + c).copy_from(&col);
    }
    for (i, e) in model.basis.iter().enumerate().filter(|(i, _)| C > 9 + i) {
        let forcing = -(e * omega_dot) - omega.cross(&(e * omega)) + e3.cross(&(e * e3)) * gg;
        let col = model.inertia.solve(&forcing);
        g.fixed_view_mut::<3, 1>(3, 9 + i).copy_from(&col);
    }
    (f, g)
}

/// Largest turn of the body over one step of the sensitivities' RK4 [rad]: the step's error,
/// `O((Ω·h)⁵)`, stays near 1e-7 of the sensitivities, far finer than Gauss–Newton needs (the
/// fit's minimum is set by the residuals, which come from the state integrated to 1e-9).
const SENSITIVITY_TURN_RAD: f64 = 0.1;
/// Longest step of the sensitivities' RK4 [s] (the field and the orbit turn under it too).
const SENSITIVITY_STEP_S: f64 = 10.0;

/// Integration accuracy of the estimator's propagations: far below the sensor noise.
const ESTIMATION_TOLERANCE: Tolerance = Tolerance {
    abs: 1e-9,
    rel: 1e-9,
};

/// The states (and with `sensitivities`, their sensitivities) at samples `0..window`.
pub(super) fn propagate(
    pass: &Pass,
    model: &Model,
    x0: &AttitudeState,
    window: usize,
    sensitivities: bool,
    columns: usize,
) -> Result<(Vec<AttitudeState>, Vec<Sens>)> {
    let states = propagate_states(pass, model, x0, window)?;
    let sens = if sensitivities {
        sensitivities_along(pass, model, &states, columns)?
    } else {
        Vec::new()
    };
    Ok((states, sens))
}

/// The states at samples `0..window`: the motion from `x0` integrated sample interval by
/// sample interval to [`ESTIMATION_TOLERANCE`], the dipole held over each interval.
pub(super) fn propagate_states(
    pass: &Pass,
    model: &Model,
    x0: &AttitudeState,
    window: usize,
) -> Result<Vec<AttitudeState>> {
    let mut states = Vec::with_capacity(window);
    let mut ode = Extrapolation::new(ESTIMATION_TOLERANCE);
    let env = &pass.env;
    let mut x = x0.to_vector();
    for k in 0..window {
        if k > 0 {
            let m = pass.dipole_am2[k - 1] + model.residual_dipole_am2;
            let mut f = crate::attitude::motion(&model.inertia, env, &m);
            x = ode.integrate(&mut f, pass.t_s[k - 1], pass.t_s[k], &x)?;
            normalize_quaternion(&mut x);
        }
        states.push(AttitudeState::from_vector(&x));
    }
    Ok(states)
}

/// The sensitivities, with `columns` of them (6, 9, 14 or [`N_DYN`]), along states that
/// [`propagate_states`] gave for the same model.
pub(super) fn sensitivities_along(
    pass: &Pass,
    model: &Model,
    states: &[AttitudeState],
    columns: usize,
) -> Result<Vec<Sens>> {
    match columns {
        6 => along::<6>(pass, model, states),
        9 => along::<9>(pass, model, states),
        14 => along::<14>(pass, model, states),
        _ => along::<N_DYN>(pass, model, states),
    }
}

/// Divides the quaternion in the first four entries of a state by its norm.
fn normalize_quaternion<const A: usize>(y: &mut SVector<f64, A>) {
    let n = Quat::new(y[0], y[1], y[2], y[3]).norm();
    for i in 0..4 {
        y[i] /= n;
    }
}

/// The `C` sensitivity columns (stored padded to [`N_DYN`]) along given states. The states come
/// from the extrapolation integrator at its tolerance ([`propagate_states`]); the sensitivities,
/// linear in themselves (`Ṡ = F·S + G`, [`variational`]), by classical RK4 on that path, `F` and
/// `G` taken at each step's ends and at its midpoint (Hairer, Nørsett & Wanner, *Solving ODEs I*,
/// §II.1), the midpoint state from the cubic Hermite of the ends, in steps of at most
/// [`SENSITIVITY_TURN_RAD`] of rotation and [`SENSITIVITY_STEP_S`]. Carried inside the
/// extrapolation, all 6·C of them cost 10–17 evaluations per sample interval; here two of `F`
/// and `G` per step (the first carried from the step before under the same dipole) and four
/// products. The error, 1.4e-5 of the Jacobian at one step per second of a 5 deg/s tumble, only
/// slows Gauss–Newton's last digits: the minimum is the residuals', from the states.
fn along<const C: usize>(
    pass: &Pass,
    model: &Model,
    states: &[AttitudeState],
) -> Result<Vec<Sens>> {
    let env = &pass.env;
    let mut s = SMatrix::<f64, 6, C>::zeros();
    s.fixed_view_mut::<6, 6>(0, 0).fill_with_identity();
    let padded = |s: &SMatrix<f64, 6, C>| {
        let mut p = Sens::zeros();
        p.as_mut_slice()[..6 * C].copy_from_slice(s.as_slice());
        p
    };
    let mut sens = Vec::with_capacity(states.len());
    if states.is_empty() {
        return Ok(sens);
    }
    sens.push(padded(&s));
    let mut carried = None;
    for k in 1..states.len() {
        let m = pass.dipole_am2[k - 1];
        let m_total = m + model.residual_dipole_am2;
        let (t0, t1) = (pass.t_s[k - 1], pass.t_s[k]);
        let span = t1 - t0;
        let mut x = states[k - 1].to_vector();
        let last = states[k].to_vector();
        let rate = states[k - 1].omega_abs_rad_s.norm();
        let steps = ((rate * span / SENSITIVITY_TURN_RAD)
            .max(span / SENSITIVITY_STEP_S)
            .ceil() as usize)
            .clamp(1, 1 << 16);
        let h = span / steps as f64;
        let mut f = crate::attitude::motion(&model.inertia, env, &m_total);
        // The interval starts where the last ended: under the same dipole, so do F, G and ẋ.
        let (mut f0, mut g0, mut d0) = match carried.take() {
            Some((m_before, f0, g0, d0)) if m_before == m => (f0, g0, d0),
            _ => {
                let e0 = env.at(t0)?;
                let (f0, g0) = variational::<C>(model, &e0, &m, &x);
                (f0, g0, state_derivative(&model.inertia, &e0, &m_total, &x))
            }
        };
        for i in 0..steps {
            let t = t0 + h * i as f64;
            // The last step ends on the sample's own state; the inner ones (sparse samples, a
            // fast tumble) by one RK4 step of the motion from the step before: they only set
            // where F and G are taken, and the chain rejoins the states at every sample.
            let (t_end, end) = if i + 1 == steps {
                (t1, last)
            } else {
                let k2 = f(t + 0.5 * h, &(x + d0 * (0.5 * h)))?;
                let k3 = f(t + 0.5 * h, &(x + k2 * (0.5 * h)))?;
                let k4 = f(t + h, &(x + k3 * h))?;
                let mut end = x + (d0 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
                normalize_quaternion(&mut end);
                (t + h, end)
            };
            // The midpoint for F and G by the cubic Hermite of the step's ends, error
            // O((Ω·h)⁴/384): it only sets where F and G are taken.
            let e1 = env.at(t_end)?;
            let d1 = state_derivative(&model.inertia, &e1, &m_total, &end);
            let mut mid = (x + end) * 0.5 + (d0 - d1) * (0.125 * (t_end - t));
            normalize_quaternion(&mut mid);
            let (fm, gm) = variational::<C>(model, &env.at(0.5 * (t + t_end))?, &m, &mid);
            let (f1, g1) = variational::<C>(model, &e1, &m, &end);
            let hs = t_end - t;
            let k1 = f0 * s + g0;
            let k2 = fm * (s + k1 * (0.5 * hs)) + gm;
            let k3 = fm * (s + k2 * (0.5 * hs)) + gm;
            let k4 = f1 * (s + k3 * hs) + g1;
            s += (k1 + (k2 + k3) * 2.0 + k4) * (hs / 6.0);
            x = end;
            (f0, g0, d0) = (f1, g1, d1);
        }
        carried = Some((m, f0, g0, d0));
        sens.push(padded(&s));
    }
    Ok(sens)
}

/// The parameter vector with the extras' entries changed from `from` to `to` (new ones zero).
pub(super) fn resize_extras(x: &DVector<f64>, from: Extras, to: Extras) -> DVector<f64> {
    let dipole = from.residual_dipole.then(|| x.rows(9, 3).clone_owned());
    let inertia = from
        .inertia
        .then(|| x.rows(from.inertia_at(), 5).clone_owned());
    let coupling = from
        .coupling
        .then(|| x.rows(from.coupling_at(), 9).clone_owned());
    let scale = from.has_scale().then(|| x[from.scale_at()]);
    let mag_scale = from
        .mag_scale
        .then(|| x.rows(from.mag_scale_at(), 6).clone_owned());
    let mut v: Vec<f64> = x.rows(0, 9).iter().copied().collect();
    if to.residual_dipole {
        v.extend(dipole.map_or(vec![0.0; 3], |d| d.iter().copied().collect()));
    }
    if to.inertia {
        v.extend(inertia.map_or(vec![0.0; 5], |d| d.iter().copied().collect()));
    }
    if to.has_scale() {
        v.push(scale.unwrap_or(0.0));
    }
    if to.coupling {
        v.extend(coupling.map_or(vec![0.0; 9], |d| d.iter().copied().collect()));
    }
    if to.mag_scale {
        v.extend(mag_scale.map_or(vec![0.0; 6], |d| d.iter().copied().collect()));
    }
    for j in 0..to.bias_steps {
        if j < from.bias_steps {
            v.extend(x.rows(from.steps_at() + 3 * j, 3).iter());
        } else {
            v.extend([0.0; 3]);
        }
    }
    if to.bias_drift {
        if from.bias_drift {
            v.extend(x.rows(from.drift_at(), 3).iter());
        } else {
            v.extend([0.0; 3]);
        }
    }
    DVector::from_vec(v)
}

/// Which model-error parameters the batch estimates besides state and bias.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Extras {
    pub residual_dipole: bool,
    pub inertia: bool,
    /// The inertia's overall scale (with `inertia`), where the torquers act.
    pub inertia_scale: bool,
    /// The torquers' field on the magnetometer, `C` (9 parameters), where the telemetry
    /// reports the dipole.
    pub coupling: bool,
    /// The magnetometer's scale and non-orthogonality left after the calibration's correction,
    /// the symmetric `D` of `B_meas = (I + D)·A·B_O + …` (6 parameters: D11, D22, D33, D12,
    /// D13, D23; the antisymmetric part is an attitude). Where the torquers' field reaches the
    /// magnetometer the scalar calibration cannot tell `D` from `C` (both change |B| along the
    /// commanded dipole), while the vector residual of the batch sees `D·B` directly.
    pub mag_scale: bool,
    /// Steps in the magnetometer bias (3 parameters each) at the samples of `Batch::step_at`.
    pub bias_steps: usize,
    /// A linear drift of the magnetometer bias, `ΔB(t) = ΔB + r·t` with `t` from the first
    /// sample (3 parameters, `r` in nT/h): the on-board magnetic sources warming up.
    pub bias_drift: bool,
}

impl Extras {
    pub(super) fn count(&self) -> usize {
        3 * usize::from(self.residual_dipole)
            + 5 * usize::from(self.inertia)
            + usize::from(self.inertia && self.inertia_scale)
            + 9 * usize::from(self.coupling)
            + 6 * usize::from(self.mag_scale)
            + 3 * self.bias_steps
            + 3 * usize::from(self.bias_drift)
    }

    /// The drift's three parameters come last.
    pub(super) fn drift_at(&self) -> usize {
        self.steps_at() + 3 * self.bias_steps
    }

    pub(super) fn steps_at(&self) -> usize {
        self.mag_scale_at() + 6 * usize::from(self.mag_scale)
    }

    pub(super) fn mag_scale_at(&self) -> usize {
        self.coupling_at() + 9 * usize::from(self.coupling)
    }

    pub(super) fn inertia_at(&self) -> usize {
        9 + 3 * usize::from(self.residual_dipole)
    }

    pub(super) fn scale_at(&self) -> usize {
        self.inertia_at() + 5 * usize::from(self.inertia)
    }

    pub(super) fn has_scale(&self) -> bool {
        self.inertia && self.inertia_scale
    }

    pub(super) fn coupling_at(&self) -> usize {
        self.scale_at() + usize::from(self.has_scale())
    }
}

/// The names of the estimated parameters, in their order in the parameter vector.
pub(super) fn names(extras: Extras) -> Vec<String> {
    let mut v = names_without_steps(extras);
    for j in 1..=extras.bias_steps {
        for a in ["x", "y", "z"] {
            v.push(format!("bias_step{j}_{a}_nT"));
        }
    }
    if extras.bias_drift {
        v.extend(["x", "y", "z"].map(|a| format!("bias_drift_{a}_nT_per_h")));
    }
    v
}

fn names_without_steps(extras: Extras) -> Vec<String> {
    let mut v: Vec<String> = [
        "att_x_rad",
        "att_y_rad",
        "att_z_rad",
        "omega_x_rad_s",
        "omega_y_rad_s",
        "omega_z_rad_s",
        "mag_bias_x_nT",
        "mag_bias_y_nT",
        "mag_bias_z_nT",
    ]
    .map(String::from)
    .to_vec();
    if extras.residual_dipole {
        v.extend(
            [
                "residual_dipole_x_Am2",
                "residual_dipole_y_Am2",
                "residual_dipole_z_Am2",
            ]
            .map(String::from),
        );
    }
    if extras.inertia {
        v.extend((1..=5).map(|i| format!("inertia_shape_{i}")));
    }
    if extras.has_scale() {
        v.push("inertia_scale".into());
    }
    if extras.coupling {
        for r in ["x", "y", "z"] {
            for c in ["x", "y", "z"] {
                v.push(format!("coupling_{r}{c}_nT_per_Am2"));
            }
        }
    }
    if extras.mag_scale {
        v.extend(MAG_SCALE_NAMES.map(String::from));
    }
    v
}

/// The names of the `D` parameters, in their order.
pub const MAG_SCALE_NAMES: [&str; 6] = [
    "mag_scale_D11",
    "mag_scale_D22",
    "mag_scale_D33",
    "mag_scale_D12",
    "mag_scale_D13",
    "mag_scale_D23",
];

/// The symmetric `D` of the parameters `[D11, D22, D33, D12, D13, D23]`.
pub fn mag_scale_matrix(d: &[f64]) -> Matrix3<f64> {
    Matrix3::new(d[0], d[3], d[4], d[3], d[1], d[5], d[4], d[5], d[2])
}

/// `∂(D·b)/∂[D11, D22, D33, D12, D13, D23]` for a field `b`, a 3×6 block.
pub fn mag_scale_jacobian(b: &Vector3<f64>) -> nalgebra::SMatrix<f64, 3, 6> {
    nalgebra::SMatrix::<f64, 3, 6>::from_row_slice(&[
        b.x, 0.0, 0.0, b.y, b.z, 0.0, //
        0.0, b.y, 0.0, b.x, 0.0, b.z, //
        0.0, 0.0, b.z, 0.0, b.x, b.y,
    ])
}
