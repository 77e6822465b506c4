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
use crate::attitude::{
    attitude_matrix, canonical, quat_conj, quat_mul, skew, AttitudeState, Inertia, Quat,
};
use crate::calibration::Calibration;
use crate::environment::{EnvSample, Environment, SampledEnvironment, DEFAULT_TABLE_STEP_S};
use crate::error::{Error, Result};
use crate::integrate::{Extrapolation, Tolerance};
use crate::least_squares::{covariance, solve, Normal, Problem, Settings, Termination};
use crate::orbit::{Tle, MU_KM3_S2};
use crate::telemetry::Telemetry;
use crate::time::{seconds_between, Epoch};
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};

/// Sensitivity columns carried through the variational equations: δθ₀, δΩ₀, residual dipole,
/// five inertia-shape parameters and the inertia scale.
pub const N_DYN: usize = 15;
const AUG: usize = 7 + 6 * N_DYN;
type Sens = SMatrix<f64, 6, N_DYN>;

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
    basis: [Matrix3<f64>; 6],
}

impl InertiaModel {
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

/// Rotation vector → unit quaternion `[sin(θ/2)·θ̂, cos(θ/2)]`.
pub fn quat_exp(theta: &Vector3<f64>) -> Quat {
    let a = theta.norm();
    if a < 1e-12 {
        return Quat::new(theta.x / 2.0, theta.y / 2.0, theta.z / 2.0, 1.0).normalize();
    }
    let v = theta * ((a / 2.0).sin() / a);
    Quat::new(v.x, v.y, v.z, (a / 2.0).cos())
}

/// Unit quaternion → rotation vector (the shorter rotation).
pub fn quat_log(q: &Quat) -> Vector3<f64> {
    let q = canonical(q);
    let v = q.xyz();
    let s = v.norm();
    if s < 1e-12 {
        return v * 2.0;
    }
    v * (2.0 * s.atan2(q.w) / s)
}

/// The model parameters a propagation uses.
#[derive(Debug, Clone)]
struct Model {
    inertia: Inertia,
    basis: [Matrix3<f64>; 6],
    residual_dipole_am2: Vector3<f64>,
}

/// Motion plus sensitivities `∂[δθ, δΩ]/∂[δθ₀, δΩ₀, m_res, p_J]`:
/// `δθ̇ = −[Ω×]δθ + δΩ`, `J·δΩ̇ = ([m×][B×] + M_gg,θ)·δθ + ([JΩ×] − [Ω×]J)·δΩ + …` with the
/// gravity-gradient term `3μ/r³·([e₃×]J − [(Je₃)×])[e₃×]` (Markley & Crassidis §7.2 for the
/// multiplicative error kinematics).
///
/// Generic over the number of sensitivity columns `C` (6: state only; 9: with the dipole; 14:
/// with the inertia) and the state length `A = 7 + 6·C`, so that a fit without extras does not
/// pay for their columns.
fn augmented_derivative<const C: usize, const A: usize>(
    model: &Model,
    env: &EnvSample,
    dipole_am2: &Vector3<f64>,
    y: &SVector<f64, A>,
) -> SVector<f64, A> {
    let j = &model.inertia.j_kgm2;
    let q = Quat::new(y[0], y[1], y[2], y[3]);
    let omega = Vector3::new(y[4], y[5], y[6]);
    let a = attitude_matrix(&q);
    let omega_rel = omega - a.column(1) * env.w_orb_rad_s;
    let qd = crate::attitude::quat_derivative(&q, &omega_rel);
    let b_body_t = a * env.b_orb_nt * 1e-9;
    let e3: Vector3<f64> = a.column(2).into();
    let m = dipole_am2 + model.residual_dipole_am2;
    let gg = 3.0 * MU_KM3_S2 / (env.r_km * env.r_km * env.r_km);
    let torque = m.cross(&b_body_t) + e3.cross(&(j * e3)) * gg;
    let h = j * omega;
    let omega_dot = model.inertia.solve(&(torque - omega.cross(&h)));

    let f_wt = skew(&m) * skew(&b_body_t) + (skew(&e3) * j - skew(&(j * e3))) * skew(&e3) * gg;
    let f_ww = skew(&h) - skew(&omega) * j;
    let s = SMatrix::<f64, 6, C>::from_column_slice(&y.as_slice()[7..]);
    let s_t = s.fixed_rows::<3>(0);
    let s_w = s.fixed_rows::<3>(3);
    let mut ds = SMatrix::<f64, 6, C>::zeros();
    ds.fixed_rows_mut::<3>(0)
        .copy_from(&(-skew(&omega) * s_t + s_w));
    let mut torque_sens = f_wt * s_t + f_ww * s_w;
    // Parameter forcing: dipole columns 6..9, inertia columns 9..14.
    let neg_b = -skew(&b_body_t);
    for c in (0..3).filter(|_| C > 6) {
        let col = torque_sens.column(6 + c) + neg_b.column(c);
        torque_sens.set_column(6 + c, &col);
    }
    for (i, e) in model.basis.iter().enumerate().filter(|(i, _)| C > 9 + i) {
        let forcing = -(e * omega_dot) - omega.cross(&(e * omega)) + e3.cross(&(e * e3)) * gg;
        let col = torque_sens.column(9 + i) + forcing;
        torque_sens.set_column(9 + i, &col);
    }
    for c in 0..C {
        let col = model.inertia.solve(&torque_sens.column(c).into());
        ds.fixed_view_mut::<3, 1>(3, c).copy_from(&col);
    }
    let mut out = SVector::<f64, A>::zeros();
    out[0] = qd.x;
    out[1] = qd.y;
    out[2] = qd.z;
    out[3] = qd.w;
    out[4] = omega_dot.x;
    out[5] = omega_dot.y;
    out[6] = omega_dot.z;
    out.as_mut_slice()[7..].copy_from_slice(ds.as_slice());
    out
}

/// Integration accuracy of the estimator's propagations: far below the sensor noise.
const ESTIMATION_TOLERANCE: Tolerance = Tolerance {
    abs: 1e-9,
    rel: 1e-9,
};

/// The states (and with `sensitivities`, their sensitivities) at samples `0..window`.
fn propagate(
    pass: &Pass,
    model: &Model,
    x0: &AttitudeState,
    window: usize,
    sensitivities: bool,
    columns: usize,
) -> Result<(Vec<AttitudeState>, Vec<Sens>)> {
    let mut states = Vec::with_capacity(window);
    let mut sens = Vec::with_capacity(if sensitivities { window } else { 0 });
    let mut ode = Extrapolation::new(ESTIMATION_TOLERANCE);
    ode.controlled = Some(7);
    let env = &pass.env;
    if sensitivities {
        match columns {
            6 => propagate_augmented::<6, 43>(
                pass,
                model,
                x0,
                window,
                &mut ode,
                &mut states,
                &mut sens,
            )?,
            9 => propagate_augmented::<9, 61>(
                pass,
                model,
                x0,
                window,
                &mut ode,
                &mut states,
                &mut sens,
            )?,
            14 => propagate_augmented::<14, 91>(
                pass,
                model,
                x0,
                window,
                &mut ode,
                &mut states,
                &mut sens,
            )?,
            _ => propagate_augmented::<N_DYN, AUG>(
                pass,
                model,
                x0,
                window,
                &mut ode,
                &mut states,
                &mut sens,
            )?,
        }
    } else {
        let mut x = x0.to_vector();
        for k in 0..window {
            if k > 0 {
                let m = pass.dipole_am2[k - 1] + model.residual_dipole_am2;
                let inertia = &model.inertia;
                let mut f = |t: f64, y: &SVector<f64, 7>| -> Result<SVector<f64, 7>> {
                    Ok(crate::attitude::state_derivative(
                        inertia,
                        &env.at(t)?,
                        &m,
                        y,
                    ))
                };
                x = ode.integrate(&mut f, pass.t_s[k - 1], pass.t_s[k], &x)?;
                let n = Quat::new(x[0], x[1], x[2], x[3]).norm();
                for i in 0..4 {
                    x[i] /= n;
                }
            }
            states.push(AttitudeState::from_vector(&x));
        }
    }
    Ok((states, sens))
}

/// The motion with `C` sensitivity columns, stored padded to [`N_DYN`].
fn propagate_augmented<const C: usize, const A: usize>(
    pass: &Pass,
    model: &Model,
    x0: &AttitudeState,
    window: usize,
    ode: &mut Extrapolation,
    states: &mut Vec<AttitudeState>,
    sens: &mut Vec<Sens>,
) -> Result<()> {
    assert_eq!(A, 7 + 6 * C, "augmented state length");
    let env = &pass.env;
    let mut y = SVector::<f64, A>::zeros();
    y.as_mut_slice()[..7].copy_from_slice(x0.to_vector().as_slice());
    for i in 0..6 {
        y[7 + 7 * i] = 1.0; // identity in the first six columns (column-major, 6 rows)
    }
    for k in 0..window {
        if k > 0 {
            let m = pass.dipole_am2[k - 1];
            let mut f = |t: f64, y: &SVector<f64, A>| -> Result<SVector<f64, A>> {
                Ok(augmented_derivative::<C, A>(model, &env.at(t)?, &m, y))
            };
            y = ode.integrate(&mut f, pass.t_s[k - 1], pass.t_s[k], &y)?;
            let n = Quat::new(y[0], y[1], y[2], y[3]).norm();
            for i in 0..4 {
                y[i] /= n;
            }
        }
        states.push(AttitudeState::from_vector(&y.fixed_rows::<7>(0).into()));
        let mut s = Sens::zeros();
        s.as_mut_slice()[..6 * C].copy_from_slice(&y.as_slice()[7..]);
        sens.push(s);
    }
    Ok(())
}

/// The parameter vector with the extras' entries changed from `from` to `to` (new ones zero).
fn resize_extras(x: &DVector<f64>, from: Extras, to: Extras) -> DVector<f64> {
    let dipole = from.residual_dipole.then(|| x.rows(9, 3).clone_owned());
    let inertia = from
        .inertia
        .then(|| x.rows(from.inertia_at(), 5).clone_owned());
    let coupling = from
        .coupling
        .then(|| x.rows(from.coupling_at(), 9).clone_owned());
    let scale = from.has_scale().then(|| x[from.scale_at()]);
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
    for j in 0..to.bias_steps {
        if j < from.bias_steps {
            v.extend(x.rows(from.steps_at() + 3 * j, 3).iter());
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
    /// Steps in the magnetometer bias (3 parameters each) at the samples of `Batch::step_at`.
    pub bias_steps: usize,
}

impl Extras {
    fn count(&self) -> usize {
        3 * usize::from(self.residual_dipole)
            + 5 * usize::from(self.inertia)
            + usize::from(self.inertia && self.inertia_scale)
            + 9 * usize::from(self.coupling)
            + 3 * self.bias_steps
    }

    fn steps_at(&self) -> usize {
        self.coupling_at() + 9 * usize::from(self.coupling)
    }

    fn inertia_at(&self) -> usize {
        9 + 3 * usize::from(self.residual_dipole)
    }

    fn scale_at(&self) -> usize {
        self.inertia_at() + 5 * usize::from(self.inertia)
    }

    fn has_scale(&self) -> bool {
        self.inertia && self.inertia_scale
    }

    fn coupling_at(&self) -> usize {
        self.scale_at() + usize::from(self.has_scale())
    }
}

/// The batch least-squares problem over the first `window` samples.
struct Batch<'a> {
    pass: &'a Pass,
    inertia: &'a InertiaModel,
    q_ref: Quat,
    window: usize,
    extras: Extras,
    /// Measurement noise [nT], to weigh the priors of the extras against the residuals.
    noise_nt: f64,
    /// Readings that may be used, per sample and axis (outliers excluded).
    mask: &'a [[bool; 3]],
    /// Huber threshold [σ] of the per-axis loss; infinite for plain least squares.
    huber_k: f64,
    /// First sample of each bias step (`extras.bias_steps` of them, ascending).
    step_at: &'a [usize],
    /// The coupling used while `extras.coupling` is off (the calibration's, in the search).
    coupling_fixed: Matrix3<f64>,
}

/// A priori 1σ of the residual dipole [A·m²] and of the inertia-shape parameters: what is known
/// of a CubeSat before flight. The extras are estimated as a maximum a posteriori fit so that a
/// short window or a poor pass cannot send them wandering.
pub const DIPOLE_PRIOR_AM2: f64 = 0.02;
pub const INERTIA_PRIOR: f64 = 0.2;
/// A priori 1σ of each element of the torquer coupling `C` [nT per A·m²]: weak (an air-core
/// coil a few cm from the magnetometer gives 10⁴–10⁵).
pub const COUPLING_PRIOR_NT_PER_AM2: f64 = 3e5;
/// Huber threshold of the robust loss, and the residual beyond which a reading is an outlier
/// and excluded from the final fit [σ].
pub const HUBER_K: f64 = 3.0;
pub const OUTLIER_SIGMA: f64 = 5.0;
/// The extras join the search once the window reaches this long [s].
const EXTRAS_FROM_S: f64 = 50.0;

/// Decoded parameter vector.
struct Params {
    q0: Quat,
    omega0_rad_s: Vector3<f64>,
    bias_nt: Vector3<f64>,
    dipole_am2: Vector3<f64>,
    inertia_p: [f64; 6],
    coupling: Matrix3<f64>,
    bias_steps_nt: Vec<Vector3<f64>>,
}

impl Batch<'_> {
    fn n_params(&self) -> usize {
        9 + self.extras.count()
    }

    fn decode(&self, x: &DVector<f64>) -> Params {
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
        let st = self.extras.steps_at();
        let bias_steps_nt = (0..self.extras.bias_steps)
            .map(|j| Vector3::new(x[st + 3 * j], x[st + 3 * j + 1], x[st + 3 * j + 2]))
            .collect();
        Params {
            coupling,
            bias_steps_nt,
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
    fn param_of_dyn(&self, c: usize) -> Option<usize> {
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
    ) -> DMatrix<f64> {
        let n = self.n_params();
        let mut h = DMatrix::zeros(3, n);
        let bx = skew(b_body_nt);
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
        let st = self.extras.steps_at();
        for (j, _) in self.step_at.iter().enumerate().filter(|(_, at)| k >= **at) {
            for r in 0..3 {
                h[(r, st + 3 * j + r)] = 1.0;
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
        attitude_matrix(&state.q) * self.pass.samples[k].b_orb_nt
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
    }

    /// Prior weights `(σ_noise/σ_prior)²` of the parameters (zero for state and bias).
    fn prior_weight(&self, i: usize) -> f64 {
        if i < 9 {
            return 0.0;
        }
        if i >= self.extras.steps_at() {
            return 0.0;
        }
        let prior = if i < self.extras.inertia_at() {
            DIPOLE_PRIOR_AM2
        } else if i < self.extras.coupling_at() {
            INERTIA_PRIOR
        } else {
            COUPLING_PRIOR_NT_PER_AM2
        };
        (self.noise_nt / prior).powi(2)
    }

    fn prior_cost(&self, x: &DVector<f64>) -> f64 {
        (9..x.len())
            .map(|i| self.prior_weight(i) * x[i] * x[i])
            .sum()
    }

    /// Residuals of every reading at `x` [nT] (None where the sample has none).
    fn residuals(&self, x: &DVector<f64>) -> Result<Vec<Option<Vector3<f64>>>> {
        let (p, states, _) = self.trajectory(x, false)?;
        Ok((0..self.window)
            .map(|k| self.pass.mag_nt[k].map(|m| m - self.predicted(&p, &states[k], k)))
            .collect())
    }

    /// RMS of the used residuals within [`OUTLIER_SIGMA`]·σ: the fit's noise level, which
    /// spikes cannot inflate.
    fn inlier_rms(&self, x: &DVector<f64>) -> f64 {
        match self.residuals(x) {
            Ok(res) => self.inlier_rms_of(&res),
            Err(_) => f64::INFINITY,
        }
    }

    /// [`Batch::inlier_rms`] of residuals already computed.
    fn inlier_rms_of(&self, res: &[Option<Vector3<f64>>]) -> f64 {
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
        let p = self.decode(x);
        let model = self.model(&p)?;
        let x0 = AttitudeState {
            q: p.q0,
            omega_abs_rad_s: p.omega0_rad_s,
        };
        let columns = if self.extras.has_scale() {
            N_DYN
        } else if self.extras.inertia {
            14
        } else if self.extras.residual_dipole {
            9
        } else {
            6
        };
        let (states, sens) =
            propagate(self.pass, &model, &x0, self.window, sensitivities, columns)?;
        Ok((p, states, sens))
    }
}

impl Batch<'_> {
    /// The normal equations at `x`, with the trajectory and sensitivities they came from.
    fn linearize_with_trajectory(
        &self,
        x: &DVector<f64>,
    ) -> Result<(Normal, Params, Vec<AttitudeState>, Vec<Sens>)> {
        let (p, states, sens) = self.trajectory(x, true)?;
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
            let h = self.jacobian_row(k, &b_body, &sens[k], &self.pass.dipole_during_am2(k));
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
        Ok(self.linearize_with_trajectory(x)?.0)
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
        Ok(data + self.prior_cost(x))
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

/// One step of the window growth: the fit so far.
struct Stage {
    q: Quat,
    x: DVector<f64>,
    extras: Extras,
    window: usize,
    rms_nt: f64,
    solution: Option<crate::least_squares::Solution>,
}

/// Settings of the batch reconstruction.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// Attitude starts of the global search (angles about the first field vector).
    pub attitude_starts: usize,
    /// Samples in the first window of the search.
    pub first_window: usize,
    /// Model-error parameters to try; kept only where observable.
    pub extras: Extras,
    /// Samples from which the magnetometer bias is known to have stepped (ascending): each
    /// step's three parameters join the fit once the window has 30 samples past it.
    pub bias_steps_at: Vec<usize>,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self {
            attitude_starts: 12,
            first_window: 120,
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
    /// Readings excluded as outliers: (sample, axis).
    pub outliers: Vec<(usize, usize)>,
    /// White-noise equivalent of the torque uncertainty this model leaves, per body axis, as a
    /// rate random-walk density [rad²/s³] (see [`torque_noise_density`]).
    pub torque_noise_density: Vector3<f64>,
    /// The bias at the end of the pass (after the last step) and its covariance [nT, nT²].
    pub final_mag_bias_nt: Vector3<f64>,
    pub final_mag_bias_covariance: Matrix3<f64>,
    pub bias_steps: Vec<BiasStepEstimate>,
    solution: DVector<f64>,
    noise_nt: f64,
    /// The coupling the model holds when it does not estimate one (the calibration's).
    pub coupling_fixed: Matrix3<f64>,
    /// The inertia the inertia parameters are relative to (the gyro's estimate, or nominal).
    pub search_inertia_kgm2: Matrix3<f64>,
}

fn names(extras: Extras) -> Vec<String> {
    let mut v = names_without_steps(extras);
    for j in 1..=extras.bias_steps {
        for a in ["x", "y", "z"] {
            v.push(format!("bias_step{j}_{a}_nT"));
        }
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
    v
}

/// The rate process noise that stands for what the batch's model leaves uncertain: the
/// residual dipole (its posterior covariance, or its prior where it was not estimated) and the
/// inertia shape (likewise). Their angular-acceleration error, `J⁻¹·[B×]·δm` and
/// `−J⁻¹·Ω×(δJ·Ω)`, is a constant-parameter error seen through the tumble, so it decorrelates
/// over `τ = 1/|Ω_rel|`; a first-order Gauss–Markov process of variance `σ²` and time constant
/// `τ` has the low-frequency density `2σ²τ`, which is what the filter gets per axis
/// (Maybeck, *Stochastic Models, Estimation and Control* I, §4.11; Gelb, *Applied Optimal
/// Estimation*, Table 3.9-1).
fn torque_noise_density(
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
    let solve3 = |m: &Matrix3<f64>| {
        Matrix3::from_columns(&[
            j.solve(&m.column(0).into()),
            j.solve(&m.column(1).into()),
            j.solve(&m.column(2).into()),
        ])
    };
    let (mut acc, mut tau, mut n) = (Matrix3::zeros(), 0.0, 0usize);
    for k in (0..states.len()).step_by(10) {
        let s = &states[k];
        let e = &pass.samples[k];
        let b_t = attitude_matrix(&s.q) * e.b_orb_nt * 1e-9;
        let g_m = solve3(&skew(&b_t));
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
        tau += 1.0 / s.omega_rel_rad_s(e.w_orb_rad_s).norm().max(1e-3);
        n += 1;
    }
    let n = n.max(1) as f64;
    let tau = (tau / n).clamp(1.0, 300.0);
    Vector3::from_fn(|i, _| 2.0 * acc[(i, i)] / n * tau)
}

/// Initial rate: with a gyro, `Ω ≈ ω_gyro − Δω` where `B × Δω = B × ω_gyro − Ḃ` is solved over the
/// pass; without, `ω` from `Ḃ_B = B_B × ω` over the first samples.
fn rate_guess(pass: &Pass, bias: &Vector3<f64>) -> Option<(Vector3<f64>, Option<Vector3<f64>>)> {
    let b = |k: usize| pass.mag_nt[k].map(|m| m - bias);
    let n = pass.len();
    let mut ata = Matrix3::zeros();
    let mut atz = Vector3::zeros();
    let mut early_ata = Matrix3::zeros();
    let mut early_atz = Vector3::zeros();
    let mut used_early = 0;
    for k in 1..n.saturating_sub(1) {
        let (Some(b0), Some(b1), Some(b2)) = (b(k - 1), b(k), b(k + 1)) else {
            continue;
        };
        let dt = pass.t_s[k + 1] - pass.t_s[k - 1];
        if dt > 4.0 {
            continue;
        }
        let bdot = (b2 - b0) / dt;
        let bx = skew(&b1);
        if let Some(g) = pass.gyro_dps[k] {
            let rhs = bx * g.map(f64::to_radians) - bdot;
            ata += bx.transpose() * bx;
            atz += bx.transpose() * rhs;
        }
        if used_early < 6 {
            early_ata += bx.transpose() * bx;
            early_atz += bx.transpose() * bdot;
            used_early += 1;
        }
    }
    let gyro_bias = pass
        .gyro_dps
        .iter()
        .any(Option::is_some)
        .then(|| ata.cholesky().map(|c| c.solve(&atz)))
        .flatten();
    let with_gyro = pass
        .gyro_dps
        .iter()
        .take(5)
        .find_map(|g| *g)
        .and_then(|g0| Some(g0.map(f64::to_radians) - gyro_bias?));
    with_gyro
        .or_else(|| early_ata.cholesky().map(|c| c.solve(&early_atz)))
        .map(|w| (w, gyro_bias))
}

/// A first inertia estimate from the gyro, for where the inertia joins the search: Euler's
/// equations `J·Ω̇ + Ω×(J·Ω) = m×B` are linear in the shape (and, with a dipole, scale)
/// parameters `p` of `J(p)`, so `Σ_k |J(p)·Ω̇_k + Ω_k×(J(p)·Ω_k) − m_k×B_k|²` is minimised by
/// one linear solve. `Ω = ω_gyro − Δω` smoothed over ±5 s, `Ω̇` by central differences over
/// ±5 s. Near-axisymmetric nominal inertias need it: there a 10 % error in the transverse
/// ratio changes the motion's character within minutes, and the search from `p = 0` can
/// settle in the wrong basin.
fn inertia_guess(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
    mag_bias_nt: &Vector3<f64>,
    with_scale: bool,
) -> Option<[f64; 6]> {
    let omega: Vec<Option<Vector3<f64>>> = pass
        .gyro_dps
        .iter()
        .map(|g| g.map(|g| g.map(f64::to_radians) - gyro_bias_rad_s))
        .collect();
    let n = pass.len();
    let half = 5usize;
    let smooth = |k: usize| -> Option<Vector3<f64>> {
        let (a, b) = (k.checked_sub(half)?, k + half);
        if b >= n || pass.t_s[b] - pass.t_s[a] > 2.5 * half as f64 {
            return None;
        }
        let mut sum = Vector3::zeros();
        for w in &omega[a..=b] {
            sum += (*w)?;
        }
        Some(sum / (2 * half + 1) as f64)
    };
    let cols = if with_scale { 6 } else { 5 };
    let mut ata = nalgebra::DMatrix::<f64>::zeros(cols, cols);
    let mut atb = nalgebra::DVector::<f64>::zeros(cols);
    let mut used = 0;
    let j0 = model.nominal;
    for k in (2 * half..n.saturating_sub(2 * half)).step_by(3) {
        let (Some(w0), Some(wm), Some(wp)) = (smooth(k), smooth(k - half), smooth(k + half)) else {
            continue;
        };
        let wdot = (wp - wm) / (pass.t_s[k + half] - pass.t_s[k - half]);
        let torque = match pass.mag_nt[k] {
            Some(b) => pass.dipole_during_am2(k).cross(&((b - mag_bias_nt) * 1e-9)),
            None => Vector3::zeros(),
        };
        let e0 = j0 * wdot + w0.cross(&(j0 * w0)) - torque;
        let g = nalgebra::DMatrix::<f64>::from_fn(3, cols, |r, c| {
            let e = &model.basis[c];
            (e * wdot + w0.cross(&(e * w0)))[r]
        });
        ata += g.transpose() * &g;
        atb -= g.transpose() * nalgebra::DVector::from_column_slice(e0.as_slice());
        used += 1;
    }
    if used < 100 {
        return None;
    }
    let p = ata.cholesky()?.solve(&atb);
    let mut out = [0.0; 6];
    for (i, v) in p.iter().enumerate() {
        // Far outside the prior is a failed guess, not an inertia.
        if !(v.is_finite() && v.abs() < 2.0 * INERTIA_PRIOR) {
            return None;
        }
        out[i] = *v;
    }
    Some(out)
}

/// Attitudes that map the first measured field direction onto the model one, spread over the
/// free angle about it.
fn attitude_starts(pass: &Pass, bias: &Vector3<f64>, count: usize) -> Option<Vec<Quat>> {
    let k = pass.mag_nt.iter().position(Option::is_some)?;
    let b_body = (pass.mag_nt[k]? - bias).normalize();
    let b_orb = pass.samples[k].b_orb_nt.normalize();
    // A_align·b_orb = b_body: the rotation of b_orb onto b_body, written as an attitude matrix.
    let axis = b_orb.cross(&b_body);
    let angle = axis.norm().atan2(b_orb.dot(&b_body));
    let rot = nalgebra::Rotation3::new(if axis.norm() > 1e-12 {
        axis.normalize() * angle
    } else {
        Vector3::zeros()
    });
    let align = *rot.matrix();
    Some(
        (0..count)
            .map(|i| {
                let psi = std::f64::consts::TAU * i as f64 / count as f64;
                let spin = nalgebra::Rotation3::new(b_body * psi);
                crate::attitude::quat_from_matrix(&(spin.matrix() * align))
            })
            .collect(),
    )
}

/// Batch reconstruction with global search. `calibration` provides the starting bias.
pub fn reconstruct(
    pass: &Pass,
    nominal_inertia: &Matrix3<f64>,
    calibration: &Calibration,
    options: &BatchOptions,
) -> Result<BatchResult> {
    let usable = pass.mag_nt.iter().filter(|m| m.is_some()).count();
    if usable < 30 {
        return Err(Error::TooFewSamples {
            usable,
            total: pass.len(),
            needed: 30,
        });
    }
    let inertia = InertiaModel::new(*nominal_inertia);
    let bias0 = calibration.bias_nt;
    let (omega0, gyro_bias0) = rate_guess(pass, &bias0).ok_or(Error::NotObservable {
        what: "angular velocity",
        reason: "the field direction does not change in the first samples".into(),
    })?;
    let p_guess = gyro_bias0
        .filter(|_| options.extras.inertia)
        .and_then(|b| inertia_guess(pass, &inertia, &b, &bias0, options.extras.has_scale()))
        .unwrap_or([0.0; 6]);
    // The search runs on the gyro's inertia estimate where there is one (the prior of the
    // inertia parameters is then centred on it).
    let inertia = if p_guess == [0.0; 6] {
        inertia
    } else {
        match Inertia::new(inertia.tensor(&p_guess)) {
            Ok(j) => InertiaModel::new(j.j_kgm2),
            Err(_) => inertia,
        }
    };
    let mask = pass.mag_inlier.clone();
    let mut steps_at: Vec<usize> = options
        .bias_steps_at
        .iter()
        .copied()
        .filter(|k| *k > 0 && *k < pass.len())
        .collect();
    steps_at.sort_unstable();
    steps_at.dedup();
    let steps_at = steps_at;
    let starts = attitude_starts(pass, &bias0, options.attitude_starts.max(1)).ok_or(
        Error::TooFewSamples {
            usable: 0,
            total: pass.len(),
            needed: 1,
        },
    )?;
    let settings = Settings {
        max_iterations: 40,
        cost_tolerance: 1e-8,
        step_tolerance: 1e-9,
    };
    // The first window spans about 1.5 turns of the tumble: long enough to fix the attitude,
    // short enough that an inertia error of 10 % has not yet shifted the motion's phase.
    let turns = (540.0 / omega0.norm().to_degrees().max(1e-3)).round() as usize;
    let first_window = turns
        .clamp(40, options.first_window.max(40))
        .min(pass.len())
        .max(10);

    // Short-window fits from every start; rank by cost.
    type Candidate = (f64, Quat, DVector<f64>, crate::least_squares::Solution, f64);
    let mut candidates: Vec<Candidate> = Vec::new();
    // The search holds the calibration's coupling (its isotropic part, which the scalar test
    // cannot see, is zero); the batch's own `C` joins with the other extras after 100 s,
    // starting from it.
    let start_extras = Extras::default();
    let c0 = calibration
        .coupling
        .filter(|_| options.extras.coupling)
        .unwrap_or_else(Matrix3::zeros);
    // Each start is fitted on the first window; two threads share the starts.
    let fit_start = |q: &Quat| -> Option<Candidate> {
        let mut problem = Batch {
            pass,
            inertia: &inertia,
            q_ref: *q,
            window: first_window,
            extras: start_extras,
            noise_nt: calibration.residual_rms_nt.max(1.0),
            mask: &mask,
            huber_k: HUBER_K,
            step_at: &[],
            coupling_fixed: c0,
        };
        let x0 = vec![
            0.0, 0.0, 0.0, omega0.x, omega0.y, omega0.z, bias0.x, bias0.y, bias0.z,
        ];
        let sol = solve(&mut problem, DVector::from_vec(x0), &settings).ok()?;
        let q0 = problem.decode(&sol.x).q0;
        let rms = problem.inlier_rms(&sol.x);
        let mut x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
        Some((sol.normal.cost, q0, x, sol, rms))
    };
    let (odd, even): (Vec<_>, Vec<_>) = starts.iter().enumerate().partition(|(i, _)| i % 2 == 1);
    std::thread::scope(|s| {
        let other = s.spawn(|| {
            odd.iter()
                .filter_map(|(_, q)| fit_start(q))
                .collect::<Vec<_>>()
        });
        candidates.extend(even.iter().filter_map(|(_, q)| fit_start(q)));
        if let Ok(more) = other.join() {
            candidates.extend(more);
        }
    });
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    candidates.dedup_by(|a, b| crate::attitude::attitude_error_rad(&a.1, &b.1) < 0.02);

    // Grow the window from the best starts; the extras join once the window is long enough
    // for the model errors to show (a few minutes), as MAP parameters with their priors.
    let noise_nt = calibration.residual_rms_nt.max(1.0);
    // From a short-window fit, grow the window to the whole pass. With `give_up`, stop as soon
    // as the fit leaves the noise level: that start has lost the motion.
    // One step of the growth: the fit over `window` samples from the stage before.
    let attempt = |stage: &Stage, window: usize| -> Stage {
        let mut x = stage.x.clone();
        let mut extras = stage.extras;
        let without_steps = Extras {
            bias_steps: 0,
            ..extras
        };
        if pass.t_s[window - 1] >= EXTRAS_FROM_S && without_steps != options.extras {
            let to = Extras {
                bias_steps: extras.bias_steps,
                ..options.extras
            };
            let adds_coupling = to.coupling && !extras.coupling;
            x = resize_extras(&x, extras, to);
            if adds_coupling {
                for r in 0..3 {
                    for c in 0..3 {
                        x[to.coupling_at() + 3 * r + c] = c0[(r, c)];
                    }
                }
            }
            extras = to;
        }
        let n_steps = steps_at.iter().filter(|a| **a + 30 < window).count();
        if n_steps != extras.bias_steps {
            let to = Extras {
                bias_steps: n_steps,
                ..extras
            };
            x = resize_extras(&x, extras, to);
            extras = to;
        }
        let mut problem = Batch {
            pass,
            inertia: &inertia,
            q_ref: stage.q,
            window,
            extras,
            noise_nt,
            mask: &mask,
            huber_k: HUBER_K,
            step_at: &steps_at[..extras.bias_steps],
            coupling_fixed: c0,
        };
        // A start that needs more than this many iterations to follow a longer window has lost
        // the motion; the whole-pass fit gets the full budget.
        let budget = if window == pass.len() {
            settings
        } else {
            // Intermediate windows only need to be near their minimum for the next to start.
            Settings {
                max_iterations: 15,
                cost_tolerance: 1e-6,
                ..settings
            }
        };
        let Ok(sol) = solve(&mut problem, x.clone(), &budget) else {
            return Stage {
                q: stage.q,
                x,
                extras,
                window,
                rms_nt: f64::INFINITY,
                solution: None,
            };
        };
        let q = problem.decode(&sol.x).q0;
        let mut x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
        let rms_nt = problem.inlier_rms(&sol.x);
        Stage {
            q,
            x,
            extras,
            window,
            rms_nt,
            solution: Some(sol),
        }
    };
    // From a short-window fit, grow the window to the whole pass, doubling it while the fit
    // stays at the noise level and taking shorter steps (down to ×1.2) where it does not: a
    // model error that a short window cannot pin down may need the intermediate data. With
    // `give_up`, stop when even the shortest step leaves the noise level: that start has lost
    // the motion.
    let grow = |mut stage: Stage, give_up: bool| -> Stage {
        let mut factor: f64 = 2.0;
        while stage.window < pass.len() {
            let mut window = ((stage.window as f64 * factor) as usize)
                .max(stage.window + 1)
                .min(pass.len());
            // A last step that would leave a short remainder takes the whole pass at once: a
            // fit over 90 % of the pass costs as much as the whole and teaches little more.
            if window as f64 >= 0.7 * pass.len() as f64 {
                window = pass.len();
            }
            let next = attempt(&stage, window);
            let ok = next.solution.is_some() && next.rms_nt <= 1.5 * noise_nt;
            // Shorter steps only while the start may still be on the motion; a start carried to
            // the end regardless takes plain doublings.
            if !ok && give_up && factor > 1.25 {
                factor = factor.sqrt();
                continue;
            }
            factor = 2.0;
            if next.solution.is_none() {
                stage.rms_nt = f64::INFINITY;
                return stage;
            }
            stage = next;
            if give_up && !ok {
                break;
            }
        }
        stage
    };
    let mut complete: Option<Stage> = None;
    let mut lost: Vec<Stage> = Vec::new();
    let starts: Vec<Stage> = candidates
        .into_iter()
        .take(3)
        .map(|(_, q, x, sol, rms_nt)| Stage {
            q,
            x,
            extras: start_extras,
            window: first_window,
            rms_nt,
            solution: Some(sol),
        })
        .collect();
    // The two best starts grow side by side (one core each): when the first has lost the
    // motion the second is ready; the third only if neither reaches the end.
    let mut grown: Vec<Stage> = Vec::new();
    let mut rest = starts.into_iter();
    let pair: Vec<Stage> = rest.by_ref().take(2).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = pair
            .into_iter()
            .map(|st| s.spawn(|| grow(st, true)))
            .collect();
        for h in handles {
            if let Ok(st) = h.join() {
                grown.push(st);
            }
        }
    });
    let mut pending = grown
        .into_iter()
        .chain(std::iter::from_fn(|| rest.next().map(|st| grow(st, true))));
    for stage in pending.by_ref() {
        if stage.window < pass.len() || stage.solution.is_none() {
            lost.push(stage);
            continue;
        }
        // Clearly at the noise: no other start can do better. Between 1.1σ and 1.5σ the next
        // starts are tried too (a model error or a step can leave a near miss there).
        let at_noise = stage.rms_nt < 1.1 * noise_nt;
        if complete.as_ref().is_none_or(|c| stage.rms_nt < c.rms_nt) {
            complete = Some(stage);
        }
        // At the noise level of the calibration residual: this is the global minimum.
        if at_noise {
            break;
        }
    }
    drop(pending);
    // No start reached the end at the noise level: carry the one that went furthest with the
    // smallest residual to the end regardless, and report what it gives.
    let best = match complete {
        Some(c) if c.rms_nt < 1.5 * noise_nt => c,
        other => {
            lost.sort_by(|a, b| b.window.cmp(&a.window).then(a.rms_nt.total_cmp(&b.rms_nt)));
            let carried = lost.into_iter().next().map(|s| grow(s, false));
            match (other, carried) {
                (Some(c), Some(l)) if l.solution.is_some() && l.rms_nt < c.rms_nt => l,
                (Some(c), _) => c,
                (None, Some(l)) if l.solution.is_some() => l,
                _ => {
                    return Err(Error::NotConverged {
                        iterations: 0,
                        rms_nt: f64::NAN,
                        termination: "no start converged",
                    })
                }
            }
        }
    };
    let Stage {
        q: mut q_ref,
        mut x,
        mut extras,
        window,
        solution,
        ..
    } = best;
    let whole = solution.filter(|_| window == pass.len());
    let mut full_fit = whole.as_ref().map(|s| (s.termination, s.iterations));
    // The growth's last linearisation is at this very point: the first decision on the extras
    // uses it instead of linearising again.
    let mut last_normal = whole.map(|s| s.normal);

    // The problem over the whole pass, robust while the extras are decided.
    let full = |q_ref: Quat, extras: Extras| Batch {
        pass,
        inertia: &inertia,
        q_ref,
        window: pass.len(),
        extras,
        noise_nt,
        mask: &mask,
        huber_k: HUBER_K,
        step_at: &steps_at[..extras.bias_steps],
        coupling_fixed: c0,
    };

    // Keep an extra only where the pass observes it: its posterior σ well inside the prior.
    for _ in 0..2 {
        if extras.count() == 0 {
            break;
        }
        let mut problem = full(q_ref, extras);
        let normal = match last_normal.take() {
            Some(n) => n,
            None => problem.linearize(&x)?,
        };
        let dof = (normal.residuals as f64 - problem.n_params() as f64).max(1.0);
        let cov = covariance(&normal.jtj, normal.cost / dof);
        let sd = |i: usize| {
            cov.as_ref()
                .map_or(f64::INFINITY, |c| c[(i, i)].max(0.0).sqrt())
        };
        let mut keep = extras;
        keep.residual_dipole &= (9..extras.inertia_at()).all(|i| sd(i) < 0.5 * DIPOLE_PRIOR_AM2);
        keep.inertia &=
            (extras.inertia_at()..extras.scale_at()).all(|i| sd(i) < 0.5 * INERTIA_PRIOR);
        keep.inertia_scale &= extras.has_scale() && sd(extras.scale_at()) < 0.5 * INERTIA_PRIOR;
        keep.coupling &= (extras.coupling_at()..extras.steps_at())
            .all(|i| sd(i) < 0.5 * COUPLING_PRIOR_NT_PER_AM2);
        if keep == extras {
            break;
        }
        x = resize_extras(&x, extras, keep);
        extras = keep;
        let mut problem = full(q_ref, extras);
        let sol = solve(&mut problem, x.clone(), &settings)?;
        full_fit = Some((sol.termination, sol.iterations));
        q_ref = problem.decode(&sol.x).q0;
        x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
    }

    finish(
        &Context {
            pass,
            inertia: &inertia,
            noise_nt,
            settings,
            coupling_fixed: c0,
            converged: full_fit,
        },
        mask,
        q_ref,
        x,
        extras,
        &steps_at[..extras.bias_steps],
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

/// The last stages over the whole pass: outlier screening, the plain least-squares fit on the
/// inliers, covariances and series.
#[allow(clippy::too_many_arguments)]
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
    let robust = Batch {
        pass,
        inertia,
        q_ref,
        window: pass.len(),
        extras,
        noise_nt,
        mask: &mask,
        huber_k: HUBER_K,
        step_at,
        coupling_fixed: ctx.coupling_fixed,
    };
    let residuals = robust.residuals(&x)?;
    let sigma_fit = robust.inlier_rms_of(&residuals).min(noise_nt * 2.0);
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
    let plain = |q_ref: Quat| Batch {
        pass,
        inertia,
        q_ref,
        window: pass.len(),
        extras,
        noise_nt,
        mask: &mask,
        huber_k: f64::INFINITY,
        step_at,
        coupling_fixed: ctx.coupling_fixed,
    };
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
    let problem = plain(q_ref);
    let (normal, p, states, sens) = problem.linearize_with_trajectory(&x)?;
    let n = problem.n_params();
    let dof = (normal.residuals as f64 - n as f64).max(1.0);
    let sigma2 = normal.cost / dof;
    let cov = covariance(&normal.jtj, sigma2).ok_or(Error::NotObservable {
        what: "attitude motion",
        reason: "the information matrix of the batch is singular".into(),
    })?;
    let mut att_sigma = Vec::with_capacity(states.len());
    let mut omega_cov = Vec::with_capacity(states.len());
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
        let pk = &m * &cov * m.transpose();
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
    // The bias after the last step, `ΔB + Σ δ_j`, with its covariance.
    let mut sel = DMatrix::zeros(3, n);
    for r in 0..3 {
        sel[(r, 6 + r)] = 1.0;
        for j in 0..extras.bias_steps {
            sel[(r, st + 3 * j + r)] = 1.0;
        }
    }
    let final_cov = &sel * &cov * sel.transpose();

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
        outliers,
        torque_noise_density,
        final_mag_bias_nt: p.bias_nt + p.bias_steps_nt.iter().sum::<Vector3<f64>>(),
        final_mag_bias_covariance: Matrix3::from_fn(|r, c| final_cov[(r, c)]),
        bias_steps,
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
    let settings = Settings {
        max_iterations: 40,
        cost_tolerance: 1e-8,
        step_tolerance: 1e-9,
    };
    let mask = pass.mag_inlier.clone();
    let mut q_ref = previous.q0;
    let mut last_fit = None;
    for round in 0..2 {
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
        };
        let sol = solve(&mut problem, x.clone(), &settings)?;
        last_fit = Some((sol.termination, sol.iterations));
        q_ref = problem.decode(&sol.x).q0;
        x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
        if round == 1 {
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
            let (from, to) = (at[j].saturating_sub(90).max(lo), (at[j] + 30).min(hi));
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
    /// The bias at sample `k`: `ΔB` plus the steps at or before it [nT].
    pub fn bias_at_nt(&self, k: usize) -> Vector3<f64> {
        self.mag_bias_nt
            + self
                .bias_steps
                .iter()
                .filter(|s| k >= s.at_sample)
                .map(|s| s.delta_nt)
                .sum::<Vector3<f64>>()
    }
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
    if n < 10 {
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

/// Conjugate helper for error metrics: the rotation from `a` to `b` as a rotation vector.
pub fn rotation_between(a: &Quat, b: &Quat) -> Vector3<f64> {
    quat_log(&quat_mul(b, &quat_conj(a)))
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
