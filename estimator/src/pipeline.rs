//! One pass, end to end: scalar calibration → batch reconstruction → gyro bias → EKF and
//! smoother, gathered in the result document that the CLI writes and the server stores.
use crate::attitude::{attitude_matrix, Inertia};
use crate::calibration::{calibrate, Calibration};
use crate::ekf::{filter_magnetometer, filter_with_gyro, Initial, Output, Tuning};
use crate::error::{Error, Result};
use crate::orbit::Tle;
use crate::reconstruction::{gyro_bias, reconstruct, BatchOptions, BatchResult, Extras, Pass};
use crate::telemetry::Telemetry;
use crate::time::{add_seconds, format_utc};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Version of the estimation chain, stored with every result.
pub const ESTIMATOR_VERSION: &str = concat!("magops-estimator ", env!("CARGO_PKG_VERSION"));

/// The satellite parameters the estimators are told (`SAT.json`); unknown keys are accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Satellite {
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub norad_id: Option<u64>,
    #[serde(default)]
    pub callsign: Option<String>,
    pub inertia_kgm2: [[f64; 3]; 3],
    #[serde(rename = "dipole_max_Am2")]
    pub dipole_max_am2: f64,
    #[serde(default = "default_mag_noise", rename = "mag_noise_nT")]
    pub mag_noise_nt: f64,
    #[serde(default = "default_gyro_noise")]
    pub gyro_noise_dps: f64,
}

fn default_mag_noise() -> f64 {
    300.0
}
fn default_gyro_noise() -> f64 {
    0.1
}

impl Satellite {
    /// SiriusSat-1 as the seed gives it (magnetorquer limit of its air-core coils).
    pub fn siriussat1() -> Self {
        Self {
            name: Some("SIRIUSSAT-1".into()),
            norad_id: Some(43595),
            callsign: Some("RS13S".into()),
            inertia_kgm2: [
                [6.9e-3, 0.3e-3, 0.0],
                [0.3e-3, 6.9e-3, 0.0],
                [0.0, 0.0, 2.9e-3],
            ],
            dipole_max_am2: 0.1,
            mag_noise_nt: 300.0,
            gyro_noise_dps: 0.1,
        }
    }

    pub fn validate(&self) -> Result<()> {
        Inertia::from_rows(&self.inertia_kgm2).map_err(|e| Error::BadScenario {
            key: "inertia_kgm2",
            reason: e.to_string(),
        })?;
        for (key, v) in [
            ("dipole_max_Am2", self.dipole_max_am2),
            ("mag_noise_nT", self.mag_noise_nt),
            ("gyro_noise_dps", self.gyro_noise_dps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::BadScenario {
                    key,
                    reason: format!("{v} must be a positive number"),
                });
            }
        }
        Ok(())
    }
}

/// What to estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Options {
    /// Also try the 9-parameter calibration (bias, scale, non-orthogonality).
    #[serde(default = "yes")]
    pub full_calibration: bool,
    /// Try to estimate a residual dipole in the batch.
    #[serde(default = "yes")]
    pub estimate_residual_dipole: bool,
    /// Try to estimate the inertia ratios in the batch.
    #[serde(default = "yes")]
    pub estimate_inertia: bool,
    /// Attitude starts of the global search.
    #[serde(default = "default_starts")]
    pub attitude_starts: usize,
}

fn yes() -> bool {
    true
}
fn default_starts() -> usize {
    12
}

impl Default for Options {
    fn default() -> Self {
        Self {
            full_calibration: true,
            estimate_residual_dipole: true,
            estimate_inertia: true,
            attitude_starts: 12,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CalibrationReport {
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [f64; 3],
    #[serde(rename = "mag_bias_sigma_nT")]
    pub mag_bias_sigma_nt: [f64; 3],
    #[serde(rename = "residual_rms_nT")]
    pub residual_rms_nt: f64,
    pub iterations: usize,
    /// Whether the measurements were corrected by the 9-parameter result's `D` (significant at
    /// 99.9 %) before the batch and the EKF.
    pub scale_applied: bool,
    /// The 9-parameter result, when the pass observes it: `D` of `B_meas = (I + D)·B + ΔB`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub full: Option<FullCalibrationReport>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FullCalibrationReport {
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [f64; 3],
    pub scale_matrix: [[f64; 3]; 3],
    /// σ of D11, D22, D33, D12, D13, D23.
    pub scale_sigma: [f64; 6],
    #[serde(rename = "residual_rms_nT")]
    pub residual_rms_nt: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BatchReport {
    pub converged: bool,
    pub termination: String,
    pub iterations: usize,
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [f64; 3],
    #[serde(rename = "mag_bias_sigma_nT")]
    pub mag_bias_sigma_nt: [f64; 3],
    pub initial_q: [f64; 4],
    pub initial_omega_rel_dps: [f64; 3],
    pub initial_omega_abs_dps: [f64; 3],
    pub initial_omega_sigma_dps: [f64; 3],
    pub attitude_sigma_deg: f64,
    #[serde(rename = "residual_rms_nT")]
    pub residual_rms_nt: f64,
    /// Names of the estimated parameters, in the order of `covariance`.
    pub estimated: Vec<String>,
    pub covariance: Vec<Vec<f64>>,
    #[serde(
        rename = "residual_dipole_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub residual_dipole_am2: Option<[f64; 3]>,
    #[serde(
        rename = "residual_dipole_sigma_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub residual_dipole_sigma_am2: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_kgm2: Option<[[f64; 3]; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EkfReport {
    #[serde(rename = "final_mag_bias_nT")]
    pub final_mag_bias_nt: [f64; 3],
    #[serde(rename = "final_mag_bias_sigma_nT")]
    pub final_mag_bias_sigma_nt: [f64; 3],
    /// Samples where the innovation test found a bias step.
    pub bias_steps_at: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_gyro_bias_dps: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_gyro_bias_sigma_dps: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Series {
    pub time_utc: Vec<String>,
    pub batch_q: Vec<[f64; 4]>,
    pub batch_omega_abs_dps: Vec<[f64; 3]>,
    pub batch_attitude_sigma_deg: Vec<f64>,
    /// Model of the measurement, `A·B_O + ΔB`, from the batch [nT].
    #[serde(rename = "batch_mag_model_nT")]
    pub batch_mag_model_nt: Vec<[f64; 3]>,
    /// |B_IGRF| along the orbit [nT].
    #[serde(rename = "igrf_total_nT")]
    pub igrf_total_nt: Vec<f64>,
    pub ekf_q: Vec<[f64; 4]>,
    #[serde(rename = "ekf_mag_bias_nT")]
    pub ekf_mag_bias_nt: Vec<[f64; 3]>,
    #[serde(rename = "ekf_mag_bias_sigma_nT")]
    pub ekf_mag_bias_sigma_nt: Vec<[f64; 3]>,
    pub smoother_q: Vec<[f64; 4]>,
    #[serde(rename = "smoother_mag_bias_nT")]
    pub smoother_mag_bias_nt: Vec<[f64; 3]>,
    pub smoother_omega_abs_dps: Vec<[f64; 3]>,
}

/// The result document (the reconstruction issue's format; more keys may be added).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    pub estimator_version: String,
    pub samples: usize,
    pub options: Options,
    pub calibration: CalibrationReport,
    pub batch: BatchReport,
    pub gyro_bias_dps: Option<[f64; 3]>,
    pub gyro_bias_sigma_dps: Option<[f64; 3]>,
    pub ekf: EkfReport,
    /// What this pass could not observe, and why (instead of a number).
    pub unobservable: BTreeMap<String, String>,
    pub series: Series,
}

fn a3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn m3(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// Runs the whole chain on one pass. `progress` is told the fraction done (0–1) between stages.
pub fn run(
    telemetry: &Telemetry,
    tle: &Tle,
    satellite: &Satellite,
    options: &Options,
    progress: &mut dyn FnMut(f64),
) -> Result<Report> {
    satellite.validate()?;
    let inertia_nominal = Matrix3::from_fn(|i, j| satellite.inertia_kgm2[i][j]);
    let pass = Pass::new(telemetry, tle)?;
    progress(0.05);
    let mut unobservable = BTreeMap::new();
    let (meas, refs) = pass.calibration_pairs();
    let cal = calibrate(&meas, &refs, false)?;
    let full = if options.full_calibration {
        match calibrate(&meas, &refs, true) {
            Ok(c) => Some(c),
            Err(e) => {
                unobservable.insert("scale_factors".into(), e.to_string());
                None
            }
        }
    } else {
        None
    };
    // Apply the 9-parameter correction only where D is significant (χ² of its six elements
    // beyond the 99.9 % point, 22.5): otherwise it would only add its own noise.
    let scale = full.as_ref().and_then(|f| {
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
        (chi2 > 22.5).then_some(f.scale)
    });
    let pass = match &scale {
        Some(d) => pass.with_scale_correction(d)?,
        None => pass,
    };
    let m = Matrix3::identity() + scale.unwrap_or_else(Matrix3::zeros);
    progress(0.1);
    let extras = Extras {
        residual_dipole: options.estimate_residual_dipole,
        inertia: options.estimate_inertia,
    };
    let batch = reconstruct(
        &pass,
        &inertia_nominal,
        &cal,
        &BatchOptions {
            attitude_starts: options.attitude_starts,
            extras,
            ..BatchOptions::default()
        },
    )?;
    for (flag, name) in [
        (
            extras.residual_dipole && !batch.extras.residual_dipole,
            "residual_dipole",
        ),
        (extras.inertia && !batch.extras.inertia, "inertia"),
    ] {
        if flag {
            unobservable.insert(name.into(), "not observable from this pass (posterior σ not well inside the prior); held at nominal".into());
        }
    }
    progress(0.7);
    let gyro = gyro_bias(&pass, &batch);
    if gyro.is_none() {
        unobservable.insert(
            "gyro_bias".into(),
            "fewer than 10 samples with gyro readings".into(),
        );
    }
    let tuning = Tuning {
        mag_noise_nt: satellite.mag_noise_nt,
        gyro_noise_dps: satellite.gyro_noise_dps,
        ..Tuning::default()
    };
    let ekf_inertia = Inertia::new(batch.inertia_kgm2.unwrap_or(inertia_nominal))?;
    let initial = Initial {
        q: batch.q0,
        omega_abs_rad_s: batch.omega0_abs_rad_s,
        mag_bias_nt: batch.mag_bias_nt,
        gyro_bias_rad_s: gyro
            .map(|g| g.0.map(f64::to_radians))
            .unwrap_or_else(Vector3::zeros),
        attitude_sigma_rad: 10f64.to_radians(),
        rate_sigma_rad_s: 0.5f64.to_radians(),
        bias_sigma_nt: (3.0 * cal.bias_sigma_nt.amax()).max(300.0),
        gyro_bias_sigma_rad_s: 1f64.to_radians(),
    };
    let ekf: Output = filter_magnetometer(&pass, &ekf_inertia, &initial, &tuning)?;
    let ekf_gyro = if gyro.is_some() {
        filter_with_gyro(&pass, &ekf_inertia, &initial, &tuning).ok()
    } else {
        None
    };
    progress(0.95);
    Ok(report(
        &pass,
        &m,
        options,
        &cal,
        full.as_ref(),
        &batch,
        gyro,
        &ekf,
        ekf_gyro.as_ref(),
        unobservable,
    ))
}

#[allow(clippy::too_many_arguments)]
fn report(
    pass: &Pass,
    // I + D of the applied scale correction (identity when none): biases estimated on the
    // corrected pass are `(I + D)⁻¹·ΔB`.
    m: &Matrix3<f64>,
    options: &Options,
    cal: &Calibration,
    full: Option<&Calibration>,
    batch: &BatchResult,
    gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    ekf: &Output,
    ekf_gyro: Option<&Output>,
    unobservable: BTreeMap<String, String>,
) -> Report {
    let sd = |i: usize| batch.covariance[(i, i)].max(0.0).sqrt();
    let bias_cov = m * batch.covariance.view((6, 6), (3, 3)).clone_owned() * m.transpose();
    let scaled = |b: &Vector3<f64>| a3(&(m * b));
    let w0 = pass.samples[0].w_orb_rad_s;
    let s0 = crate::attitude::AttitudeState {
        q: batch.q0,
        omega_abs_rad_s: batch.omega0_abs_rad_s,
    };
    let dipole_idx = batch
        .parameter_names
        .iter()
        .position(|n| n == "residual_dipole_x_Am2");
    let last = ekf.filtered.last().expect("non-empty pass");
    let q4 = |q: &crate::attitude::Quat| [q.x, q.y, q.z, q.w];
    let deg = |v: &Vector3<f64>| a3(&v.map(f64::to_degrees));
    let time_of = |k: usize| format_utc(&add_seconds(&pass.start, pass.t_s[k]));
    Report {
        estimator_version: ESTIMATOR_VERSION.into(),
        samples: pass.len(),
        options: *options,
        calibration: CalibrationReport {
            mag_bias_nt: a3(&cal.bias_nt),
            mag_bias_sigma_nt: a3(&cal.bias_sigma_nt),
            residual_rms_nt: cal.residual_rms_nt,
            iterations: cal.iterations,
            scale_applied: *m != Matrix3::identity(),
            full: full.map(|f| FullCalibrationReport {
                mag_bias_nt: a3(&f.bias_nt),
                scale_matrix: m3(&f.scale),
                scale_sigma: f.scale_sigma.unwrap_or_default(),
                residual_rms_nt: f.residual_rms_nt,
            }),
        },
        batch: BatchReport {
            converged: batch.converged,
            termination: batch.termination.as_str().into(),
            iterations: batch.iterations,
            mag_bias_nt: scaled(&batch.mag_bias_nt),
            mag_bias_sigma_nt: [
                bias_cov[(0, 0)].sqrt(),
                bias_cov[(1, 1)].sqrt(),
                bias_cov[(2, 2)].sqrt(),
            ],
            initial_q: q4(&batch.q0),
            initial_omega_rel_dps: deg(&s0.omega_rel_rad_s(w0)),
            initial_omega_abs_dps: deg(&batch.omega0_abs_rad_s),
            initial_omega_sigma_dps: [sd(3).to_degrees(), sd(4).to_degrees(), sd(5).to_degrees()],
            attitude_sigma_deg: batch.attitude_sigma_rad.to_degrees(),
            residual_rms_nt: batch.residual_rms_nt,
            estimated: batch.parameter_names.clone(),
            covariance: (0..batch.covariance.nrows())
                .map(|i| batch.covariance.row(i).iter().copied().collect())
                .collect(),
            residual_dipole_am2: batch.residual_dipole_am2.map(|d| a3(&d)),
            residual_dipole_sigma_am2: dipole_idx.map(|i| [sd(i), sd(i + 1), sd(i + 2)]),
            inertia_kgm2: batch.inertia_kgm2.map(|j| m3(&j)),
        },
        gyro_bias_dps: gyro.map(|g| a3(&g.0)),
        gyro_bias_sigma_dps: gyro.map(|g| a3(&g.1)),
        ekf: EkfReport {
            final_mag_bias_nt: scaled(&last.mag_bias_nt),
            final_mag_bias_sigma_nt: a3(&last.mag_bias_sigma_nt),
            bias_steps_at: ekf.steps_detected.iter().map(|k| time_of(*k)).collect(),
            final_gyro_bias_dps: ekf_gyro
                .and_then(|o| o.filtered.last())
                .map(|e| deg(&e.gyro_bias_rad_s)),
            final_gyro_bias_sigma_dps: ekf_gyro
                .and_then(|o| o.filtered.last())
                .map(|e| deg(&e.gyro_bias_sigma_rad_s)),
        },
        unobservable,
        series: Series {
            time_utc: (0..pass.len()).map(time_of).collect(),
            batch_q: batch
                .states
                .iter()
                .map(|s| q4(&crate::attitude::canonical(&s.q)))
                .collect(),
            batch_omega_abs_dps: batch
                .states
                .iter()
                .map(|s| deg(&s.omega_abs_rad_s))
                .collect(),
            batch_attitude_sigma_deg: batch
                .attitude_sigma_series_rad
                .iter()
                .map(|s| s.to_degrees())
                .collect(),
            batch_mag_model_nt: batch
                .states
                .iter()
                .zip(&pass.samples)
                .map(|(s, e)| scaled(&(attitude_matrix(&s.q) * e.b_orb_nt + batch.mag_bias_nt)))
                .collect(),
            igrf_total_nt: pass.samples.iter().map(|e| e.b_orb_nt.norm()).collect(),
            ekf_q: ekf.filtered.iter().map(|e| q4(&e.q)).collect(),
            ekf_mag_bias_nt: ekf
                .filtered
                .iter()
                .map(|e| scaled(&e.mag_bias_nt))
                .collect(),
            ekf_mag_bias_sigma_nt: ekf
                .filtered
                .iter()
                .map(|e| a3(&e.mag_bias_sigma_nt))
                .collect(),
            smoother_q: ekf.smoothed.iter().map(|e| q4(&e.q)).collect(),
            smoother_mag_bias_nt: ekf
                .smoothed
                .iter()
                .map(|e| scaled(&e.mag_bias_nt))
                .collect(),
            smoother_omega_abs_dps: ekf
                .smoothed
                .iter()
                .map(|e| deg(&e.omega_abs_rad_s))
                .collect(),
        },
    }
}
