//! `magops bench accuracy`: the Monte Carlo harness of the reconstruction. Simulated passes like
//! the seed's (SiriusSat-1, ISS-like orbit, 60 min at 1 Hz, 300 nT and 0.1 deg/s noise, the
//! seed's biases, tumbling at 2–10 deg/s from random attitudes) are reconstructed with no
//! initial guess and compared with the simulator's truth and with the Cramér–Rao bound.
use anyhow::Result;
use clap::Args;
use estimator::attitude::{attitude_error_rad, Inertia, Quat};
use estimator::calibration::calibrate;
use estimator::ekf::{filter_magnetometer, FilterModel, Initial, Tuning};
use estimator::pipeline::{self, Options, Satellite};
use estimator::reconstruction::{
    fisher_information, gyro_bias, quat_exp, reconstruct, rotation_between, BatchOptions, Pass,
};
use estimator::sim::{simulate, BiasStep, Scenario};
use nalgebra::{DVector, Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct AccuracyArgs {
    /// Exact-model runs (NEES, Cramér–Rao, global-minimum rate).
    #[arg(long, default_value_t = 50)]
    pub exact_runs: usize,
    /// Runs with model errors (inertia, residual dipole, scale factors).
    #[arg(long, default_value_t = 20)]
    pub model_error_runs: usize,
    /// EKF runs from a 30° attitude error with a 2000 nT bias step.
    #[arg(long, default_value_t = 10)]
    pub ekf_runs: usize,
    /// Model-error passes run through the whole chain as they are, with spikes, with a bias
    /// step, with jitter and a gap, and with control and torquer coupling.
    #[arg(long, default_value_t = 20)]
    pub trust_runs: usize,
    /// Exit with an error when a trust target is not met.
    #[arg(long)]
    pub check: bool,
    /// Pass length [s].
    #[arg(long, default_value_t = 3600.0)]
    pub duration_s: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the per-run figures as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

const TLE: [&str; 2] = [
    "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999",
    "2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869",
];

fn base(duration_s: f64, rng: &mut ChaCha8Rng, seed: u64) -> Scenario {
    let q: [f64; 4] = loop {
        let v: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 0.1 && n <= 1.0 {
            break v.map(|x| x / n);
        }
    };
    let dir = loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if v.norm() > 0.1 && v.norm() <= 1.0 {
            break v.normalize();
        }
    };
    let rate = dir * rng.random_range(2.0..10.0);
    Scenario {
        name: "SIRIUSSAT-1".into(),
        tle: TLE.map(String::from).to_vec(),
        start: "2019-10-24T18:30:00Z".into(),
        duration_s,
        sample_s: 1.0,
        inertia_kgm2: Satellite::siriussat1().inertia_kgm2,
        true_inertia_kgm2: None,
        q0: q,
        omega_rel0_dps: [rate.x, rate.y, rate.z],
        mag_bias_nt: [4980.0, -560.0, -4710.0],
        gyro_bias_dps: [5.94, 1.72, 1.28],
        mag_noise_nt: 300.0,
        gyro_noise_dps: 0.1,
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
    }
}

#[derive(Debug, Clone, Serialize, Default)]
struct Run {
    kind: &'static str,
    rate_dps: f64,
    seconds: f64,
    residual_rms_nt: f64,
    global_minimum: bool,
    attitude_rms_deg: f64,
    attitude_sigma_deg: f64,
    initial_attitude_deg: f64,
    crb_initial_attitude_deg: f64,
    mag_bias_error_nt: [f64; 3],
    crb_mag_bias_nt: [f64; 3],
    gyro_bias_error_dps: [f64; 3],
    nees: f64,
    estimated: Vec<String>,
    error: Option<String>,
    /// The scenario of a run that missed the global minimum, to replay it with `magops simulate`.
    #[serde(skip_serializing_if = "Option::is_none")]
    scenario: Option<Scenario>,
}

fn exact_run(sc: &Scenario) -> Result<Run> {
    let sim = simulate(sc)?;
    let pass = Pass::new(&sim.telemetry, &sim.tle)?;
    let j = Matrix3::from_fn(|i, k| sc.inertia_kgm2[i][k]);
    let t = Instant::now();
    let (meas, refs) = pass.calibration_pairs();
    let cal = calibrate(&meas, &refs, false)?;
    let b = reconstruct(&pass, &j, &cal, &BatchOptions::default())?;
    let seconds = t.elapsed().as_secs_f64();
    let truth0 = &sim.truth[0];
    let q_true = Quat::from(truth0.q);
    let w_true = Vector3::from(truth0.omega_abs_dps).map(f64::to_radians);
    let bias_true = Vector3::from(sc.mag_bias_nt);
    let e = rotation_between(&b.q0, &q_true);
    let err = DVector::from_iterator(
        9,
        e.iter()
            .copied()
            .chain((w_true - b.omega0_abs_rad_s).iter().copied())
            .chain((bias_true - b.mag_bias_nt).iter().copied()),
    );
    let nees = b
        .covariance
        .clone()
        .cholesky()
        .map(|c| err.dot(&c.solve(&err)) / 9.0)
        .unwrap_or(f64::NAN);
    let crb = fisher_information(&pass, &j, &q_true, &w_true, &bias_true, sc.mag_noise_nt)?
        .cholesky()
        .map(|c| c.inverse())
        .ok_or_else(|| anyhow::anyhow!("singular Fisher information"))?;
    let att: Vec<f64> = b
        .states
        .iter()
        .zip(&sim.truth)
        .map(|(s, t)| attitude_error_rad(&s.q, &Quat::from(t.q)).to_degrees())
        .collect();
    let gyro = gyro_bias(&pass, &b)
        .map(|g| g.0 - Vector3::from(sc.gyro_bias_dps))
        .unwrap_or_else(|| Vector3::repeat(f64::NAN));
    Ok(Run {
        kind: "exact",
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        seconds,
        residual_rms_nt: b.residual_rms_nt,
        global_minimum: b.residual_rms_nt < 1.1 * sc.mag_noise_nt,
        attitude_rms_deg: rms(&att),
        attitude_sigma_deg: b.attitude_sigma_rad.to_degrees(),
        initial_attitude_deg: e.norm().to_degrees(),
        crb_initial_attitude_deg: (crb[(0, 0)] + crb[(1, 1)] + crb[(2, 2)])
            .sqrt()
            .to_degrees(),
        mag_bias_error_nt: [err[6], err[7], err[8]],
        crb_mag_bias_nt: [crb[(6, 6)].sqrt(), crb[(7, 7)].sqrt(), crb[(8, 8)].sqrt()],
        gyro_bias_error_dps: [gyro.x, gyro.y, gyro.z],
        nees,
        estimated: b.parameter_names.clone(),
        error: None,
        scenario: (b.residual_rms_nt >= 1.1 * sc.mag_noise_nt).then(|| sc.clone()),
    })
}

fn model_error_run(mut sc: Scenario, rng: &mut ChaCha8Rng) -> Result<Run> {
    estimator::sim::add_model_errors(&mut sc, rng);
    let sim = simulate(&sc)?;
    let t = Instant::now();
    let replay = sc.clone();
    let report = pipeline::run(
        &sim.telemetry,
        &sim.tle,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )?;
    let seconds = t.elapsed().as_secs_f64();
    let att: Vec<f64> = report
        .series
        .batch_q
        .iter()
        .zip(&sim.truth)
        .map(|(q, t)| attitude_error_rad(&Quat::from(*q), &Quat::from(t.q)).to_degrees())
        .collect();
    let bias = Vector3::from(report.batch.mag_bias_nt) - Vector3::from(sc.mag_bias_nt);
    let gyro = report
        .gyro_bias_dps
        .map(|g| Vector3::from(g) - Vector3::from(sc.gyro_bias_dps))
        .unwrap_or_else(|| Vector3::repeat(f64::NAN));
    Ok(Run {
        kind: "model_errors",
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        seconds,
        residual_rms_nt: report.batch.residual_rms_nt,
        global_minimum: report.batch.residual_rms_nt < 1.1 * sc.mag_noise_nt,
        attitude_rms_deg: rms(&att),
        attitude_sigma_deg: report.batch.attitude_sigma_deg,
        mag_bias_error_nt: [bias.x, bias.y, bias.z],
        gyro_bias_error_dps: [gyro.x, gyro.y, gyro.z],
        estimated: report.batch.estimated.clone(),
        scenario: (report.batch.residual_rms_nt >= 1.1 * sc.mag_noise_nt).then_some(replay),
        ..Run::default()
    })
}

#[derive(Debug, Clone, Serialize)]
struct EkfRun {
    attitude_after_20min_deg: f64,
    bias_after_20min_nt: f64,
    bias_10min_after_step_nt: f64,
    filter_attitude_rms_deg: f64,
    smoother_attitude_rms_deg: f64,
    seconds: f64,
}

fn ekf_run(mut sc: Scenario, rng: &mut ChaCha8Rng) -> Result<EkfRun> {
    sc.mag_bias_step = Some(BiasStep {
        at_s: 2400.0,
        delta_nt: [2000.0 * rng.random_range(-1.0f64..1.0).signum(), 0.0, 0.0],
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
        q: estimator::attitude::quat_mul(
            &quat_exp(&(axis * 30f64.to_radians())),
            &Quat::from(t0.q),
        ),
        omega_abs_rad_s: Vector3::from(t0.omega_abs_dps)
            .map(|w| (w + rng.random_range(-0.3..0.3)).to_radians()),
        mag_bias_nt: Vector3::from(sc.mag_bias_nt)
            + Vector3::from_fn(|_, _| rng.random_range(-200.0..200.0)),
        gyro_bias_rad_s: Vector3::zeros(),
        attitude_sigma_rad: 30f64.to_radians(),
        rate_sigma_rad_s: 1f64.to_radians(),
        bias_sigma_nt: 500.0,
        gyro_bias_sigma_rad_s: 10f64.to_radians(),
    };
    let t = Instant::now();
    let out = filter_magnetometer(
        &pass,
        &FilterModel::nominal(Inertia::from_rows(&sc.inertia_kgm2)?),
        &initial,
        &Tuning::default(),
    )?;
    let seconds = t.elapsed().as_secs_f64();
    let att = |s: &[estimator::ekf::Estimate], k: usize| {
        attitude_error_rad(&s[k].q, &Quat::from(sim.truth[k].q)).to_degrees()
    };
    let bias = |s: &[estimator::ekf::Estimate], k: usize| {
        (s[k].mag_bias_nt - Vector3::from(sim.truth[k].mag_bias_nt)).amax()
    };
    let n = pass.len();
    let f: Vec<f64> = (600..n).map(|k| att(&out.filtered, k)).collect();
    let s: Vec<f64> = (600..n).map(|k| att(&out.smoothed, k)).collect();
    Ok(EkfRun {
        attitude_after_20min_deg: att(&out.filtered, 1200.min(n - 1)),
        bias_after_20min_nt: bias(&out.filtered, 1200.min(n - 1)),
        bias_10min_after_step_nt: bias(&out.filtered, 3000.min(n - 1)),
        filter_attitude_rms_deg: rms(&f),
        smoother_attitude_rms_deg: rms(&s),
        seconds,
    })
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn parallel<T: Send, F: Fn(usize) -> T + Sync>(n: usize, f: F) -> Vec<T> {
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(n.max(1));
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

fn failed(kind: &'static str, e: anyhow::Error) -> Run {
    Run {
        kind,
        error: Some(e.to_string()),
        ..Run::default()
    }
}

/// Runs the harness and prints its summary; the JSON of every run goes to `--out`.
pub fn accuracy(a: &AccuracyArgs) -> Result<()> {
    let scenario = |kind: u64, i: usize| {
        let seed = a.seed * 1_000_003 + kind * 10_007 + i as u64;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (base(a.duration_s, &mut rng, seed), rng)
    };
    let exact = parallel(a.exact_runs, |i| {
        exact_run(&scenario(1, i).0).unwrap_or_else(|e| failed("exact", e))
    });
    let model = parallel(a.model_error_runs, |i| {
        let (sc, mut rng) = scenario(2, i);
        model_error_run(sc, &mut rng).unwrap_or_else(|e| failed("model_errors", e))
    });
    let ekf: Vec<Result<EkfRun>> = parallel(a.ekf_runs, |i| {
        let (sc, mut rng) = scenario(3, i);
        ekf_run(sc, &mut rng)
    });
    let trust: Vec<TrustRun> = parallel(a.trust_runs, |i| {
        let (sc, mut rng) = scenario(4, i);
        trust_run(sc, &mut rng).unwrap_or_else(|e| TrustRun {
            error: Some(e.to_string()),
            ..TrustRun::default()
        })
    });

    let ok = |runs: &[Run]| {
        runs.iter()
            .filter(|r| r.error.is_none())
            .cloned()
            .collect::<Vec<_>>()
    };
    let ex = ok(&exact);
    let me = ok(&model);
    println!(
        "# MagOps reconstruction accuracy ({} s passes, seed {})",
        a.duration_s, a.seed
    );
    println!();
    if !ex.is_empty() {
        let global = exact.iter().filter(|r| r.global_minimum).count();
        let at_min: Vec<Run> = ex.iter().filter(|r| r.global_minimum).cloned().collect();
        let att0: Vec<f64> = at_min.iter().map(|r| r.initial_attitude_deg).collect();
        let crb0 = rms(&at_min
            .iter()
            .map(|r| r.crb_initial_attitude_deg)
            .collect::<Vec<_>>());
        let bias_rms: Vec<f64> = (0..3)
            .map(|i| {
                rms(&at_min
                    .iter()
                    .map(|r| r.mag_bias_error_nt[i])
                    .collect::<Vec<_>>())
            })
            .collect();
        let bias_crb: Vec<f64> = (0..3)
            .map(|i| {
                rms(&at_min
                    .iter()
                    .map(|r| r.crb_mag_bias_nt[i])
                    .collect::<Vec<_>>())
            })
            .collect();
        let nees = at_min.iter().map(|r| r.nees).sum::<f64>() / at_min.len().max(1) as f64;
        let secs: Vec<f64> = ex.iter().map(|r| r.seconds).collect();
        println!("## Exact model ({} runs)", exact.len());
        println!(
            "- global minimum reached (residual < 1.1 σ): {global}/{} = {:.1} %",
            exact.len(),
            100.0 * global as f64 / exact.len() as f64
        );
        println!(
            "- initial attitude error RMS {:.4}° vs Cramér–Rao {:.4}° (ratio {:.2})",
            rms(&att0),
            crb0,
            rms(&att0) / crb0
        );
        println!("- magnetometer bias error RMS [{:.1}, {:.1}, {:.1}] nT vs Cramér–Rao [{:.1}, {:.1}, {:.1}] nT", bias_rms[0], bias_rms[1], bias_rms[2], bias_crb[0], bias_crb[1], bias_crb[2]);
        println!("- mean NEES (per parameter, 9 parameters): {nees:.2}");
        println!(
            "- attitude error RMS over the pass: mean {:.4}°, worst {:.4}°",
            at_min.iter().map(|r| r.attitude_rms_deg).sum::<f64>() / at_min.len().max(1) as f64,
            at_min
                .iter()
                .map(|r| r.attitude_rms_deg)
                .fold(0.0, f64::max)
        );
        println!(
            "- gyro bias error worst {:.4} deg/s",
            at_min
                .iter()
                .flat_map(|r| r.gyro_bias_error_dps)
                .fold(0.0, |m: f64, x| m.max(x.abs()))
        );
        println!("- batch time incl. global search: mean {:.3} s, worst {:.3} s (release build, both cores shared by two runs)", secs.iter().sum::<f64>() / secs.len() as f64, secs.iter().cloned().fold(0.0, f64::max));
        println!();
    }
    if !me.is_empty() {
        println!("## With model errors ({} runs: inertia ±5–10 %, residual dipole 2–5 mA·m², 1 % scale errors)", model.len());
        println!(
            "- attitude error RMS: mean {:.3}°, worst {:.3}°",
            me.iter().map(|r| r.attitude_rms_deg).sum::<f64>() / me.len() as f64,
            me.iter().map(|r| r.attitude_rms_deg).fold(0.0, f64::max)
        );
        println!(
            "- magnetometer bias error worst per axis: {:.1} nT",
            me.iter()
                .flat_map(|r| r.mag_bias_error_nt)
                .fold(0.0, |m: f64, x| m.max(x.abs()))
        );
        println!(
            "- gyro bias error worst per axis: {:.4} deg/s",
            me.iter()
                .flat_map(|r| r.gyro_bias_error_dps)
                .fold(0.0, |m: f64, x| m.max(x.abs()))
        );
        println!(
            "- residual RMS: worst {:.1} nT; estimated extras in {} of {} runs",
            me.iter().map(|r| r.residual_rms_nt).fold(0.0, f64::max),
            me.iter().filter(|r| r.estimated.len() > 9).count(),
            me.len()
        );
        println!();
    }
    let ekf_ok: Vec<&EkfRun> = ekf.iter().filter_map(|r| r.as_ref().ok()).collect();
    if !ekf_ok.is_empty() {
        println!(
            "## EKF from a 30° attitude error, 2000 nT bias step at 40 min ({} runs)",
            ekf.len()
        );
        println!(
            "- after 20 min: attitude worst {:.3}°, bias worst {:.1} nT",
            ekf_ok
                .iter()
                .map(|r| r.attitude_after_20min_deg)
                .fold(0.0, f64::max),
            ekf_ok
                .iter()
                .map(|r| r.bias_after_20min_nt)
                .fold(0.0, f64::max)
        );
        println!(
            "- 10 min after the step: bias error worst {:.1} nT",
            ekf_ok
                .iter()
                .map(|r| r.bias_10min_after_step_nt)
                .fold(0.0, f64::max)
        );
        println!("- attitude RMS (after 10 min): filter {:.4}°, smoother {:.4}° (smoother better in {} of {})", ekf_ok.iter().map(|r| r.filter_attitude_rms_deg).sum::<f64>() / ekf_ok.len() as f64, ekf_ok.iter().map(|r| r.smoother_attitude_rms_deg).sum::<f64>() / ekf_ok.len() as f64, ekf_ok.iter().filter(|r| r.smoother_attitude_rms_deg < r.filter_attitude_rms_deg).count(), ekf_ok.len());
    }
    let errors: Vec<String> = exact
        .iter()
        .chain(&model)
        .filter_map(|r| r.error.clone())
        .chain(
            ekf.iter()
                .filter_map(|r| r.as_ref().err().map(|e| e.to_string())),
        )
        .collect();
    if !errors.is_empty() {
        println!("\n{} runs failed: {:?}", errors.len(), errors);
    }
    let mut trust_met = true;
    if !trust.is_empty() {
        let (text, met) = trust_summary(&trust);
        trust_met = met;
        println!("\n{text}");
    }
    if let Some(path) = &a.out {
        let ekf_json: Vec<&EkfRun> = ekf_ok.clone();
        std::fs::write(
            path,
            serde_json::to_string_pretty(
                &serde_json::json!({"exact": exact, "model_errors": model, "ekf": ekf_json, "trust": trust}),
            )?,
        )?;
    }
    if a.check && !trust_met {
        anyhow::bail!("a trust target was not met (see the table above)");
    }
    Ok(())
}

/// One model-error pass run through the whole chain in its variants: as it is, with spikes,
/// with a 1000 nT bias step at 30 min, with time-tag jitter and a 3-minute gap, and under
/// on-board control with the torquers' field on the magnetometer.
#[derive(Debug, Clone, Serialize, Default)]
struct TrustRun {
    rate_dps: f64,
    /// Model errors, no spikes.
    batch_bias_error_nt: f64,
    batch_attitude_rms_deg: f64,
    batch_nees: f64,
    ekf_final_bias_error_nt: f64,
    ekf_final_bias_nees: f64,
    ekf_attitude_rms_last20_deg: f64,
    smoother_attitude_nees: f64,
    false_steps: usize,
    verdict: String,
    refusals: usize,
    seconds: f64,
    /// With 1 % spikes of 10–30 µT.
    spikes_batch_bias_error_nt: f64,
    spikes_batch_attitude_rms_deg: f64,
    spikes_ekf_final_bias_error_nt: f64,
    spikes_outliers: usize,
    spikes_injected: usize,
    /// With a 1000 nT step at 1800 s.
    step_found_after_s: Option<f64>,
    step_ekf_bias_error_10min_nt: f64,
    step_ekf_final_bias_error_nt: f64,
    step_uplink_bias_error_nt: f64,
    step_verdict: String,
    /// Why a found step could not be modelled, if it could not.
    step_model_failure: Option<String>,
    /// With 30 ms jitter and a 180 s gap.
    jitter_batch_bias_error_nt: f64,
    jitter_batch_attitude_rms_deg: f64,
    /// Control on board, coupling C of about 60 000 nT per A·m².
    coupling_batch_bias_error_nt: f64,
    coupling_batch_attitude_rms_deg: f64,
    coupling_c_error_nt_per_am2: f64,
    coupling_c_sigma_nt_per_am2: f64,
    coupling_ekf_final_bias_error_nt: f64,
    coupling_peak_field_nt: f64,
    error: Option<String>,
}

fn run_chain(sc: &Scenario) -> Result<(estimator::sim::Simulation, pipeline::Report)> {
    let sim = simulate(sc)?;
    let report = pipeline::run(
        &sim.telemetry,
        &sim.tle,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )?;
    Ok((sim, report))
}

fn attitude_rms(qs: &[[f64; 4]], sim: &estimator::sim::Simulation, from: usize) -> f64 {
    let v: Vec<f64> = (from..qs.len().min(sim.truth.len()))
        .map(|k| attitude_error_rad(&Quat::from(qs[k]), &Quat::from(sim.truth[k].q)).to_degrees())
        .collect();
    rms(&v)
}

/// The largest per-axis error of the bias at sample k.
fn bias_error(b: [f64; 3], sim: &estimator::sim::Simulation, k: usize) -> f64 {
    (Vector3::from(b) - Vector3::from(sim.truth[k].mag_bias_nt)).amax()
}

fn trust_run(sc: Scenario, rng: &mut ChaCha8Rng) -> Result<TrustRun> {
    let mut sc = sc;
    estimator::sim::add_model_errors(&mut sc, rng);
    let mut out = TrustRun {
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        ..TrustRun::default()
    };
    let t = Instant::now();
    let (sim, r) = run_chain(&sc)?;
    out.seconds = t.elapsed().as_secs_f64();
    let n = sim.truth.len();
    let last = n - 1;
    out.batch_bias_error_nt = bias_error(r.batch.mag_bias_nt, &sim, 0);
    out.batch_attitude_rms_deg = attitude_rms(&r.series.batch_q, &sim, 0);
    // NEES of the nine state-and-bias parameters, in the frame the batch estimated them.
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
    let err = DVector::from_iterator(
        9,
        e_att
            .iter()
            .chain(e_w.iter())
            .chain((bias_true - bias_est).iter())
            .copied(),
    );
    let cov = nalgebra::DMatrix::from_fn(9, 9, |i, j| r.batch.covariance[i][j]);
    out.batch_nees = cov
        .cholesky()
        .map(|c| err.dot(&c.solve(&err)) / 9.0)
        .unwrap_or(f64::NAN);
    let e = Vector3::from(r.ekf.final_mag_bias_nt) - Vector3::from(sim.truth[last].mag_bias_nt);
    out.ekf_final_bias_error_nt = e.amax();
    out.ekf_final_bias_nees = (0..3)
        .map(|i| (e[i] / r.ekf.final_mag_bias_sigma_nt[i]).powi(2))
        .sum::<f64>()
        / 3.0;
    out.ekf_attitude_rms_last20_deg = attitude_rms(&r.series.ekf_q, &sim, n.saturating_sub(1200));
    // Smoother attitude NEES per axis over the pass after the first 10 minutes: the error
    // `δθ` of `q_true = δq(δθ) ⊗ q̂` against the smoother's per-axis σ.
    let mut nees = Vec::new();
    for k in (600..n).step_by(5) {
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
    spiky.mag_spikes = Some(estimator::sim::Spikes {
        fraction: 0.01,
        min_nt: 10_000.0,
        max_nt: 30_000.0,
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
            (0..3).any(|i| (a.mag_nt[i].unwrap_or(0.0) - b.mag_nt[i].unwrap_or(0.0)).abs() > 1.0)
        })
        .count();

    let mut stepped = sc.clone();
    stepped.mag_bias_step = Some(BiasStep {
        at_s: 1800.0,
        delta_nt: [1000.0 * rng.random_range(-1.0f64..1.0).signum(), 0.0, 0.0],
    });
    let (sim_b, rb) = run_chain(&stepped)?;
    let start = estimator::time::parse_utc(&sc.start)?;
    out.step_found_after_s = rb
        .ekf
        .bias_steps_at
        .iter()
        .filter_map(|t| estimator::time::parse_utc(t).ok())
        .map(|t| estimator::time::seconds_between(&start, &t) - 1800.0)
        .find(|dt| *dt >= -60.0);
    let k10 = (2400).min(last);
    out.step_ekf_bias_error_10min_nt = bias_error(rb.series.ekf_mag_bias_nt[k10], &sim_b, k10);
    out.step_ekf_final_bias_error_nt = bias_error(rb.ekf.final_mag_bias_nt, &sim_b, last);
    out.step_uplink_bias_error_nt = bias_error(rb.uplink.mag_bias_nt, &sim_b, last);
    out.step_verdict = rb.consistency.verdict.clone();
    out.step_model_failure = rb.unobservable.get("bias_step_model").cloned();

    let mut jittery = sc.clone();
    jittery.time_jitter_s = Some(0.03);
    jittery.gap_s = Some([1200.0, 1380.0]);
    let (sim_j, rj) = run_chain(&jittery)?;
    out.jitter_batch_bias_error_nt = bias_error(rj.batch.mag_bias_nt, &sim_j, 0);
    out.jitter_batch_attitude_rms_deg = attitude_rms(&rj.series.batch_q, &sim_j, 0);

    let mut coupled = sc.clone();
    coupled.k_omega = Some(2.32e4);
    coupled.k_a = Some(13.4);
    coupled.dipole_max_am2 = Some(0.1);
    let c = 60_000.0;
    let coupling = Matrix3::from_fn(|i, j| {
        if i == j {
            c * rng.random_range(0.8..1.2)
        } else {
            c * rng.random_range(-0.1..0.1)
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

fn trust_summary(runs: &[TrustRun]) -> (String, bool) {
    let ok: Vec<&TrustRun> = runs.iter().filter(|r| r.error.is_none()).collect();
    let worst = |f: &dyn Fn(&TrustRun) -> f64| ok.iter().map(|r| f(r)).fold(0.0, f64::max);
    let mean = |f: &dyn Fn(&TrustRun) -> f64| {
        ok.iter().map(|r| f(r)).sum::<f64>() / ok.len().max(1) as f64
    };
    let mut lines = vec![
        format!(
            "## Trust: model errors, spikes, a bias step, jitter, torquer coupling ({} passes, {} failed)",
            runs.len(),
            runs.len() - ok.len()
        ),
        String::new(),
        "Model errors in every pass: inertia ±5–10 % per axis with products of inertia up to 0.1e-3 kg·m², a residual dipole of 2–5 mA·m², 1 % scale and 0.5 % non-orthogonality, 300 nT noise.".into(),
        String::new(),
        "| figure (worst pass unless said) | value | target | |".into(),
        "|---|---|---|---|".into(),
    ];
    let mut all = true;
    // `what`, the worst value, its target (≤), met or not.
    let row = |lines: &mut Vec<String>,
               all: &mut bool,
               what: &str,
               v: f64,
               target: f64,
               digits: usize,
               unit: &str| {
        let pass = v <= target;
        *all &= pass;
        lines.push(format!(
            "| {what} | {v:.digits$}{unit} | ≤ {target}{unit} | {} |",
            if pass { "met" } else { "**not met**" }
        ));
    };
    row(
        &mut lines,
        &mut all,
        "batch bias error",
        worst(&|r| r.batch_bias_error_nt),
        50.0,
        1,
        " nT",
    );
    row(
        &mut lines,
        &mut all,
        "batch attitude RMS",
        worst(&|r| r.batch_attitude_rms_deg),
        0.3,
        3,
        "°",
    );
    row(
        &mut lines,
        &mut all,
        "EKF final bias error",
        worst(&|r| r.ekf_final_bias_error_nt),
        100.0,
        1,
        " nT",
    );
    row(
        &mut lines,
        &mut all,
        "EKF attitude RMS, last 20 min",
        worst(&|r| r.ekf_attitude_rms_last20_deg),
        1.0,
        3,
        "°",
    );
    row(
        &mut lines,
        &mut all,
        "false bias steps (all passes)",
        ok.iter().map(|r| r.false_steps as f64).sum(),
        0.0,
        0,
        "",
    );
    for (what, v) in [
        (
            "mean NEES per dof, batch (9 parameters)",
            mean(&|r| r.batch_nees),
        ),
        (
            "mean NEES per dof, EKF final bias",
            mean(&|r| r.ekf_final_bias_nees),
        ),
        (
            "mean NEES per dof, smoother attitude",
            mean(&|r| r.smoother_attitude_nees),
        ),
    ] {
        let pass = (0.3..=3.0).contains(&v);
        all &= pass;
        lines.push(format!(
            "| {what} | {v:.2} | 0.3–3 | {} |",
            if pass { "met" } else { "**not met**" }
        ));
    }
    let ratio = |a: &dyn Fn(&TrustRun) -> f64, b: &dyn Fn(&TrustRun) -> f64| {
        ok.iter().map(|r| a(r) / b(r).max(1e-9)).fold(0.0, f64::max)
    };
    let floor = |x: f64, f: f64| x.max(f);
    row(
        &mut lines,
        &mut all,
        "spikes: batch bias error / without spikes (floor 10 nT)",
        ratio(&|r| floor(r.spikes_batch_bias_error_nt, 10.0), &|r| {
            floor(r.batch_bias_error_nt, 10.0)
        }),
        1.5,
        2,
        "×",
    );
    row(
        &mut lines,
        &mut all,
        "spikes: batch attitude RMS / without spikes",
        ratio(&|r| r.spikes_batch_attitude_rms_deg, &|r| {
            r.batch_attitude_rms_deg
        }),
        1.5,
        2,
        "×",
    );
    row(
        &mut lines,
        &mut all,
        "spikes: EKF final bias error / without spikes (floor 20 nT)",
        ratio(&|r| floor(r.spikes_ekf_final_bias_error_nt, 20.0), &|r| {
            floor(r.ekf_final_bias_error_nt, 20.0)
        }),
        1.5,
        2,
        "×",
    );
    let found: Vec<f64> = ok
        .iter()
        .map(|r| r.step_found_after_s.unwrap_or(f64::INFINITY))
        .collect();
    row(
        &mut lines,
        &mut all,
        "1000 nT step: found after",
        found.iter().cloned().fold(0.0, f64::max),
        300.0,
        0,
        " s",
    );
    row(
        &mut lines,
        &mut all,
        "1000 nT step: EKF bias error 10 min after",
        worst(&|r| r.step_ekf_bias_error_10min_nt),
        300.0,
        1,
        " nT",
    );
    row(
        &mut lines,
        &mut all,
        "1000 nT step: uplink bias error",
        worst(&|r| r.step_uplink_bias_error_nt),
        100.0,
        1,
        " nT",
    );
    row(
        &mut lines,
        &mut all,
        "jitter 30 ms + 180 s gap: batch bias error",
        worst(&|r| r.jitter_batch_bias_error_nt),
        50.0,
        1,
        " nT",
    );
    row(
        &mut lines,
        &mut all,
        "jitter 30 ms + 180 s gap: batch attitude RMS",
        worst(&|r| r.jitter_batch_attitude_rms_deg),
        0.3,
        3,
        "°",
    );
    row(
        &mut lines,
        &mut all,
        "coupling: batch bias error",
        worst(&|r| r.coupling_batch_bias_error_nt),
        50.0,
        1,
        " nT",
    );
    row(
        &mut lines,
        &mut all,
        "coupling: batch attitude RMS",
        worst(&|r| r.coupling_batch_attitude_rms_deg),
        0.3,
        3,
        "°",
    );
    lines.push(String::new());
    lines.push(format!(
        "- spikes: {} readings set aside for {} spiked samples in all passes; the verdict was `consistent` in {} of {} clean passes, {} of {} with a step",
        ok.iter().map(|r| r.spikes_outliers).sum::<usize>(),
        ok.iter().map(|r| r.spikes_injected).sum::<usize>(),
        ok.iter().filter(|r| r.verdict == "consistent").count(),
        ok.len(),
        ok.iter().filter(|r| r.step_verdict == "consistent").count(),
        ok.len()
    ));
    lines.push(format!(
        "- coupling: peak torquer field {:.0} nT (worst pass); C error worst {:.0} nT/(A·m²) against a reported σ up to {:.0}; EKF final bias error worst {:.1} nT",
        worst(&|r| r.coupling_peak_field_nt),
        worst(&|r| r.coupling_c_error_nt_per_am2),
        worst(&|r| r.coupling_c_sigma_nt_per_am2),
        worst(&|r| r.coupling_ekf_final_bias_error_nt)
    ));
    lines.push(format!(
        "- whole chain per clean pass: mean {:.2} s, worst {:.2} s (release, both cores shared by two passes)",
        mean(&|r| r.seconds),
        worst(&|r| r.seconds)
    ));
    for r in runs.iter().filter(|r| r.error.is_some()) {
        lines.push(format!("- failed: {}", r.error.as_deref().unwrap_or("")));
    }
    (lines.join("\n"), all)
}
