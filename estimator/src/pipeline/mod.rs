//! One pass, end to end: scalar calibration → batch reconstruction → gyro bias → EKF and
//! smoother, gathered in the result document that the CLI writes and the server stores.
//!
//! The process (this module, `chain`, `calibration_only`) is kept apart from the solution it
//! is written into (`report`: the result document's types and their builders; `consistency`:
//! whether the bias estimates agree).
mod alias;
mod calibration_only;
mod chain;
mod consistency;
#[cfg(test)]
mod gate_tests;
mod report;
mod solution;

pub use consistency::{consistency, BiasEstimate, Consistency, ConsistencyPair};
pub use report::{
    BatchReport, BiasStepReport, CalibrationReport, EkfReport, FullCalibrationReport, FullReport,
    Mode, OutlierReading, OutlierReport, Report, Series, UplinkBias,
};

use crate::attitude::Inertia;
use crate::ekf::Tuning;
use crate::error::{Error, Result};
use crate::orbit::Tle;
use crate::reconstruction::Pass;
use crate::telemetry::Telemetry;
use calibration_only::calibration_only;
use chain::{chain, Chain};
use nalgebra::Vector3;
use report::report;
use serde::{Deserialize, Serialize};
use solution::time_of;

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
    let c = match chain(&pass, satellite, options, &[], None) {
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
    let mut c = with_bias_steps(&pass, satellite, options, c, &check)?;
    // On a regular log a spin of whole turns between samples is invisible: a motion found that
    // such an alias explains as well is no attitude to send (the calibration still is).
    // Checked before the near miss: where both hold, the alias is the cause.
    if let Some(reason) = alias::aliased(&c.pass, &c.batch, c.gyro, satellite.mag_noise_nt) {
        return calibration_only(&pass, satellite, options, |_| reason);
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
    let unobservable = std::mem::take(&mut c.unobservable);
    Ok(report(&c.solution(), options, satellite, unobservable))
}

/// A step the filter found is not in the first chain's model (a constant bias), which bends
/// to absorb it and then shows false steps of its own: add the strongest new detection,
/// run the chain again with it, and repeat while new ones appear (at most
/// [`MAX_BIAS_STEPS`]). The detection comes a little after the step: the time search starts
/// half a window earlier.
fn with_bias_steps(
    pass: &Pass,
    satellite: &Satellite,
    options: &Options,
    mut c: Chain,
    check: &dyn Fn(&'static str) -> Result<()>,
) -> Result<Chain> {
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
        let searched = chain(pass, satellite, options, &next, None);
        let found = better("search", searched).or_else(|| {
            let refit = chain(pass, satellite, options, &next, Some(&c.batch));
            better("refit", refit)
        });
        let Some(mut with_step) = found else {
            c.unobservable.insert(
                "bias_step_model".into(),
                format!(
                    "the bias step found near {} could not be modelled ({}); the estimates are those of a constant bias",
                    time_of(pass, k),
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
            match chain(pass, satellite, options, &significant, None) {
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
    Ok(c)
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
