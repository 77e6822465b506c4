//! The Monte Carlo cases of the telemetry the satellite actually sends (issue 21, point 6):
//! sparse on-board logs, single beacon passes, and a day of beacon passes pooled by the
//! multi-pass calibration. Seeded like the other runs; each figure is checked against its
//! target, and a figure that is NaN (or has no run behind it) is not met.
use super::{
    attitude_rms, base_scenario, batch_nees, exact_run_on, parallel, ExactSummary, Run, Target,
    GLOBAL_MINIMUM_SIGMA, KIND_STRIDE, SEED_STRIDE,
};
use crate::calibration::{calibrate_passes, PassPairs};
use crate::error::{Error, Result};
use crate::pipeline::{self, FullReport, Mode, Options, Report, Satellite};
use crate::reconstruction::Pass;
use crate::sim::{add_model_errors, simulate, Scenario, Simulation};
use crate::telemetry::Telemetry;
use crate::time::{add_seconds, format_utc, parse_utc};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

mod rows;
#[cfg(test)]
mod tests;

pub use rows::{
    beacon_rows, cadence_exact_rows, cadence_rows, day_rows, mean_strict, met, sparse_failures,
    sparse_rows, worst_strict, CaseRow,
};

/// The log cadences [s].
pub const CADENCES_S: [f64; 5] = [2.0, 5.0, 10.0, 30.0, 60.0];
/// Logs this sparse or sparser are judged by "within 3σ, or calibration-only" only [s].
const SPARSEST_S: f64 = 60.0;
/// From this spacing on, the EKF's attitude target is 2° instead of 1° [s].
const WIDE_SPACING_S: f64 = 30.0;
/// The orbit's period from the TLE's mean motion, 86 400 s / 15.64098836 rev [s].
const ORBIT_S: f64 = 86_400.0 / 15.640_988_36;
/// The tumble rate of the sparse logs, relative to the orbital frame [deg/s].
const CADENCE_RATE_RANGE_DPS: std::ops::Range<f64> = 0.5..6.0;
/// The EKF attitude is judged over the last 20 min [s].
const LAST_20MIN_S: f64 = 1200.0;
/// Beacons: 30 s apart, 10–25 per ground pass.
const BEACON_SPACING_S: f64 = 30.0;
const BEACONS: std::ops::RangeInclusive<usize> = 10..=25;
/// A day of beacons: this many passes, starting anywhere in the 24 h around the TLE's day.
const DAY_PASSES: std::ops::RangeInclusive<usize> = 4..=8;
const DAY_S: f64 = 86_400.0;
/// The bias-error bound in σ of a calibration-only or multi-pass bias.
const WITHIN_SIGMAS: f64 = 3.0;
/// Seeds: kind (5 sparse logs with model errors, 6 exact sparse logs, 7 beacon passes, 8 days)
/// and, within a kind, `cadence·1000 + i` so that run `i` is the same whatever the count.
const CADENCE_STRIDE: u64 = 1000;

/// One sparse-log run under model errors, through the whole chain.
#[derive(Debug, Clone, Serialize, Default)]
pub struct CadenceRun {
    pub sample_s: f64,
    pub orbits: usize,
    pub gyro: bool,
    pub rate_dps: f64,
    pub samples: usize,
    pub calibration_only: bool,
    /// `unobservable.attitude` of a calibration-only run.
    pub reason: Option<String>,
    /// Full mode with the batch residual below 1.1× the noise.
    pub global_minimum: bool,
    /// NaN in a calibration-only run.
    pub residual_rms_nt: f64,
    pub batch_bias_error_nt: f64,
    pub batch_attitude_rms_deg: f64,
    pub batch_nees: f64,
    pub ekf_final_bias_error_nt: f64,
    pub ekf_attitude_rms_last20_deg: f64,
    /// The uplink bias against the truth at the pass's end, `max_i |e_i|/σ_i`.
    pub uplink_bias_z: f64,
    pub uplink_source: String,
    pub seconds: f64,
    /// The chain's time on the log's 1 Hz twin (the same scenario sampled every second), when
    /// asked for ([`super::Plan::twin_1hz`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub twin_1hz_seconds: Option<f64>,
    pub error: Option<String>,
    /// The scenario of a run that missed the global minimum, to replay it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<Scenario>,
}

/// One exact-model sparse-log run ([`super::exact_run`] on the log), with its cadence. A batch
/// that declines the log (as the chain would, for a calibration-only run) is `declined`, not
/// a failed run.
#[derive(Debug, Clone, Serialize)]
pub struct CadenceExactRun {
    pub sample_s: f64,
    pub orbits: usize,
    pub gyro: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub declined: Option<String>,
    #[serde(flatten)]
    pub run: Run,
}

/// One ground pass of beacons: calibration-only, its bias against the truth.
#[derive(Debug, Clone, Serialize, Default)]
pub struct BeaconRun {
    pub beacons: usize,
    pub rate_dps: f64,
    pub calibration_only: bool,
    pub uplink_source: String,
    pub bias_error_nt: [f64; 3],
    pub bias_sigma_nt: [f64; 3],
    /// `max_i |e_i|/σ_i`.
    pub bias_z: f64,
    /// `Σ (e_i/σ_i)² / 3`.
    pub bias_nees: f64,
    pub seconds: f64,
    pub error: Option<String>,
}

/// A day of beacon passes pooled by [`calibrate_passes`].
#[derive(Debug, Clone, Serialize, Default)]
pub struct DayRun {
    pub passes: usize,
    pub readings: usize,
    pub passes_set_aside: usize,
    pub readings_set_aside: usize,
    pub scale_applied: bool,
    pub bias_error_nt: [f64; 3],
    pub bias_sigma_nt: [f64; 3],
    /// The Cramér–Rao bound of the bias from the readings of the final fit, `√diag F⁻¹` with
    /// `F = Σ u uᵀ/σ²` at the true bias.
    pub bound_nt: [f64; 3],
    pub bias_z: f64,
    /// `max_i σ_i / bound_i`.
    pub sigma_over_bound: f64,
    pub bias_nees: f64,
    pub seconds: f64,
    pub error: Option<String>,
}

/// The new cases' runs.
#[derive(Debug, Clone, Default)]
pub struct SparseRuns {
    pub cadence: Vec<CadenceRun>,
    pub cadence_exact: Vec<CadenceExactRun>,
    pub beacon: Vec<BeaconRun>,
    pub day: Vec<DayRun>,
    /// Wall time of each case [s]: sparse logs, exact sparse logs, beacon passes, days.
    pub wall_s: [f64; 4],
}

/// `max_i |e_i|/σ_i` and `Σ(e_i/σ_i)²/3` of a bias error against its σ.
fn z_and_nees(e: &Vector3<f64>, sigma: &[f64; 3]) -> (f64, f64) {
    let z = Vector3::from_fn(|i, _| e[i] / sigma[i]);
    (z.amax(), z.norm_squared() / 3.0)
}

/// The telemetry without its gyro columns (a log of the magnetometer alone).
pub(super) fn without_gyro(t: &Telemetry) -> Telemetry {
    let mut t = t.clone();
    t.has_gyro = false;
    for s in &mut t.samples {
        s.gyro_dps = [None; 3];
    }
    t
}

/// The chain on `telemetry` with SiriusSat-1's parameters.
fn run_report(telemetry: &Telemetry, sim: &Simulation) -> Result<Report> {
    pipeline::run(
        telemetry,
        &sim.tle,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )
}

/// The scenario of sparse-log run `i` at `sample_s`: the seed's satellite from a random attitude
/// tumbling at 0.5–6 deg/s, over one orbit (even `i`) or two (odd `i`), with the gyro for
/// `i mod 4 ∈ {0, 3}` (so that any two consecutive runs differ in both).
pub fn cadence_scenario(
    sample_s: f64,
    i: usize,
    rng: &mut ChaCha8Rng,
    seed: u64,
) -> (Scenario, bool) {
    let orbits = 1 + i % 2;
    let mut sc = base_scenario(orbits as f64 * ORBIT_S, rng, seed);
    let axis = Vector3::from(sc.omega_rel0_dps).normalize();
    let w = axis * rng.random_range(CADENCE_RATE_RANGE_DPS);
    sc.omega_rel0_dps = [w.x, w.y, w.z];
    sc.sample_s = sample_s;
    (sc, matches!(i % 4, 0 | 3))
}

/// The first sample at or after the last 20 min of the pass.
fn last_20min_from(sim: &Simulation) -> usize {
    let end = sim.truth.last().map_or(0.0, |t| t.t_s);
    sim.truth.partition_point(|t| t.t_s < end - LAST_20MIN_S)
}

/// A sparse-log run: model errors added ([`add_model_errors`]), the whole chain, compared with
/// the truth: the batch's bias error (largest axis) and attitude RMS over the log, its NEES of
/// the nine state-and-bias parameters, the EKF's final bias error and its attitude RMS over the
/// last 20 min, and the uplink bias `max_i |e_i|/σ_i` at the end.
pub fn cadence_run(
    mut sc: Scenario,
    gyro: bool,
    rng: &mut ChaCha8Rng,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<CadenceRun> {
    add_model_errors(&mut sc, rng);
    let sim = simulate(&sc)?;
    let telemetry = if gyro {
        sim.telemetry.clone()
    } else {
        without_gyro(&sim.telemetry)
    };
    let t = now_s();
    let report = run_report(&telemetry, &sim)?;
    let seconds = now_s() - t;
    let last = sim.truth.len() - 1;
    let e_up =
        Vector3::from(report.uplink.mag_bias_nt) - Vector3::from(sim.truth[last].mag_bias_nt);
    let mut out = CadenceRun {
        sample_s: sc.sample_s,
        orbits: (sc.duration_s / ORBIT_S).round() as usize,
        gyro,
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        samples: report.samples,
        uplink_bias_z: z_and_nees(&e_up, &report.uplink.mag_bias_sigma_nt).0,
        uplink_source: report.uplink.source.clone(),
        seconds,
        residual_rms_nt: f64::NAN,
        batch_bias_error_nt: f64::NAN,
        batch_attitude_rms_deg: f64::NAN,
        batch_nees: f64::NAN,
        ekf_final_bias_error_nt: f64::NAN,
        ekf_attitude_rms_last20_deg: f64::NAN,
        ..CadenceRun::default()
    };
    if report.mode == Mode::CalibrationOnly {
        out.calibration_only = true;
        out.reason = report.unobservable.get("attitude").cloned();
        out.scenario = Some(sc);
        return Ok(out);
    }
    let r: FullReport = report.try_into()?;
    out.residual_rms_nt = r.batch.residual_rms_nt;
    out.global_minimum = r.batch.residual_rms_nt < GLOBAL_MINIMUM_SIGMA * sc.mag_noise_nt;
    out.batch_bias_error_nt =
        (Vector3::from(r.batch.mag_bias_nt) - Vector3::from(sim.truth[0].mag_bias_nt)).amax();
    out.batch_attitude_rms_deg = attitude_rms(&r.series.batch_q, &sim, 0);
    out.batch_nees = batch_nees(&r, &sc, &sim);
    out.ekf_final_bias_error_nt = (Vector3::from(r.ekf.final_mag_bias_nt)
        - Vector3::from(sim.truth[last].mag_bias_nt))
    .amax();
    out.ekf_attitude_rms_last20_deg = attitude_rms(&r.series.ekf_q, &sim, last_20min_from(&sim));
    if !out.global_minimum {
        out.scenario = Some(sc);
    }
    Ok(out)
}

/// An exact-model sparse-log run: [`super::exact_run`] on the log (with or without its gyro);
/// a batch that declines the log (not observable, too few samples, no convergence) is recorded
/// as declined and counts as a run that missed the global minimum.
pub fn cadence_exact_run(
    sc: &Scenario,
    gyro: bool,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> CadenceExactRun {
    let (run, declined) = match exact_run_on(sc, gyro, now_s) {
        Ok(r) => (r, None),
        Err(
            e @ (Error::NotObservable { .. }
            | Error::TooFewSamples { .. }
            | Error::NotConverged { .. }
            | Error::StepTooSmall { .. }),
        ) => (
            Run {
                kind: "exact_sparse",
                scenario: Some(sc.clone()),
                ..Run::default()
            },
            Some(e.to_string()),
        ),
        Err(e) => (Run::failed("exact_sparse", &e), None),
    };
    CadenceExactRun {
        sample_s: sc.sample_s,
        orbits: (sc.duration_s / ORBIT_S).round() as usize,
        gyro,
        declined,
        run,
    }
}

/// A random start in the 24 h around the scenarios' pass start.
fn random_start(rng: &mut ChaCha8Rng) -> Result<String> {
    let start = parse_utc(super::START_UTC)?;
    Ok(format_utc(&add_seconds(
        &start,
        rng.random_range(-DAY_S / 2.0..DAY_S / 2.0),
    )))
}

/// A ground pass of 10–25 beacons 30 s apart from a random time of the day, under the model
/// errors (the magnetometer's scale errors are what matter to a calibration).
fn beacon_scenario(rng: &mut ChaCha8Rng, seed: u64) -> Result<Scenario> {
    let n = rng.random_range(BEACONS);
    let mut sc = base_scenario((n - 1) as f64 * BEACON_SPACING_S, rng, seed);
    sc.sample_s = BEACON_SPACING_S;
    sc.start = random_start(rng)?;
    Ok(sc)
}

/// A beacon-pass run: the whole chain, which must give a calibration-only result; its uplink
/// bias against the truth, `z = max_i |e_i|/σ_i` and `NEES = Σ(e_i/σ_i)²/3`.
pub fn beacon_run(
    rng: &mut ChaCha8Rng,
    seed: u64,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<BeaconRun> {
    let mut sc = beacon_scenario(rng, seed)?;
    add_model_errors(&mut sc, rng);
    let sim = simulate(&sc)?;
    let t = now_s();
    let r = run_report(&sim.telemetry, &sim)?;
    let seconds = now_s() - t;
    let e = Vector3::from(r.uplink.mag_bias_nt) - Vector3::from(sim.truth[0].mag_bias_nt);
    let (bias_z, bias_nees) = z_and_nees(&e, &r.uplink.mag_bias_sigma_nt);
    Ok(BeaconRun {
        beacons: sim.telemetry.samples.len(),
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        calibration_only: r.mode == Mode::CalibrationOnly,
        uplink_source: r.uplink.source.clone(),
        bias_error_nt: e.into(),
        bias_sigma_nt: r.uplink.mag_bias_sigma_nt,
        bias_z,
        bias_nees,
        seconds,
        error: None,
    })
}

/// The Cramér–Rao bound of a bias from readings `meas` [nT] with noise `sigma` [nT],
/// independently of the fit: `F = Σ u uᵀ/σ²`, `u = (B_meas − ΔB)/|B_meas − ΔB|` at the true
/// bias (the Jacobian of `|B_meas − b|`); the bound is `√diag F⁻¹` (NaN where `F` is singular).
pub fn bias_bound(meas: &[Vector3<f64>], bias: &Vector3<f64>, sigma: f64) -> [f64; 3] {
    let f = meas.iter().fold(Matrix3::zeros(), |f, m| {
        let u = (m - bias).normalize();
        f + u * u.transpose() / (sigma * sigma)
    });
    f.try_inverse()
        .map_or([f64::NAN; 3], |p| std::array::from_fn(|i| p[(i, i)].sqrt()))
}

/// A day of beacons: 4–8 passes of one satellite (one bias, one set of model errors) from
/// random times over 24 h (as from several stations), each of 10–25 beacons 30 s apart from
/// its own attitude and tumble, pooled by [`calibrate_passes`]; the pooled bias against the
/// truth and its σ against the bound of the readings of the final fit ([`bias_bound`]).
pub fn day_run(
    rng: &mut ChaCha8Rng,
    seed: u64,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<DayRun> {
    let passes = rng.random_range(DAY_PASSES);
    let mut first = beacon_scenario(rng, seed)?;
    add_model_errors(&mut first, rng);
    let mut pairs = Vec::with_capacity(passes);
    for p in 0..passes {
        let mut sc = if p == 0 {
            first.clone()
        } else {
            beacon_scenario(rng, seed + p as u64 * SEED_STRIDE)?
        };
        // One satellite: its bias and its errors are the same in every pass.
        sc.true_inertia_kgm2 = first.true_inertia_kgm2;
        sc.residual_dipole_am2 = first.residual_dipole_am2;
        sc.mag_scale_error = first.mag_scale_error;
        let sim = simulate(&sc)?;
        let pass = Pass::new(&sim.telemetry, &sim.tle)?;
        let (meas_nt, reference_nt) = pass.calibration_pairs();
        pairs.push(PassPairs {
            id: p as i64 + 1,
            meas_nt,
            reference_nt,
        });
    }
    let t = now_s();
    let m = calibrate_passes(&pairs)?;
    let seconds = now_s() - t;
    let truth = Vector3::from(first.mag_bias_nt);
    // The readings of the final fit: the passes kept, less the single readings set aside.
    let mut used = Vec::new();
    for (p, o) in pairs.iter().zip(&m.passes) {
        if o.set_aside.is_some() {
            continue;
        }
        for (k, b) in p.meas_nt.iter().enumerate() {
            let rejected = m
                .readings_set_aside
                .iter()
                .any(|r| r.pass_id == p.id && r.index == k);
            if !rejected {
                used.push(*b);
            }
        }
    }
    let bound = bias_bound(&used, &truth, first.mag_noise_nt);
    let e = m.bias_nt - truth;
    let sigma: [f64; 3] = m.bias_sigma_nt.into();
    let (bias_z, bias_nees) = z_and_nees(&e, &sigma);
    Ok(DayRun {
        passes,
        readings: pairs.iter().map(|p| p.meas_nt.len()).sum(),
        passes_set_aside: m.passes.iter().filter(|p| p.set_aside.is_some()).count(),
        readings_set_aside: m.readings_set_aside.len(),
        scale_applied: m.scale_applied,
        bias_error_nt: e.into(),
        bias_sigma_nt: sigma,
        bound_nt: bound,
        bias_z,
        sigma_over_bound: (0..3).map(|i| sigma[i] / bound[i]).fold(0.0, |a, b| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        }),
        bias_nees,
        seconds,
        error: None,
    })
}

/// The seed of run `i` of `kind` at cadence index `c`.
fn seed_of(seed: u64, kind: u64, c: usize, i: usize) -> u64 {
    seed * SEED_STRIDE + kind * KIND_STRIDE + c as u64 * CADENCE_STRIDE + i as u64
}

/// Runs the plan's sparse cases on `workers` threads: `cadence_runs` sparse-log runs (each with
/// its 1 Hz twin timed when `twin_1hz`) and `exact_cadence_runs` exact sparse-log runs per
/// cadence (the exact ones at 2–30 s only), `beacon_runs` beacon passes and `day_runs` days.
pub fn run_sparse(
    plan: &super::Plan,
    workers: usize,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> SparseRuns {
    let super::Plan {
        seed,
        cadence_runs,
        exact_cadence_runs: exact_runs,
        beacon_runs,
        day_runs,
        twin_1hz,
        ..
    } = *plan;
    let scenario = |kind: u64, c: usize, i: usize| {
        let s = seed_of(seed, kind, c, i);
        let mut rng = ChaCha8Rng::seed_from_u64(s);
        let (sc, gyro) = cadence_scenario(CADENCES_S[c], i, &mut rng, s);
        (sc, gyro, rng)
    };
    let t0 = now_s();
    let cadence = parallel(workers, CADENCES_S.len() * cadence_runs, |j| {
        let (c, i) = (j / cadence_runs, j % cadence_runs);
        let (sc, gyro, mut rng) = scenario(5, c, i);
        let (sample_s, orbits) = (sc.sample_s, 1 + i % 2);
        let mut run = cadence_run(sc, gyro, &mut rng, now_s).unwrap_or_else(|e| CadenceRun {
            sample_s,
            orbits,
            gyro,
            error: Some(e.to_string()),
            ..CadenceRun::default()
        });
        if twin_1hz {
            // The same draws (scenario, model errors, noise), only sampled every second.
            let (mut sc, gyro, mut rng) = scenario(5, c, i);
            sc.sample_s = 1.0;
            run.twin_1hz_seconds = cadence_run(sc, gyro, &mut rng, now_s)
                .ok()
                .map(|r| r.seconds);
        }
        run
    });
    let t1 = now_s();
    let exact_cadences = CADENCES_S.iter().filter(|c| **c < SPARSEST_S).count();
    let cadence_exact = parallel(workers, exact_cadences * exact_runs, |j| {
        let (c, i) = (j / exact_runs, j % exact_runs);
        let (sc, gyro, _) = scenario(6, c, i);
        cadence_exact_run(&sc, gyro, now_s)
    });
    let t2 = now_s();
    let beacon = parallel(workers, beacon_runs, |i| {
        let s = seed_of(seed, 7, 0, i);
        beacon_run(&mut ChaCha8Rng::seed_from_u64(s), s, now_s).unwrap_or_else(|e| BeaconRun {
            error: Some(e.to_string()),
            ..BeaconRun::default()
        })
    });
    let t3 = now_s();
    let day = parallel(workers, day_runs, |i| {
        let s = seed_of(seed, 8, 0, i);
        day_run(&mut ChaCha8Rng::seed_from_u64(s), s, now_s).unwrap_or_else(|e| DayRun {
            error: Some(e.to_string()),
            ..DayRun::default()
        })
    });
    let t4 = now_s();
    SparseRuns {
        cadence,
        cadence_exact,
        beacon,
        day,
        wall_s: [t1 - t0, t2 - t1, t3 - t2, t4 - t3],
    }
}
