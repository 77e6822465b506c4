//! One run of the process: calibration → batch → gyro bias → filters and smoother, with the
//! bias stepping where told, and the drift test of a batch.
use super::solution::Solution;
use super::{
    Options, Satellite, DRIFT_HINT_SIGMA, DRIFT_MEMORY_S, DRIFT_SIGNIFICANCE_CHI2,
    FILTER_START_ATTITUDE_SIGMA_DEG, FILTER_START_BIAS_SIGMA_RATIO,
    FILTER_START_GYRO_BIAS_SIGMA_DPS, FILTER_START_MIN_BIAS_SIGMA_NT, FILTER_START_RATE_SIGMA_DPS,
    MIN_DRIFT_SPAN_S, MODEL_FITS_NOISE_RATIO, SCALE_SIGNIFICANCE_CHI2,
};
use crate::attitude::{attitude_matrix, Inertia};
use crate::calibration::{calibrate_robust, Calibration};
use crate::ekf::{
    filter_magnetometer, filter_with_gyro_forward, FilterModel, Initial, Output, Tuning,
};
use crate::error::{Error, Result};
use crate::reconstruction::{
    gyro_bias, reconstruct, refit_with_bias_steps, refit_with_drift, BatchOptions, BatchResult,
    Extras, Pass,
};
use nalgebra::{Matrix3, Vector3};
use std::collections::BTreeMap;

/// A scale or non-orthogonality beyond this is no magnetometer's (theirs are a few % at most):
/// it is the 9-parameter fit trading scale for bias where the field's directions in body axes
/// do not separate them (a body that turns whole turns between samples shows the field from
/// the same few directions: D of 0.47 at 8σ "significance", its bias 19 000 nT off).
pub(super) const MAX_PLAUSIBLE_SCALE: f64 = 0.1;

/// Everything one run of the chain produced.
pub(super) struct Chain {
    pub pass: Pass,
    pub m: Matrix3<f64>,
    pub cal: Calibration,
    pub full: Option<Calibration>,
    pub scale_applied: bool,
    pub batch: BatchResult,
    pub gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    pub ekf: Output,
    pub ekf_gyro: Option<Output>,
    pub calibration_outliers: Vec<usize>,
    pub mag_noise_nt: f64,
    pub unobservable: BTreeMap<String, String>,
}

impl Chain {
    /// The results as the report reads them.
    pub(super) fn solution(&self) -> Solution<'_> {
        Solution {
            pass: &self.pass,
            m: &self.m,
            cal: &self.cal,
            full: self.full.as_ref(),
            scale_applied: self.scale_applied,
            batch: &self.batch,
            gyro: self.gyro,
            ekf: &self.ekf,
            ekf_gyro: self.ekf_gyro.as_ref(),
            calibration_outliers: &self.calibration_outliers,
            mag_noise_nt: self.mag_noise_nt,
        }
    }
}

/// Calibration → batch → gyro bias → filters, with the bias stepping at `steps_at`. With
/// `from`, the batch is not searched for but refitted from that earlier solution.
pub(super) fn chain(
    pass: &Pass,
    satellite: &Satellite,
    options: &Options,
    steps_at: &[usize],
    from: Option<&BatchResult>,
) -> Result<Chain> {
    let inertia_nominal = Matrix3::from_fn(|i, j| satellite.inertia_kgm2[i][j]);
    let mut pass = pass.clone();
    let mut unobservable = BTreeMap::new();
    let coupling_wanted = options.estimate_coupling && pass.has_dipole();
    let (cal, full) = calibrations(&pass, options, steps_at, &mut unobservable)?;
    let (cal_index, _) = pass.calibration_samples();
    // Samples the calibration rejected stay out of the batch's search (the batch then judges
    // every reading again, axis by axis, against its final model).
    let calibration_outliers: Vec<usize> = cal.outliers.iter().map(|i| cal_index[*i]).collect();
    for k in &calibration_outliers {
        pass.mag_inlier[*k] = [false; 3];
    }
    // Apply the 9-parameter correction only where D is significant (χ² of its six elements
    // beyond the 99.9 % point, 22.5): otherwise it would only add its own noise.
    let scale = full.as_ref().and_then(significant_scale);
    // Where the torquers' field reaches the magnetometer the scalar fit trades D against C
    // (both change |B| along the commanded dipole) and its D can be wrong by several of its own
    // σ; the batch then estimates D from the vector residual instead (`Extras::mag_scale`).
    let scale = scale.filter(|_| !coupling_wanted);
    let pass = match &scale {
        Some(d) => pass.with_scale_correction(d)?,
        None => pass,
    };
    let m = Matrix3::identity() + scale.unwrap_or_else(Matrix3::zeros);
    // The batch takes its noise level (the weight of its residuals, its Huber threshold and
    // what counts as "at the noise" in its search) from the calibration's residual. On the
    // corrected readings that is the 9-parameter fit's: the bias-only residual also holds the
    // scale error just removed (370 against 300 nT on a log with 1 % scale error, so that a
    // wrong motion at 1.46× the noise passed for one at the noise).
    let search_cal = match (&scale, &full) {
        (Some(_), Some(f)) => Calibration {
            residual_rms_nt: f.residual_rms_nt.min(cal.residual_rms_nt),
            ..cal.clone()
        },
        _ => cal.clone(),
    };
    let extras = Extras {
        residual_dipole: options.estimate_residual_dipole,
        inertia: options.estimate_inertia,
        inertia_scale: options.estimate_inertia && pass.has_dipole(),
        coupling: coupling_wanted,
        // With the torquers' field on the magnetometer the scalar calibration trades `D`
        // against `C`; the batch's vector residual sees `D·B` apart from `C·m`. (Estimating
        // what an applied scalar `D` left, as well, halved the worst bias of the 1 Hz trust
        // passes, but on a drifting bias `D` took part of the drift: EKF 26 → 50 nT off at the
        // end in `tests/trust.rs`; left for a batch that decides `D` and the drift together.)
        mag_scale: coupling_wanted && options.full_calibration,
        bias_steps: 0,
        bias_drift: false,
    };
    let batch = match from {
        Some(previous) => refit_with_bias_steps(&pass, previous, steps_at)?,
        None => {
            let searched = reconstruct(
                &pass,
                &inertia_nominal,
                &search_cal,
                &BatchOptions {
                    attitude_starts: options.attitude_starts,
                    extras,
                    bias_steps_at: steps_at.to_vec(),
                    ..BatchOptions::default()
                },
            )?;
            if steps_at.is_empty() {
                searched
            } else {
                refit_with_bias_steps(&pass, &searched, steps_at)?
            }
        }
    };
    for (flag, name) in [
        (
            extras.residual_dipole && !batch.extras.residual_dipole,
            "residual_dipole",
        ),
        (extras.inertia && !batch.extras.inertia, "inertia"),
        (
            extras.inertia_scale && batch.extras.inertia && !batch.extras.inertia_scale,
            "inertia_scale",
        ),
        (
            extras.coupling && !batch.extras.coupling,
            "torquer_coupling",
        ),
    ] {
        if flag {
            unobservable.insert(name.into(), "not observable from this pass (posterior σ not well inside the prior); held at nominal".into());
        }
    }
    let batch = with_drift(&pass, batch, &mut unobservable)?;
    let gyro = gyro_bias(&pass, &batch);
    if gyro.is_none() {
        unobservable.insert(
            "gyro_bias".into(),
            "fewer than 10 samples with gyro readings".into(),
        );
    }
    let (ekf, ekf_gyro) = filters(&pass, satellite, &cal, &batch, gyro, &inertia_nominal)?;
    let mag_noise_nt = satellite.mag_noise_nt;
    Ok(Chain {
        pass,
        m,
        cal,
        full,
        scale_applied: scale.is_some(),
        batch,
        gyro,
        ekf,
        ekf_gyro,
        calibration_outliers,
        mag_noise_nt,
        unobservable,
    })
}

/// The scalar calibration with the bias stepping at `steps_at` (and the 9-parameter one where
/// asked; what it cannot observe is said in `unobservable`), fitting the torquer coupling
/// where asked and the telemetry has the dipole.
fn calibrations(
    pass: &Pass,
    options: &Options,
    steps_at: &[usize],
    unobservable: &mut BTreeMap<String, String>,
) -> Result<(Calibration, Option<Calibration>)> {
    let (meas, refs) = pass.calibration_pairs();
    let (cal_index, cal_dipoles) = pass.calibration_samples();
    let coupling_wanted = options.estimate_coupling && pass.has_dipole();
    let dipoles = coupling_wanted.then_some(cal_dipoles.as_slice());
    if options.estimate_coupling && !pass.has_dipole() {
        unobservable.insert(
            "torquer_coupling".into(),
            "the telemetry reports no dipole (dipole_Am2), so the torquers' field cannot be told apart".into(),
        );
    }
    // The steps as positions in the calibration's list of readings.
    let cal_steps: Vec<usize> = steps_at
        .iter()
        .map(|k| cal_index.partition_point(|i| i < k))
        .collect();
    let cal = calibrate_robust(&meas, &refs, dipoles, &cal_steps, false)?;
    let full = if options.full_calibration {
        match calibrate_robust(&meas, &refs, dipoles, &cal_steps, true) {
            Ok(c) => Some(c),
            Err(e) => {
                unobservable.insert("scale_factors".into(), e.to_string());
                None
            }
        }
    } else {
        None
    };
    Ok((cal, full))
}

/// The magnetometer-only filter and (with a gyro bias) the gyro variant, on the batch's model
/// and from its solution, with the readings the batch set aside left out.
fn filters(
    pass: &Pass,
    satellite: &Satellite,
    cal: &Calibration,
    batch: &BatchResult,
    gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    inertia_nominal: &Matrix3<f64>,
) -> Result<(Output, Option<Output>)> {
    // The filters run on the batch's model; what it leaves uncertain enters as rate process
    // noise. R is the sensor's noise, not the batch residual: a bias step inflates the
    // latter, and a filter told the larger noise would not see the step.
    let mag_noise_nt = satellite.mag_noise_nt;
    // A drifting bias is followed by a random walk that spans the drift over
    // DRIFT_MEMORY_S: `q = (r·√T)²`, r the fastest axis's drift plus 2σ [nT/s].
    let bias_walk_nt = batch.bias_drift.as_ref().map_or(0.0, |d| {
        let fastest = (0..3)
            .map(|i| d.rate_nt_per_h[i].abs() + 2.0 * d.covariance[(i, i)].max(0.0).sqrt())
            .fold(0.0, f64::max);
        fastest / 3600.0 * DRIFT_MEMORY_S.sqrt()
    });
    let tuning = Tuning {
        mag_noise_nt,
        gyro_noise_dps: satellite.gyro_noise_dps,
        bias_walk_nt: bias_walk_nt.max(Tuning::default().bias_walk_nt),
        ..Tuning::default()
    };
    let model = FilterModel {
        inertia: Inertia::new(batch.inertia_kgm2.unwrap_or(*inertia_nominal))?,
        residual_dipole_am2: batch.residual_dipole_am2.unwrap_or_else(Vector3::zeros),
        coupling_nt_per_am2: batch.coupling_nt_per_am2.unwrap_or(batch.coupling_fixed),
        mag_scale: batch.mag_scale.unwrap_or_else(Matrix3::zeros),
        model_rate_density: batch.torque_noise_density,
    };
    // Readings the batch set aside stay out of the filters too (ground processing).
    let mut filter_pass = pass.clone();
    for (k, a) in &batch.outliers {
        filter_pass.mag_inlier[*k][*a] = false;
    }
    let initial = Initial {
        q: batch.q0,
        omega_abs_rad_s: batch.omega0_abs_rad_s,
        mag_bias_nt: batch.mag_bias_nt,
        gyro_bias_rad_s: gyro
            .map(|g| g.0.map(f64::to_radians))
            .unwrap_or_else(Vector3::zeros),
        attitude_sigma_rad: FILTER_START_ATTITUDE_SIGMA_DEG.to_radians(),
        rate_sigma_rad_s: FILTER_START_RATE_SIGMA_DPS.to_radians(),
        bias_sigma_nt: (FILTER_START_BIAS_SIGMA_RATIO * cal.bias_sigma_nt.amax())
            .max(FILTER_START_MIN_BIAS_SIGMA_NT),
        gyro_bias_sigma_rad_s: FILTER_START_GYRO_BIAS_SIGMA_DPS.to_radians(),
    };
    // The two filter variants are independent: one thread each. Of the gyro variant the report
    // reads the final estimate and the steps only, so it runs without its smoother.
    let (ekf, ekf_gyro) = std::thread::scope(|s| {
        let with_gyro = gyro.is_some().then(|| {
            s.spawn(|| filter_with_gyro_forward(&filter_pass, &model, &initial, &tuning).ok())
        });
        let ekf = filter_magnetometer(&filter_pass, &model, &initial, &tuning);
        let g = with_gyro.and_then(|h| h.join().ok().flatten());
        (ekf, g)
    });
    // A filter that diverges on a batch far from the noise says little by itself: name
    // the cause the operator can act on.
    let ekf = ekf.map_err(|e| {
        if batch.residual_rms_nt > MODEL_FITS_NOISE_RATIO * satellite.mag_noise_nt {
            Error::NotObservable {
                what: "attitude motion",
                reason: format!(
                    "the batch residual is {:.0} nT, {:.1}× the magnetometer noise: the orbit (TLE) or the model does not explain the data ({e})",
                    batch.residual_rms_nt,
                    batch.residual_rms_nt / satellite.mag_noise_nt
                ),
            }
        } else {
            e
        }
    })?;
    Ok((ekf, ekf_gyro))
}

/// The batch with a linear bias drift where the pass shows one, else as it is. The drift is
/// tried only on passes of at least [`MIN_DRIFT_SPAN_S`] whose residuals trend in body axes
/// (a slope beyond [`DRIFT_HINT_SIGMA`] of its σ on some axis, [`drift_hint`]); it is kept
/// where the pass observes it (posterior σ below half the prior, the rule of the other
/// extras), it is significant (`χ²(3)` of `r` beyond its 99.9 % point, 16.3) and the fit
/// explains the data better. A drift the pass cannot observe is said in `unobservable`.
fn with_drift(
    pass: &Pass,
    batch: BatchResult,
    unobservable: &mut BTreeMap<String, String>,
) -> Result<BatchResult> {
    let span_s = pass.t_s.last().copied().unwrap_or(0.0);
    if span_s < MIN_DRIFT_SPAN_S || batch.bias_drift.is_some() {
        return Ok(batch);
    }
    if drift_hint(pass, &batch) < DRIFT_HINT_SIGMA {
        return Ok(batch);
    }
    let Ok(drifting) = refit_with_drift(pass, &batch) else {
        return Ok(batch);
    };
    let Some(d) = drifting.bias_drift.as_ref() else {
        return Ok(batch);
    };
    if !d.observable() {
        unobservable.insert(
            "bias_drift".into(),
            "not observable from this pass (posterior σ not well inside the prior); the bias is held constant".into(),
        );
        return Ok(batch);
    }
    let better = drifting.residual_rms_nt < batch.residual_rms_nt;
    Ok(
        if drifting.converged && better && d.chi2() > DRIFT_SIGNIFICANCE_CHI2 {
            drifting
        } else {
            batch
        },
    )
}

/// The largest `|ŝ|/σ_ŝ` over the body axes of the slope `ŝ` of a straight line fitted to the
/// batch residuals `B_meas − (A·B_O + ΔB + C·m)` against time (ordinary least squares,
/// `σ_ŝ = σ/√Σ(t − t̄)²` with σ the residuals' scatter about the line): a drifting bias
/// leaves such a trend, which the attitude of a tumbling body cannot absorb.
pub fn drift_hint(pass: &Pass, batch: &BatchResult) -> f64 {
    let scale = Matrix3::identity() + batch.mag_scale.unwrap_or_else(Matrix3::zeros);
    let coupling = batch.coupling_nt_per_am2.unwrap_or(batch.coupling_fixed);
    let mut z: f64 = 0.0;
    for a in 0..3 {
        let pts: Vec<(f64, f64)> = (0..pass.len())
            .filter(|k| pass.mag_inlier[*k][a])
            .filter_map(|k| {
                let m = pass.mag_nt[k]?;
                let model = scale * attitude_matrix(&batch.states[k].q) * pass.samples[k].b_orb_nt
                    + batch.bias_at_nt(k)
                    + coupling * pass.dipole_during_am2(k);
                Some((pass.t_s[k], m[a] - model[a]))
            })
            .collect();
        if pts.len() < 3 {
            continue;
        }
        let n = pts.len() as f64;
        let (tm, rm) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let stt: f64 = pts.iter().map(|p| (p.0 - tm).powi(2)).sum();
        if stt <= 0.0 {
            continue;
        }
        let slope = pts.iter().map(|p| (p.0 - tm) * (p.1 - rm)).sum::<f64>() / stt;
        let scatter = (pts
            .iter()
            .map(|p| (p.1 - rm - slope * (p.0 - tm)).powi(2))
            .sum::<f64>()
            / (n - 2.0))
            .sqrt();
        z = z.max(slope.abs() / (scatter / stt.sqrt()).max(1e-12));
    }
    z
}

/// `D` of a 9-parameter calibration where it is significant: χ² of its six elements against
/// their covariance beyond the 99.9 % point of χ²(6), 22.5 (otherwise applying it would only
/// add its own noise), and plausible (no element beyond [`MAX_PLAUSIBLE_SCALE`]).
pub(super) fn significant_scale(f: &Calibration) -> Option<Matrix3<f64>> {
    if f.scale.amax() > MAX_PLAUSIBLE_SCALE {
        return None;
    }
    let d = nalgebra::DVector::from_iterator(
        6,
        [
            f.scale[(0, 0)],
            f.scale[(1, 1)],
            f.scale[(2, 2)],
            f.scale[(0, 1)],
            f.scale[(0, 2)],
            f.scale[(1, 2)],
        ],
    );
    let cov = f.covariance.view((3, 3), (6, 6)).clone_owned();
    let chi2 = cov.cholesky().map(|c| d.dot(&c.solve(&d)))?;
    (chi2 > SCALE_SIGNIFICANCE_CHI2).then_some(f.scale)
}
