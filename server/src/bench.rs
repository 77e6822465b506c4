//! `magops bench accuracy`: the Monte Carlo harness of the reconstruction. Simulated passes like
//! the seed's (SiriusSat-1, ISS-like orbit, 60 min at 1 Hz, 300 nT and 0.1 deg/s noise, the
//! seed's biases, tumbling at 2–10 deg/s from random attitudes) are reconstructed with no
//! initial guess and compared with the simulator's truth and with the Cramér–Rao bound.
use anyhow::Result;
use clap::Args;
use estimator::attitude::{attitude_error_rad, Inertia, Quat};
use estimator::calibration::calibrate;
use estimator::ekf::{filter_magnetometer, Initial, Tuning};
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
    let j = Matrix3::from_fn(|i, k| sc.inertia_kgm2[i][k]);
    let d = Matrix3::from_diagonal(&Vector3::from_fn(|_, _| {
        let sign: f64 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        (1.0 + sign * rng.random_range(0.05..0.10)).sqrt()
    }));
    let jt = d * j * d;
    sc.true_inertia_kgm2 = Some(std::array::from_fn(|r| std::array::from_fn(|c| jt[(r, c)])));
    let dir = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let m = dir * rng.random_range(0.002..0.005);
    sc.residual_dipole_am2 = Some([m.x, m.y, m.z]);
    let mut s = [[0.0; 3]; 3];
    for (r, row) in s.iter_mut().enumerate() {
        row[r] = rng.random_range(-0.01..0.01);
    }
    for (r, c) in [(0, 1), (0, 2), (1, 2)] {
        let v = rng.random_range(-0.005..0.005);
        s[r][c] = v;
        s[c][r] = v;
    }
    sc.mag_scale_error = Some(s);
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
        &Inertia::from_rows(&sc.inertia_kgm2)?,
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
    if let Some(path) = &a.out {
        let ekf_json: Vec<&EkfRun> = ekf_ok.clone();
        std::fs::write(
            path,
            serde_json::to_string_pretty(
                &serde_json::json!({"exact": exact, "model_errors": model, "ekf": ekf_json}),
            )?,
        )?;
    }
    Ok(())
}
