//! Quaternions, the attitude matrix, kinematics and Euler's equations exactly as
//! `CONVENTIONS.md` defines them, and the propagation of the attitude motion.
//!
//! `q = (q1, q2, q3, q4)`, scalar last; `A(q) = (q4² − qᵀq)·I + 2·q·qᵀ − 2·q4·[q×]` maps orbital to
//! body axes (Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination and
//! Control*, eq. 2.125).
use crate::environment::{EnvSample, Environment};
use crate::error::{Error, Result};
use crate::integrate::{Extrapolation, Tolerance};
use crate::orbit::MU_KM3_S2;
use nalgebra::{Cholesky, Matrix3, SVector, Vector3, Vector4};

pub type Quat = Vector4<f64>;
pub type Vector7 = SVector<f64, 7>;

/// `[a×]`, with `[a×]·b = a × b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The attitude matrix `A(q)` (orbital → body) of a unit quaternion.
pub fn attitude_matrix(q: &Quat) -> Matrix3<f64> {
    let v = q.xyz();
    let s = q.w;
    Matrix3::identity() * (s * s - v.dot(&v)) + v * v.transpose() * 2.0 - skew(&v) * (2.0 * s)
}

/// Quaternion product with `A(p ⊗ q) = A(p)·A(q)` (Markley & Crassidis eq. 2.82):
/// `p ⊗ q = [p4·q_v + q4·p_v − p_v × q_v ; p4·q4 − p_v·q_v]`.
pub fn quat_mul(p: &Quat, q: &Quat) -> Quat {
    let (pv, qv) = (p.xyz(), q.xyz());
    let v = qv * p.w + pv * q.w - pv.cross(&qv);
    Quat::new(v.x, v.y, v.z, p.w * q.w - pv.dot(&qv))
}

/// The inverse (conjugate) of a unit quaternion.
pub fn quat_conj(q: &Quat) -> Quat {
    Quat::new(-q.x, -q.y, -q.z, q.w)
}

/// The sign with `q4 ≥ 0`, as outputs use.
pub fn canonical(q: &Quat) -> Quat {
    if q.w < 0.0 {
        -q
    } else {
        *q
    }
}

/// The quaternion of a rotation matrix (Shepperd's method, numerically safe for every angle).
pub fn quat_from_matrix(a: &Matrix3<f64>) -> Quat {
    let tr = a.trace();
    // Pick the largest of 4q4², 4q1², 4q2², 4q3² to divide by.
    let cand = [tr, a[(0, 0)], a[(1, 1)], a[(2, 2)]];
    let i = (0..4)
        .max_by(|&x, &y| cand[x].total_cmp(&cand[y]))
        .unwrap_or(0);
    // With A = (q4² − qᵀq)I + 2qqᵀ − 2q4[q×]: A23 − A32 = 4 q1 q4, etc.
    let q = match i {
        0 => {
            let s = 2.0 * (1.0 + tr).sqrt();
            Quat::new(
                (a[(1, 2)] - a[(2, 1)]) / s,
                (a[(2, 0)] - a[(0, 2)]) / s,
                (a[(0, 1)] - a[(1, 0)]) / s,
                s / 4.0,
            )
        }
        1 => {
            let s = 2.0 * (1.0 + 2.0 * a[(0, 0)] - tr).sqrt();
            Quat::new(
                s / 4.0,
                (a[(0, 1)] + a[(1, 0)]) / s,
                (a[(0, 2)] + a[(2, 0)]) / s,
                (a[(1, 2)] - a[(2, 1)]) / s,
            )
        }
        2 => {
            let s = 2.0 * (1.0 + 2.0 * a[(1, 1)] - tr).sqrt();
            Quat::new(
                (a[(0, 1)] + a[(1, 0)]) / s,
                s / 4.0,
                (a[(1, 2)] + a[(2, 1)]) / s,
                (a[(2, 0)] - a[(0, 2)]) / s,
            )
        }
        _ => {
            let s = 2.0 * (1.0 + 2.0 * a[(2, 2)] - tr).sqrt();
            Quat::new(
                (a[(0, 2)] + a[(2, 0)]) / s,
                (a[(1, 2)] + a[(2, 1)]) / s,
                s / 4.0,
                (a[(0, 1)] - a[(1, 0)]) / s,
            )
        }
    };
    canonical(&q.normalize())
}

/// The rotation angle [rad] of `A_est·A_trueᵀ`: `2·acos(|q_est·q_true|)` for unit quaternions.
pub fn attitude_error_rad(q_est: &Quat, q_true: &Quat) -> f64 {
    2.0 * (q_est.dot(q_true).abs() / (q_est.norm() * q_true.norm()))
        .min(1.0)
        .acos()
}

/// Rotation vector → unit quaternion `δq(θ) = [sin(θ/2)·θ̂, cos(θ/2)]` (Markley & Crassidis
/// eq. 2.124, the exponential map of the rotation group).
pub fn quat_exp(theta: &Vector3<f64>) -> Quat {
    let a = theta.norm();
    if a < 1e-12 {
        return Quat::new(theta.x / 2.0, theta.y / 2.0, theta.z / 2.0, 1.0).normalize();
    }
    let v = theta * ((a / 2.0).sin() / a);
    Quat::new(v.x, v.y, v.z, (a / 2.0).cos())
}

/// Unit quaternion → rotation vector (the shorter rotation): `θ = 2·atan2(|q_v|, q4)·q_v/|q_v|`
/// of the canonical sign, the inverse of [`quat_exp`].
pub fn quat_log(q: &Quat) -> Vector3<f64> {
    let q = canonical(q);
    let v = q.xyz();
    let s = v.norm();
    if s < 1e-12 {
        return v * 2.0;
    }
    v * (2.0 * s.atan2(q.w) / s)
}

/// The rotation from `a` to `b` as a rotation vector, `log(b ⊗ a⁻¹)`, so that
/// `b = δq(θ) ⊗ a` (the multiplicative error of Markley & Crassidis §6.2, for error metrics).
pub fn rotation_between(a: &Quat, b: &Quat) -> Vector3<f64> {
    quat_log(&quat_mul(b, &quat_conj(a)))
}

/// Kinematics `q̇ = ½·[q4·ω + q × ω ; −ωᵀ·q]`, ω the rate of body relative to the orbital frame
/// [rad/s] in body axes; it gives `Ȧ = −[ω×]·A`.
pub fn quat_derivative(q: &Quat, omega_rel_rad_s: &Vector3<f64>) -> Quat {
    let v = q.xyz();
    let d = (omega_rel_rad_s * q.w + v.cross(omega_rel_rad_s)) * 0.5;
    Quat::new(d.x, d.y, d.z, -0.5 * omega_rel_rad_s.dot(&v))
}

/// A validated inertia tensor with its Cholesky factor, so that Euler's equations solve with
/// `J` instead of inverting it.
#[derive(Debug, Clone)]
pub struct Inertia {
    pub j_kgm2: Matrix3<f64>,
    /// The lower Cholesky factor `L` (`J = L·Lᵀ`), row by row: `[L00, L10, L11, L20, L21, L22]`.
    l: [f64; 6],
    /// The reciprocals of `L`'s diagonal, `[1/L00, 1/L11, 1/L22]`.
    l_diag_inv: [f64; 3],
}

impl Inertia {
    /// Accepts a symmetric positive definite tensor [kg·m²].
    pub fn new(j_kgm2: Matrix3<f64>) -> Result<Self> {
        let asym = (j_kgm2 - j_kgm2.transpose()).abs().max();
        let min_eigenvalue_kgm2 = j_kgm2.symmetric_eigenvalues().min();
        if asym > 1e-9 * j_kgm2.abs().max() || !j_kgm2.iter().all(|x| x.is_finite()) {
            return Err(Error::BadInertia {
                min_eigenvalue_kgm2,
            });
        }
        let chol = Cholesky::new(j_kgm2)
            .filter(|_| min_eigenvalue_kgm2 > 0.0)
            .ok_or(Error::BadInertia {
                min_eigenvalue_kgm2,
            })?;
        let l = chol.l_dirty();
        let l = [
            l[(0, 0)],
            l[(1, 0)],
            l[(1, 1)],
            l[(2, 0)],
            l[(2, 1)],
            l[(2, 2)],
        ];
        let l_diag_inv = [1.0 / l[0], 1.0 / l[2], 1.0 / l[5]];
        Ok(Self {
            j_kgm2,
            l,
            l_diag_inv,
        })
    }

    /// From a row-major 3×3 array.
    pub fn from_rows(rows: &[[f64; 3]; 3]) -> Result<Self> {
        Self::new(Matrix3::from_fn(|i, j| rows[i][j]))
    }

    /// SiriusSat-1's nominal inertia (the seed): `[[6.9, 0.3, 0], [0.3, 6.9, 0], [0, 0, 2.9]]·10⁻³`.
    pub fn siriussat() -> Self {
        Self::from_rows(&[
            [6.9e-3, 0.3e-3, 0.0],
            [0.3e-3, 6.9e-3, 0.0],
            [0.0, 0.0, 2.9e-3],
        ])
        .expect("SPD")
    }

    /// `J⁻¹·x` by the Cholesky factor: `L·z = x`, then `Lᵀ·y = z`, written out for 3×3 with
    /// the pivots' reciprocals: it runs in every evaluation of the motion and of its
    /// variational equations (14 times in one with the inertia's columns), where six
    /// dependent divisions were a sixth of the batch's time. Equal to nalgebra's
    /// `Cholesky::solve` to a few units of the last place.
    #[inline]
    pub fn solve(&self, x: &Vector3<f64>) -> Vector3<f64> {
        let [_, l10, _, l20, l21, _] = self.l;
        let [i00, i11, i22] = self.l_diag_inv;
        let z0 = x.x * i00;
        let z1 = (x.y - l10 * z0) * i11;
        let z2 = (x.z - l20 * z0 - l21 * z1) * i22;
        let y2 = z2 * i22;
        let y1 = (z1 - l21 * y2) * i11;
        let y0 = (z0 - l10 * y1 - l20 * y2) * i00;
        Vector3::new(y0, y1, y2)
    }

    /// `J⁻¹·M`, column by column with the Cholesky factor.
    pub fn solve_matrix(&self, m: &Matrix3<f64>) -> Matrix3<f64> {
        Matrix3::from_columns(&[
            self.solve(&m.column(0).into()),
            self.solve(&m.column(1).into()),
            self.solve(&m.column(2).into()),
        ])
    }
}

/// The linearised torque of Euler's equations `J·Ω̇ = m × B_B + M_grav − Ω × J·Ω` about a
/// state, for the multiplicative attitude error `q = δq(δθ) ⊗ q̂`:
/// `J·δΩ̇ = M_θ·δθ + M_Ω·δΩ` with `M_θ = [m×][B×] + 3μ/r³·([e₃×]J − [(Je₃)×])[e₃×]` (magnetic and
/// gravity-gradient torque) and `M_Ω = [(JΩ)×] − [Ω×]J` (gyroscopic term); Markley & Crassidis
/// §7.2. `B_B` in tesla, `e₃` the radial unit vector in body axes. Returns `(M_θ, M_Ω)`.
pub fn torque_jacobians(
    j_kgm2: &Matrix3<f64>,
    omega_abs_rad_s: &Vector3<f64>,
    dipole_am2: &Vector3<f64>,
    b_body_t: &Vector3<f64>,
    e3_body: &Vector3<f64>,
    r_km: f64,
) -> (Matrix3<f64>, Matrix3<f64>) {
    let gg = 3.0 * MU_KM3_S2 / (r_km * r_km * r_km);
    let m_theta = skew(dipole_am2) * skew(b_body_t)
        + (skew(e3_body) * j_kgm2 - skew(&(j_kgm2 * e3_body))) * skew(e3_body) * gg;
    let m_omega = skew(&(j_kgm2 * omega_abs_rad_s)) - skew(omega_abs_rad_s) * j_kgm2;
    (m_theta, m_omega)
}

/// Attitude and absolute angular velocity at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeState {
    /// Orbital → body quaternion, scalar last.
    pub q: Quat,
    /// Absolute angular velocity Ω in body axes [rad/s].
    pub omega_abs_rad_s: Vector3<f64>,
}

impl AttitudeState {
    /// From the angular velocity relative to the orbital frame: `Ω = ω + A·w_orb`.
    pub fn from_relative(q: Quat, omega_rel_rad_s: Vector3<f64>, w_orb_rad_s: f64) -> Self {
        let q = q.normalize();
        Self {
            q,
            omega_abs_rad_s: omega_rel_rad_s
                + attitude_matrix(&q) * Vector3::new(0.0, w_orb_rad_s, 0.0),
        }
    }

    /// `ω = Ω − A·w_orb` [rad/s].
    pub fn omega_rel_rad_s(&self, w_orb_rad_s: f64) -> Vector3<f64> {
        self.omega_abs_rad_s - attitude_matrix(&self.q) * Vector3::new(0.0, w_orb_rad_s, 0.0)
    }

    pub fn to_vector(&self) -> Vector7 {
        Vector7::from_iterator(self.q.iter().chain(self.omega_abs_rad_s.iter()).copied())
    }

    pub fn from_vector(x: &Vector7) -> Self {
        Self {
            q: Quat::new(x[0], x[1], x[2], x[3]),
            omega_abs_rad_s: Vector3::new(x[4], x[5], x[6]),
        }
    }
}

/// Gravity-gradient torque `M = 3μ/|r|³·(e3_B × J·e3_B)` [N·m], `e3_B` the radial unit vector
/// in body axes (`CONVENTIONS.md`, Dynamics).
pub fn gravity_gradient_torque(
    inertia: &Inertia,
    e3_body: &Vector3<f64>,
    r_km: f64,
) -> Vector3<f64> {
    e3_body.cross(&(inertia.j_kgm2 * e3_body)) * (3.0 * MU_KM3_S2 / (r_km * r_km * r_km))
}

/// Right-hand side of the motion: kinematics and `J·Ω̇ + Ω × J·Ω = m × B_B + M_grav`, with
/// `B_B = A·B_O` converted to tesla and `m` [A·m²] the applied dipole.
pub fn state_derivative(
    inertia: &Inertia,
    env: &EnvSample,
    dipole_am2: &Vector3<f64>,
    x: &Vector7,
) -> Vector7 {
    let s = AttitudeState::from_vector(x);
    let a = attitude_matrix(&s.q);
    let omega = s.omega_abs_rad_s;
    let omega_rel = omega - a.column(1) * env.w_orb_rad_s;
    let qd = quat_derivative(&s.q, &omega_rel);
    let b_body_t = a * env.b_orb_nt * 1e-9;
    let e3_body: Vector3<f64> = a.column(2).into();
    let torque = dipole_am2.cross(&b_body_t) + gravity_gradient_torque(inertia, &e3_body, env.r_km);
    let wd = inertia.solve(&(torque - omega.cross(&(inertia.j_kgm2 * omega))));
    Vector7::from_column_slice(&[qd.x, qd.y, qd.z, qd.w, wd.x, wd.y, wd.z])
}

/// The motion's right-hand side through an environment with the dipole held constant,
/// `t, x ↦ ẋ` of [`state_derivative`] with `B_O`, `r` and `w_orb` taken at `t`, as the
/// integrator takes it.
pub fn motion<'a, E: Environment>(
    inertia: &'a Inertia,
    env: &'a E,
    dipole_am2: &'a Vector3<f64>,
) -> impl FnMut(f64, &Vector7) -> Result<Vector7> + 'a {
    move |t, x| Ok(state_derivative(inertia, &env.at(t)?, dipole_am2, x))
}

/// Kinetic energy ½·Ωᵀ·J·Ω [J].
pub fn kinetic_energy_j(inertia: &Inertia, omega_abs_rad_s: &Vector3<f64>) -> f64 {
    0.5 * omega_abs_rad_s.dot(&(inertia.j_kgm2 * omega_abs_rad_s))
}

/// Propagates the attitude motion through an environment, sample interval by sample interval.
pub struct Propagator<'a, E: Environment> {
    pub inertia: &'a Inertia,
    pub env: &'a E,
    ode: Extrapolation,
}

impl<'a, E: Environment> Propagator<'a, E> {
    pub fn new(inertia: &'a Inertia, env: &'a E, tolerance: Tolerance) -> Self {
        Self {
            inertia,
            env,
            ode: Extrapolation::new(tolerance),
        }
    }

    /// Right-hand-side evaluations so far.
    pub fn evaluations(&self) -> usize {
        self.ode.evaluations
    }

    /// Integrates from `t0_s` to `t1_s` [s from the pass start] with the dipole held constant;
    /// the quaternion is renormalised at the end (a projection that the error control makes tiny).
    pub fn step(
        &mut self,
        state: &AttitudeState,
        t0_s: f64,
        t1_s: f64,
        dipole_am2: &Vector3<f64>,
    ) -> Result<AttitudeState> {
        let (inertia, env) = (self.inertia, self.env);
        let mut f = motion(inertia, env, dipole_am2);
        let x = self.ode.integrate(&mut f, t0_s, t1_s, &state.to_vector())?;
        let mut s = AttitudeState::from_vector(&x);
        s.q = s.q.normalize();
        Ok(s)
    }

    /// States at every time of `times_s` (increasing), starting from `state` at `times_s[0]`,
    /// with the dipole `dipoles_am2[k]` applied from `times_s[k]` to `times_s[k+1]` (zero when
    /// the slice is shorter).
    pub fn propagate(
        &mut self,
        state: &AttitudeState,
        times_s: &[f64],
        dipoles_am2: &[Vector3<f64>],
    ) -> Result<Vec<AttitudeState>> {
        let mut out = Vec::with_capacity(times_s.len());
        let mut s = *state;
        for (k, t) in times_s.iter().enumerate() {
            if k > 0 {
                let m = dipoles_am2
                    .get(k - 1)
                    .copied()
                    .unwrap_or_else(Vector3::zeros);
                s = self.step(&s, times_s[k - 1], *t, &m)?;
            }
            out.push(s);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::environment::TorqueFree;
    use nalgebra::Rotation3;

    fn q_of(axis: [f64; 3], angle: f64) -> Quat {
        quat_from_matrix(Rotation3::new(Vector3::from(axis).normalize() * angle).matrix())
    }

    #[test]
    fn matrix_quaternion_product_and_round_trip() {
        let p = Quat::new(0.3, -0.5, 0.2, 0.78).normalize();
        let q = Quat::new(-0.1, 0.7, 0.4, -0.3).normalize();
        let a = attitude_matrix(&p);
        assert!(
            (a * a.transpose() - Matrix3::identity()).norm() < 1e-14
                && (a.determinant() - 1.0).abs() < 1e-14
        );
        assert!(
            (attitude_matrix(&quat_mul(&p, &q)) - attitude_matrix(&p) * attitude_matrix(&q)).norm()
                < 1e-14
        );
        assert!((quat_from_matrix(&a) - canonical(&p)).norm() < 1e-14);
        // A small rotation angle is recovered by the error metric.
        let r = q_of([1.0, 2.0, 3.0], 0.01);
        let err = attitude_error_rad(&quat_mul(&r, &p), &p);
        assert!((err - 0.01).abs() < 1e-12, "{err}");
        // A(q) is the passive form: a positive rotation of the body frame about z.
        let z = attitude_matrix(&Quat::new(0.0, 0.0, (0.25f64).sin(), (0.25f64).cos()));
        assert!(
            (z * Vector3::x() - Vector3::new(0.5f64.cos(), -(0.5f64.sin()), 0.0)).norm() < 1e-15
        );
    }

    #[test]
    fn kinematics_give_a_dot_equals_minus_omega_cross_a() {
        let q = Quat::new(0.3, -0.5, 0.2, 0.78).normalize();
        let w = Vector3::new(0.03, -0.05, 0.07);
        let h = 1e-6;
        let qd = quat_derivative(&q, &w);
        let a_dot = (attitude_matrix(&(q + qd * h)) - attitude_matrix(&(q - qd * h))) / (2.0 * h);
        assert!((a_dot + skew(&w) * attitude_matrix(&q)).norm() < 1e-9);
    }

    #[test]
    fn inertia_solve_is_nalgebras_cholesky_to_the_last_places() {
        let tensors = [
            Inertia::siriussat().j_kgm2,
            Matrix3::new(
                0.031, -0.0012, 0.0004, -0.0012, 0.029, 0.0021, 0.0004, 0.0021, 0.0071,
            ),
            Matrix3::new(2.0, 0.7, -0.3, 0.7, 1.5, 0.2, -0.3, 0.2, 0.9),
        ];
        for j in tensors {
            let inertia = Inertia::new(j).unwrap();
            let chol = Cholesky::new(j).unwrap();
            for k in 0..200 {
                let t = k as f64;
                let x = Vector3::new(
                    (0.37 * t).sin() * 1e-6,
                    (1.3 * t + 0.2).cos() * 10f64.powi(k % 7 - 3),
                    (2.9 * t).sin() - 0.5,
                );
                let mine = inertia.solve(&x);
                let theirs = chol.solve(&x);
                assert!(
                    (mine - theirs).amax() <= 1e-14 * theirs.amax(),
                    "{j} {x}: {mine} against {theirs}"
                );
                assert!((j * mine - x).amax() <= 1e-13 * x.amax(), "{j} {x}");
            }
        }
    }

    #[test]
    fn rejects_bad_inertia() {
        assert!(matches!(
            Inertia::from_rows(&[[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]),
            Err(Error::BadInertia { .. })
        ));
        assert!(matches!(
            Inertia::from_rows(&[[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
            Err(Error::BadInertia { .. })
        ));
    }

    /// Closed-form torque-free motion of an axisymmetric body (Markley & Crassidis §3.3;
    /// Landau & Lifshitz §33): `Ω = H_B/I − λ·e3` with `λ = (1/I − 1/I3)·H3`, hence
    /// `A(t) = exp(λt[e3×])·A0·exp(−(|H|/I)t[ĥ_I×])`.
    #[test]
    fn val_symmetric_top_closed_form() {
        for rate_dps in [[2.0, -3.0, 4.0], [6.0, 5.0, -5.0]] {
            let (i, i3) = (6.9e-3, 2.9e-3);
            let inertia =
                Inertia::from_rows(&[[i, 0.0, 0.0], [0.0, i, 0.0], [0.0, 0.0, i3]]).unwrap();
            let q0 = Quat::new(0.3, -0.5, 0.2, 0.78).normalize();
            let w0 = Vector3::from(rate_dps).map(f64::to_radians);
            let a0 = attitude_matrix(&q0);
            let h_body = inertia.j_kgm2 * w0;
            let h_inertial = a0.transpose() * h_body;
            let lambda = (1.0 / i - 1.0 / i3) * h_body.z;
            let env = TorqueFree;
            let mut prop = Propagator::new(&inertia, &env, Tolerance::TRUTH);
            let times: Vec<f64> = (0..=3600).map(f64::from).collect();
            let states = prop
                .propagate(
                    &AttitudeState {
                        q: q0,
                        omega_abs_rad_s: w0,
                    },
                    &times,
                    &[],
                )
                .unwrap();
            let mut worst: f64 = 0.0;
            for (t, s) in times.iter().zip(&states) {
                let e = Rotation3::new(Vector3::z() * (lambda * t));
                let f = Rotation3::new(h_inertial.normalize() * (-h_inertial.norm() / i * t));
                let q_exact = quat_from_matrix(&(e.matrix() * a0 * f.matrix()));
                let q = canonical(&s.q);
                worst = worst.max((q - q_exact).abs().max());
            }
            assert!(
                worst < 1e-9,
                "max quaternion error {worst:e} at {rate_dps:?} deg/s"
            );
        }
    }

    #[test]
    fn torque_free_conserves_energy_and_momentum() {
        let inertia = Inertia::siriussat();
        let env = TorqueFree;
        let w0 = Vector3::new(5.0, -7.0, 6.0).map(f64::to_radians);
        let s0 = AttitudeState {
            q: Quat::new(0.1, 0.2, 0.3, 0.9).normalize(),
            omega_abs_rad_s: w0,
        };
        let times: Vec<f64> = (0..=3600).map(f64::from).collect();
        let states = Propagator::new(&inertia, &env, Tolerance::TRUTH)
            .propagate(&s0, &times, &[])
            .unwrap();
        let (e0, h0) = (
            kinetic_energy_j(&inertia, &w0),
            (inertia.j_kgm2 * w0).norm(),
        );
        for s in &states {
            let e = kinetic_energy_j(&inertia, &s.omega_abs_rad_s);
            let h = (inertia.j_kgm2 * s.omega_abs_rad_s).norm();
            assert!(
                ((e - e0) / e0).abs() < 1e-9 && ((h - h0) / h0).abs() < 1e-9,
                "E {e} vs {e0}, H {h} vs {h0}"
            );
        }
        // The inertial momentum vector, not just its size, is conserved too.
        let hi = |s: &AttitudeState| {
            attitude_matrix(&s.q).transpose() * (inertia.j_kgm2 * s.omega_abs_rad_s)
        };
        assert!((hi(&states[3600]) - hi(&states[0])).norm() / h0 < 1e-9);
    }
}
