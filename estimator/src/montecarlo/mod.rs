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

mod cases;
pub mod sparse;
mod summary;
#[cfg(test)]
mod tests;
mod trust;

pub use cases::{ekf_run, exact_run, exact_run_on, model_error_run, EkfRun};
pub use sparse::{CaseRow, SparseRuns};
pub use summary::{
    ekf_ok, ekf_summary, exact_summary, model_error_summary, EkfSummary, ExactSummary,
    ModelErrorSummary,
};
use trust::batch_nees;
pub use trust::{trust_run, trust_summary, Target, TrustRow, TrustRun, TrustSummary};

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
    /// Sparse logs per cadence (2, 5, 10, 30 and 60 s) under model errors
    /// ([`sparse::cadence_run`]).
    pub cadence_runs: usize,
    /// Exact-model sparse logs per cadence at 2–30 s ([`sparse::cadence_exact_run`]): cheap, so
    /// that a reduced run still has enough of them for a ratio to the Cramér–Rao bound.
    pub exact_cadence_runs: usize,
    /// Ground passes of 10–25 beacons ([`sparse::beacon_run`]).
    pub beacon_runs: usize,
    /// Days of beacon passes pooled by the multi-pass calibration ([`sparse::day_run`]).
    pub day_runs: usize,
    /// With each sparse log, its 1 Hz twin (the same scenario sampled every second) through
    /// the same chain, timed: a sparse log should cost no more than the 1 Hz pass of its span.
    pub twin_1hz: bool,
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
    let sparse = sparse::run_sparse(plan, workers, now_s);
    Runs {
        exact,
        model_errors,
        ekf,
        trust,
        sparse,
    }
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

/// The mean NEES per degree of freedom an honest covariance gives over a few passes.
const NEES_RANGE: (f64, f64) = (0.3, 3.0);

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
