//! The solution side of the pipeline: the result document's DTOs (the structs serialised into
//! the stored result, whose keys are the format) and the builders that fill them from one
//! chain's [`Solution`]. Nothing here estimates: it converts, in the raw magnetometer frame.
use super::consistency::{compare, BiasEstimates, Consistency};
use super::solution::{a3, m3, Solution};
use super::{Options, Satellite, ESTIMATOR_VERSION, LATE_STEP_S, MODEL_FITS_NOISE_RATIO};
use crate::attitude::{attitude_matrix, canonical, AttitudeState, Quat};
use crate::calibration::Calibration;
use crate::error::{Error, Result};
use crate::reconstruction::{BiasDriftEstimate, MAG_SCALE_NAMES};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// The torquer coupling `C` [nT per A·m²] the calibration fitted with the bias, when the
    /// telemetry has the dipole.
    #[serde(
        rename = "coupling_nT_per_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub coupling_nt_per_am2: Option<[[f64; 3]; 3]>,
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
    /// The torquers' field on the magnetometer, `B_meas += C·m` with `m` the dipole flowing
    /// during the reading [nT per A·m²], with its 1σ, where the pass observes it.
    #[serde(
        rename = "coupling_nT_per_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub coupling_nt_per_am2: Option<[[f64; 3]; 3]>,
    #[serde(
        rename = "coupling_sigma_nT_per_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub coupling_sigma_nt_per_am2: Option<[[f64; 3]; 3]>,
    /// The magnetometer's scale and non-orthogonality the batch estimated, the symmetric `D` of
    /// `B_meas = (I + D)·A·B_O + ΔB + C·m` (dimensionless), with the 1σ of D11, D22, D33, D12,
    /// D13, D23; where the torquers' field reaches the magnetometer (then the scalar
    /// calibration's `D` is reported but not applied).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mag_scale: Option<[[f64; 3]; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mag_scale_sigma: Option<[f64; 6]>,
    /// The rate random-walk density the filters add for this model's torque uncertainty
    /// [rad²/s³ per body axis].
    pub model_rate_density: [f64; 3],
    /// The bias at the end of the pass: `mag_bias_nT` plus every step below.
    #[serde(rename = "final_mag_bias_nT")]
    pub final_mag_bias_nt: [f64; 3],
    #[serde(rename = "final_mag_bias_sigma_nT")]
    pub final_mag_bias_sigma_nt: [f64; 3],
    /// Bias steps the batch modelled (where a filter found one), each from `time_utc` on.
    pub bias_steps: Vec<BiasStepReport>,
    /// The bias drift `r` of `ΔB(t) = ΔB + r·t` (t from the first sample) [nT/h] with its 1σ,
    /// where the pass shows and observes one (then `mag_bias_nT` is the bias at the first
    /// sample and `final_mag_bias_nT` the one at the last).
    #[serde(
        rename = "bias_drift_nT_per_h",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub bias_drift_nt_per_h: Option<[f64; 3]>,
    #[serde(
        rename = "bias_drift_sigma_nT_per_h",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub bias_drift_sigma_nt_per_h: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BiasStepReport {
    pub time_utc: String,
    #[serde(rename = "delta_nT")]
    pub delta_nt: [f64; 3],
    #[serde(rename = "delta_sigma_nT")]
    pub delta_sigma_nt: [f64; 3],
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
    /// Bias steps found by the gyro variant.
    #[serde(default)]
    pub gyro_variant_bias_steps_at: Vec<String>,
    /// The smoother's bias at the first sample, with its 1σ.
    #[serde(rename = "smoother_initial_mag_bias_nT")]
    pub smoother_initial_mag_bias_nt: [f64; 3],
    #[serde(rename = "smoother_initial_mag_bias_sigma_nT")]
    pub smoother_initial_mag_bias_sigma_nt: [f64; 3],
    /// Mean normalised innovation squared per axis (≈ 1 when the filter is honest).
    pub mean_nis: f64,
    /// Magnetometer noise σ the filters assumed (the satellite's) [nT].
    #[serde(rename = "mag_noise_nT")]
    pub mag_noise_nt: f64,
}

/// Readings set aside as outliers, by the stage that found them.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
pub struct OutlierReport {
    /// Distinct readings (sample, axis) left out of the final estimates.
    pub count: usize,
    /// Samples the scalar calibration rejected (kept out of the batch's search only; the
    /// batch then judges each of their axes again).
    pub calibration: usize,
    /// Axis readings the batch excluded beyond its 5σ residual test.
    pub batch: usize,
    /// Axis readings the filter's innovation gate rejected (beyond those above).
    pub filter: usize,
    /// Time and axis of each, in time order.
    pub readings: Vec<OutlierReading>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OutlierReading {
    pub time_utc: String,
    pub axis: String,
    pub stage: String,
}

/// The bias an uplink should carry, and what stands against sending it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UplinkBias {
    /// The estimator chosen: `batch` (whole-pass fit, smallest honest σ) when no filter found
    /// a bias step, else `ekf_final` (the bias at the end of the pass).
    pub source: String,
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [f64; 3],
    #[serde(rename = "mag_bias_sigma_nT")]
    pub mag_bias_sigma_nt: [f64; 3],
    /// Steps either filter found in the last 10 minutes of the pass.
    pub steps_in_last_10_min: Vec<String>,
    /// When the bias is the one of an instant (the pass's end, with a drift): that instant,
    /// and the drift [nT/h] with its 1σ, so that the uplink can carry it forward to its
    /// `valid_from` with a σ that grows with the drift's σ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epoch_utc: Option<String>,
    #[serde(
        rename = "drift_nT_per_h",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub drift_nt_per_h: Option<[f64; 3]>,
    #[serde(
        rename = "drift_sigma_nT_per_h",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub drift_sigma_nt_per_h: Option<[f64; 3]>,
    /// Why a package must not be built from this run (empty when it may).
    pub refusals: Vec<String>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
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
    /// The smoother's attitude 1σ per body axis [deg].
    #[serde(default)]
    pub smoother_attitude_sigma_deg: Vec<[f64; 3]>,
}

/// What a run could estimate from its pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Calibration, batch attitude motion, gyro bias, filters and smoother.
    #[default]
    Full,
    /// The pass cannot give the attitude (too few samples, or too sparse for the rate): the
    /// scalar calibration only, with `unobservable.attitude` saying why in numbers.
    CalibrationOnly,
}

/// The result document (the reconstruction issue's format; more keys may be added).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    pub estimator_version: String,
    /// `full`, or `calibration_only` (then `batch` and `ekf` are absent and the series holds
    /// the times and the IGRF only); documents without the key are full runs.
    #[serde(default)]
    pub mode: Mode,
    pub samples: usize,
    pub options: Options,
    pub calibration: CalibrationReport,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch: Option<BatchReport>,
    pub gyro_bias_dps: Option<[f64; 3]>,
    pub gyro_bias_sigma_dps: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ekf: Option<EkfReport>,
    /// What this pass could not observe, and why (instead of a number).
    pub unobservable: BTreeMap<String, String>,
    pub outliers: OutlierReport,
    pub consistency: Consistency,
    pub uplink: UplinkBias,
    pub series: Series,
}

/// A full run's report with its batch and filter results at hand (the rest through `Deref`).
#[derive(Debug, Clone)]
pub struct FullReport {
    pub batch: BatchReport,
    pub ekf: EkfReport,
    pub report: Report,
}

impl std::ops::Deref for FullReport {
    type Target = Report;
    fn deref(&self) -> &Report {
        &self.report
    }
}

impl TryFrom<Report> for FullReport {
    type Error = Error;
    /// A calibration-only report is refused with its `unobservable.attitude` reason.
    fn try_from(report: Report) -> Result<Self> {
        match (report.batch.clone(), report.ekf.clone()) {
            (Some(batch), Some(ekf)) => Ok(Self { batch, ekf, report }),
            _ => Err(Error::NotObservable {
                what: "attitude motion",
                reason: report
                    .unobservable
                    .get("attitude")
                    .cloned()
                    .unwrap_or_else(|| "a calibration-only run".into()),
            }),
        }
    }
}

fn q4(q: &Quat) -> [f64; 4] {
    [q.x, q.y, q.z, q.w]
}

fn deg(v: &Vector3<f64>) -> [f64; 3] {
    a3(&v.map(f64::to_degrees))
}

/// `√P_ii` of a drift estimate's covariance [nT/h].
fn drift_sd(d: &BiasDriftEstimate) -> [f64; 3] {
    std::array::from_fn(|i| d.covariance[(i, i)].max(0.0).sqrt())
}

/// The scalar calibration's part: its bias, the 9-parameter result where there is one, and
/// whether that result's `D` corrected the pass.
pub(super) fn calibration_report(
    cal: &Calibration,
    full: Option<&Calibration>,
    scale_applied: bool,
) -> CalibrationReport {
    CalibrationReport {
        mag_bias_nt: a3(&cal.bias_nt),
        mag_bias_sigma_nt: a3(&cal.bias_sigma_nt),
        residual_rms_nt: cal.residual_rms_nt,
        iterations: cal.iterations,
        scale_applied,
        full: full.map(|f| FullCalibrationReport {
            mag_bias_nt: a3(&f.bias_nt),
            scale_matrix: m3(&f.scale),
            scale_sigma: f.scale_sigma.unwrap_or_default(),
            residual_rms_nt: f.residual_rms_nt,
        }),
        coupling_nt_per_am2: cal.coupling.map(|c| m3(&c)),
    }
}

/// Outliers: the batch judges every reading again against its final model (including the
/// samples the scalar calibration set aside), so what stays out is the batch's set plus what
/// the filters' gate rejected besides.
fn outlier_report(s: &Solution) -> OutlierReport {
    let mut seen = BTreeMap::<(usize, usize), &str>::new();
    for r in &s.batch.outliers {
        seen.entry(*r).or_insert("batch");
    }
    for r in &s.ekf.outliers {
        seen.entry(*r).or_insert("filter");
    }
    let count_of = |stage: &str| seen.values().filter(|st| **st == stage).count();
    OutlierReport {
        count: seen.len(),
        calibration: s.calibration_outliers.len(),
        batch: count_of("batch"),
        filter: count_of("filter"),
        readings: seen
            .iter()
            .map(|((k, a), stage)| OutlierReading {
                time_utc: s.time_of(*k),
                axis: ["x", "y", "z"][*a].into(),
                stage: (*stage).into(),
            })
            .collect(),
    }
}

/// The batch's part: its solution, covariance and extras in the raw magnetometer frame.
fn batch_report(s: &Solution, e: &BiasEstimates) -> BatchReport {
    let batch = s.batch;
    let m = s.m;
    let bias_cov = m * batch.covariance.view((6, 6), (3, 3)).clone_owned() * m.transpose();
    let w0 = s.pass.samples[0].w_orb_rad_s;
    let s0 = AttitudeState {
        q: batch.q0,
        omega_abs_rad_s: batch.omega0_abs_rad_s,
    };
    let dipole_idx = s.parameter("residual_dipole_x_Am2");
    let coupling_idx = s.parameter("coupling_xx_nT_per_Am2");
    let mag_scale_idx = s.parameter(MAG_SCALE_NAMES[0]);
    let drift = batch.bias_drift.as_ref();
    BatchReport {
        converged: batch.converged,
        termination: batch.termination.as_str().into(),
        iterations: batch.iterations,
        mag_bias_nt: s.scaled(&batch.mag_bias_nt),
        mag_bias_sigma_nt: [
            bias_cov[(0, 0)].sqrt(),
            bias_cov[(1, 1)].sqrt(),
            bias_cov[(2, 2)].sqrt(),
        ],
        initial_q: q4(&batch.q0),
        initial_omega_rel_dps: deg(&s0.omega_rel_rad_s(w0)),
        initial_omega_abs_dps: deg(&batch.omega0_abs_rad_s),
        initial_omega_sigma_dps: [
            s.sd(3).to_degrees(),
            s.sd(4).to_degrees(),
            s.sd(5).to_degrees(),
        ],
        attitude_sigma_deg: batch.attitude_sigma_rad.to_degrees(),
        residual_rms_nt: batch.residual_rms_nt,
        estimated: batch.parameter_names.clone(),
        covariance: (0..batch.covariance.nrows())
            .map(|i| batch.covariance.row(i).iter().copied().collect())
            .collect(),
        residual_dipole_am2: batch.residual_dipole_am2.map(|d| a3(&d)),
        residual_dipole_sigma_am2: dipole_idx.map(|i| [s.sd(i), s.sd(i + 1), s.sd(i + 2)]),
        inertia_kgm2: batch.inertia_kgm2.map(|j| m3(&j)),
        coupling_nt_per_am2: batch.coupling_nt_per_am2.map(|c| m3(&(m * c))),
        coupling_sigma_nt_per_am2: coupling_idx
            .map(|i| std::array::from_fn(|r| std::array::from_fn(|c| s.sd(i + 3 * r + c)))),
        mag_scale: batch.mag_scale.map(|d| m3(&d)),
        mag_scale_sigma: mag_scale_idx.map(|i| std::array::from_fn(|j| s.sd(i + j))),
        model_rate_density: a3(&batch.torque_noise_density),
        final_mag_bias_nt: a3(&e.batch_final),
        final_mag_bias_sigma_nt: a3(&e.batch_final_sigma),
        bias_steps: batch
            .bias_steps
            .iter()
            .map(|st| BiasStepReport {
                time_utc: s.time_of(st.at_sample),
                delta_nt: a3(&(m * st.delta_nt)),
                delta_sigma_nt: a3(&st.delta_sigma_nt),
            })
            .collect(),
        bias_drift_nt_per_h: drift.map(|d| a3(&(m * d.rate_nt_per_h))),
        bias_drift_sigma_nt_per_h: drift.map(drift_sd),
    }
}

/// The filters' and the smoother's part.
fn ekf_report(s: &Solution, e: &BiasEstimates) -> EkfReport {
    let last = s.ekf.filtered.last().expect("non-empty pass");
    let gyro_last = s.ekf_gyro.and_then(|o| o.filtered.last());
    EkfReport {
        final_mag_bias_nt: s.scaled(&last.mag_bias_nt),
        final_mag_bias_sigma_nt: a3(&last.mag_bias_sigma_nt),
        bias_steps_at: s.ekf.steps_detected.iter().map(|k| s.time_of(*k)).collect(),
        final_gyro_bias_dps: gyro_last.map(|e| deg(&e.gyro_bias_rad_s)),
        final_gyro_bias_sigma_dps: gyro_last.map(|e| deg(&e.gyro_bias_sigma_rad_s)),
        gyro_variant_bias_steps_at: s
            .ekf_gyro
            .map(|o| o.steps_detected.iter().map(|k| s.time_of(*k)).collect())
            .unwrap_or_default(),
        smoother_initial_mag_bias_nt: a3(&e.smoother_initial),
        smoother_initial_mag_bias_sigma_nt: a3(&s.ekf.smoothed[0].mag_bias_sigma_nt),
        mean_nis: s.ekf.mean_nis,
        mag_noise_nt: s.mag_noise_nt,
    }
}

/// The bias an uplink should carry and what stands against it: a drifting bias is sent as the
/// filter has it at the pass's end (it follows the drift as it is, not as a line) with the
/// batch's rate to carry it forward; without a drift, the batch's bias after its last step
/// unless only a filter found a step (then the filter's final bias).
fn uplink(
    s: &Solution,
    satellite: &Satellite,
    e: &BiasEstimates,
    consistency: &Consistency,
) -> UplinkBias {
    let (pass, batch) = (s.pass, s.batch);
    let last = s.ekf.filtered.last().expect("non-empty pass");
    let end_s = *pass.t_s.last().unwrap_or(&0.0);
    let mut steps: Vec<usize> = s.ekf.steps_detected.clone();
    if let Some(g) = s.ekf_gyro {
        steps.extend(&g.steps_detected);
    }
    let steps_late: Vec<String> = steps
        .iter()
        .filter(|k| pass.t_s[**k] > end_s - LATE_STEP_S)
        .map(|k| s.time_of(*k))
        .collect();
    let mut refusals = Vec::new();
    if consistency.verdict != "consistent" {
        refusals.push(format!(
            "the bias estimates disagree: {}",
            consistency.disagreeing.join(", ")
        ));
    }
    if !steps_late.is_empty() {
        refusals.push(format!(
            "a bias step was detected in the last 10 minutes of the pass (at {})",
            steps_late.join(", ")
        ));
    }
    if batch.residual_rms_nt > MODEL_FITS_NOISE_RATIO * satellite.mag_noise_nt {
        refusals.push(format!(
            "the batch residual RMS {:.0} nT is above 1.5 × the magnetometer noise ({:.0} nT): the model does not explain the data",
            batch.residual_rms_nt, satellite.mag_noise_nt
        ));
    }
    if !batch.converged {
        refusals.push(format!(
            "the batch did not converge ({})",
            batch.termination.as_str()
        ));
    }
    let ekf_final = |epoch_utc, drift: Option<&BiasDriftEstimate>| UplinkBias {
        source: "ekf_final".into(),
        mag_bias_nt: a3(&e.ekf_final),
        mag_bias_sigma_nt: a3(&last.mag_bias_sigma_nt),
        steps_in_last_10_min: steps_late.clone(),
        refusals: refusals.clone(),
        epoch_utc,
        drift_nt_per_h: drift.map(|d| a3(&(s.m * d.rate_nt_per_h))),
        drift_sigma_nt_per_h: drift.map(drift_sd),
    };
    if let Some(d) = batch.bias_drift.as_ref() {
        ekf_final(Some(s.time_of(pass.len() - 1)), Some(d))
    } else if steps.is_empty() || !batch.bias_steps.is_empty() {
        UplinkBias {
            source: if batch.bias_steps.is_empty() {
                "batch".into()
            } else {
                "batch_final".into()
            },
            mag_bias_nt: a3(&e.batch_final),
            mag_bias_sigma_nt: a3(&e.batch_final_sigma),
            steps_in_last_10_min: steps_late,
            refusals,
            epoch_utc: None,
            drift_nt_per_h: None,
            drift_sigma_nt_per_h: None,
        }
    } else {
        ekf_final(None, None)
    }
}

/// The time series: the batch's and the filters' states per sample, and the batch's model of
/// the measurement `(I + D)·A·B_O + ΔB(t) + C·m` in the raw magnetometer frame.
fn series(s: &Solution) -> Series {
    let (pass, batch, ekf) = (s.pass, s.batch, s.ekf);
    let scale = Matrix3::identity() + batch.mag_scale.unwrap_or_else(Matrix3::zeros);
    let coupling = batch.coupling_nt_per_am2.unwrap_or(batch.coupling_fixed);
    Series {
        time_utc: (0..pass.len()).map(|k| s.time_of(k)).collect(),
        batch_q: batch
            .states
            .iter()
            .map(|st| q4(&canonical(&st.q)))
            .collect(),
        batch_omega_abs_dps: batch
            .states
            .iter()
            .map(|st| deg(&st.omega_abs_rad_s))
            .collect(),
        batch_attitude_sigma_deg: batch
            .attitude_sigma_series_rad
            .iter()
            .map(|a| a.to_degrees())
            .collect(),
        batch_mag_model_nt: batch
            .states
            .iter()
            .zip(&pass.samples)
            .enumerate()
            .map(|(k, (st, e))| {
                s.scaled(
                    &(scale * attitude_matrix(&st.q) * e.b_orb_nt
                        + batch.bias_at_nt(k)
                        + coupling * pass.dipole_during_am2(k)),
                )
            })
            .collect(),
        igrf_total_nt: pass.samples.iter().map(|e| e.b_orb_nt.norm()).collect(),
        ekf_q: ekf.filtered.iter().map(|e| q4(&e.q)).collect(),
        ekf_mag_bias_nt: ekf
            .filtered
            .iter()
            .map(|e| s.scaled(&e.mag_bias_nt))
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
            .map(|e| s.scaled(&e.mag_bias_nt))
            .collect(),
        smoother_omega_abs_dps: ekf
            .smoothed
            .iter()
            .map(|e| deg(&e.omega_abs_rad_s))
            .collect(),
        smoother_attitude_sigma_deg: ekf
            .smoothed
            .iter()
            .map(|e| deg(&e.attitude_sigma_rad))
            .collect(),
    }
}

/// The result document of a full run: each part from its builder, the consistency of the
/// bias estimates (`consistency::compare`) and the uplink's choice from them.
pub(super) fn report(
    s: &Solution,
    options: &Options,
    satellite: &Satellite,
    unobservable: BTreeMap<String, String>,
) -> Report {
    let estimates = BiasEstimates::of(s);
    let consistency = compare(s, &estimates);
    let uplink = uplink(s, satellite, &estimates, &consistency);
    Report {
        estimator_version: ESTIMATOR_VERSION.into(),
        mode: Mode::Full,
        samples: s.pass.len(),
        options: *options,
        calibration: calibration_report(s.cal, s.full, s.scale_applied),
        batch: Some(batch_report(s, &estimates)),
        gyro_bias_dps: s.gyro.map(|g| a3(&g.0)),
        gyro_bias_sigma_dps: s.gyro.map(|g| a3(&g.1)),
        ekf: Some(ekf_report(s, &estimates)),
        unobservable,
        outliers: outlier_report(s),
        consistency,
        uplink,
        series: series(s),
    }
}
