//! The starts of the global search: the rate (central differences of the field, a search
//! along it, or the gyro with its bias from the torque-free invariants) and the attitudes.
use super::model::Pass;
use crate::attitude::{skew, Quat};
use nalgebra::{Matrix3, Vector3};

/// Two rate starts within this of each other are one [rad/s].
const SAME_RATE_RAD_S: f64 = 0.002;
/// Central differences of the field are used for the rate where they span at most this long
/// [s], or where the field direction turns by at most [`MAX_DIFFERENCE_TURN_DEG`] across them:
/// the chord's error grows with the turn, not with time, and is corrected for a rotation at a
/// constant rate (`(b₊ − b₋)/2h = (sin φ/φ)·Ḃ`, φ half the turn), exact where the axis is normal
/// to the field and a start otherwise.
const MAX_DIFFERENCE_SPAN_S: f64 = 4.0;
const MAX_DIFFERENCE_TURN_DEG: f64 = 90.0;
/// The search over the rate along the field: steps of this fraction of the differences' rate,
/// at least [`RATE_SEARCH_MIN_STEP_DPS`] [deg/s], at these multiples of the step.
const RATE_SEARCH_FRACTION: f64 = 0.3;
const RATE_SEARCH_MIN_STEP_DPS: f64 = 0.25;
const RATE_SEARCH_STEPS: [f64; 2] = [1.0, -1.0];
/// Samples of the field's rotation that give the rate without a gyro.
const EARLY_RATE_SAMPLES: usize = 6;
/// The gyro rate start is the first reading among this many samples.
const FIRST_GYRO_WITHIN_SAMPLES: usize = 5;

/// The rate starts, best first, and the gyro bias where the differences give it.
type RateStarts = (Vec<Vector3<f64>>, Option<Vector3<f64>>);

/// Initial rates, best first: with a gyro, `Ω ≈ ω_gyro − Δω` where `B × Δω = B × ω_gyro − Ḃ` is
/// solved over the pass; and `ω` from `Ḃ_B = B_B × ω` over the first samples (where the field
/// turns far between samples the gyro's bias from the same differences can be the worse of the
/// two, so both are starts); without a gyro start, the field's start moved by ± one step along
/// the early field's direction, which differences cannot see (a search over that component).
/// The gyro bias, where the differences give it.
pub(super) fn rate_guess(
    pass: &Pass,
    bias: &Vector3<f64>,
    j_kgm2: &Matrix3<f64>,
) -> Option<RateStarts> {
    let b = |k: usize| pass.mag_nt[k].map(|m| m - bias);
    let n = pass.len();
    let mut ata = Matrix3::zeros();
    let mut atz = Vector3::zeros();
    let mut early_ata = Matrix3::zeros();
    let mut early_atz = Vector3::zeros();
    let mut used_early = 0;
    let mut used_gyro = 0;
    let mut used_total = 0;
    for k in 1..n.saturating_sub(1) {
        let (Some(b0), Some(b1), Some(b2)) = (b(k - 1), b(k), b(k + 1)) else {
            continue;
        };
        let dt = pass.t_s[k + 1] - pass.t_s[k - 1];
        let turn = turn_deg(&b0, &b2);
        if dt > MAX_DIFFERENCE_SPAN_S && turn > MAX_DIFFERENCE_TURN_DEG {
            continue;
        }
        let half = (turn / 2.0).to_radians();
        let chord = if half > 1e-6 { half / half.sin() } else { 1.0 };
        let bdot = (b2 - b0) / dt * chord;
        let bx = skew(&b1);
        used_total += 1;
        if let Some(g) = pass.gyro_dps[k] {
            let rhs = bx * g.map(f64::to_radians) - bdot;
            ata += bx.transpose() * bx;
            atz += bx.transpose() * rhs;
            used_gyro += 1;
        }
        if used_early < EARLY_RATE_SAMPLES {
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
    let first_gyro = pass
        .gyro_dps
        .iter()
        .take(FIRST_GYRO_WITHIN_SAMPLES)
        .find_map(|g| *g)
        .map(|g| g.map(f64::to_radians));
    let with_gyro = first_gyro.and_then(|g0| Some(g0 - gyro_bias?));
    // Where the field turns too far between some samples for their differences, the gyro's
    // bias from the motion's invariants gives the next start.
    let gyro_readings = pass.gyro_dps.iter().filter(|g| g.is_some()).count();
    let from_invariants = first_gyro
        .filter(|_| (used_gyro as f64) < INVARIANTS_BELOW_DIFFERENCES * gyro_readings as f64)
        .and_then(|g0| Some(g0 - gyro_bias_from_invariants(pass, j_kgm2)?));
    let from_field = early_ata.cholesky().map(|c| c.solve(&early_atz));
    let gyro_start = with_gyro.is_some() || from_invariants.is_some();
    let mut rates: Vec<Vector3<f64>> = Vec::new();
    // Each start is a candidate only where it is another rate.
    for w in with_gyro
        .into_iter()
        .chain(from_invariants)
        .chain(from_field)
    {
        if rates.iter().all(|r| (r - w).norm() >= SAME_RATE_RAD_S) {
            rates.push(w);
        }
    }
    // Without a gyro, where the field turns too far between some samples for their differences,
    // a grid search over the rate gives the next starts.
    let field_readings = pass.mag_nt.iter().filter(|m| m.is_some()).count();
    if !gyro_start
        && (used_early < EARLY_RATE_SAMPLES
            || (used_total as f64) < INVARIANTS_BELOW_DIFFERENCES * field_readings as f64)
    {
        for w in super::rate_grid::rate_grid_starts(pass, bias, j_kgm2) {
            if rates.iter().all(|r| (r - w).norm() >= SAME_RATE_RAD_S) {
                rates.push(w);
            }
        }
    }
    // Differences see only the rate across the field: along the early field's mean direction
    // (the weakest direction of their normal matrix) the rate is a guess where no gyro gives
    // it. A search over that component gives the next starts, tried only where the ones before
    // lost the motion.
    if let Some(w) = from_field.filter(|_| !gyro_start) {
        let eig = early_ata.symmetric_eigen();
        let weak: Vector3<f64> = eig.eigenvectors.column(eig.eigenvalues.imin()).into();
        let step = (RATE_SEARCH_FRACTION * w.norm()).max(RATE_SEARCH_MIN_STEP_DPS.to_radians());
        for k in RATE_SEARCH_STEPS {
            rates.push(w + weak * (k * step));
        }
    }
    (!rates.is_empty()).then_some((rates, gyro_bias))
}

/// Below this ratio of the smallest to the largest eigenvalue of its normal matrix, a direction
/// of the gyro bias is not seen by the invariants (the axis of a near-axisymmetric body).
const INVARIANTS_WEAK_RATIO: f64 = 1e-2;
/// A body whose axial and transverse moments differ by less than this fraction does not
/// precess fast enough to give the axial rate.
const MIN_ASYMMETRY: f64 = 0.01;
/// The invariants give a gyro-bias start where differences are used at fewer than this fraction
/// of the gyro readings.
const INVARIANTS_BELOW_DIFFERENCES: f64 = 0.9;
/// The invariants need this many gyro readings.
const MIN_INVARIANT_READINGS: usize = 10;

/// The gyro bias `b` of a pass whose field turns too far between samples for differences, from
/// the invariants of the torque-free motion (Euler's equations, `J·Ω̇ = −Ω × J·Ω`): the kinetic
/// energy `ΩᵀJΩ` and the squared momentum `|JΩ|²` are constant, so with `Ω_k = ω_k − b`,
/// `ω_kᵀJω_k − 2(Jω_k)ᵀb = c₁` and `ω_kᵀJ²ω_k − 2(J²ω_k)ᵀb = c₂` are linear in `(b, c₁, c₂)`
/// (least squares over the readings, each law scaled to rad²/s²). Along the symmetry axis `e` of
/// a near-axisymmetric body (the weak direction of the normal matrix) both laws are blind: there
/// the transverse rate precesses about `e` at `λ = Ω_a·(J_a − J_t)/J_t` (Landau & Lifshitz,
/// Mechanics §33), so the median turn of the transverse readings between samples (which must be
/// below 180°) gives `Ω_a`, and `b_a = ⟨ω_a⟩ − Ω_a`. A start for the search, not an estimate:
/// torques and an inertia error bend both laws.
fn gyro_bias_from_invariants(pass: &Pass, j_kgm2: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let readings: Vec<(f64, Vector3<f64>)> = pass
        .t_s
        .iter()
        .zip(&pass.gyro_dps)
        .filter_map(|(t, g)| g.map(|g| (*t, g.map(f64::to_radians))))
        .collect();
    if readings.len() < MIN_INVARIANT_READINGS {
        return None;
    }
    let j_mean = j_kgm2.trace() / 3.0;
    let (j1, j2) = (j_kgm2 / j_mean, j_kgm2 * j_kgm2 / (j_mean * j_mean));
    let mut n = nalgebra::Matrix5::<f64>::zeros();
    let mut z = nalgebra::Vector5::<f64>::zeros();
    for (_, w) in &readings {
        for (law, jm) in [(3, &j1), (4, &j2)] {
            let g = 2.0 * jm * w;
            let mut row = nalgebra::Vector5::zeros();
            row.fixed_rows_mut::<3>(0).copy_from(&g);
            row[law] = 1.0;
            n += row * row.transpose();
            z += row * w.dot(&(jm * w));
        }
    }
    // The bias block once the two constants are eliminated (its Schur complement).
    let n_bb = n.fixed_view::<3, 3>(0, 0).into_owned();
    let n_bc = n.fixed_view::<3, 2>(0, 3).into_owned();
    let n_cc = n.fixed_view::<2, 2>(3, 3).into_owned();
    let n_cc_chol = n_cc.cholesky()?;
    let schur = n_bb - n_bc * n_cc_chol.solve(&n_bc.transpose());
    let z_b = z.fixed_rows::<3>(0) - n_bc * n_cc_chol.solve(&z.fixed_rows::<2>(3).into_owned());
    let eig = schur.symmetric_eigen();
    let (i_min, i_max) = (eig.eigenvalues.imin(), eig.eigenvalues.imax());
    let largest = eig.eigenvalues[i_max];
    if largest.is_nan() || largest <= 0.0 {
        return None;
    }
    // Solve in the eigenbasis, leaving out the directions the laws do not see.
    let mut b = Vector3::zeros();
    let mut weak = None;
    for i in 0..3 {
        let v: Vector3<f64> = eig.eigenvectors.column(i).into();
        let l = eig.eigenvalues[i];
        if l > INVARIANTS_WEAK_RATIO * largest {
            b += v * (v.dot(&z_b) / l);
        } else if i == i_min {
            weak = Some(v);
        } else {
            return None;
        }
    }
    if let Some(e) = weak {
        let j_a = e.dot(&(j_kgm2 * e));
        let j_t = (j_kgm2.trace() - j_a) / 2.0;
        if ((j_a - j_t) / j_t).abs() < MIN_ASYMMETRY {
            return None;
        }
        // The transverse rate's turn about e between consecutive readings.
        let mut rates = Vec::new();
        for p in readings.windows(2) {
            let ((t0, w0), (t1, w1)) = (p[0], p[1]);
            let (a, c) = (w0 - b, w1 - b);
            let (a, c) = (a - e * e.dot(&a), c - e * e.dot(&c));
            if a.norm() < 1e-6 || c.norm() < 1e-6 || t1 <= t0 {
                continue;
            }
            let turn = e.dot(&a.cross(&c)).atan2(a.dot(&c));
            rates.push(turn / (t1 - t0));
        }
        if rates.is_empty() {
            return None;
        }
        rates.sort_by(f64::total_cmp);
        let lambda = rates[rates.len() / 2];
        let omega_a = lambda * j_t / (j_a - j_t);
        let mean_a = readings.iter().map(|(_, w)| e.dot(w)).sum::<f64>() / readings.len() as f64;
        b += e * (mean_a - omega_a);
    }
    b.iter().all(|x| x.is_finite()).then_some(b)
}

/// The angle between two field vectors [deg].
fn turn_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// Why [`rate_guess`] found no rate, in numbers: the samples' spacing and the field's turn
/// between them (median over the pass), against the limits of the differences.
pub(super) fn rate_unobservable_reason(pass: &Pass, bias: &Vector3<f64>) -> String {
    let mut spacing = Vec::new();
    let mut turn = Vec::new();
    for k in 1..pass.len() {
        if let (Some(a), Some(b)) = (pass.mag_nt[k - 1], pass.mag_nt[k]) {
            spacing.push(pass.t_s[k] - pass.t_s[k - 1]);
            turn.push(turn_deg(&(a - bias), &(b - bias)));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let (dt, th) = (median(spacing), median(turn));
    if th < 0.5 {
        format!("the field direction does not change between samples (~{th:.2}° per sample, {dt:.0} s apart): the body does not turn")
    } else {
        format!(
            "samples {dt:.0} s apart while the field turns ~{th:.0}° per sample: the rate cannot be started from the field's differences (at most {MAX_DIFFERENCE_TURN_DEG:.0}° across two samples){}",
            if pass.gyro_dps.iter().any(Option::is_some) {
                ", and the gyro's bias cannot be told from them"
            } else {
                ", and there is no gyro"
            }
        )
    }
}

/// Attitudes that map the first measured field direction onto the model one, spread over the
/// free angle about it.
pub(super) fn attitude_starts(pass: &Pass, bias: &Vector3<f64>, count: usize) -> Option<Vec<Quat>> {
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
