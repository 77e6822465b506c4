//! The result of a pass that cannot give the attitude: the scalar calibration alone.
use super::chain::{significant_scale, MAX_PLAUSIBLE_SCALE};
use super::consistency::consistency;
use super::report::{
    calibration_report, Mode, OutlierReading, OutlierReport, Report, Series, UplinkBias,
};
use super::solution::{a3, time_of};
use super::{Options, Satellite, ESTIMATOR_VERSION, MODEL_FITS_NOISE_RATIO};
use crate::calibration::{calibrate_robust, scale_consider_covariance};
use crate::error::{Error, Result};
use crate::priors::MAG_SCALE_CONSIDER;
use crate::reconstruction::Pass;
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// not a result but a wrong orbit, clock or model: that is an error naming both.
/// The calibration-only result of a pass that cannot give the attitude (`reason`): the scalar
/// calibration's bias (and scale, where significant) with its honest σ, offered to the uplink
/// as `source = "calibration"`. A calibration that does not fit |B_IGRF| along the orbit
/// (residual beyond 1.5× the magnetometer noise, and the scatter of an RMS of few readings) is
pub(super) fn calibration_only(
    pass: &Pass,
    satellite: &Satellite,
    options: &Options,
    reason: impl FnOnce(&Vector3<f64>) -> String,
) -> Result<Report> {
    let mut unobservable = BTreeMap::new();
    let (meas, refs) = pass.calibration_pairs();
    let (cal_index, cal_dipoles) = pass.calibration_samples();
    let dipoles =
        (options.estimate_coupling && pass.has_dipole()).then_some(cal_dipoles.as_slice());
    let cal = calibrate_robust(&meas, &refs, dipoles, &[], false)?;
    let reason = reason(&cal.bias_nt);
    // The residual RMS of a few readings scatters: its 99.9 % point is about 1 + 3.1/√(2·dof)
    // times the noise (χ² over n − 3 degrees of freedom), on top of the model's 1.5×.
    let dof = (cal.samples.saturating_sub(cal.outliers.len()) as f64 - 3.0).max(1.0);
    let allowed = MODEL_FITS_NOISE_RATIO * (1.0 + 3.1 / (2.0 * dof).sqrt());
    if cal.residual_rms_nt > allowed * satellite.mag_noise_nt {
        return Err(Error::NotObservable {
            what: "attitude motion",
            reason: format!(
                "{reason}; and the calibration residual is {:.0} nT, {:.1}× the magnetometer noise: the orbit (TLE), the clock or the model does not explain the field",
                cal.residual_rms_nt,
                cal.residual_rms_nt / satellite.mag_noise_nt
            ),
        });
    }
    let full = if options.full_calibration {
        match calibrate_robust(&meas, &refs, dipoles, &[], true) {
            Ok(c) => Some(c),
            Err(e) => {
                unobservable.insert("scale_factors".into(), e.to_string());
                None
            }
        }
    } else {
        None
    };
    let scale_applied = full.as_ref().and_then(significant_scale).is_some();
    if let Some(f) = full
        .as_ref()
        .filter(|f| f.scale.amax() > MAX_PLAUSIBLE_SCALE)
    {
        unobservable.insert(
            "scale_factors".into(),
            format!(
                "the 9-parameter fit's scale reaches {:.2}, beyond the plausible {MAX_PLAUSIBLE_SCALE}: the field's directions in body axes do not separate scale from bias; the 3-parameter bias is used",
                f.scale.amax()
            ),
        );
    }
    // The σ of the fit whose bias is sent, floored at the magnetometer's noise by that fit's
    // own residual; a bias-only fit also carries the scale it did not estimate (on a beacon
    // pass a systematic error of the order of the noise's own share), as a consider parameter.
    let (bias, sigma) = match full.as_ref().filter(|_| scale_applied) {
        Some(f) => (
            f.bias_nt,
            Vector3::from_fn(|i, _| f.covariance[(i, i)].max(0.0).sqrt())
                * noise_floor_factor(f, satellite.mag_noise_nt),
        ),
        None => {
            let sigma = cal.bias_sigma_nt * noise_floor_factor(&cal, satellite.mag_noise_nt);
            let used: Vec<bool> = (0..meas.len())
                .map(|i| !cal.outliers.contains(&i))
                .collect();
            let sigma = scale_consider_covariance(&meas, &used, &cal.bias_nt, MAG_SCALE_CONSIDER)
                .map_or(sigma, |c| {
                    Vector3::from_fn(|i, _| (sigma[i] * sigma[i] + c[(i, i)].max(0.0)).sqrt())
                });
            (cal.bias_nt, sigma)
        }
    };
    unobservable.insert("attitude".into(), reason);
    unobservable.insert(
        "gyro_bias".into(),
        "needs the attitude motion (a calibration-only run)".into(),
    );
    if options.estimate_coupling && !pass.has_dipole() {
        unobservable.insert(
            "torquer_coupling".into(),
            "the telemetry reports no dipole (dipole_Am2), so the torquers' field cannot be told apart".into(),
        );
    }
    let outliers = OutlierReport {
        count: cal.outliers.len(),
        calibration: cal.outliers.len(),
        batch: 0,
        filter: 0,
        readings: cal
            .outliers
            .iter()
            .map(|i| OutlierReading {
                time_utc: time_of(pass, cal_index[*i]),
                axis: "magnitude".into(),
                stage: "calibration".into(),
            })
            .collect(),
    };
    Ok(Report {
        estimator_version: ESTIMATOR_VERSION.into(),
        mode: Mode::CalibrationOnly,
        samples: pass.len(),
        options: *options,
        calibration: calibration_report(&cal, full.as_ref(), scale_applied),
        batch: None,
        gyro_bias_dps: None,
        gyro_bias_sigma_dps: None,
        ekf: None,
        unobservable,
        outliers,
        consistency: consistency(&[]),
        uplink: UplinkBias {
            source: "calibration".into(),
            mag_bias_nt: a3(&bias),
            mag_bias_sigma_nt: a3(&sigma),
            steps_in_last_10_min: Vec::new(),
            refusals: Vec::new(),
            epoch_utc: None,
            drift_nt_per_h: None,
            drift_sigma_nt_per_h: None,
        },
        series: Series {
            time_utc: (0..pass.len()).map(|k| time_of(pass, k)).collect(),
            igrf_total_nt: pass.samples.iter().map(|e| e.b_orb_nt.norm()).collect(),
            ..Series::default()
        },
    })
}

/// The factor `max(1, σ_noise/σ̂)` that floors a calibration's bias σ at the magnetometer's
/// known noise: the fit scales its covariance by the a posteriori variance `σ̂² = cost/(n − p)`,
/// which over the 7–22 degrees of freedom of a beacon pass scatters so much that `e/σ` follows
/// Student's t, whose tails beyond 3σ hold up to seven times the normal's (2.0 % at 7 degrees
/// of freedom, 0.66 % at 22, against 0.27 %). Taking the larger of the a priori and the a
/// posteriori variance factor is the usual rule where the sensor's noise is known; a residual
/// above the noise (model errors) still widens σ.
fn noise_floor_factor(cal: &crate::calibration::Calibration, noise_nt: f64) -> f64 {
    let n = cal.samples as f64;
    let p = cal.covariance.nrows() as f64;
    let posterior_nt = cal.residual_rms_nt * (n / (n - p).max(1.0)).sqrt();
    if posterior_nt > 0.0 {
        (noise_nt / posterior_nt).max(1.0)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::noise_floor_factor;
    use crate::calibration::Calibration;
    use nalgebra::{DMatrix, Matrix3, Vector3};

    fn fit(samples: usize, residual_rms_nt: f64) -> Calibration {
        Calibration {
            bias_nt: Vector3::zeros(),
            bias_sigma_nt: Vector3::repeat(100.0),
            scale: Matrix3::zeros(),
            scale_sigma: None,
            coupling: None,
            covariance: DMatrix::identity(3, 3),
            residual_rms_nt,
            iterations: 3,
            samples,
            outliers: Vec::new(),
        }
    }

    /// 15 readings, 3 parameters: `σ̂ = rms·√(15/12)`. Below the noise the σ is scaled up to it,
    /// above it (model errors) it is left as the fit gave it.
    #[test]
    fn the_noise_floor_scales_a_fit_below_the_noise_up_to_it_and_no_other() {
        let below = noise_floor_factor(&fit(15, 200.0), 300.0);
        assert!(
            (below - 300.0 / (200.0 * 1.25f64.sqrt())).abs() < 1e-12,
            "{below}"
        );
        assert_eq!(noise_floor_factor(&fit(15, 400.0), 300.0), 1.0);
        // Exactly at the noise, and a fit with no residual at all (nothing to scale by).
        assert_eq!(
            noise_floor_factor(&fit(15, 300.0 / 1.25f64.sqrt()), 300.0),
            1.0
        );
        assert_eq!(noise_floor_factor(&fit(15, 0.0), 300.0), 1.0);
    }
}
