//! One pass, end to end: scalar calibration → batch reconstruction → gyro bias → EKF and
//! smoother, gathered in the result document that the CLI writes and the server stores.
use crate::attitude::{attitude_matrix, Inertia};
use crate::calibration::{calibrate_robust, Calibration};
use crate::ekf::{filter_magnetometer, filter_with_gyro, FilterModel, Initial, Output, Tuning};
use crate::error::{Error, Result};
use crate::orbit::Tle;
use crate::reconstruction::{
    gyro_bias, reconstruct, refit_with_bias_steps, refit_with_drift, BatchOptions, BatchResult,
    Extras, Pass,
};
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
    /// Estimate the torquers' field on the magnetometer where the telemetry has the dipole.
    #[serde(default = "yes")]
    pub estimate_coupling: bool,
}

/// Most attitude starts a run may ask for: each costs a short fit, and the search needs far
/// fewer (the free angle is one-dimensional).
pub const MAX_ATTITUDE_STARTS: usize = 64;

/// Most bias steps the chain models in one pass.
pub const MAX_BIAS_STEPS: usize = 2;

/// A modelled step must exceed this many σ on some axis, or it is dropped as a false alarm.
pub const STEP_SIGNIFICANCE: f64 = 5.0;

/// A batch residual beyond this many times the magnetometer noise has lost the motion: its
/// filter's "steps" are that failure, and no step rounds are run.
const LOST_MOTION_NOISE_RATIO: f64 = 2.0;
/// A new step detection this close to a modelled one is the same step [samples].
const MIN_STEP_SEPARATION_SAMPLES: usize = 120;
/// The 9-parameter scale correction is applied only where χ²(6) of D exceeds its 99.9 % point.
const SCALE_SIGNIFICANCE_CHI2: f64 = 22.5;
/// The filters' start σ around the batch: attitude [deg], rate [deg/s], gyro bias [deg/s], and
/// the bias as a multiple of the calibration's σ, at least [nT].
const FILTER_START_ATTITUDE_SIGMA_DEG: f64 = 10.0;
const FILTER_START_RATE_SIGMA_DPS: f64 = 0.5;
const FILTER_START_GYRO_BIAS_SIGMA_DPS: f64 = 1.0;
const FILTER_START_BIAS_SIGMA_RATIO: f64 = 3.0;
const FILTER_START_MIN_BIAS_SIGMA_NT: f64 = 300.0;
/// A batch residual RMS within this many times the magnetometer noise is a model that explains
/// the data (otherwise the uplink is refused and a filter failure is blamed on the model).
const MODEL_FITS_NOISE_RATIO: f64 = 1.5;
/// Two bias estimates agree where they differ by at most this many combined σ on every axis.
const CONSISTENT_MAX_Z_SIGMA: f64 = 3.0;
/// A bias step detected this close to the end of the pass refuses the uplink [s].
const LATE_STEP_S: f64 = 600.0;
/// Fewer magnetometer samples than this give a calibration-only run (the batch's nine
/// parameters and its extras need many more readings than the calibration's three).
pub const MIN_ATTITUDE_SAMPLES: usize = 30;
/// A drift is tried on passes at least this long [s] (shorter ones cannot tell it from the
/// bias and the attitude).
const MIN_DRIFT_SPAN_S: f64 = 1200.0;
/// A residual trend beyond this many σ of its slope makes the batch try a drift.
const DRIFT_HINT_SIGMA: f64 = 4.0;
/// The drift is kept where `χ²(3)` of its rate exceeds the 99.9 % point.
const DRIFT_SIGNIFICANCE_CHI2: f64 = 16.27;
/// The filters follow a drifting bias with a random walk that spans the drift over this long
/// [s].
const DRIFT_MEMORY_S: f64 = 600.0;
/// A log whose samples are further apart than this (median) is sparse: a batch there that has
/// lost the motion gives a calibration-only run [s]. (A 1 Hz pass keeps its failed batch, whose
/// residuals an engineer reads to find the cause; the gate refuses it.)
const SPARSE_SPACING_S: f64 = 1.5;
/// On such a log the final batch must be this close to the noise, or the run is
/// calibration-only: there a wrong local minimum can come within 1.4–1.6× the noise (bench runs
/// at 10 and 60 s: attitude 0.9–1.5° off, bias 66 nT off, NEES in the thousands), where at 1 Hz
/// a start that leaves the motion is far from it and a model error stays within 1.05×.
const SPARSE_NEAR_MISS_NOISE_RATIO: f64 = 1.25;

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
            estimate_coupling: true,
        }
    }
}

impl Options {
    pub fn validate(&self) -> Result<()> {
        if self.attitude_starts == 0 || self.attitude_starts > MAX_ATTITUDE_STARTS {
            return Err(Error::BadScenario {
                key: "attitude_starts",
                reason: format!(
                    "{} is outside 1..={MAX_ATTITUDE_STARTS}",
                    self.attitude_starts
                ),
            });
        }
        Ok(())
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

/// One pair of bias estimates compared against their combined σ.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ConsistencyPair {
    pub a: String,
    pub b: String,
    /// `b − a` [nT].
    #[serde(rename = "difference_nT")]
    pub difference_nt: [f64; 3],
    /// `√(σ_a² + σ_b²)` [nT].
    #[serde(rename = "sigma_nT")]
    pub sigma_nt: [f64; 3],
    pub max_z: f64,
    pub consistent: bool,
}

/// Whether the bias estimates agree: `verdict` is `consistent`, or `inconsistent` with the
/// pairs that differ beyond 3σ in `disagreeing`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Consistency {
    pub verdict: String,
    pub disagreeing: Vec<String>,
    pub pairs: Vec<ConsistencyPair>,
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
///
/// When a filter finds a bias step, the chain runs again with the step in every model
/// (calibration, batch and its search), since a constant-bias fit bends the scale factors,
/// attitude, dipole and inertia to absorb it; each step's time is then refined by the batch.
pub fn run(
    telemetry: &Telemetry,
    tle: &Tle,
    satellite: &Satellite,
    options: &Options,
    progress: &mut dyn FnMut(f64),
) -> Result<Report> {
    run_until(telemetry, tle, satellite, options, progress, &|| false)
}

/// [`run`], which gives up with [`Error::Stopped`] when `stop` says so (it is asked between the
/// chain's stages: after the environment, after the first chain, before each bias-step rerun),
/// so that a caller can bound a run's time or cancel it.
pub fn run_until(
    telemetry: &Telemetry,
    tle: &Tle,
    satellite: &Satellite,
    options: &Options,
    progress: &mut dyn FnMut(f64),
    stop: &dyn Fn() -> bool,
) -> Result<Report> {
    let check = |stage: &'static str| {
        if stop() {
            Err(Error::Stopped { stage })
        } else {
            Ok(())
        }
    };
    satellite.validate()?;
    options.validate()?;
    let pass = Pass::new(telemetry, tle)?;
    progress(0.05);
    check("environment")?;
    if let Some(reason) = attitude_unobservable(&pass) {
        return calibration_only(&pass, satellite, options, |_| reason);
    }
    let mut c = match chain(&pass, satellite, options, &[], None) {
        Ok(c) => c,
        // The attitude could not be had from this pass: the calibration still can.
        Err(
            e @ (Error::NotObservable { .. }
            | Error::TooFewSamples { .. }
            | Error::NotConverged { .. }
            | Error::StepTooSmall { .. }),
        ) => {
            return calibration_only(&pass, satellite, options, |bias| {
                format!("{}: {e}", sampling(&pass, bias).1)
            })
        }
        Err(e) => return Err(e),
    };
    // On a sparse log a batch far from the noise has not found the motion between the samples
    // (at 1 Hz such a batch is kept, with its residuals to diagnose, and the gate refuses it).
    let lost = c.batch.residual_rms_nt > LOST_MOTION_NOISE_RATIO * satellite.mag_noise_nt;
    // The sampling is looked at only for a batch that lost the motion (never on a good pass).
    if lost && sampling(&pass, &c.cal.bias_nt).0 > SPARSE_SPACING_S {
        let rms = c.batch.residual_rms_nt;
        return calibration_only(&pass, satellite, options, |bias| {
            format!(
                "{}: the batch found no motion that explains the field (residual {rms:.0} nT, {:.1}× the magnetometer noise)",
                sampling(&pass, bias).1,
                rms / satellite.mag_noise_nt
            )
        });
    }
    progress(0.6);
    check("first chain")?;
    // A step the filter found is not in the first chain's model (a constant bias), which bends
    // to absorb it and then shows false steps of its own: add the strongest new detection,
    // run the chain again with it, and repeat while new ones appear (at most
    // MAX_BIAS_STEPS). The detection comes a little after the step: the time search starts
    // half a window earlier.
    let mut steps: Vec<usize> = Vec::new();
    // A batch far from the noise has lost the motion (the gate refuses it); its "steps" are
    // that failure, not the bias.
    let rounds = if c.batch.residual_rms_nt < LOST_MOTION_NOISE_RATIO * satellite.mag_noise_nt {
        MAX_BIAS_STEPS
    } else {
        0
    };
    for _ in 0..rounds {
        check("bias-step rerun")?;
        let strongest = c
            .ekf
            .steps_detected
            .iter()
            .zip(&c.ekf.step_scores)
            .map(|(k, score)| (k.saturating_sub(Tuning::default().step_window / 2), *score))
            .filter(|(k, _)| {
                steps
                    .iter()
                    .all(|s| s.abs_diff(*k) > MIN_STEP_SEPARATION_SAMPLES)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((k, _)) = strongest else { break };
        let mut next = steps.clone();
        next.push(k);
        next.sort_unstable();
        // The whole search again with the step in the model; where that loses the motion, a
        // refit from the chain before. The rerun must explain the data better than it.
        let mut why = Vec::new();
        let mut better = |what: &str, r: Result<Chain>| match r {
            Ok(n) if n.batch.residual_rms_nt < c.batch.residual_rms_nt => Some(n),
            Ok(n) => {
                why.push(format!(
                    "{what}: residual {:.0} nT, not below {:.0} nT",
                    n.batch.residual_rms_nt, c.batch.residual_rms_nt
                ));
                None
            }
            Err(e) => {
                why.push(format!("{what}: {e}"));
                None
            }
        };
        let searched = chain(&pass, satellite, options, &next, None);
        let found = better("search", searched).or_else(|| {
            let refit = chain(&pass, satellite, options, &next, Some(&c.batch));
            better("refit", refit)
        });
        let Some(mut with_step) = found else {
            c.unobservable.insert(
                "bias_step_model".into(),
                format!(
                    "the bias step found near {} could not be modelled ({}); the estimates are those of a constant bias",
                    format_utc(&add_seconds(&pass.start, pass.t_s[k])),
                    why.join("; ")
                ),
            );
            break;
        };
        // A step the batch finds no bigger than its noise was a false alarm of an earlier,
        // bent model: drop it and run the chain once more without it.
        let significant: Vec<usize> = with_step
            .batch
            .bias_steps
            .iter()
            .filter(|st| {
                (0..3)
                    .map(|i| st.delta_nt[i].abs() / st.delta_sigma_nt[i].max(1e-9))
                    .fold(0.0, f64::max)
                    >= STEP_SIGNIFICANCE
            })
            .map(|st| st.at_sample)
            .collect();
        if significant.len() < with_step.batch.bias_steps.len() {
            match chain(&pass, satellite, options, &significant, None) {
                Ok(pruned) if pruned.batch.residual_rms_nt <= c.batch.residual_rms_nt => {
                    with_step = pruned
                }
                _ => break,
            }
        }
        steps = with_step
            .batch
            .bias_steps
            .iter()
            .map(|s| s.at_sample)
            .collect();
        c = with_step;
    }
    let rms = c.batch.residual_rms_nt;
    if rms > SPARSE_NEAR_MISS_NOISE_RATIO * satellite.mag_noise_nt
        && sampling(&pass, &c.cal.bias_nt).0 > SPARSE_SPACING_S
    {
        return calibration_only(&pass, satellite, options, |bias| {
            format!(
                "{}: the batch's best fit is not at the noise (residual {rms:.0} nT, {:.2}× the magnetometer noise, above {SPARSE_NEAR_MISS_NOISE_RATIO}×): on a log this sparse such a near miss is a wrong local minimum whose attitude would look certain",
                sampling(&pass, bias).1,
                rms / satellite.mag_noise_nt
            )
        });
    }
    progress(0.95);
    Ok(report(
        &c.pass,
        &c.m,
        options,
        satellite,
        &c.cal,
        c.full.as_ref(),
        c.scale_applied,
        &c.batch,
        c.gyro,
        &c.ekf,
        c.ekf_gyro.as_ref(),
        &c.calibration_outliers,
        c.mag_noise_nt,
        c.unobservable,
    ))
}

/// Everything one run of the chain produced.
struct Chain {
    pass: Pass,
    m: Matrix3<f64>,
    cal: Calibration,
    full: Option<Calibration>,
    scale_applied: bool,
    batch: BatchResult,
    gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    ekf: Output,
    ekf_gyro: Option<Output>,
    calibration_outliers: Vec<usize>,
    mag_noise_nt: f64,
    unobservable: BTreeMap<String, String>,
}

/// Calibration → batch → gyro bias → filters, with the bias stepping at `steps_at`. With
/// `from`, the batch is not searched for but refitted from that earlier solution.
fn chain(
    pass: &Pass,
    satellite: &Satellite,
    options: &Options,
    steps_at: &[usize],
    from: Option<&BatchResult>,
) -> Result<Chain> {
    let inertia_nominal = Matrix3::from_fn(|i, j| satellite.inertia_kgm2[i][j]);
    let mut pass = pass.clone();
    let mut unobservable = BTreeMap::new();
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
    let extras = Extras {
        residual_dipole: options.estimate_residual_dipole,
        inertia: options.estimate_inertia,
        inertia_scale: options.estimate_inertia && pass.has_dipole(),
        coupling: coupling_wanted,
        // With the torquers' field on the magnetometer the scalar calibration trades `D`
        // against `C`; the batch's vector residual sees `D·B` apart from `C·m`.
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
                &cal,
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
        inertia: Inertia::new(batch.inertia_kgm2.unwrap_or(inertia_nominal))?,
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
    // The two filter variants are independent: one thread each.
    let (ekf, ekf_gyro) = std::thread::scope(|s| {
        let with_gyro = gyro
            .is_some()
            .then(|| s.spawn(|| filter_with_gyro(&filter_pass, &model, &initial, &tuning).ok()));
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
/// add its own noise).
fn significant_scale(f: &Calibration) -> Option<Matrix3<f64>> {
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

/// Median of finite values (None for none).
fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// Why this pass cannot give the attitude motion, in numbers, before anything is tried: fewer
/// than [`MIN_ATTITUDE_SAMPLES`] magnetometer samples. `None` where the batch is worth trying.
pub fn attitude_unobservable(pass: &Pass) -> Option<String> {
    let with_mag: Vec<usize> = (0..pass.len())
        .filter(|k| pass.mag_nt[*k].is_some())
        .collect();
    if with_mag.len() >= MIN_ATTITUDE_SAMPLES {
        return None;
    }
    let span_s = match (with_mag.first(), with_mag.last()) {
        (Some(a), Some(b)) => pass.t_s[*b] - pass.t_s[*a],
        _ => 0.0,
    };
    let spacing_s = median(
        with_mag
            .windows(2)
            .map(|w| pass.t_s[w[1]] - pass.t_s[w[0]])
            .collect(),
    );
    Some(format!(
        "{} magnetometer samples over {span_s:.0} s{}: the attitude motion needs at least {MIN_ATTITUDE_SAMPLES}",
        with_mag.len(),
        spacing_s.map_or(String::new(), |d| format!(", {d:.0} s apart")),
    ))
}

/// The sampling of a pass in numbers: the median spacing [s], the field's median turn between
/// samples after the calibration's bias [deg], and the gyro's median rate [deg/s] where there
/// is one, with what it makes per sample.
fn sampling(pass: &Pass, bias_nt: &Vector3<f64>) -> (f64, String) {
    let mut spacing = Vec::new();
    let mut turn = Vec::new();
    for k in 1..pass.len() {
        if let (Some(a), Some(b)) = (pass.mag_nt[k - 1], pass.mag_nt[k]) {
            let (a, b) = (a - bias_nt, b - bias_nt);
            spacing.push(pass.t_s[k] - pass.t_s[k - 1]);
            turn.push(a.cross(&b).norm().atan2(a.dot(&b)).to_degrees());
        }
    }
    let dt = median(spacing).unwrap_or(f64::NAN);
    let th = median(turn).unwrap_or(f64::NAN);
    let gyro = median(pass.gyro_dps.iter().flatten().map(|g| g.norm()).collect());
    let text = format!(
        "samples {dt:.0} s apart while the field turns ~{th:.0}° per sample{}",
        gyro.map_or(String::new(), |w| format!(
            " and the gyro reads ~{w:.1} deg/s before its bias (~{:.0}° per sample)",
            w * dt
        ))
    );
    (dt, text)
}

/// The calibration-only result of a pass that cannot give the attitude (`reason`): the scalar
/// calibration's bias (and scale, where significant) with its honest σ, offered to the uplink
/// as `source = "calibration"`. A calibration that does not fit |B_IGRF| along the orbit
/// (residual beyond 1.5× the magnetometer noise, and the scatter of an RMS of few readings) is
/// not a result but a wrong orbit, clock or model: that is an error naming both.
fn calibration_only(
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
    let (bias, sigma) = match full.as_ref().filter(|_| scale_applied) {
        Some(f) => (
            f.bias_nt,
            Vector3::from_fn(|i, _| f.covariance[(i, i)].max(0.0).sqrt()),
        ),
        None => (cal.bias_nt, cal.bias_sigma_nt),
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
    let time_of = |k: usize| format_utc(&add_seconds(&pass.start, pass.t_s[k]));
    let outliers = OutlierReport {
        count: cal.outliers.len(),
        calibration: cal.outliers.len(),
        batch: 0,
        filter: 0,
        readings: cal
            .outliers
            .iter()
            .map(|i| OutlierReading {
                time_utc: time_of(cal_index[*i]),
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
        calibration: CalibrationReport {
            mag_bias_nt: a3(&cal.bias_nt),
            mag_bias_sigma_nt: a3(&cal.bias_sigma_nt),
            residual_rms_nt: cal.residual_rms_nt,
            iterations: cal.iterations,
            scale_applied,
            full: full.as_ref().map(|f| FullCalibrationReport {
                mag_bias_nt: a3(&f.bias_nt),
                scale_matrix: m3(&f.scale),
                scale_sigma: f.scale_sigma.unwrap_or_default(),
                residual_rms_nt: f.residual_rms_nt,
            }),
            coupling_nt_per_am2: cal.coupling.map(|c| m3(&c)),
        },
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
            time_utc: (0..pass.len()).map(time_of).collect(),
            igrf_total_nt: pass.samples.iter().map(|e| e.b_orb_nt.norm()).collect(),
            ..Series::default()
        },
    })
}

/// A named bias estimate and its per-axis 1σ [nT].
pub type BiasEstimate<'a> = (&'a str, Vector3<f64>, Vector3<f64>);

/// Compares bias estimates pairwise: `|b − a| ≤ 3·√(σ_a² + σ_b²)` on every axis. The
/// estimates share data, so the combined σ of independent errors is conservative for the
/// batch–filter pairs; a disagreement beyond it is real.
pub fn consistency(groups: &[&[BiasEstimate]]) -> Consistency {
    let mut pairs = Vec::new();
    for group in groups {
        for (i, (na, a, sa)) in group.iter().enumerate() {
            for (nb, b, sb) in &group[i + 1..] {
                let d = b - a;
                let sigma = Vector3::from_fn(|k, _| (sa[k].powi(2) + sb[k].powi(2)).sqrt());
                let max_z = (0..3).map(|k| d[k].abs() / sigma[k]).fold(0.0, f64::max);
                pairs.push(ConsistencyPair {
                    a: (*na).into(),
                    b: (*nb).into(),
                    difference_nt: a3(&d),
                    sigma_nt: a3(&sigma),
                    max_z,
                    consistent: max_z <= CONSISTENT_MAX_Z_SIGMA,
                });
            }
        }
    }
    let disagreeing: Vec<String> = pairs
        .iter()
        .filter(|p| !p.consistent)
        .map(|p| format!("{} vs {} ({:.1}σ)", p.a, p.b, p.max_z))
        .collect();
    Consistency {
        verdict: if disagreeing.is_empty() {
            "consistent".into()
        } else {
            "inconsistent".into()
        },
        disagreeing,
        pairs,
    }
}

#[allow(clippy::too_many_arguments)]
fn report(
    pass: &Pass,
    // I + D of the applied scale correction (identity when none): biases estimated on the
    // corrected pass are `(I + D)⁻¹·ΔB`.
    m: &Matrix3<f64>,
    options: &Options,
    satellite: &Satellite,
    cal: &Calibration,
    full: Option<&Calibration>,
    scale_applied: bool,
    batch: &BatchResult,
    gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    ekf: &Output,
    ekf_gyro: Option<&Output>,
    calibration_outliers: &[usize],
    mag_noise_nt: f64,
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
    let coupling_idx = batch
        .parameter_names
        .iter()
        .position(|n| n == "coupling_xx_nT_per_Am2");
    let mag_scale_idx = batch
        .parameter_names
        .iter()
        .position(|n| n == crate::reconstruction::MAG_SCALE_NAMES[0]);
    // Outliers: the batch judges every reading again against its final model (including the
    // samples the scalar calibration set aside), so what stays out is the batch's set plus
    // what the filters' gate rejected besides.
    let mut seen = std::collections::BTreeMap::<(usize, usize), &str>::new();
    for r in &batch.outliers {
        seen.entry(*r).or_insert("batch");
    }
    for r in &ekf.outliers {
        seen.entry(*r).or_insert("filter");
    }
    let count_of = |stage: &str| seen.values().filter(|s| **s == stage).count();
    let outliers = OutlierReport {
        count: seen.len(),
        calibration: calibration_outliers.len(),
        batch: count_of("batch"),
        filter: count_of("filter"),
        readings: seen
            .iter()
            .map(|((k, a), stage)| OutlierReading {
                time_utc: time_of(*k),
                axis: ["x", "y", "z"][*a].into(),
                stage: (*stage).into(),
            })
            .collect(),
    };
    // The bias estimates in the raw magnetometer frame (scale correction undone), with 1σ.
    let batch_bias = m * batch.mag_bias_nt;
    let batch_sigma = Vector3::from_fn(|i, _| bias_cov[(i, i)].max(0.0).sqrt());
    let (cal_bias, cal_sigma) = match full.filter(|_| scale_applied) {
        Some(f) => (
            f.bias_nt,
            Vector3::from_fn(|i, _| f.covariance[(i, i)].max(0.0).sqrt()),
        ),
        None => (cal.bias_nt, cal.bias_sigma_nt),
    };
    let ekf_bias = m * last.mag_bias_nt;
    let first_s = &ekf.smoothed[0];
    let smoother_bias = m * first_s.mag_bias_nt;
    let final_cov = m * batch.final_mag_bias_covariance * m.transpose();
    let batch_final = m * batch.final_mag_bias_nt;
    let batch_final_sigma = Vector3::from_fn(|i, _| final_cov[(i, i)].max(0.0).sqrt());
    // With the bias constant, all four estimate the same thing; with steps, the start of the
    // pass (batch before the first step, smoother at the first sample) and its end (batch
    // after the last step, filter at the last sample) are compared separately, and the
    // scalar calibration (a constant bias) is left out.
    let drift = batch.bias_drift.as_ref();
    let consistency = if let Some(d) = drift {
        // Each estimate at its own epoch: the batch at the first sample against the smoother
        // there, at the last against the filter there, and its mean over the pass (the epoch
        // a constant-bias calibration sees) against the calibration.
        let n = pass.len().max(1);
        let mean_h = d.sample_hours.iter().sum::<f64>() / n as f64;
        let mut sel = nalgebra::DMatrix::zeros(3, batch.covariance.nrows());
        let da = batch
            .parameter_names
            .iter()
            .position(|p| p == "bias_drift_x_nT_per_h")
            .unwrap_or(0);
        for r in 0..3 {
            sel[(r, 6 + r)] = 1.0;
            sel[(r, da + r)] = mean_h;
        }
        let mean_cov = m
            * (&sel * &batch.covariance * sel.transpose()).fixed_view::<3, 3>(0, 0)
            * m.transpose();
        let batch_mean = m * (batch.mag_bias_nt + d.rate_nt_per_h * mean_h);
        let batch_mean_sigma = Vector3::from_fn(|i, _| mean_cov[(i, i)].max(0.0).sqrt());
        // A real drift is not quite a line (a thermal term at the orbit's period): the RMS
        // between the smoother's bias and the batch's line over the pass is the line's own
        // error, added to the batch's σ (conservatively: it holds the smoother's noise too).
        let adequacy = Vector3::from_fn(|i, _| {
            let sq: f64 = ekf
                .smoothed
                .iter()
                .enumerate()
                .map(|(k, e)| (m * (e.mag_bias_nt - batch.bias_at_nt(k)))[i].powi(2))
                .sum();
            (sq / n as f64).sqrt()
        });
        let widen = |s: Vector3<f64>| s.zip_map(&adequacy, |a, b| a.hypot(b));
        consistency(&[
            &[
                ("batch_initial", batch_bias, widen(batch_sigma)),
                ("smoother_initial", smoother_bias, first_s.mag_bias_sigma_nt),
            ],
            &[
                ("batch_final", batch_final, widen(batch_final_sigma)),
                ("ekf_final", ekf_bias, last.mag_bias_sigma_nt),
            ],
            &[
                ("calibration", cal_bias, cal_sigma),
                ("batch_mean", batch_mean, widen(batch_mean_sigma)),
            ],
        ])
    } else if batch.bias_steps.is_empty() {
        consistency(&[&[
            ("calibration", cal_bias, cal_sigma),
            ("batch", batch_bias, batch_sigma),
            ("ekf_final", ekf_bias, last.mag_bias_sigma_nt),
            ("smoother_initial", smoother_bias, first_s.mag_bias_sigma_nt),
        ]])
    } else {
        consistency(&[
            &[
                ("batch_initial", batch_bias, batch_sigma),
                ("smoother_initial", smoother_bias, first_s.mag_bias_sigma_nt),
            ],
            &[
                ("batch_final", batch_final, batch_final_sigma),
                ("ekf_final", ekf_bias, last.mag_bias_sigma_nt),
            ],
        ])
    };
    let end_s = *pass.t_s.last().unwrap_or(&0.0);
    let mut steps: Vec<usize> = ekf.steps_detected.clone();
    if let Some(g) = ekf_gyro {
        steps.extend(&g.steps_detected);
    }
    let steps_late: Vec<String> = steps
        .iter()
        .filter(|k| pass.t_s[**k] > end_s - LATE_STEP_S)
        .map(|k| time_of(*k))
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
    let drift_sd = |d: &crate::reconstruction::BiasDriftEstimate| {
        std::array::from_fn(|i| d.covariance[(i, i)].max(0.0).sqrt())
    };
    let uplink = if let Some(d) = drift {
        // A drifting bias is sent as the filter has it at the pass's end (it follows the
        // drift as it is, not as a line), with the batch's rate to carry it forward.
        UplinkBias {
            source: "ekf_final".into(),
            mag_bias_nt: a3(&ekf_bias),
            mag_bias_sigma_nt: a3(&last.mag_bias_sigma_nt),
            steps_in_last_10_min: steps_late,
            refusals,
            epoch_utc: Some(time_of(pass.len() - 1)),
            drift_nt_per_h: Some(a3(&(m * d.rate_nt_per_h))),
            drift_sigma_nt_per_h: Some(drift_sd(d)),
        }
    } else if steps.is_empty() || !batch.bias_steps.is_empty() {
        UplinkBias {
            source: if batch.bias_steps.is_empty() {
                "batch".into()
            } else {
                "batch_final".into()
            },
            mag_bias_nt: a3(&batch_final),
            mag_bias_sigma_nt: a3(&batch_final_sigma),
            steps_in_last_10_min: steps_late,
            refusals,
            epoch_utc: None,
            drift_nt_per_h: None,
            drift_sigma_nt_per_h: None,
        }
    } else {
        UplinkBias {
            source: "ekf_final".into(),
            mag_bias_nt: a3(&ekf_bias),
            mag_bias_sigma_nt: a3(&last.mag_bias_sigma_nt),
            steps_in_last_10_min: steps_late,
            refusals,
            epoch_utc: None,
            drift_nt_per_h: None,
            drift_sigma_nt_per_h: None,
        }
    };
    Report {
        estimator_version: ESTIMATOR_VERSION.into(),
        mode: Mode::Full,
        samples: pass.len(),
        options: *options,
        calibration: CalibrationReport {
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
        },
        batch: Some(BatchReport {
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
            coupling_nt_per_am2: batch.coupling_nt_per_am2.map(|c| m3(&(m * c))),
            coupling_sigma_nt_per_am2: coupling_idx
                .map(|i| std::array::from_fn(|r| std::array::from_fn(|c| sd(i + 3 * r + c)))),
            mag_scale: batch.mag_scale.map(|d| m3(&d)),
            mag_scale_sigma: mag_scale_idx.map(|i| std::array::from_fn(|j| sd(i + j))),
            model_rate_density: a3(&batch.torque_noise_density),
            final_mag_bias_nt: a3(&batch_final),
            final_mag_bias_sigma_nt: a3(&batch_final_sigma),
            bias_steps: batch
                .bias_steps
                .iter()
                .map(|st| BiasStepReport {
                    time_utc: time_of(st.at_sample),
                    delta_nt: a3(&(m * st.delta_nt)),
                    delta_sigma_nt: a3(&st.delta_sigma_nt),
                })
                .collect(),
            bias_drift_nt_per_h: drift.map(|d| a3(&(m * d.rate_nt_per_h))),
            bias_drift_sigma_nt_per_h: drift.map(drift_sd),
        }),
        gyro_bias_dps: gyro.map(|g| a3(&g.0)),
        gyro_bias_sigma_dps: gyro.map(|g| a3(&g.1)),
        ekf: Some(EkfReport {
            final_mag_bias_nt: scaled(&last.mag_bias_nt),
            final_mag_bias_sigma_nt: a3(&last.mag_bias_sigma_nt),
            bias_steps_at: ekf.steps_detected.iter().map(|k| time_of(*k)).collect(),
            final_gyro_bias_dps: ekf_gyro
                .and_then(|o| o.filtered.last())
                .map(|e| deg(&e.gyro_bias_rad_s)),
            final_gyro_bias_sigma_dps: ekf_gyro
                .and_then(|o| o.filtered.last())
                .map(|e| deg(&e.gyro_bias_sigma_rad_s)),
            gyro_variant_bias_steps_at: ekf_gyro
                .map(|o| o.steps_detected.iter().map(|k| time_of(*k)).collect())
                .unwrap_or_default(),
            smoother_initial_mag_bias_nt: a3(&smoother_bias),
            smoother_initial_mag_bias_sigma_nt: a3(&first_s.mag_bias_sigma_nt),
            mean_nis: ekf.mean_nis,
            mag_noise_nt,
        }),
        unobservable,
        outliers,
        consistency,
        uplink,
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
                .enumerate()
                .map(|(k, (s, e))| {
                    scaled(
                        &((Matrix3::identity() + batch.mag_scale.unwrap_or_else(Matrix3::zeros))
                            * attitude_matrix(&s.q)
                            * e.b_orb_nt
                            + batch.bias_at_nt(k)
                            + batch.coupling_nt_per_am2.unwrap_or(batch.coupling_fixed)
                                * pass.dipole_during_am2(k)),
                    )
                })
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
            smoother_attitude_sigma_deg: ekf
                .smoothed
                .iter()
                .map(|e| deg(&e.attitude_sigma_rad))
                .collect(),
        },
    }
}

/// The estimator's side of the uplink gate (`report`): its refusals at their boundaries and the
/// choice of the bias an uplink carries, on one seeded chain whose batch and filter results are
/// then edited one field at a time. Each test names the mutations of `report` it catches.
#[cfg(test)]
mod gate_tests {
    use super::*;
    use crate::reconstruction::{BiasDriftEstimate, BiasStepEstimate};
    use std::sync::OnceLock;

    /// The 900-s tumble pass of `examples/tumble.json` (seed 11, 1 Hz, 300 nT noise) through
    /// the first chain: no step, converged, a residual at the noise.
    fn seeded() -> &'static Chain {
        static CHAIN: OnceLock<Chain> = OnceLock::new();
        CHAIN.get_or_init(|| {
            let mut sc: crate::sim::Scenario =
                serde_json::from_str(include_str!("../../examples/tumble.json")).unwrap();
            sc.duration_s = 900.0;
            let sim = crate::sim::simulate(&sc).unwrap();
            let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
            chain(
                &pass,
                &Satellite::siriussat1(),
                &Options::default(),
                &[],
                None,
            )
            .unwrap()
        })
    }

    fn gate(batch: &BatchResult, ekf: &Output, ekf_gyro: Option<&Output>) -> Report {
        let c = seeded();
        report(
            &c.pass,
            &c.m,
            &Options::default(),
            &Satellite::siriussat1(),
            &c.cal,
            c.full.as_ref(),
            c.scale_applied,
            batch,
            c.gyro,
            ekf,
            ekf_gyro,
            &c.calibration_outliers,
            c.mag_noise_nt,
            BTreeMap::new(),
        )
    }

    fn with_steps(o: &Output, at: &[usize]) -> Output {
        let mut o = o.clone();
        o.steps_detected = at.to_vec();
        o.step_scores = vec![50.0; at.len()];
        o
    }

    fn sigma_of(cov: &Matrix3<f64>) -> [f64; 3] {
        std::array::from_fn(|i| cov[(i, i)].sqrt())
    }

    /// The sample exactly 600 s before the pass's end (1 Hz: whole seconds); written out, not
    /// `LATE_STEP_S`, so that a changed constant fails.
    fn boundary_sample() -> usize {
        let t = &seeded().pass.t_s;
        let end = *t.last().unwrap();
        t.iter()
            .position(|s| *s == end - 600.0)
            .expect("a sample 600 s before the end")
    }

    /// The unedited chain goes up from the batch (`batch`, its bias and σ at the end of the
    /// pass), with nothing against it. Catches: `!batch.converged` → `batch.converged`, the
    /// residual test inverted, the step-free branch taking the filter's bias or the
    /// `batch_final` name, the "no step anywhere" test as `steps.is_empty() && …`.
    #[test]
    fn a_clean_pass_goes_up_from_the_batch() {
        let c = seeded();
        assert!(c.batch.converged && c.batch.bias_steps.is_empty() && c.batch.bias_drift.is_none());
        assert!(
            c.ekf.steps_detected.is_empty(),
            "{:?}",
            c.ekf.steps_detected
        );
        let r = gate(&c.batch, &c.ekf, c.ekf_gyro.as_ref());
        assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
        assert_eq!(r.uplink.source, "batch");
        let cov = c.m * c.batch.final_mag_bias_covariance * c.m.transpose();
        assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * c.batch.final_mag_bias_nt)));
        assert_eq!(r.uplink.mag_bias_sigma_nt, sigma_of(&cov));
        assert!(r.uplink.epoch_utc.is_none() && r.uplink.drift_nt_per_h.is_none());
    }

    /// A step one filter found that the batch did not model: the filter's bias and σ at the
    /// pass's end (`ekf_final`), for the magnetometer-only filter and for the gyro variant
    /// alone. Catches: this branch sending the batch's (pre-step) bias or its σ, the name
    /// `batch`/`batch_final`, and the gyro variant's steps left out of `steps`.
    #[test]
    fn a_step_only_a_filter_found_sends_the_filters_final_bias() {
        let c = seeded();
        let gyro = c.ekf_gyro.as_ref().expect("the pass has gyro readings");
        for (ekf, ekf_gyro) in [
            (with_steps(&c.ekf, &[100]), Some(gyro.clone())),
            (c.ekf.clone(), Some(with_steps(gyro, &[100]))),
        ] {
            let r = gate(&c.batch, &ekf, ekf_gyro.as_ref());
            let last = ekf.filtered.last().unwrap();
            assert_eq!(r.uplink.source, "ekf_final");
            assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * last.mag_bias_nt)));
            assert_eq!(r.uplink.mag_bias_sigma_nt, a3(&last.mag_bias_sigma_nt));
            // The filter's and the batch's figures differ, so the two branches are told apart.
            assert_ne!(r.uplink.mag_bias_nt, a3(&(c.m * c.batch.final_mag_bias_nt)));
            assert_ne!(
                r.uplink.mag_bias_sigma_nt,
                sigma_of(&(c.m * c.batch.final_mag_bias_covariance * c.m.transpose()))
            );
            // An early step is no refusal.
            assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
        }
    }

    /// A step the batch modelled: the batch's bias after it (`batch_final`), even though a
    /// filter found it too. Catches: `!batch.bias_steps.is_empty()` negated or dropped (then
    /// `ekf_final`), the names swapped, the pre-step bias sent.
    #[test]
    fn a_step_the_batch_modelled_sends_the_batchs_bias_after_it() {
        let c = seeded();
        let mut batch = c.batch.clone();
        let delta = Vector3::new(2000.0, -1500.0, 1000.0);
        batch.bias_steps = vec![BiasStepEstimate {
            at_sample: 200,
            delta_nt: delta,
            delta_sigma_nt: Vector3::repeat(20.0),
        }];
        batch.final_mag_bias_nt = batch.mag_bias_nt + delta;
        let r = gate(&batch, &with_steps(&c.ekf, &[205]), c.ekf_gyro.as_ref());
        assert_eq!(r.uplink.source, "batch_final");
        assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * batch.final_mag_bias_nt)));
        assert_ne!(r.uplink.mag_bias_nt, a3(&(c.m * batch.mag_bias_nt)));
        assert!(r
            .consistency
            .pairs
            .iter()
            .any(|p| p.a == "batch_final" && p.b == "ekf_final"));
    }

    /// A drifting bias goes up as the filter has it at the pass's end, with that epoch and the
    /// batch's rate. Catches: the drift branch sending the batch's bias, no epoch, the rate
    /// not carried (or not through the scale correction).
    #[test]
    fn a_drifting_bias_sends_the_filters_bias_at_the_end_with_its_rate() {
        let c = seeded();
        let mut batch = c.batch.clone();
        let n = c.pass.len();
        batch.bias_drift = Some(BiasDriftEstimate {
            rate_nt_per_h: Vector3::new(120.0, -60.0, 30.0),
            covariance: Matrix3::from_diagonal_element(25.0),
            sample_hours: c.pass.t_s.iter().map(|t| t / 3600.0).collect(),
        });
        let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
        let last = c.ekf.filtered.last().unwrap();
        assert_eq!(r.uplink.source, "ekf_final");
        assert_eq!(r.uplink.mag_bias_nt, a3(&(c.m * last.mag_bias_nt)));
        assert_eq!(
            r.uplink.epoch_utc.as_deref(),
            Some(format_utc(&add_seconds(&c.pass.start, c.pass.t_s[n - 1])).as_str())
        );
        assert_eq!(
            r.uplink.drift_nt_per_h,
            Some(a3(&(c.m * Vector3::new(120.0, -60.0, 30.0))))
        );
        assert_eq!(r.uplink.drift_sigma_nt_per_h, Some([5.0; 3]));
    }

    /// A step exactly `LATE_STEP_S` (600 s) before the end is not late; one sample later is,
    /// from either filter, and is named with its time. Catches: `>` → `>=`, `end_s -
    /// LATE_STEP_S` → `+`, 600 s changed either way by a second or more, and the gyro
    /// variant's steps left out of the late test.
    #[test]
    fn a_step_is_late_only_within_the_last_600_seconds() {
        let c = seeded();
        let k = boundary_sample();
        let refusal = |r: &Report| {
            r.uplink
                .refusals
                .iter()
                .any(|s| s.contains("last 10 minutes"))
        };
        let on_time = gate(&c.batch, &with_steps(&c.ekf, &[k]), c.ekf_gyro.as_ref());
        assert!(!refusal(&on_time), "{:?}", on_time.uplink.refusals);
        assert!(on_time.uplink.steps_in_last_10_min.is_empty());
        let at = format_utc(&add_seconds(&c.pass.start, c.pass.t_s[k + 1]));
        let gyro = c.ekf_gyro.as_ref().unwrap();
        for (ekf, ekf_gyro) in [
            (with_steps(&c.ekf, &[k + 1]), gyro.clone()),
            (c.ekf.clone(), with_steps(gyro, &[k + 1])),
        ] {
            let late = gate(&c.batch, &ekf, Some(&ekf_gyro));
            assert!(refusal(&late), "{:?}", late.uplink.refusals);
            assert_eq!(late.uplink.steps_in_last_10_min, vec![at.clone()]);
            assert_eq!(late.uplink.refusals.len(), 1, "{:?}", late.uplink.refusals);
        }
    }

    /// A batch residual of exactly 1.5 × the declared noise (450 nT) passes; a hair above is
    /// refused, with the figures. Catches: `>` → `>=`, the ratio changed (1.4 refuses the
    /// first, 1.6 passes the second), the noise taken from the batch instead of the satellite.
    #[test]
    fn the_residual_is_refused_just_above_one_and_a_half_times_the_noise() {
        let c = seeded();
        let noise = Satellite::siriussat1().mag_noise_nt;
        let refusal = |r: &Report| r.uplink.refusals.iter().any(|s| s.contains("1.5 ×"));
        let mut batch = c.batch.clone();
        batch.residual_rms_nt = 1.5 * noise;
        let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
        assert!(!refusal(&r), "{:?}", r.uplink.refusals);
        batch.residual_rms_nt = (1.5 * noise) * (1.0 + 1e-12);
        let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
        assert!(refusal(&r), "{:?}", r.uplink.refusals);
        assert!(
            r.uplink.refusals[0].contains("450 nT") && r.uplink.refusals[0].contains("(300 nT)"),
            "{:?}",
            r.uplink.refusals
        );
        assert_eq!(r.uplink.refusals.len(), 1, "{:?}", r.uplink.refusals);
    }

    /// A batch that did not converge is refused, naming its termination. Catches the test
    /// dropped or inverted (the clean pass then refused).
    #[test]
    fn a_batch_that_did_not_converge_is_refused() {
        let c = seeded();
        let mut batch = c.batch.clone();
        batch.converged = false;
        let r = gate(&batch, &c.ekf, c.ekf_gyro.as_ref());
        assert_eq!(r.uplink.refusals.len(), 1, "{:?}", r.uplink.refusals);
        assert!(
            r.uplink.refusals[0].contains("did not converge")
                && r.uplink.refusals[0].contains(c.batch.termination.as_str()),
            "{:?}",
            r.uplink.refusals
        );
    }

    /// A filter whose final bias is 10σ off the others on z alone is refused, naming the
    /// pairs. Catches the verdict not looked at, and a `max_z` over the x axis only.
    #[test]
    fn disagreeing_estimates_are_refused_naming_the_pair() {
        let c = seeded();
        // 10 × the largest combined σ of any pair on z.
        let base = gate(&c.batch, &c.ekf, c.ekf_gyro.as_ref());
        let s = base
            .consistency
            .pairs
            .iter()
            .map(|p| p.sigma_nt[2])
            .fold(0.0, f64::max);
        let mut ekf = c.ekf.clone();
        ekf.filtered.last_mut().unwrap().mag_bias_nt.z += 10.0 * s / c.m[(2, 2)];
        let r = gate(&c.batch, &ekf, c.ekf_gyro.as_ref());
        assert_eq!(r.consistency.verdict, "inconsistent");
        assert_eq!(r.uplink.refusals.len(), 1, "{:?}", r.uplink.refusals);
        assert!(
            r.uplink.refusals[0].contains("disagree") && r.uplink.refusals[0].contains("ekf_final"),
            "{:?}",
            r.uplink.refusals
        );
    }

    /// Two estimates exactly 3 combined σ apart agree, a hair further they do not; on any
    /// axis. Catches `<=` → `<`, the 3σ changed, σ combined other than in quadrature (3 and 4
    /// make 5), and `max_z` folded over fewer axes.
    #[test]
    fn estimates_agree_up_to_three_combined_sigma_on_every_axis() {
        for axis in 0..3 {
            let at = |d: f64| {
                let mut b = Vector3::zeros();
                b[axis] = d;
                consistency(&[&[
                    ("a", Vector3::zeros(), Vector3::repeat(3.0)),
                    ("b", b, Vector3::repeat(4.0)),
                ]])
            };
            let edge = at(15.0);
            assert_eq!(edge.verdict, "consistent", "axis {axis}");
            assert_eq!(edge.pairs[0].max_z, 3.0);
            assert_eq!(edge.pairs[0].sigma_nt, [5.0; 3]);
            let over = at(15.0 * (1.0 + 1e-12));
            assert_eq!(over.verdict, "inconsistent", "axis {axis}");
            assert_eq!(over.disagreeing, vec!["a vs b (3.0σ)".to_string()]);
        }
    }
}
