//! The Monte Carlo harness of the reconstruction (`magops bench accuracy`). Simulated passes like
//! the seed's (SiriusSat-1, ISS-like orbit, 60 min at 1 Hz, 300 nT and 0.1 deg/s noise, the
//! seed's biases, tumbling at 2–10 deg/s from random attitudes) are reconstructed with no
//! initial guess and compared with the simulator's truth and with the Cramér–Rao bound
//! (`P ≥ F⁻¹`, `F = JᵀJ/σ²`; Kay, *Fundamentals of Statistical Signal Processing* I, §3.7), and
//! the filter's consistency by the normalised estimation error squared
//! `NEES = eᵀP⁻¹e / n`, 1 for an honest covariance (Bar-Shalom, Li & Kirubarajan, *Estimation
//! with Applications to Tracking and Navigation*, §5.4).
//!
//! The telemetry the satellite sends, logs of 2–60 s, beacon passes and days of them, is in
//! [`sparse`].
//!
//! Pure: the runs return typed rows and the summaries typed figures; the caller prints them.
//! The wall clock is the caller's too (`now_s`, monotonic seconds), so that nothing here reads
//! global state.
use crate::attitude::{attitude_error_rad, quat_exp, quat_mul, rotation_between, Inertia, Quat};
use crate::calibration::calibrate;
use crate::ekf::{filter_magnetometer, Estimate, FilterModel, Initial, Tuning};
use crate::error::{Error, Result};
use crate::pipeline::{self, FullReport, Options, Satellite};
use crate::reconstruction::{fisher_information, gyro_bias, reconstruct, BatchOptions, Pass};
use crate::sim::{add_model_errors, simulate, BiasStep, Scenario, Simulation, Spikes};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub mod sparse;
pub use sparse::{CaseRow, SparseRuns};

/// SiriusSat-1's TLE of 24 October 2019 (the seed's flight experiment).
pub const TLE: [&str; 2] = [
    "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999",
    "2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869",
];
/// The pass start of every scenario.
const START_UTC: &str = "2019-10-24T18:30:00Z";
/// The tumble rate relative to the orbital frame is drawn from this range [deg/s].
const RATE_RANGE_DPS: std::ops::Range<f64> = 2.0..10.0;
/// The seed's magnetometer bias [nT] and gyro bias [deg/s].
const SEED_MAG_BIAS_NT: [f64; 3] = [4980.0, -560.0, -4710.0];
const SEED_GYRO_BIAS_DPS: [f64; 3] = [5.94, 1.72, 1.28];
/// The seed's sensor noise: magnetometer [nT] and gyro [deg/s], 1σ per axis.
const MAG_NOISE_NT: f64 = 300.0;
const GYRO_NOISE_DPS: f64 = 0.1;
/// A fit whose residual RMS is below this many noise σ has reached the global minimum.
const GLOBAL_MINIMUM_SIGMA: f64 = 1.1;
/// The EKF runs: the start's attitude error [deg], rate error bound [deg/s], bias error bound
/// [nT], and the bias step (size [nT], time [s]).
const EKF_START_ATTITUDE_ERROR_DEG: f64 = 30.0;
const EKF_START_RATE_ERROR_DPS: f64 = 0.3;
const EKF_START_BIAS_ERROR_NT: f64 = 200.0;
const EKF_STEP_NT: f64 = 2000.0;
const EKF_STEP_AT_S: f64 = 2400.0;
/// The EKF runs' start σ: attitude [deg], rate [deg/s], bias [nT], gyro bias [deg/s].
const EKF_ATTITUDE_SIGMA_DEG: f64 = 30.0;
const EKF_RATE_SIGMA_DPS: f64 = 1.0;
const EKF_BIAS_SIGMA_NT: f64 = 500.0;
const EKF_GYRO_BIAS_SIGMA_DPS: f64 = 10.0;
/// Samples after which the filter is judged (10 min at 1 Hz), and the samples at 20 min and
/// 10 min after the EKF runs' step (50 min).
const SETTLED_FROM_SAMPLE: usize = 600;
const AFTER_20MIN_SAMPLE: usize = 1200;
const AFTER_STEP_SAMPLE: usize = 3000;
/// The trust runs' EKF attitude is judged over the last 20 min [samples].
const LAST_20MIN_SAMPLES: usize = 1200;
/// Every how many samples the smoother's attitude NEES is taken.
const NEES_STRIDE_SAMPLES: usize = 5;
/// Spikes: the fraction of samples hit and their size range [nT].
const SPIKE_FRACTION: f64 = 0.01;
const SPIKE_MIN_NT: f64 = 10_000.0;
const SPIKE_MAX_NT: f64 = 30_000.0;
/// A reading changed by more than this is a spiked one [nT].
const SPIKE_DETECT_NT: f64 = 1.0;
/// The trust runs' bias step: size [nT] at this time [s]; a detection earlier than this before
/// it does not count [s]; its error is judged 10 min after it [sample].
const TRUST_STEP_NT: f64 = 1000.0;
const TRUST_STEP_AT_S: f64 = 1800.0;
const EARLY_DETECTION_S: f64 = -60.0;
const TRUST_AFTER_STEP_SAMPLE: usize = 2400;
/// Time-tag jitter [s] and a gap [s from the start] of the jitter variant.
const JITTER_S: f64 = 0.03;
const GAP_S: [f64; 2] = [1200.0, 1380.0];
/// The coupled variant's control gains (`k_ω` [A·m²·s/T], `k_a` [A·m²/T]) and dipole limit
/// [A·m²], and the torquers' field on the magnetometer: `C` about this on the diagonal
/// [nT per A·m²], ×0.8–1.2, off-diagonal up to ±10 % of it.
const COUPLED_K_OMEGA: f64 = 2.32e4;
const COUPLED_K_A: f64 = 13.4;
const COUPLED_DIPOLE_MAX_AM2: f64 = 0.1;
const COUPLING_NT_PER_AM2: f64 = 60_000.0;
const COUPLING_DIAGONAL_RANGE: std::ops::Range<f64> = 0.8..1.2;
const COUPLING_OFF_DIAGONAL_RANGE: std::ops::Range<f64> = -0.1..0.1;
/// Seeds of the four kinds of run: `seed·SEED_STRIDE + kind·KIND_STRIDE + i`.
const SEED_STRIDE: u64 = 1_000_003;
const KIND_STRIDE: u64 = 10_007;

/// How many runs of each kind, and their passes.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Exact-model runs (NEES, Cramér–Rao, global-minimum rate).
    pub exact_runs: usize,
    /// Runs with model errors (inertia, residual dipole, scale factors).
    pub model_error_runs: usize,
    /// EKF runs from a 30° attitude error with a 2000 nT bias step.
    pub ekf_runs: usize,
    /// Model-error passes through the whole chain in their variants ([`TrustRun`]).
    pub trust_runs: usize,
    /// Pass length [s].
    pub duration_s: f64,
    pub seed: u64,
    /// Sparse logs per cadence (2, 5, 10, 30 and 60 s) under model errors, and as many exact-model
    /// ones per cadence at 2–30 s ([`sparse::cadence_run`], [`sparse::cadence_exact_run`]).
    pub cadence_runs: usize,
    /// Ground passes of 10–25 beacons ([`sparse::beacon_run`]).
    pub beacon_runs: usize,
    /// Days of beacon passes pooled by the multi-pass calibration ([`sparse::day_run`]).
    pub day_runs: usize,
}

/// A random unit vector (uniform on the sphere, by rejection from the cube).
fn random_direction<const N: usize>(rng: &mut ChaCha8Rng) -> [f64; N] {
    loop {
        let v: [f64; N] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 0.1 && n <= 1.0 {
            break v.map(|x| x / n);
        }
    }
}

/// The scenario of one run: the seed's satellite and sensors from a random attitude, tumbling
/// at 2–10 deg/s about a random axis.
pub fn base_scenario(duration_s: f64, rng: &mut ChaCha8Rng, seed: u64) -> Scenario {
    let q: [f64; 4] = random_direction(rng);
    let dir = Vector3::from(random_direction::<3>(rng));
    let rate = dir * rng.random_range(RATE_RANGE_DPS);
    Scenario {
        name: "SIRIUSSAT-1".into(),
        tle: TLE.map(String::from).to_vec(),
        start: START_UTC.into(),
        duration_s,
        sample_s: 1.0,
        inertia_kgm2: Satellite::siriussat1().inertia_kgm2,
        true_inertia_kgm2: None,
        q0: q,
        omega_rel0_dps: [rate.x, rate.y, rate.z],
        mag_bias_nt: SEED_MAG_BIAS_NT,
        gyro_bias_dps: SEED_GYRO_BIAS_DPS,
        mag_noise_nt: MAG_NOISE_NT,
        gyro_noise_dps: GYRO_NOISE_DPS,
        seed,
        residual_dipole_am2: None,
        mag_scale_error: None,
        mag_bias_step: None,
        k_omega: None,
        k_a: None,
        dipole_max_am2: None,
        mag_spikes: None,
        torquer_coupling_nt_per_am2: None,
        time_jitter_s: None,
        gap_s: None,
        mag_bias_drift: None,
    }
}

/// One exact-model or model-error run.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Run {
    pub kind: &'static str,
    pub rate_dps: f64,
    pub seconds: f64,
    pub residual_rms_nt: f64,
    pub global_minimum: bool,
    pub attitude_rms_deg: f64,
    pub attitude_sigma_deg: f64,
    pub initial_attitude_deg: f64,
    pub crb_initial_attitude_deg: f64,
    pub mag_bias_error_nt: [f64; 3],
    pub crb_mag_bias_nt: [f64; 3],
    pub gyro_bias_error_dps: [f64; 3],
    pub nees: f64,
    pub estimated: Vec<String>,
    pub error: Option<String>,
    /// The scenario of a run that missed the global minimum, to replay it with `magops simulate`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<Scenario>,
}

impl Run {
    /// A run that failed with `e`.
    fn failed(kind: &'static str, e: &Error) -> Self {
        Self {
            kind,
            error: Some(e.to_string()),
            ..Self::default()
        }
    }
}

/// Root mean square, `√(Σx²/n)` (0 for no values).
pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// `mean(x)` over `max(n, 1)` values.
fn mean(v: impl Iterator<Item = f64>, n: usize) -> f64 {
    v.sum::<f64>() / n.max(1) as f64
}

/// The largest of the values, at least 0; NaN where any is NaN (`f64::max` would drop it, and
/// a NaN figure would then meet every "at most" target).
fn worst(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |a: f64, b| {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    })
}

/// NEES per degree of freedom of the nine state-and-bias parameters, `eᵀP⁻¹e/9`, with
/// `e = [δθ, δΩ, δΔB]` (NaN where `P` is not positive definite).
fn nees9(
    e_att: &Vector3<f64>,
    e_w: &Vector3<f64>,
    e_b: &Vector3<f64>,
    covariance: DMatrix<f64>,
) -> (DVector<f64>, f64) {
    let err = DVector::from_iterator(9, e_att.iter().chain(e_w.iter()).chain(e_b.iter()).copied());
    let nees = covariance
        .cholesky()
        .map(|c| err.dot(&c.solve(&err)) / 9.0)
        .unwrap_or(f64::NAN);
    (err, nees)
}

/// RMS over samples `from..` of the attitude error of `qs` against the truth [deg].
fn attitude_rms(qs: &[[f64; 4]], sim: &Simulation, from: usize) -> f64 {
    let v: Vec<f64> = (from..qs.len().min(sim.truth.len()))
        .map(|k| attitude_error_rad(&Quat::from(qs[k]), &Quat::from(sim.truth[k].q)).to_degrees())
        .collect();
    rms(&v)
}

/// The largest per-axis error of the bias `b` against the truth at sample k [nT].
fn bias_error(b: [f64; 3], sim: &Simulation, k: usize) -> f64 {
    (Vector3::from(b) - Vector3::from(sim.truth[k].mag_bias_nt)).amax()
}

/// The gyro-bias error against the scenario's (NaN where there is no estimate) [deg/s].
fn gyro_error(estimate: Option<Vector3<f64>>, sc: &Scenario) -> [f64; 3] {
    let g = estimate
        .map(|g| g - Vector3::from(sc.gyro_bias_dps))
        .unwrap_or_else(|| Vector3::repeat(f64::NAN));
    [g.x, g.y, g.z]
}

/// An exact-model run: scalar calibration and the batch on the simulator's own model, against
/// the truth and the Cramér–Rao bound.
pub fn exact_run(sc: &Scenario, now_s: &(dyn Fn() -> f64 + Sync)) -> Result<Run> {
    exact_run_on(sc, true, now_s)
}

/// [`exact_run`], with the gyro columns dropped from the log where `gyro` is false (the batch
/// then starts its rate without the gyro).
pub fn exact_run_on(sc: &Scenario, gyro: bool, now_s: &(dyn Fn() -> f64 + Sync)) -> Result<Run> {
    let mut sim = simulate(sc)?;
    if !gyro {
        sim.telemetry = sparse::without_gyro(&sim.telemetry);
    }
    let pass = Pass::new(&sim.telemetry, &sim.tle)?;
    let j = Matrix3::from_fn(|i, k| sc.inertia_kgm2[i][k]);
    let t = now_s();
    let (meas, refs) = pass.calibration_pairs();
    let cal = calibrate(&meas, &refs, false)?;
    let b = reconstruct(&pass, &j, &cal, &BatchOptions::default())?;
    let seconds = now_s() - t;
    let truth0 = &sim.truth[0];
    let q_true = Quat::from(truth0.q);
    let w_true = Vector3::from(truth0.omega_abs_dps).map(f64::to_radians);
    let bias_true = Vector3::from(sc.mag_bias_nt);
    let e = rotation_between(&b.q0, &q_true);
    let (err, nees) = nees9(
        &e,
        &(w_true - b.omega0_abs_rad_s),
        &(bias_true - b.mag_bias_nt),
        b.covariance.clone(),
    );
    let crb = fisher_information(&pass, &j, &q_true, &w_true, &bias_true, sc.mag_noise_nt)?
        .cholesky()
        .map(|c| c.inverse())
        .ok_or_else(|| Error::NotObservable {
            what: "Cramér–Rao bound",
            reason: "singular Fisher information".into(),
        })?;
    let att: Vec<f64> = b
        .states
        .iter()
        .zip(&sim.truth)
        .map(|(s, t)| attitude_error_rad(&s.q, &Quat::from(t.q)).to_degrees())
        .collect();
    Ok(Run {
        kind: "exact",
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        seconds,
        residual_rms_nt: b.residual_rms_nt,
        global_minimum: b.residual_rms_nt < GLOBAL_MINIMUM_SIGMA * sc.mag_noise_nt,
        attitude_rms_deg: rms(&att),
        attitude_sigma_deg: b.attitude_sigma_rad.to_degrees(),
        initial_attitude_deg: e.norm().to_degrees(),
        crb_initial_attitude_deg: (crb[(0, 0)] + crb[(1, 1)] + crb[(2, 2)])
            .sqrt()
            .to_degrees(),
        mag_bias_error_nt: [err[6], err[7], err[8]],
        crb_mag_bias_nt: [crb[(6, 6)].sqrt(), crb[(7, 7)].sqrt(), crb[(8, 8)].sqrt()],
        gyro_bias_error_dps: gyro_error(gyro_bias(&pass, &b).map(|g| g.0), sc),
        nees,
        estimated: b.parameter_names.clone(),
        error: None,
        scenario: (b.residual_rms_nt >= GLOBAL_MINIMUM_SIGMA * sc.mag_noise_nt).then(|| sc.clone()),
    })
}

/// The whole chain (`pipeline::run`) on a simulated pass, with SiriusSat-1's parameters.
fn chain(sim: &Simulation) -> Result<FullReport> {
    pipeline::run(
        &sim.telemetry,
        &sim.tle,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )?
    .try_into()
}

/// A model-error run: the scenario with model errors added, through the whole chain.
pub fn model_error_run(
    mut sc: Scenario,
    rng: &mut ChaCha8Rng,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<Run> {
    add_model_errors(&mut sc, rng);
    let sim = simulate(&sc)?;
    let t = now_s();
    let report = chain(&sim)?;
    let seconds = now_s() - t;
    let bias = Vector3::from(report.batch.mag_bias_nt) - Vector3::from(sc.mag_bias_nt);
    Ok(Run {
        kind: "model_errors",
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        seconds,
        residual_rms_nt: report.batch.residual_rms_nt,
        global_minimum: report.batch.residual_rms_nt < GLOBAL_MINIMUM_SIGMA * sc.mag_noise_nt,
        attitude_rms_deg: attitude_rms(&report.series.batch_q, &sim, 0),
        attitude_sigma_deg: report.batch.attitude_sigma_deg,
        mag_bias_error_nt: [bias.x, bias.y, bias.z],
        gyro_bias_error_dps: gyro_error(report.gyro_bias_dps.map(Vector3::from), &sc),
        estimated: report.batch.estimated.clone(),
        scenario: (report.batch.residual_rms_nt >= GLOBAL_MINIMUM_SIGMA * sc.mag_noise_nt)
            .then_some(sc),
        ..Run::default()
    })
}

/// An EKF run: the magnetometer-only filter from a 30° attitude error with a 2000 nT bias step
/// at 40 min.
#[derive(Debug, Clone, Serialize)]
pub struct EkfRun {
    pub attitude_after_20min_deg: f64,
    pub bias_after_20min_nt: f64,
    pub bias_10min_after_step_nt: f64,
    pub filter_attitude_rms_deg: f64,
    pub smoother_attitude_rms_deg: f64,
    pub seconds: f64,
}

/// One [`EkfRun`].
pub fn ekf_run(
    mut sc: Scenario,
    rng: &mut ChaCha8Rng,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<EkfRun> {
    sc.mag_bias_step = Some(BiasStep {
        at_s: EKF_STEP_AT_S,
        delta_nt: [
            EKF_STEP_NT * rng.random_range(-1.0f64..1.0).signum(),
            0.0,
            0.0,
        ],
    });
    let sim = simulate(&sc)?;
    let pass = Pass::new(&sim.telemetry, &sim.tle)?;
    let t0 = &sim.truth[0];
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let initial = Initial {
        q: quat_mul(
            &quat_exp(&(axis * EKF_START_ATTITUDE_ERROR_DEG.to_radians())),
            &Quat::from(t0.q),
        ),
        omega_abs_rad_s: Vector3::from(t0.omega_abs_dps).map(|w| {
            (w + rng.random_range(-EKF_START_RATE_ERROR_DPS..EKF_START_RATE_ERROR_DPS)).to_radians()
        }),
        mag_bias_nt: Vector3::from(sc.mag_bias_nt)
            + Vector3::from_fn(|_, _| {
                rng.random_range(-EKF_START_BIAS_ERROR_NT..EKF_START_BIAS_ERROR_NT)
            }),
        gyro_bias_rad_s: Vector3::zeros(),
        attitude_sigma_rad: EKF_ATTITUDE_SIGMA_DEG.to_radians(),
        rate_sigma_rad_s: EKF_RATE_SIGMA_DPS.to_radians(),
        bias_sigma_nt: EKF_BIAS_SIGMA_NT,
        gyro_bias_sigma_rad_s: EKF_GYRO_BIAS_SIGMA_DPS.to_radians(),
    };
    let t = now_s();
    let out = filter_magnetometer(
        &pass,
        &FilterModel::nominal(Inertia::from_rows(&sc.inertia_kgm2)?),
        &initial,
        &Tuning::default(),
    )?;
    let seconds = now_s() - t;
    let att = |s: &[Estimate], k: usize| {
        attitude_error_rad(&s[k].q, &Quat::from(sim.truth[k].q)).to_degrees()
    };
    let bias = |s: &[Estimate], k: usize| {
        (s[k].mag_bias_nt - Vector3::from(sim.truth[k].mag_bias_nt)).amax()
    };
    let n = pass.len();
    let f: Vec<f64> = (SETTLED_FROM_SAMPLE..n)
        .map(|k| att(&out.filtered, k))
        .collect();
    let s: Vec<f64> = (SETTLED_FROM_SAMPLE..n)
        .map(|k| att(&out.smoothed, k))
        .collect();
    Ok(EkfRun {
        attitude_after_20min_deg: att(&out.filtered, AFTER_20MIN_SAMPLE.min(n - 1)),
        bias_after_20min_nt: bias(&out.filtered, AFTER_20MIN_SAMPLE.min(n - 1)),
        bias_10min_after_step_nt: bias(&out.filtered, AFTER_STEP_SAMPLE.min(n - 1)),
        filter_attitude_rms_deg: rms(&f),
        smoother_attitude_rms_deg: rms(&s),
        seconds,
    })
}

/// One model-error pass run through the whole chain in its variants: as it is, with spikes,
/// with a 1000 nT bias step at 30 min, with time-tag jitter and a 3-minute gap, and under
/// on-board control with the torquers' field on the magnetometer.
#[derive(Debug, Clone, Serialize, Default)]
pub struct TrustRun {
    pub rate_dps: f64,
    /// Model errors, no spikes.
    pub batch_bias_error_nt: f64,
    pub batch_attitude_rms_deg: f64,
    pub batch_nees: f64,
    pub ekf_final_bias_error_nt: f64,
    pub ekf_final_bias_nees: f64,
    pub ekf_attitude_rms_last20_deg: f64,
    pub smoother_attitude_nees: f64,
    pub false_steps: usize,
    pub verdict: String,
    pub refusals: usize,
    pub seconds: f64,
    /// With 1 % spikes of 10–30 µT.
    pub spikes_batch_bias_error_nt: f64,
    pub spikes_batch_attitude_rms_deg: f64,
    pub spikes_ekf_final_bias_error_nt: f64,
    pub spikes_outliers: usize,
    pub spikes_injected: usize,
    /// With a 1000 nT step at 1800 s.
    pub step_found_after_s: Option<f64>,
    pub step_ekf_bias_error_10min_nt: f64,
    pub step_ekf_final_bias_error_nt: f64,
    pub step_uplink_bias_error_nt: f64,
    pub step_verdict: String,
    /// Why a found step could not be modelled, if it could not.
    pub step_model_failure: Option<String>,
    /// With 30 ms jitter and a 180 s gap.
    pub jitter_batch_bias_error_nt: f64,
    pub jitter_batch_attitude_rms_deg: f64,
    /// Control on board, coupling C of about 60 000 nT per A·m².
    pub coupling_batch_bias_error_nt: f64,
    pub coupling_batch_attitude_rms_deg: f64,
    pub coupling_c_error_nt_per_am2: f64,
    pub coupling_c_sigma_nt_per_am2: f64,
    pub coupling_ekf_final_bias_error_nt: f64,
    pub coupling_peak_field_nt: f64,
    pub error: Option<String>,
}

/// The scenario simulated and run through the whole chain.
fn run_chain(sc: &Scenario) -> Result<(Simulation, FullReport)> {
    let sim = simulate(sc)?;
    let report = chain(&sim)?;
    Ok((sim, report))
}

/// NEES per dof of the batch's nine state-and-bias parameters against the truth, `eᵀP⁻¹e/9`
/// with `P` the batch's covariance, in the frame the batch estimated them (the bias corrected by
/// the calibration's `(I + D)⁻¹` where its scale was applied).
fn batch_nees(r: &FullReport, sc: &Scenario, sim: &Simulation) -> f64 {
    let m = r
        .calibration
        .full
        .as_ref()
        .filter(|_| r.calibration.scale_applied)
        .map(|f| Matrix3::from_fn(|i, j| f.scale_matrix[i][j]) + Matrix3::identity())
        .unwrap_or_else(Matrix3::identity);
    let lu = m.lu();
    let bias_true = lu
        .solve(&Vector3::from(sc.mag_bias_nt))
        .unwrap_or_else(Vector3::zeros);
    let bias_est = lu
        .solve(&Vector3::from(r.batch.mag_bias_nt))
        .unwrap_or_else(Vector3::zeros);
    let e_att = rotation_between(&Quat::from(r.batch.initial_q), &Quat::from(sim.truth[0].q));
    let e_w = Vector3::from(sim.truth[0].omega_abs_dps).map(f64::to_radians)
        - Vector3::from(r.batch.initial_omega_abs_dps).map(f64::to_radians);
    let cov = DMatrix::from_fn(9, 9, |i, j| r.batch.covariance[i][j]);
    nees9(&e_att, &e_w, &(bias_true - bias_est), cov).1
}

/// One [`TrustRun`].
pub fn trust_run(
    sc: Scenario,
    rng: &mut ChaCha8Rng,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<TrustRun> {
    let mut sc = sc;
    add_model_errors(&mut sc, rng);
    let mut out = TrustRun {
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        ..TrustRun::default()
    };
    let t = now_s();
    let (sim, r) = run_chain(&sc)?;
    out.seconds = now_s() - t;
    let n = sim.truth.len();
    let last = n - 1;
    out.batch_bias_error_nt = bias_error(r.batch.mag_bias_nt, &sim, 0);
    out.batch_attitude_rms_deg = attitude_rms(&r.series.batch_q, &sim, 0);
    out.batch_nees = batch_nees(&r, &sc, &sim);
    let e = Vector3::from(r.ekf.final_mag_bias_nt) - Vector3::from(sim.truth[last].mag_bias_nt);
    out.ekf_final_bias_error_nt = e.amax();
    out.ekf_final_bias_nees = (0..3)
        .map(|i| (e[i] / r.ekf.final_mag_bias_sigma_nt[i]).powi(2))
        .sum::<f64>()
        / 3.0;
    out.ekf_attitude_rms_last20_deg =
        attitude_rms(&r.series.ekf_q, &sim, n.saturating_sub(LAST_20MIN_SAMPLES));
    // Smoother attitude NEES per axis over the pass after the first 10 minutes: the error
    // `δθ` of `q_true = δq(δθ) ⊗ q̂` against the smoother's per-axis σ.
    let mut nees = Vec::new();
    for k in (SETTLED_FROM_SAMPLE..n).step_by(NEES_STRIDE_SAMPLES) {
        let d = rotation_between(
            &Quat::from(r.series.smoother_q[k]),
            &Quat::from(sim.truth[k].q),
        );
        let s = r.series.smoother_attitude_sigma_deg[k];
        nees.push(
            (0..3)
                .map(|i| (d[i] / s[i].to_radians()).powi(2))
                .sum::<f64>()
                / 3.0,
        );
    }
    out.smoother_attitude_nees = nees.iter().sum::<f64>() / nees.len().max(1) as f64;
    out.false_steps = r.ekf.bias_steps_at.len() + r.ekf.gyro_variant_bias_steps_at.len();
    out.verdict = r.consistency.verdict.clone();
    out.refusals = r.uplink.refusals.len();

    let mut spiky = sc.clone();
    spiky.mag_spikes = Some(Spikes {
        fraction: SPIKE_FRACTION,
        min_nt: SPIKE_MIN_NT,
        max_nt: SPIKE_MAX_NT,
    });
    let (sim_s, rs) = run_chain(&spiky)?;
    out.spikes_batch_bias_error_nt = bias_error(rs.batch.mag_bias_nt, &sim_s, 0);
    out.spikes_batch_attitude_rms_deg = attitude_rms(&rs.series.batch_q, &sim_s, 0);
    out.spikes_ekf_final_bias_error_nt = bias_error(rs.ekf.final_mag_bias_nt, &sim_s, last);
    out.spikes_outliers = rs.outliers.count;
    out.spikes_injected = sim_s
        .telemetry
        .samples
        .iter()
        .zip(&sim.telemetry.samples)
        .filter(|(a, b)| {
            (0..3).any(|i| {
                (a.mag_nt[i].unwrap_or(0.0) - b.mag_nt[i].unwrap_or(0.0)).abs() > SPIKE_DETECT_NT
            })
        })
        .count();

    let mut stepped = sc.clone();
    stepped.mag_bias_step = Some(BiasStep {
        at_s: TRUST_STEP_AT_S,
        delta_nt: [
            TRUST_STEP_NT * rng.random_range(-1.0f64..1.0).signum(),
            0.0,
            0.0,
        ],
    });
    let (sim_b, rb) = run_chain(&stepped)?;
    let start = crate::time::parse_utc(&sc.start)?;
    out.step_found_after_s = rb
        .ekf
        .bias_steps_at
        .iter()
        .filter_map(|t| crate::time::parse_utc(t).ok())
        .map(|t| crate::time::seconds_between(&start, &t) - TRUST_STEP_AT_S)
        .find(|dt| *dt >= EARLY_DETECTION_S);
    let k10 = TRUST_AFTER_STEP_SAMPLE.min(last);
    out.step_ekf_bias_error_10min_nt = bias_error(rb.series.ekf_mag_bias_nt[k10], &sim_b, k10);
    out.step_ekf_final_bias_error_nt = bias_error(rb.ekf.final_mag_bias_nt, &sim_b, last);
    out.step_uplink_bias_error_nt = bias_error(rb.uplink.mag_bias_nt, &sim_b, last);
    out.step_verdict = rb.consistency.verdict.clone();
    out.step_model_failure = rb.unobservable.get("bias_step_model").cloned();

    let mut jittery = sc.clone();
    jittery.time_jitter_s = Some(JITTER_S);
    jittery.gap_s = Some(GAP_S);
    let (sim_j, rj) = run_chain(&jittery)?;
    out.jitter_batch_bias_error_nt = bias_error(rj.batch.mag_bias_nt, &sim_j, 0);
    out.jitter_batch_attitude_rms_deg = attitude_rms(&rj.series.batch_q, &sim_j, 0);

    let mut coupled = sc.clone();
    coupled.k_omega = Some(COUPLED_K_OMEGA);
    coupled.k_a = Some(COUPLED_K_A);
    coupled.dipole_max_am2 = Some(COUPLED_DIPOLE_MAX_AM2);
    let c = COUPLING_NT_PER_AM2;
    let coupling = Matrix3::from_fn(|i, j| {
        if i == j {
            c * rng.random_range(COUPLING_DIAGONAL_RANGE)
        } else {
            c * rng.random_range(COUPLING_OFF_DIAGONAL_RANGE)
        }
    });
    coupled.torquer_coupling_nt_per_am2 = Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| coupling[(i, j)])
    }));
    let (sim_c, rc) = run_chain(&coupled)?;
    out.coupling_batch_bias_error_nt = bias_error(rc.batch.mag_bias_nt, &sim_c, 0);
    out.coupling_batch_attitude_rms_deg = attitude_rms(&rc.series.batch_q, &sim_c, 0);
    out.coupling_ekf_final_bias_error_nt = bias_error(rc.ekf.final_mag_bias_nt, &sim_c, last);
    out.coupling_peak_field_nt = sim_c
        .telemetry
        .samples
        .iter()
        .filter_map(|s| {
            Some(Vector3::new(
                s.dipole_am2[0]?,
                s.dipole_am2[1]?,
                s.dipole_am2[2]?,
            ))
        })
        .map(|d| (coupling * d).norm())
        .fold(0.0, f64::max);
    if let (Some(est), Some(sig)) = (
        rc.batch.coupling_nt_per_am2,
        rc.batch.coupling_sigma_nt_per_am2,
    ) {
        let est = Matrix3::from_fn(|i, j| est[i][j]);
        out.coupling_c_error_nt_per_am2 = (est - coupling).amax();
        out.coupling_c_sigma_nt_per_am2 = sig.iter().flatten().cloned().fold(0.0, f64::max);
    } else {
        out.coupling_c_error_nt_per_am2 = f64::NAN;
    }
    Ok(out)
}

/// `f(0..n)` on `workers` scoped threads, in index order.
pub fn parallel<T: Send, F: Fn(usize) -> T + Sync>(workers: usize, n: usize, f: F) -> Vec<T> {
    let workers = workers.max(1).min(n.max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = f(i);
                results
                    .lock()
                    .expect("no panics hold the lock")
                    .push((i, r));
            });
        }
    });
    let mut v = results.into_inner().expect("threads joined");
    v.sort_by_key(|(i, _)| *i);
    v.into_iter().map(|(_, r)| r).collect()
}

/// Every run of a [`Plan`].
#[derive(Debug, Clone)]
pub struct Runs {
    pub exact: Vec<Run>,
    pub model_errors: Vec<Run>,
    /// Failed EKF runs hold their error.
    pub ekf: Vec<std::result::Result<EkfRun, String>>,
    pub trust: Vec<TrustRun>,
    /// Sparse logs, beacon passes and days of beacons.
    pub sparse: SparseRuns,
}

/// Runs the plan on `workers` threads. Run `i` of kind `k` (1 exact, 2 model errors, 3 EKF,
/// 4 trust) has the seed `seed·1 000 003 + k·10 007 + i`; the sparse cases (kinds 5–8) add
/// `c·1000` for cadence `c` ([`sparse::run_sparse`]).
pub fn run_all(plan: &Plan, workers: usize, now_s: &(dyn Fn() -> f64 + Sync)) -> Runs {
    let scenario = |kind: u64, i: usize| {
        let seed = plan.seed * SEED_STRIDE + kind * KIND_STRIDE + i as u64;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (base_scenario(plan.duration_s, &mut rng, seed), rng)
    };
    let exact = parallel(workers, plan.exact_runs, |i| {
        exact_run(&scenario(1, i).0, now_s).unwrap_or_else(|e| Run::failed("exact", &e))
    });
    let model_errors = parallel(workers, plan.model_error_runs, |i| {
        let (sc, mut rng) = scenario(2, i);
        model_error_run(sc, &mut rng, now_s).unwrap_or_else(|e| Run::failed("model_errors", &e))
    });
    let ekf = parallel(workers, plan.ekf_runs, |i| {
        let (sc, mut rng) = scenario(3, i);
        ekf_run(sc, &mut rng, now_s).map_err(|e| e.to_string())
    });
    let trust = parallel(workers, plan.trust_runs, |i| {
        let (sc, mut rng) = scenario(4, i);
        trust_run(sc, &mut rng, now_s).unwrap_or_else(|e| TrustRun {
            error: Some(e.to_string()),
            ..TrustRun::default()
        })
    });
    let sparse = sparse::run_sparse(
        plan.seed,
        plan.cadence_runs,
        plan.beacon_runs,
        plan.day_runs,
        workers,
        now_s,
    );
    Runs {
        exact,
        model_errors,
        ekf,
        trust,
        sparse,
    }
}

/// The exact-model runs in figures (over the runs at the global minimum where said).
#[derive(Debug, Clone, Serialize)]
pub struct ExactSummary {
    pub runs: usize,
    pub global_minimum: usize,
    /// At the global minimum: the initial attitude error RMS and its Cramér–Rao bound [deg].
    pub initial_attitude_rms_deg: f64,
    pub crb_initial_attitude_deg: f64,
    /// At the global minimum: the bias error RMS and its Cramér–Rao bound per axis [nT].
    pub mag_bias_rms_nt: [f64; 3],
    pub crb_mag_bias_nt: [f64; 3],
    /// At the global minimum: mean NEES per parameter.
    pub mean_nees: f64,
    pub attitude_rms_mean_deg: f64,
    pub attitude_rms_worst_deg: f64,
    pub gyro_bias_worst_dps: f64,
    /// Over the runs that did not fail [s].
    pub seconds_mean: f64,
    pub seconds_worst: f64,
}

/// The model-error runs in figures (over the runs that did not fail).
#[derive(Debug, Clone, Serialize)]
pub struct ModelErrorSummary {
    pub runs: usize,
    pub attitude_rms_mean_deg: f64,
    pub attitude_rms_worst_deg: f64,
    pub mag_bias_worst_nt: f64,
    pub gyro_bias_worst_dps: f64,
    pub residual_rms_worst_nt: f64,
    /// Runs that estimated extras besides the nine state-and-bias parameters.
    pub with_extras: usize,
    pub ok: usize,
}

/// The EKF runs in figures (over the runs that did not fail).
#[derive(Debug, Clone, Serialize)]
pub struct EkfSummary {
    pub runs: usize,
    pub attitude_after_20min_worst_deg: f64,
    pub bias_after_20min_worst_nt: f64,
    pub bias_10min_after_step_worst_nt: f64,
    pub filter_attitude_rms_mean_deg: f64,
    pub smoother_attitude_rms_mean_deg: f64,
    pub smoother_better: usize,
    pub ok: usize,
}

/// The ok runs of `runs`.
fn ok_runs(runs: &[Run]) -> Vec<&Run> {
    runs.iter().filter(|r| r.error.is_none()).collect()
}

/// The exact-model summary, None where every run failed.
pub fn exact_summary(exact: &[Run]) -> Option<ExactSummary> {
    let ex = ok_runs(exact);
    if ex.is_empty() {
        return None;
    }
    let at_min: Vec<&Run> = ex.iter().copied().filter(|r| r.global_minimum).collect();
    let of = |f: &dyn Fn(&Run) -> f64| at_min.iter().map(|r| f(r)).collect::<Vec<_>>();
    let secs: Vec<f64> = ex.iter().map(|r| r.seconds).collect();
    Some(ExactSummary {
        runs: exact.len(),
        global_minimum: exact.iter().filter(|r| r.global_minimum).count(),
        initial_attitude_rms_deg: rms(&of(&|r| r.initial_attitude_deg)),
        crb_initial_attitude_deg: rms(&of(&|r| r.crb_initial_attitude_deg)),
        mag_bias_rms_nt: std::array::from_fn(|i| rms(&of(&|r| r.mag_bias_error_nt[i]))),
        crb_mag_bias_nt: std::array::from_fn(|i| rms(&of(&|r| r.crb_mag_bias_nt[i]))),
        mean_nees: mean(at_min.iter().map(|r| r.nees), at_min.len()),
        attitude_rms_mean_deg: mean(at_min.iter().map(|r| r.attitude_rms_deg), at_min.len()),
        attitude_rms_worst_deg: worst(at_min.iter().map(|r| r.attitude_rms_deg)),
        gyro_bias_worst_dps: worst(
            at_min
                .iter()
                .flat_map(|r| r.gyro_bias_error_dps)
                .map(f64::abs),
        ),
        seconds_mean: secs.iter().sum::<f64>() / secs.len() as f64,
        seconds_worst: worst(secs.iter().copied()),
    })
}

/// The model-error summary, None where every run failed.
pub fn model_error_summary(model: &[Run]) -> Option<ModelErrorSummary> {
    let me = ok_runs(model);
    if me.is_empty() {
        return None;
    }
    Some(ModelErrorSummary {
        runs: model.len(),
        attitude_rms_mean_deg: me.iter().map(|r| r.attitude_rms_deg).sum::<f64>() / me.len() as f64,
        attitude_rms_worst_deg: worst(me.iter().map(|r| r.attitude_rms_deg)),
        mag_bias_worst_nt: worst(me.iter().flat_map(|r| r.mag_bias_error_nt).map(f64::abs)),
        gyro_bias_worst_dps: worst(me.iter().flat_map(|r| r.gyro_bias_error_dps).map(f64::abs)),
        residual_rms_worst_nt: worst(me.iter().map(|r| r.residual_rms_nt)),
        with_extras: me.iter().filter(|r| r.estimated.len() > 9).count(),
        ok: me.len(),
    })
}

/// The EKF runs that did not fail.
pub fn ekf_ok(ekf: &[std::result::Result<EkfRun, String>]) -> Vec<&EkfRun> {
    ekf.iter().filter_map(|r| r.as_ref().ok()).collect()
}

/// The EKF summary, None where every run failed.
pub fn ekf_summary(ekf: &[std::result::Result<EkfRun, String>]) -> Option<EkfSummary> {
    let ok = ekf_ok(ekf);
    if ok.is_empty() {
        return None;
    }
    Some(EkfSummary {
        runs: ekf.len(),
        attitude_after_20min_worst_deg: worst(ok.iter().map(|r| r.attitude_after_20min_deg)),
        bias_after_20min_worst_nt: worst(ok.iter().map(|r| r.bias_after_20min_nt)),
        bias_10min_after_step_worst_nt: worst(ok.iter().map(|r| r.bias_10min_after_step_nt)),
        filter_attitude_rms_mean_deg: ok.iter().map(|r| r.filter_attitude_rms_deg).sum::<f64>()
            / ok.len() as f64,
        smoother_attitude_rms_mean_deg: ok.iter().map(|r| r.smoother_attitude_rms_deg).sum::<f64>()
            / ok.len() as f64,
        smoother_better: ok
            .iter()
            .filter(|r| r.smoother_attitude_rms_deg < r.filter_attitude_rms_deg)
            .count(),
        ok: ok.len(),
    })
}

/// The errors of the runs that failed, exact, model-error and EKF runs in that order.
pub fn failures(runs: &Runs) -> Vec<String> {
    runs.exact
        .iter()
        .chain(&runs.model_errors)
        .filter_map(|r| r.error.clone())
        .chain(runs.ekf.iter().filter_map(|r| r.as_ref().err().cloned()))
        .collect()
}

/// What a trust figure must meet.
#[derive(Debug, Clone, Copy, Serialize)]
pub enum Target {
    /// At most this.
    AtMost(f64),
    /// At least this.
    AtLeast(f64),
    /// Within this range (both ends included).
    Within(f64, f64),
}

/// One row of the trust table: a figure over the passes, its target, met or not, and how the
/// value is written (decimals, unit).
#[derive(Debug, Clone, Serialize)]
pub struct TrustRow {
    pub what: &'static str,
    pub value: f64,
    pub target: Target,
    pub digits: usize,
    pub unit: &'static str,
    pub met: bool,
}

/// The trust runs in figures.
#[derive(Debug, Clone, Serialize)]
pub struct TrustSummary {
    pub passes: usize,
    pub failed: usize,
    pub rows: Vec<TrustRow>,
    /// Every target met.
    pub all_met: bool,
    pub spikes_outliers: usize,
    pub spikes_injected: usize,
    /// Passes whose verdict was `consistent`: clean, and with a step.
    pub consistent_clean: usize,
    pub consistent_step: usize,
    pub coupling_peak_field_worst_nt: f64,
    pub coupling_c_error_worst_nt_per_am2: f64,
    pub coupling_c_sigma_worst_nt_per_am2: f64,
    pub coupling_ekf_final_bias_error_worst_nt: f64,
    pub seconds_mean: f64,
    pub seconds_worst: f64,
    pub failures: Vec<String>,
}

/// A ratio's denominator floor, against division by zero.
const RATIO_FLOOR: f64 = 1e-9;
/// The spike ratios' floors: errors below these are at the noise either way [nT].
const SPIKE_BATCH_FLOOR_NT: f64 = 10.0;
const SPIKE_EKF_FLOOR_NT: f64 = 20.0;
/// The mean NEES per degree of freedom an honest covariance gives over a few passes.
const NEES_RANGE: (f64, f64) = (0.3, 3.0);

/// How a trust figure is taken from the passes.
enum Figure {
    /// The largest over the passes.
    Worst(fn(&TrustRun) -> f64),
    /// The sum over the passes.
    Sum(fn(&TrustRun) -> f64),
    /// The mean over the passes.
    Mean(fn(&TrustRun) -> f64),
    /// The largest ratio `a/max(b, 1e-9)` over the passes.
    WorstRatio(fn(&TrustRun) -> f64, fn(&TrustRun) -> f64),
}

/// The trust table: what, how, target, decimals, unit.
fn trust_rows() -> Vec<(&'static str, Figure, Target, usize, &'static str)> {
    use Figure::*;
    use Target::*;
    let nees = Within(NEES_RANGE.0, NEES_RANGE.1);
    vec![
        (
            "batch bias error",
            Worst(|r| r.batch_bias_error_nt),
            AtMost(50.0),
            1,
            " nT",
        ),
        (
            "batch attitude RMS",
            Worst(|r| r.batch_attitude_rms_deg),
            AtMost(0.3),
            3,
            "°",
        ),
        (
            "EKF final bias error",
            Worst(|r| r.ekf_final_bias_error_nt),
            AtMost(100.0),
            1,
            " nT",
        ),
        (
            "EKF attitude RMS, last 20 min",
            Worst(|r| r.ekf_attitude_rms_last20_deg),
            AtMost(1.0),
            3,
            "°",
        ),
        (
            "false bias steps (all passes)",
            Sum(|r| r.false_steps as f64),
            AtMost(0.0),
            0,
            "",
        ),
        (
            "mean NEES per dof, batch (9 parameters)",
            Mean(|r| r.batch_nees),
            nees,
            2,
            "",
        ),
        (
            "mean NEES per dof, EKF final bias",
            Mean(|r| r.ekf_final_bias_nees),
            nees,
            2,
            "",
        ),
        (
            "mean NEES per dof, smoother attitude",
            Mean(|r| r.smoother_attitude_nees),
            nees,
            2,
            "",
        ),
        (
            "spikes: batch bias error / without spikes (floor 10 nT)",
            WorstRatio(
                |r| r.spikes_batch_bias_error_nt.max(SPIKE_BATCH_FLOOR_NT),
                |r| r.batch_bias_error_nt.max(SPIKE_BATCH_FLOOR_NT),
            ),
            AtMost(1.5),
            2,
            "×",
        ),
        (
            "spikes: batch attitude RMS / without spikes",
            WorstRatio(
                |r| r.spikes_batch_attitude_rms_deg,
                |r| r.batch_attitude_rms_deg,
            ),
            AtMost(1.5),
            2,
            "×",
        ),
        (
            "spikes: EKF final bias error / without spikes (floor 20 nT)",
            WorstRatio(
                |r| r.spikes_ekf_final_bias_error_nt.max(SPIKE_EKF_FLOOR_NT),
                |r| r.ekf_final_bias_error_nt.max(SPIKE_EKF_FLOOR_NT),
            ),
            AtMost(1.5),
            2,
            "×",
        ),
        (
            "1000 nT step: found after",
            Worst(|r| r.step_found_after_s.unwrap_or(f64::INFINITY)),
            AtMost(300.0),
            0,
            " s",
        ),
        (
            "1000 nT step: EKF bias error 10 min after",
            Worst(|r| r.step_ekf_bias_error_10min_nt),
            AtMost(300.0),
            1,
            " nT",
        ),
        (
            "1000 nT step: uplink bias error",
            Worst(|r| r.step_uplink_bias_error_nt),
            AtMost(100.0),
            1,
            " nT",
        ),
        (
            "jitter 30 ms + 180 s gap: batch bias error",
            Worst(|r| r.jitter_batch_bias_error_nt),
            AtMost(50.0),
            1,
            " nT",
        ),
        (
            "jitter 30 ms + 180 s gap: batch attitude RMS",
            Worst(|r| r.jitter_batch_attitude_rms_deg),
            AtMost(0.3),
            3,
            "°",
        ),
        (
            "coupling: batch bias error",
            Worst(|r| r.coupling_batch_bias_error_nt),
            AtMost(50.0),
            1,
            " nT",
        ),
        (
            "coupling: batch attitude RMS",
            Worst(|r| r.coupling_batch_attitude_rms_deg),
            AtMost(0.3),
            3,
            "°",
        ),
    ]
}

/// The trust runs against their targets.
pub fn trust_summary(runs: &[TrustRun]) -> TrustSummary {
    let ok: Vec<&TrustRun> = runs.iter().filter(|r| r.error.is_none()).collect();
    let worst_of = |f: &dyn Fn(&TrustRun) -> f64| worst(ok.iter().map(|r| f(r)));
    let mean_of = |f: &dyn Fn(&TrustRun) -> f64| mean(ok.iter().map(|r| f(r)), ok.len());
    let rows: Vec<TrustRow> = trust_rows()
        .into_iter()
        .map(|(what, figure, target, digits, unit)| {
            let value = match figure {
                Figure::Worst(f) => worst_of(&f),
                Figure::Sum(f) => ok.iter().map(|r| f(r)).sum(),
                Figure::Mean(f) => mean_of(&f),
                Figure::WorstRatio(a, b) => worst(ok.iter().map(|r| a(r) / b(r).max(RATIO_FLOOR))),
            };
            let met = sparse::met(value, target);
            TrustRow {
                what,
                value,
                target,
                digits,
                unit,
                met,
            }
        })
        .collect();
    TrustSummary {
        passes: runs.len(),
        failed: runs.len() - ok.len(),
        all_met: rows.iter().all(|r| r.met),
        rows,
        spikes_outliers: ok.iter().map(|r| r.spikes_outliers).sum(),
        spikes_injected: ok.iter().map(|r| r.spikes_injected).sum(),
        consistent_clean: ok.iter().filter(|r| r.verdict == "consistent").count(),
        consistent_step: ok.iter().filter(|r| r.step_verdict == "consistent").count(),
        coupling_peak_field_worst_nt: worst_of(&|r| r.coupling_peak_field_nt),
        coupling_c_error_worst_nt_per_am2: worst_of(&|r| r.coupling_c_error_nt_per_am2),
        coupling_c_sigma_worst_nt_per_am2: worst_of(&|r| r.coupling_c_sigma_nt_per_am2),
        coupling_ekf_final_bias_error_worst_nt: worst_of(&|r| r.coupling_ekf_final_bias_error_nt),
        seconds_mean: mean_of(&|r| r.seconds),
        seconds_worst: worst_of(&|r| r.seconds),
        failures: runs.iter().filter_map(|r| r.error.clone()).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trust_run() -> TrustRun {
        TrustRun {
            batch_bias_error_nt: 10.0,
            batch_attitude_rms_deg: 0.05,
            batch_nees: 1.0,
            ekf_final_bias_error_nt: 30.0,
            ekf_final_bias_nees: 1.0,
            ekf_attitude_rms_last20_deg: 0.5,
            smoother_attitude_nees: 1.0,
            spikes_batch_bias_error_nt: 10.0,
            spikes_batch_attitude_rms_deg: 0.05,
            spikes_ekf_final_bias_error_nt: 30.0,
            step_found_after_s: Some(100.0),
            step_ekf_bias_error_10min_nt: 50.0,
            step_uplink_bias_error_nt: 20.0,
            jitter_batch_bias_error_nt: 10.0,
            jitter_batch_attitude_rms_deg: 0.05,
            coupling_batch_bias_error_nt: 10.0,
            coupling_batch_attitude_rms_deg: 0.05,
            ..TrustRun::default()
        }
    }

    /// `worst` keeps a NaN wherever it is (the old `fold(0.0, f64::max)` returned 3 here).
    #[test]
    fn the_worst_of_values_with_a_nan_is_nan() {
        assert_eq!(worst([1.0, 3.0, 2.0].into_iter()), 3.0);
        for v in [
            [f64::NAN, 1.0, 3.0],
            [1.0, f64::NAN, 3.0],
            [1.0, 3.0, f64::NAN],
        ] {
            assert!(worst(v.into_iter()).is_nan(), "{v:?}");
        }
        assert!(mean([1.0, f64::NAN].into_iter(), 2).is_nan());
        assert!(rms(&[1.0, f64::NAN]).is_nan());
    }

    /// One pass whose figure is NaN fails that figure's row and the table, whatever the
    /// other passes gave, for every kind of reduction (worst, ratio, mean, sum); the clean
    /// passes meet every row. Fails on the old `worst`, which dropped the NaN.
    #[test]
    fn a_nan_figure_in_one_pass_fails_its_trust_row() {
        let clean = trust_summary(&[trust_run(), trust_run()]);
        assert!(clean.all_met, "{:?}", clean.rows);
        type Poison = (&'static str, fn(&mut TrustRun));
        let cases: [Poison; 5] = [
            ("batch bias error", |r| r.batch_bias_error_nt = f64::NAN),
            ("EKF attitude RMS, last 20 min", |r| {
                r.ekf_attitude_rms_last20_deg = f64::NAN
            }),
            ("spikes: batch attitude RMS / without spikes", |r| {
                r.spikes_batch_attitude_rms_deg = f64::NAN
            }),
            ("mean NEES per dof, batch (9 parameters)", |r| {
                r.batch_nees = f64::NAN
            }),
            ("1000 nT step: found after", |r| r.step_found_after_s = None),
        ];
        for (row, poison) in cases {
            let mut bad = trust_run();
            poison(&mut bad);
            let s = trust_summary(&[trust_run(), bad, trust_run()]);
            let r = s.rows.iter().find(|r| r.what == row).expect(row);
            assert!(!r.met, "{row}: {}", r.value);
            assert!(!s.all_met, "{row}");
            assert_eq!(s.rows.iter().filter(|r| !r.met).count(), 1, "{row}");
        }
    }

    /// The exact-model and EKF summaries keep a NaN too: the bench's `value <= target` checks
    /// are then false.
    #[test]
    fn the_summaries_keep_a_nan() {
        let run = |att: f64| Run {
            global_minimum: true,
            attitude_rms_deg: att,
            ..Run::default()
        };
        let s = exact_summary(&[run(0.01), run(f64::NAN), run(0.02)]).unwrap();
        assert!(s.attitude_rms_worst_deg.is_nan() && s.attitude_rms_mean_deg.is_nan());
        let me = model_error_summary(&[run(0.01), run(f64::NAN)]).unwrap();
        assert!(me.attitude_rms_worst_deg.is_nan());
        let ekf = |bias: f64| {
            Ok(EkfRun {
                attitude_after_20min_deg: 1.0,
                bias_after_20min_nt: bias,
                bias_10min_after_step_nt: 50.0,
                filter_attitude_rms_deg: 1.0,
                smoother_attitude_rms_deg: 0.5,
                seconds: 1.0,
            })
        };
        let e = ekf_summary(&[ekf(60.0), ekf(f64::NAN)]).unwrap();
        assert!(e.bias_after_20min_worst_nt.is_nan());
        assert_eq!(
            ekf_summary(&[ekf(60.0), ekf(70.0)])
                .unwrap()
                .bias_after_20min_worst_nt,
            70.0
        );
    }
}
