//! A rate start for logs without a gyro whose field turns too far between samples for
//! differences: a grid search over the initial rate, each candidate's attitude solved in closed
//! form (Wahba's problem), so that only the three rate components are searched.
use super::model::Pass;
use nalgebra::{Cholesky, Matrix3, Rotation3, Vector3, U3};

/// The grids, coarse to fine: half span on each axis and step [deg/s], and the field readings
/// (from the first) each fits. A rate error `δΩ` turns the last reading by `δΩ·(t_n − t_1)`, so
/// the coarse grid fits few readings (a wide basin) and each finer one more (a sharper one); few
/// enough at the end that a 10 % inertia error or a residual dipole has not shifted the phase.
const RATE_GRIDS: [(f64, f64, usize); 3] = [(7.5, 0.75, 4), (0.75, 0.25, 6), (0.25, 0.08, 8)];
/// The best distinct points of each grid carried to the next.
const CARRIED: usize = 5;
/// The propagation's step turns the body by at most this much [rad].
const MAX_STEP_TURN_RAD: f64 = 0.2;
/// The distinct minima handed to the search as rate starts, at least this far apart [deg/s].
const RATE_GRID_STARTS: usize = 3;
const DISTINCT_RATE_DPS: f64 = 0.5;

/// Rate starts, best first: the initial body rates `Ω₀` [rad/s] whose torque-free motion (Euler's
/// equations with the nominal inertia, `J·Ω̇ = −Ω × J·Ω`; the orbital frame's own turn at
/// `w_orb` about its y axis taken out of the reference) carries the first readings' directions
/// best onto the model field's. For each `Ω₀` the body's turn `Q_k` from the first reading is
/// propagated, the readings are turned back, `b′_k = Q_kᵀ·b̂_k`, and the attitude `A₀` minimising
/// `Σ |b′_k − A₀·r̂_k|²` is Wahba's (Markley & Crassidis, Fundamentals of Spacecraft Attitude
/// Determination and Control, §5.5): its loss is `2·(n − σ₁ − σ₂ − d·σ₃)` with `σᵢ` the singular
/// values of `B = Σ b′_k r̂_kᵀ` and `d = sign det B`. A coarse grid, then a finer one around its
/// best distinct minima.
pub(super) fn rate_grid_starts(
    pass: &Pass,
    bias_nt: &Vector3<f64>,
    j_kgm2: &Matrix3<f64>,
) -> Vec<Vector3<f64>> {
    let chol = match j_kgm2.cholesky() {
        Some(c) => c,
        None => return Vec::new(),
    };
    // The first readings: time, measured direction, and the model direction in the orbital
    // frame of the first reading.
    let mut readings: Vec<(f64, Vector3<f64>, Vector3<f64>)> = Vec::new();
    let mut frame_turn = 0.0;
    let mut last_t: Option<f64> = None;
    for k in 0..pass.len() {
        let t = pass.t_s[k];
        let w_orb = pass.samples[k].w_orb_rad_s;
        if let Some(t0) = last_t {
            frame_turn += w_orb * (t - t0);
        }
        last_t = Some(t);
        let Some(m) = pass.mag_nt[k] else {
            continue;
        };
        let b = m - bias_nt;
        let r = Rotation3::new(Vector3::y() * frame_turn) * pass.samples[k].b_orb_nt;
        if b.norm() > 0.0 && r.norm() > 0.0 {
            readings.push((t, b.normalize(), r.normalize()));
        }
        if readings.len() == RATE_GRIDS[RATE_GRIDS.len() - 1].2 {
            break;
        }
    }
    if readings.len() < RATE_GRIDS[RATE_GRIDS.len() - 1].2 {
        return Vec::new();
    }
    let mut centres = vec![Vector3::zeros()];
    for (i, (half_span_dps, step_dps, n)) in RATE_GRIDS.iter().enumerate() {
        let mut scored: Vec<(f64, Vector3<f64>)> = centres
            .iter()
            .flat_map(|c| grid(c, *half_span_dps, *step_dps))
            .map(|w| (wahba_loss(&readings[..*n], &w, j_kgm2, &chol), w))
            .collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let last = i + 1 == RATE_GRIDS.len();
        let keep = if last { RATE_GRID_STARTS } else { CARRIED };
        centres = distinct(
            &scored,
            keep,
            if last { DISTINCT_RATE_DPS } else { *step_dps },
        );
    }
    centres
}

/// The points `centre + step·(i, j, k)` within `±half_span` on each axis [rad/s], from spans in
/// deg/s.
fn grid(centre: &Vector3<f64>, half_span_dps: f64, step_dps: f64) -> Vec<Vector3<f64>> {
    let n = (half_span_dps / step_dps).round() as i32;
    let step = step_dps.to_radians();
    let mut out = Vec::with_capacity(((2 * n + 1).pow(3)) as usize);
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                out.push(centre + Vector3::new(i as f64, j as f64, k as f64) * step);
            }
        }
    }
    out
}

/// The `count` best of `scored` (ascending loss), more than `apart_dps` apart.
fn distinct(scored: &[(f64, Vector3<f64>)], count: usize, apart_dps: f64) -> Vec<Vector3<f64>> {
    let mut out: Vec<Vector3<f64>> = Vec::new();
    for (l, w) in scored {
        if !l.is_finite() {
            continue;
        }
        if out
            .iter()
            .all(|o| (o - w).norm() > 1.01 * apart_dps.to_radians())
        {
            out.push(*w);
            if out.len() == count {
                break;
            }
        }
    }
    out
}

/// Wahba's loss of the readings turned back to the first by the torque-free motion from `w0`.
fn wahba_loss(
    readings: &[(f64, Vector3<f64>, Vector3<f64>)],
    w0: &Vector3<f64>,
    j: &Matrix3<f64>,
    chol: &Cholesky<f64, U3>,
) -> f64 {
    let omega_dot = |w: &Vector3<f64>| chol.solve(&(-w.cross(&(j * w))));
    let mut w = *w0;
    // Q maps body coordinates at the first reading to those at the current time.
    let mut q = Rotation3::identity();
    let mut t = readings[0].0;
    let mut b = Matrix3::zeros();
    for (tk, bk, rk) in readings {
        while t < *tk {
            let h = (*tk - t)
                .min(MAX_STEP_TURN_RAD / w.norm().max(1e-9))
                .max(1e-6);
            // RK4 for the rate; the attitude turned by the step's mean rate.
            let k1 = omega_dot(&w);
            let k2 = omega_dot(&(w + k1 * (h / 2.0)));
            let k3 = omega_dot(&(w + k2 * (h / 2.0)));
            let k4 = omega_dot(&(w + k3 * h));
            let w_next = w + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            // Body coordinates of a fixed vector turn by −Ω·h.
            q = Rotation3::new(-(w + w_next) / 2.0 * h) * q;
            w = w_next;
            t += h;
        }
        b += (q.inverse() * bk) * rk.transpose();
    }
    let mut s: Vec<f64> = b
        .svd(false, false)
        .singular_values
        .iter()
        .copied()
        .collect();
    s.sort_by(|a, b| b.total_cmp(a));
    let d = b.determinant().signum();
    2.0 * (readings.len() as f64 - s[0] - s[1] - d * s[2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{simulate, Scenario};

    /// A 30 s log of the seed's satellite at 5.1 deg/s (the field turns ~150° a sample): the
    /// best start is within 0.5 deg/s of the simulator's initial rate, with the true bias taken
    /// out (the search's own bias start is the scalar calibration's).
    #[test]
    fn the_grid_finds_the_rate_of_a_fast_sparse_log() {
        let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
        let mut sc: Scenario =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        sc.duration_s = 1800.0;
        sc.sample_s = 30.0;
        sc.omega_rel0_dps = [3.0, -2.0, 3.5];
        sc.seed = 7;
        let sim = simulate(&sc).unwrap();
        let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
        let truth = &sim.truth[0];
        let starts = rate_grid_starts(
            &pass,
            &Vector3::from(truth.mag_bias_nt),
            &Matrix3::from(sc.inertia_kgm2),
        );
        assert!(!starts.is_empty());
        let w_true = Vector3::from(truth.omega_rel_dps);
        let e = (starts[0].map(f64::to_degrees) - w_true).norm();
        assert!(
            e < 0.5,
            "start {:?} vs {w_true:?} deg/s",
            starts[0].map(f64::to_degrees)
        );
    }
}
