//! The three-axis magnetic control law of the seed (`CONVENTIONS.md`, Control).
use crate::attitude::attitude_matrix;
use crate::attitude::Quat;
use nalgebra::{Matrix3, Vector3};

/// Gains of `m = −k_ω·(B × ω) − k_a·(B × S)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// `k_ω` [A·m²·s/T].
    pub k_omega: f64,
    /// `k_a` [A·m²/T].
    pub k_a: f64,
}

/// `S = [A23 − A32, A31 − A13, A12 − A21]` (1-based) of the attitude relative to the orbital
/// frame: `S = 4·q4·q` for `A(q)`, zero at the target attitude, so `−k_a·B×S` is a restoring term.
pub fn attitude_error_vector(a: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        a[(1, 2)] - a[(2, 1)],
        a[(2, 0)] - a[(0, 2)],
        a[(0, 1)] - a[(1, 0)],
    )
}

/// The commanded dipole [A·m²]: `m = −k_ω·(B × ω) − k_a·(B × S)`, `B` the bias-corrected field in
/// body axes [T], `ω` the rate relative to the orbital frame [rad/s], then saturated by
/// [`saturate`] at `m_max`.
pub fn control_dipole(
    gains: &Gains,
    b_body_t: &Vector3<f64>,
    omega_rel_rad_s: &Vector3<f64>,
    q: &Quat,
    dipole_max_am2: f64,
) -> Vector3<f64> {
    let s = attitude_error_vector(&attitude_matrix(q));
    let m = -b_body_t.cross(omega_rel_rad_s) * gains.k_omega - b_body_t.cross(&s) * gains.k_a;
    saturate(&m, dipole_max_am2)
}

/// Where a component exceeds `m_max`, the whole vector is scaled by `m_max / max|mᵢ|`, keeping
/// its direction.
pub fn saturate(m: &Vector3<f64>, dipole_max_am2: f64) -> Vector3<f64> {
    let peak = m.amax();
    if peak > dipole_max_am2 {
        m * (dipole_max_am2 / peak)
    } else {
        *m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_keeps_direction_and_s_vanishes_at_target() {
        let m = saturate(&Vector3::new(0.3, -0.1, 0.05), 0.1);
        assert!((m - Vector3::new(0.1, -0.1 / 3.0, 0.05 / 3.0)).norm() < 1e-15);
        assert_eq!(
            saturate(&Vector3::new(0.01, 0.0, 0.0), 0.1),
            Vector3::new(0.01, 0.0, 0.0)
        );
        let q = Quat::new(0.0, 0.0, 0.0, 1.0);
        assert_eq!(
            attitude_error_vector(&attitude_matrix(&q)),
            Vector3::zeros()
        );
        let q = Quat::new(0.1, -0.2, 0.3, 0.927).normalize();
        assert!(
            (attitude_error_vector(&attitude_matrix(&q)) - q.xyz() * (4.0 * q.w)).norm() < 1e-14
        );
    }

    #[test]
    fn damping_term_removes_energy() {
        // With k_a = 0 the torque m × B = −k_ω (B × ω) × B has a non-positive power m×B·ω.
        let g = Gains {
            k_omega: 1e4,
            k_a: 0.0,
        };
        let b = Vector3::new(2e-5, -1e-5, 3e-5);
        let w = Vector3::new(0.05, 0.02, -0.04);
        let m = control_dipole(&g, &b, &w, &Quat::new(0.0, 0.0, 0.0, 1.0), 1.0);
        assert!(m.cross(&b).dot(&w) < 0.0);
    }
}

/// What a gain design is asked to cover.
#[derive(Debug, Clone)]
pub struct DesignSpec {
    pub inertia_kgm2: Matrix3<f64>,
    pub dipole_max_am2: f64,
    pub mag_noise_nt: f64,
    /// Noise of the rate the on-board law uses [deg/s]: the gyro's white noise averaged over the
    /// 1 s control period (0.1 deg/s at 10 Hz gives 0.03 deg/s).
    pub rate_noise_dps: f64,
    /// 1σ of the magnetometer bias left after correction [nT].
    pub residual_bias_sigma_nt: f64,
    /// 1σ of the gyro bias left after correction [deg/s].
    pub residual_gyro_bias_sigma_dps: f64,
    /// Initial tumbling rate [deg/s] (directions and attitudes random).
    pub initial_rate_dps: f64,
    /// Initial conditions per gain pair.
    pub starts: usize,
    /// Simulated time [s].
    pub duration_s: f64,
    /// `k_ω` values [A·m²·s/T] and `k_a` values [A·m²/T] of the sweep.
    pub k_omega_grid: Vec<f64>,
    pub k_a_grid: Vec<f64>,
    pub seed: u64,
}

impl DesignSpec {
    /// A sweep around the natural scales `k_ω ~ m_max/(B·ω)` and `k_a ~ m_max/B` for a LEO field
    /// of ~40 µT, with `k_a` kept small enough (`k_a·|B|²/J ≪ w_orb²`) that the field's rotation
    /// over the orbit averages the law into a stable one; eight orbits from four 5 deg/s tumbles.
    pub fn new(inertia_kgm2: Matrix3<f64>, dipole_max_am2: f64) -> Self {
        let log = |lo: f64, hi: f64, n: usize| {
            (0..n)
                .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
                .collect::<Vec<_>>()
        };
        let scale = dipole_max_am2 / 0.1;
        Self {
            inertia_kgm2,
            dipole_max_am2,
            mag_noise_nt: 300.0,
            rate_noise_dps: 0.1 / 10f64.sqrt(),
            residual_bias_sigma_nt: 20.0,
            residual_gyro_bias_sigma_dps: 0.002,
            initial_rate_dps: 5.0,
            starts: 4,
            duration_s: 8.0 * 5560.0,
            k_omega_grid: log(5e3 * scale, 5e4 * scale, 4),
            k_a_grid: log(3.0 * scale, 60.0 * scale, 5),
            seed: 1,
        }
    }
}

/// The figures of one gain pair over the design's starts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GainFigures {
    pub k_omega: f64,
    pub k_a: f64,
    /// Starts that reached 10° of the orbital attitude and hold it (RMS over the last orbit).
    pub settled: usize,
    pub starts: usize,
    /// Worst time to first reach 10° of the orbital attitude [s] (None when a start never did).
    pub settle_time_s: Option<f64>,
    /// Worst RMS attitude error over the last orbit [deg].
    pub steady_error_deg: f64,
    /// Largest dipole component commanded [A·m²].
    pub peak_dipole_am2: f64,
    /// Fraction of control steps at saturation.
    pub duty: f64,
}

/// One closed-loop run: returns (time to first reach 10°, RMS error over the last orbit, peak
/// dipole, saturated steps).
///
/// The on-board law of [`control_dipole`] runs once a second on the measured field (with noise
/// and a residual bias) and the measured rate (noise and residual gyro bias), the attitude it
/// needs taken as known; the motion is the full model (gravity gradient, magnetic torque,
/// IGRF-14 along SGP4) with the dipole held between updates.
pub fn closed_loop<E: crate::environment::Environment>(
    env: &E,
    inertia: &crate::attitude::Inertia,
    gains: &Gains,
    spec: &DesignSpec,
    start: &crate::attitude::AttitudeState,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> crate::Result<(Option<f64>, f64, f64, usize)> {
    use rand_distr::{Distribution, Normal};
    let mag =
        Normal::new(0.0, spec.mag_noise_nt.max(1e-12)).map_err(|e| crate::Error::BadScenario {
            key: "mag_noise_nT",
            reason: e.to_string(),
        })?;
    let gyro = Normal::new(0.0, spec.rate_noise_dps.to_radians().max(1e-15)).map_err(|e| {
        crate::Error::BadScenario {
            key: "rate_noise_dps",
            reason: e.to_string(),
        }
    })?;
    let bias_b = Vector3::from_fn(|_, _| {
        Normal::new(0.0, spec.residual_bias_sigma_nt.max(1e-12))
            .map(|n| n.sample(rng))
            .unwrap_or(0.0)
    });
    let bias_w = Vector3::from_fn(|_, _| {
        Normal::new(
            0.0,
            spec.residual_gyro_bias_sigma_dps.to_radians().max(1e-15),
        )
        .map(|n| n.sample(rng))
        .unwrap_or(0.0)
    });
    let mut prop = crate::attitude::Propagator::new(
        inertia,
        env,
        crate::integrate::Tolerance {
            abs: 1e-8,
            rel: 1e-8,
        },
    );
    let steps = spec.duration_s as usize;
    let last_orbit = steps.saturating_sub(5560);
    let mut state = *start;
    let (mut reached, mut peak, mut saturated, mut sq, mut n_sq) =
        (None::<f64>, 0.0f64, 0usize, 0.0, 0usize);
    for k in 0..steps {
        let t = k as f64;
        let e = env.at(t)?;
        let err_deg = (2.0 * state.q.w.abs().min(1.0).acos()).to_degrees();
        if err_deg <= 10.0 {
            reached.get_or_insert(t);
        }
        if k >= last_orbit {
            sq += err_deg * err_deg;
            n_sq += 1;
        }
        let a = attitude_matrix(&state.q);
        let b_meas_t = (a * e.b_orb_nt + bias_b + Vector3::from_fn(|_, _| mag.sample(rng))) * 1e-9;
        let w_meas = state.omega_rel_rad_s(e.w_orb_rad_s)
            + bias_w
            + Vector3::from_fn(|_, _| gyro.sample(rng));
        let m = control_dipole(gains, &b_meas_t, &w_meas, &state.q, spec.dipole_max_am2);
        peak = peak.max(m.amax());
        if m.amax() >= spec.dipole_max_am2 * (1.0 - 1e-9) {
            saturated += 1;
        }
        state = prop.step(&state, t, t + 1.0, &m)?;
    }
    Ok((reached, (sq / n_sq.max(1) as f64).sqrt(), peak, saturated))
}

/// Proposes `k_ω`, `k_a` by closed-loop simulation over a grid: the pair that settles from the
/// most starts, then the fastest worst-case settling, then the smallest steady error. Returns the
/// best and the whole sweep.
pub fn design_gains<E: crate::environment::Environment>(
    env: &E,
    w_orb_rad_s: f64,
    spec: &DesignSpec,
) -> crate::Result<(GainFigures, Vec<GainFigures>)> {
    use rand::{Rng, SeedableRng};
    let inertia = crate::attitude::Inertia::new(spec.inertia_kgm2)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
    let starts: Vec<crate::attitude::AttitudeState> = (0..spec.starts.max(1))
        .map(|_| {
            let q = loop {
                let v = Quat::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                if v.norm() > 0.1 && v.norm() <= 1.0 {
                    break v.normalize();
                }
            };
            let d = loop {
                let v = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                if v.norm() > 0.1 && v.norm() <= 1.0 {
                    break v.normalize();
                }
            };
            crate::attitude::AttitudeState::from_relative(
                q,
                d * spec.initial_rate_dps.to_radians(),
                w_orb_rad_s,
            )
        })
        .collect();
    let mut sweep = Vec::new();
    for &k_omega in &spec.k_omega_grid {
        for &k_a in &spec.k_a_grid {
            let gains = Gains { k_omega, k_a };
            let (mut settled, mut worst_settle, mut steady, mut peak, mut sat) =
                (0, 0.0f64, 0.0f64, 0.0f64, 0usize);
            let mut all_settled = true;
            for (i, s) in starts.iter().enumerate() {
                let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(
                    spec.seed.wrapping_mul(7919).wrapping_add(i as u64),
                );
                let (t, e, p, n) = closed_loop(env, &inertia, &gains, spec, s, &mut r)?;
                match t {
                    Some(t) => worst_settle = worst_settle.max(t),
                    None => all_settled = false,
                }
                if t.is_some() && e <= 10.0 {
                    settled += 1;
                }
                steady = steady.max(e);
                peak = peak.max(p);
                sat += n;
            }
            sweep.push(GainFigures {
                k_omega,
                k_a,
                settled,
                starts: starts.len(),
                settle_time_s: all_settled.then_some(worst_settle),
                steady_error_deg: steady,
                peak_dipole_am2: peak,
                duty: sat as f64 / (starts.len() as f64 * spec.duration_s),
            });
        }
    }
    let best = sweep
        .iter()
        .min_by(|a, b| {
            b.settled
                .cmp(&a.settled)
                .then(
                    a.settle_time_s
                        .unwrap_or(f64::INFINITY)
                        .total_cmp(&b.settle_time_s.unwrap_or(f64::INFINITY)),
                )
                .then(a.steady_error_deg.total_cmp(&b.steady_error_deg))
        })
        .cloned()
        .ok_or(crate::Error::BadScenario {
            key: "k_omega_grid",
            reason: "the sweep is empty".into(),
        })?;
    Ok((best, sweep))
}
