//! The inertia guess the search starts from: least squares on Euler's equations with the
//! gyro's rate, with the torquers' dipole or torque-free.
use super::model::{InertiaModel, Pass};
use super::problem::INERTIA_PRIOR;
use nalgebra::{Matrix3, Vector3};

/// A smoothing window with samples further apart than this on average is a gap [s].
const MAX_SAMPLE_SPACING_S: f64 = 2.5;
/// Every how many samples (at 1 Hz; seconds otherwise) the inertia guess takes an equation.
const INERTIA_GUESS_STRIDE_SAMPLES: usize = 3;
/// The inertia guess needs this many equations.
const MIN_INERTIA_GUESS_SAMPLES: usize = 100;
/// Half width of the gyro smoothing and of the central differences of the torque-free inertia
/// guess [s at 1 Hz: samples there, their span in seconds at other spacings].
const SMOOTHING_HALF_WIDTH_SAMPLES: usize = 5;
/// The torqued inertia guess integrates Euler's equations over windows of this many samples.
const INERTIA_GUESS_SPAN_SAMPLES: usize = 40;
/// Half width of the means at the inertia guess's window ends [samples].
const INERTIA_GUESS_END_HALF_WIDTH_SAMPLES: usize = 10;
/// An inertia guess beyond this many prior σ is a failed guess, not an inertia.
const INERTIA_GUESS_LIMIT_SIGMA: f64 = 2.0;

/// A first inertia estimate from the gyro, for where the inertia joins the search (see
/// [`inertia_guess_torqued`] and [`inertia_guess_free`]). Near-axisymmetric nominal inertias
/// need it: there a 10 % error in the transverse ratio changes the motion's character within
/// minutes, and the search from `p = 0` can settle in the wrong basin.
pub(super) fn inertia_guess(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
    mag_bias_nt: &Vector3<f64>,
    with_scale: bool,
) -> Option<[f64; 6]> {
    if with_scale {
        inertia_guess_torqued(pass, model, gyro_bias_rad_s, mag_bias_nt)
    } else {
        inertia_guess_free(pass, model, gyro_bias_rad_s)
    }
}

/// The inertia parameters of the normal equations of a guess, or None where the guess failed.
fn solve_guess(
    ata: nalgebra::DMatrix<f64>,
    atb: nalgebra::DVector<f64>,
    used: usize,
) -> Option<[f64; 6]> {
    if used < MIN_INERTIA_GUESS_SAMPLES {
        return None;
    }
    let p = ata.cholesky()?.solve(&atb);
    let mut out = [0.0; 6];
    for (i, v) in p.iter().enumerate() {
        // Far outside the prior is a failed guess, not an inertia.
        if !(v.is_finite() && v.abs() < INERTIA_GUESS_LIMIT_SIGMA * INERTIA_PRIOR) {
            return None;
        }
        out[i] = *v;
    }
    Some(out)
}

/// The inertia guess of a pass where the torquers act: Euler's equations integrated over a window, `J·(Ω(t_b) − Ω(t_a)) = ∫ (m×B − Ω×(J·Ω)) dt`, are linear in
/// the shape (and, with a dipole, scale) parameters `p` of `J(p)`, so the sum of their squared
/// residuals over the pass is minimised by one linear solve. `Ω = ω_gyro − Δω`; the window ends
/// are means over ±5 samples, and the right-hand side is averaged over the same shifts, so both
/// sides see the same smoothing: under a torque that turns with the body (a tumbling satellite
/// under B-dot-like control) a smoothed `Ω̇` set against the instantaneous torque would be
/// attenuated, and the inertia's scale with it. The torque on each sample interval is the dipole
/// commanded at its start (`dipole_Am2` of that row) across the mean of the two field readings.
/// Near-axisymmetric nominal inertias need the guess: there a 10 % error in the transverse ratio
/// changes the motion's character within minutes, and the search from `p = 0` can settle in the
/// wrong basin.
fn inertia_guess_torqued(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
    mag_bias_nt: &Vector3<f64>,
) -> Option<[f64; 6]> {
    let with_scale = true;
    let n = pass.len();
    let half = INERTIA_GUESS_END_HALF_WIDTH_SAMPLES;
    if n < 4 * half + INERTIA_GUESS_SPAN_SAMPLES {
        return None;
    }
    let omega: Vec<Option<Vector3<f64>>> = pass
        .gyro_dps
        .iter()
        .map(|g| g.map(|g| g.map(f64::to_radians) - gyro_bias_rad_s))
        .collect();
    let cols = if with_scale { 6 } else { 5 };
    // Per sample interval j = [t_j, t_j+1]: the torque impulse and, for the nominal inertia and
    // each basis matrix E, the gyroscopic impulse Ω×(E·Ω)·dt; prefix sums of all of them (None
    // once an interval lacks a reading, so that a window over it is skipped).
    let mats: Vec<Matrix3<f64>> = std::iter::once(model.nominal)
        .chain(model.basis.iter().take(cols).copied())
        .collect();
    let m = mats.len();
    let mut prefix: Vec<Option<Vec<Vector3<f64>>>> = Vec::with_capacity(n);
    prefix.push(Some(vec![Vector3::zeros(); m + 1]));
    for j in 0..n - 1 {
        let dt = pass.t_s[j + 1] - pass.t_s[j];
        let step = match (omega[j], omega[j + 1], pass.mag_nt[j], pass.mag_nt[j + 1]) {
            (Some(w0), Some(w1), Some(b0), Some(b1)) if dt <= MAX_SAMPLE_SPACING_S => {
                let w = (w0 + w1) / 2.0;
                let b_t = ((b0 + b1) / 2.0 - mag_bias_nt) * 1e-9;
                let mut v = Vec::with_capacity(m + 1);
                v.push(pass.dipole_am2[j].cross(&b_t) * dt);
                v.extend(mats.iter().map(|e| w.cross(&(e * w)) * dt));
                Some(v)
            }
            _ => None,
        };
        let next = match (&prefix[j], step) {
            (Some(p), Some(v)) => Some(p.iter().zip(&v).map(|(a, b)| a + b).collect()),
            _ => None,
        };
        prefix.push(next);
    }
    // Sum over [a, b] of each impulse (None where an interval in between lacks readings).
    let between = |a: usize, b: usize| -> Option<Vec<Vector3<f64>>> {
        let (pa, pb) = (prefix[a].as_ref()?, prefix[b].as_ref()?);
        Some(pb.iter().zip(pa).map(|(x, y)| x - y).collect())
    };
    let mut ata = nalgebra::DMatrix::<f64>::zeros(cols, cols);
    let mut atb = nalgebra::DVector::<f64>::zeros(cols);
    let mut used = 0;
    // The two ends' means do not share a sample, so that the noise of ΔΩ is σ²·2/(2h+1) per
    // axis, uncorrelated between axes.
    let span = INERTIA_GUESS_SPAN_SAMPLES.max(2 * half + 1);
    let d_omega_var = gyro_noise_rad_s(&omega).powi(2) * 2.0 / (2 * half + 1) as f64;
    'windows: for a in (half..n.saturating_sub(span + half)).step_by(INERTIA_GUESS_STRIDE_SAMPLES) {
        let b = a + span;
        // Ω(t_b) − Ω(t_a), each end the mean over ±half samples, and the impulses averaged
        // over the same shifts.
        let mut d_omega = Vector3::zeros();
        let mut impulse = vec![Vector3::zeros(); m + 1];
        for o in 0..=2 * half {
            let (aa, bb) = (a + o - half, b + o - half);
            let (Some(wa), Some(wb)) = (omega[aa], omega[bb]) else {
                continue 'windows;
            };
            let Some(v) = between(aa, bb) else {
                continue 'windows;
            };
            d_omega += wb - wa;
            for (acc, x) in impulse.iter_mut().zip(&v) {
                *acc += x;
            }
        }
        let k = (2 * half + 1) as f64;
        d_omega /= k;
        for x in impulse.iter_mut() {
            *x /= k;
        }
        // J(p)·ΔΩ + Σ Ω×(J(p)·Ω)·dt − Σ m×B·dt = 0, J(p) = J₀ + Σ p_c·E_c.
        let e0 = mats[0] * d_omega + impulse[1] - impulse[0];
        let g = nalgebra::DMatrix::<f64>::from_fn(3, cols, |r, c| {
            (mats[c + 1] * d_omega + impulse[c + 2])[r]
        });
        ata += g.transpose() * &g;
        atb -= g.transpose() * nalgebra::DVector::from_column_slice(e0.as_slice());
        used += 1;
    }
    if used < MIN_INERTIA_GUESS_SAMPLES {
        return None;
    }
    // Errors in variables: the gyro noise in ΔΩ sits in the regressor as well as in the
    // residual, which would pull the estimate (the scale most) towards zero. Its expected part,
    // `E[(E_c·n)ᵀ(E_d·n)] = σ²·tr(E_cᵀE_d)` and `E[(E_c·n)ᵀ(J₀·n)] = σ²·tr(E_cᵀJ₀)`, is
    // taken out of the normal equations (corrected least squares).
    for c in 0..cols {
        for d in 0..cols {
            ata[(c, d)] -=
                used as f64 * d_omega_var * (mats[c + 1].transpose() * mats[d + 1]).trace();
        }
        atb[c] += used as f64 * d_omega_var * (mats[c + 1].transpose() * mats[0]).trace();
    }
    solve_guess(ata, atb, used)
}

/// The inertia guess of a pass without torquers: Euler's equations `J·Ω̇ + Ω×(J·Ω) = 0` are
/// linear in the shape parameters `p` of `J(p)`, so `Σ_k |J(p)·Ω̇_k + Ω_k×(J(p)·Ω_k)|²` is
/// minimised by one linear solve. `Ω = ω_gyro − Δω` smoothed over ±5 s, `Ω̇` by central
/// differences over ±5 s. (The scale is not observable here, and the shapes do not suffer the
/// errors in variables that [`inertia_guess_torqued`] corrects for: it is validated over the
/// model-error runs as it stands.)
fn inertia_guess_free(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
) -> Option<[f64; 6]> {
    let omega: Vec<Option<Vector3<f64>>> = pass
        .gyro_dps
        .iter()
        .map(|g| g.map(|g| g.map(f64::to_radians) - gyro_bias_rad_s))
        .collect();
    let n = pass.len();
    // The half width and the stride in samples from their spans in seconds at the pass's
    // median spacing (at 1 Hz: ±5 samples, every 3rd); a window whose samples are on average
    // more than 1.25× the median apart spans a gap.
    let dt = median_spacing_s(pass);
    let half = ((SMOOTHING_HALF_WIDTH_SAMPLES as f64 / dt).round() as usize).max(1);
    let stride = ((INERTIA_GUESS_STRIDE_SAMPLES as f64 / dt).round() as usize).max(1);
    let max_span_s = MAX_SAMPLE_SPACING_S * half as f64 * dt;
    let smooth = |k: usize| -> Option<Vector3<f64>> {
        let (a, b) = (k.checked_sub(half)?, k + half);
        if b >= n || pass.t_s[b] - pass.t_s[a] > max_span_s {
            return None;
        }
        let mut sum = Vector3::zeros();
        for w in &omega[a..=b] {
            sum += (*w)?;
        }
        Some(sum / (2 * half + 1) as f64)
    };
    let cols = 5;
    let mut ata = nalgebra::DMatrix::<f64>::zeros(cols, cols);
    let mut atb = nalgebra::DVector::<f64>::zeros(cols);
    let mut used = 0;
    let j0 = model.nominal;
    for k in (2 * half..n.saturating_sub(2 * half)).step_by(stride) {
        let (Some(w0), Some(wm), Some(wp)) = (smooth(k), smooth(k - half), smooth(k + half)) else {
            continue;
        };
        let wdot = (wp - wm) / (pass.t_s[k + half] - pass.t_s[k - half]);
        let e0 = j0 * wdot + w0.cross(&(j0 * w0));
        let g = nalgebra::DMatrix::<f64>::from_fn(3, cols, |r, c| {
            let e = &model.basis[c];
            (e * wdot + w0.cross(&(e * w0)))[r]
        });
        ata += g.transpose() * &g;
        atb -= g.transpose() * nalgebra::DVector::from_column_slice(e0.as_slice());
        used += 1;
    }
    solve_guess(ata, atb, used)
}

/// The median spacing of the samples [s] (1 for fewer than two).
fn median_spacing_s(pass: &Pass) -> f64 {
    let mut d: Vec<f64> = pass.t_s.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return 1.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2].max(1e-3)
}

/// White noise of the gyro per axis from its second differences, `σ² = ⟨(ω_k+1 − 2ω_k + ω_k−1)²⟩/6`
/// (the motion's own curvature at 1 Hz is far below it) [rad/s].
fn gyro_noise_rad_s(omega: &[Option<Vector3<f64>>]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for w in omega.windows(3) {
        if let (Some(a), Some(b), Some(c)) = (w[0], w[1], w[2]) {
            sum += (c - 2.0 * b + a).norm_squared() / 3.0;
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        (sum / n as f64 / 6.0).sqrt()
    }
}
