//! The chain on the telemetry the satellite sends: logs sampled every few seconds, passes of a
//! few beacons 30 s apart. Truth from the simulator; the estimators told only the nominal model.
use estimator::attitude::{attitude_error_rad, Quat};
use estimator::pipeline::{self, Mode, Options, Report, Satellite};
use estimator::sim::{simulate, Scenario, Simulation};
use nalgebra::Vector3;

fn scenario(duration_s: f64, sample_s: f64, rate_dps: [f64; 3], seed: u64) -> Scenario {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    let mut sc: Scenario = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    sc.duration_s = duration_s;
    sc.sample_s = sample_s;
    sc.omega_rel0_dps = rate_dps;
    sc.seed = seed;
    sc
}

fn run(sim: &Simulation) -> Report {
    run_chain(sim, true).unwrap()
}

/// The whole chain on the simulated log, with its gyro or without it.
fn run_chain(sim: &Simulation, gyro: bool) -> estimator::Result<Report> {
    let mut telemetry = sim.telemetry.clone();
    if !gyro {
        telemetry.has_gyro = false;
        for s in &mut telemetry.samples {
            s.gyro_dps = [None; 3];
        }
    }
    pipeline::run(
        &telemetry,
        &sim.tle,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )
}

/// RMS attitude error of the batch against the truth [deg].
fn attitude_rms_deg(r: &Report, sim: &Simulation) -> f64 {
    let e: Vec<f64> = r
        .series
        .batch_q
        .iter()
        .zip(&sim.truth)
        .map(|(q, t)| attitude_error_rad(&Quat::from(*q), &Quat::from(t.q)).to_degrees())
        .collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len().max(1) as f64).sqrt()
}

/// The largest per-axis bias error in units of the estimate's own σ.
fn bias_z(b: [f64; 3], s: [f64; 3], truth: [f64; 3]) -> f64 {
    (0..3)
        .map(|i| (b[i] - truth[i]).abs() / s[i])
        .fold(0.0, f64::max)
}

/// A 3 s log at about 3 deg/s (the field turns ~9° a sample): the whole chain, as at 1 Hz.
/// The old search refused it ("the field direction does not change in the first samples")
/// because its differences were bounded at 4 s.
#[test]
fn a_log_every_3_s_reconstructs() {
    let sim = simulate(&scenario(1800.0, 3.0, [1.0, -1.5, 2.0], 3)).unwrap();
    let r = run(&sim);
    assert_eq!(r.mode, Mode::Full, "{:?}", r.unobservable);
    let b = r.batch.as_ref().unwrap();
    let att = attitude_rms_deg(&r, &sim);
    eprintln!(
        "3 s: residual {:.0} nT, attitude {att:.3}°, bias {:?} ± {:?}",
        b.residual_rms_nt, b.mag_bias_nt, b.mag_bias_sigma_nt
    );
    assert!(
        b.converged && b.residual_rms_nt < 330.0,
        "{}",
        b.residual_rms_nt
    );
    // 1.5× the seeded 0.065°; the bias (0.7σ) within 3σ.
    assert!(att < 0.098, "{att}");
    let z = bias_z(b.mag_bias_nt, b.mag_bias_sigma_nt, sim.truth[0].mag_bias_nt);
    assert!(z < 3.0, "{z}");
}

/// One ground pass of 15 beacons 30 s apart: too few samples for the attitude, enough for the
/// bias. The run succeeds as a calibration-only result whose reason gives the numbers, and its
/// bias lies within 3σ of the truth.
#[test]
fn a_beacon_pass_is_a_calibration_only_result() {
    let sim = simulate(&scenario(420.0, 30.0, [2.0, -3.0, 4.0], 5)).unwrap();
    assert_eq!(sim.telemetry.samples.len(), 15);
    let r = run(&sim);
    assert_eq!(r.mode, Mode::CalibrationOnly);
    let why = &r.unobservable["attitude"];
    assert!(
        why.starts_with("15 magnetometer samples over 420 s, 30 s apart"),
        "{why}"
    );
    assert_eq!(r.uplink.source, "calibration");
    assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
    let truth = sim.truth[0].mag_bias_nt;
    let z = bias_z(r.uplink.mag_bias_nt, r.uplink.mag_bias_sigma_nt, truth);
    eprintln!(
        "beacon pass: bias {:?} ± {:?} (truth {truth:?}), z {z:.2}",
        r.uplink.mag_bias_nt, r.uplink.mag_bias_sigma_nt
    );
    assert!(z < 3.0, "{z}");
    // The σ is a beacon pass's, not a 1 Hz pass's: a few hundred nT at most.
    assert!(r
        .uplink
        .mag_bias_sigma_nt
        .iter()
        .all(|s| *s > 20.0 && *s < 600.0));
    // What the dashboard plots for it: the times and |B_IGRF| of every sample, nothing else.
    assert_eq!(r.series.time_utc.len(), 15);
    assert_eq!(
        r.series.time_utc[0],
        estimator::time::format_utc(&sim.telemetry.samples[0].time)
    );
    assert_eq!(r.series.igrf_total_nt.len(), 15);
    assert!(r
        .series
        .igrf_total_nt
        .iter()
        .all(|b| (20_000.0..65_000.0).contains(b)));
    assert!(r.series.batch_q.is_empty() && r.series.ekf_q.is_empty());
}

/// The same pass against the wrong orbit (another satellite's TLE): the calibration does not
/// fit |B_IGRF| along it, so the run is an error naming the residual, never a bias to send.
#[test]
fn a_beacon_pass_on_the_wrong_orbit_is_refused() {
    let sim = simulate(&scenario(420.0, 30.0, [2.0, -3.0, 4.0], 5)).unwrap();
    let other = estimator::orbit::Tle::parse(
        "SIRIUSSAT-2\n1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876",
    )
    .unwrap();
    let e = pipeline::run(
        &sim.telemetry,
        &other,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("calibration residual"), "{e}");
}

/// A body that turns ~150° between samples (30 s apart at 5.1 deg/s) still gives its motion:
/// once the first-window fits could take the residual dipole, the search reaches it (0.23°
/// RMS; before, this very log was calibration-only).
#[test]
fn a_log_at_150_deg_per_sample_reconstructs() {
    let sim = simulate(&scenario(1800.0, 30.0, [3.0, -2.0, 3.5], 7)).unwrap();
    let r = run(&sim);
    assert_eq!(r.mode, Mode::Full, "{:?}", r.unobservable);
    let e = attitude_rms_deg(&r, &sim);
    assert!(e < 1.0, "attitude RMS {e:.2}°");
}

/// A body that turns ~300° between samples (60 s apart at 5.1 deg/s) still gives its motion,
/// with its gyro (whose bias the motion's invariants give) and without it (the grid search
/// over the rate): 0.35° RMS without the gyro. Before both, this log was calibration-only.
#[test]
fn a_log_at_300_deg_per_sample_reconstructs_with_or_without_gyro() {
    let sim = simulate(&scenario(3600.0, 60.0, [3.0, -2.0, 3.5], 7)).unwrap();
    for gyro in [true, false] {
        let r = run_chain(&sim, gyro).unwrap();
        assert_eq!(r.mode, Mode::Full, "gyro {gyro}: {:?}", r.unobservable);
        let e = attitude_rms_deg(&r, &sim);
        assert!(e < 1.0, "gyro {gyro}: attitude RMS {e:.2}°");
    }
}

/// Every cadence from 2 s to 60 s at 1–5 deg/s, with and without a gyro: each run is either a
/// full result at the truth (attitude within 1°, bias within 3.5σ) or a calibration-only one
/// whose bias is within 3.5σ; never a confident wrong answer, never an error.
#[test]
fn every_cadence_gives_the_truth_or_says_what_it_cannot() {
    let mut full = 0;
    let mut cases = 0;
    for (i, (sample_s, duration_s)) in [
        (2.0, 1800.0),
        (5.0, 2400.0),
        (10.0, 5400.0),
        (30.0, 5400.0),
        (60.0, 5400.0),
    ]
    .into_iter()
    .enumerate()
    {
        for (j, rate) in [[0.4, -0.5, 0.6], [1.0, -1.5, 2.0], [2.0, -3.0, 3.0]]
            .into_iter()
            .enumerate()
        {
            for gyro in [true, false] {
                let seed = 100 + 10 * i as u64 + j as u64;
                let sim = simulate(&scenario(duration_s, sample_s, rate, seed)).unwrap();
                let r = run_chain(&sim, gyro)
                    .unwrap_or_else(|e| panic!("{sample_s} s, {rate:?}, gyro {gyro}: {e}"));
                let truth = sim.truth[0].mag_bias_nt;
                let z = bias_z(r.uplink.mag_bias_nt, r.uplink.mag_bias_sigma_nt, truth);
                let att = attitude_rms_deg(&r, &sim);
                eprintln!(
                    "{sample_s:>4} s {:>4.1} deg/s gyro {gyro:>5}: {:?} z {z:.2} att {att:.3}° {}",
                    Vector3::from(rate).norm(),
                    r.mode,
                    r.unobservable.get("attitude").map_or("", |s| s.as_str())
                );
                cases += 1;
                // Worst seeded: z 2.53; a full result's attitude 0.397° (60 s, 4.7 deg/s, no
                // gyro: 280° a sample, which only the grid search over the rate reaches).
                assert!(z < 3.0, "{sample_s} s {rate:?} gyro {gyro}: z {z}");
                if r.mode == Mode::Full {
                    full += 1;
                    if r.uplink.refusals.is_empty() {
                        assert!(att < 0.5, "{sample_s} s {rate:?} gyro {gyro}: {att}°");
                    }
                }
            }
        }
    }
    eprintln!("{full} of {cases} full");
}

/// Logs at 2, 5 and 10 s under the model errors of the trust runs (inertia ±5–10 %, a residual
/// dipole, scale errors) at 0.5–6 deg/s: at least 90 % reach the motion (24 of 24 at the time
/// of writing; before the inertia guess worked at any spacing and the search tried the field's
/// rate start after the gyro's, 20 of 24), and each that does is at the truth (attitude within
/// 0.5°, bias within 60 nT); the others are calibration-only.
#[test]
fn sparse_logs_under_model_errors_reach_the_motion() {
    use rand::{Rng, SeedableRng};
    let (mut full, mut cases) = (0, 0);
    for seed in 0..8u64 {
        for sample_s in [2.0, 5.0, 10.0] {
            let mut sc = scenario(5400.0, sample_s, [0.0; 3], 500 + seed);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let dir = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
            let rate = rng.random_range(0.5..6.0);
            sc.omega_rel0_dps = (dir * rate).into();
            estimator::sim::add_model_errors(&mut sc, &mut rng);
            let sim = simulate(&sc).unwrap();
            let r = run(&sim);
            let att = attitude_rms_deg(&r, &sim);
            eprintln!(
                "seed {seed} {sample_s} s {rate:.1} deg/s: {:?} {att:.3}°",
                r.mode
            );
            cases += 1;
            if let Some(b) = r.batch.as_ref() {
                full += 1;
                let e = (Vector3::from(b.mag_bias_nt) - Vector3::from(sc.mag_bias_nt)).amax();
                eprintln!("    bias error {e:.1} nT");
                // 1.5× the seeded worst: attitude 0.140° (seed 0, 10 s), bias 39.0 nT.
                assert!(
                    att < 0.21 && e < 58.0,
                    "seed {seed} {sample_s} s: {att}° {e} nT"
                );
            }
        }
    }
    assert!(full * 10 >= cases * 9, "{full} of {cases}");
}

/// Replays a stored bench run (its scenario after the model errors, and whether it had its
/// gyro) through the whole chain and returns the report with the scenario's noise.
fn replay(file: &str) -> (Report, f64) {
    let path = format!("{}/tests/data/{file}", env!("CARGO_MANIFEST_DIR"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let sc: Scenario = serde_json::from_value(v["scenario"].clone()).unwrap();
    let sim = simulate(&sc).unwrap();
    let r = run_chain(&sim, v["gyro"] != false).unwrap();
    (r, sc.mag_noise_nt)
}

/// Asserts a replayed run is a full result at the global minimum (within 1.1 σ of the noise).
fn assert_at_global_minimum(file: &str) {
    let (r, noise_nt) = replay(file);
    assert_eq!(r.mode, Mode::Full, "{:?}", r.unobservable);
    let b = r.batch.as_ref().unwrap();
    assert!(
        b.residual_rms_nt < 1.1 * noise_nt,
        "residual {:.0} nT",
        b.residual_rms_nt
    );
}

/// A 10 s log without gyro (two orbits, 2.1 deg/s, model errors) whose differences give the
/// rate across the field but not along it: the rate search along the field finds the motion
/// (residual 297 nT at the noise of 300 nT). Before it the chain gave up on this very log
/// (calibration-only, residual 1854 nT; `magops bench accuracy` run 49 at 119e229, stored
/// with its scenario in tests/data/sparse_10s_rate_search.json).
#[test]
fn a_sparse_log_without_gyro_needs_the_rate_along_the_field() {
    assert_at_global_minimum("sparse_10s_rate_search.json");
}

/// A slow 10 s log without gyro (two orbits, 1.0 deg/s, a 3.2 mA·m² residual dipole): over the
/// 300 s first window the dipole's torque changes the rate by about a third, and every rate
/// start, the truth's included, settled on the same wrong fit (rate ~0.7× the truth's) until
/// the first-window fits could take the dipole. Before: calibration-only, residual 1887 nT
/// (bench run 53 at 79d40f1, tests/data/sparse_10s_first_window_dipole.json); now 299 nT.
#[test]
fn a_slow_sparse_log_needs_the_dipole_in_its_first_window() {
    assert_at_global_minimum("sparse_10s_first_window_dipole.json");
}

/// A 30 s log at 5.4 deg/s with a gyro biased by ~6 deg/s (two orbits, model errors): the field
/// turns ~120° between samples, so differences give neither the rate nor the gyro's bias. The
/// energy and momentum of the torque-free motion do (and the precession about the symmetry
/// axis its axial part), within 0.1 deg/s. Before: calibration-only, residual 1699 nT (bench
/// run 63 at 79d40f1, tests/data/sparse_30s_gyro_invariants.json); now 292 nT.
#[test]
fn a_fast_30_s_log_takes_its_gyro_bias_from_the_invariants() {
    assert_at_global_minimum("sparse_30s_gyro_invariants.json");
}

/// A 30 s log at 6.0 deg/s without a gyro (one orbit, model errors): the field turns ~123°
/// between samples, so neither differences nor a gyro give a rate. The grid search over the
/// initial rate (each candidate's attitude by Wahba's problem) starts the search within
/// 0.4 deg/s of the truth. Before: calibration-only (bench run 66 at 79d40f1,
/// tests/data/sparse_30s_rate_grid.json); now at the noise (290 nT).
#[test]
fn a_fast_30_s_log_without_gyro_finds_its_rate_on_a_grid() {
    assert_at_global_minimum("sparse_30s_rate_grid.json");
}

/// A slow 5 s log without gyro (two orbits, 0.83 deg/s, a 1 % scale error among the model
/// errors): the search took its noise level from the bias-only calibration's residual (370 nT,
/// the scale error it held included), so a wrong motion at 542 nT passed for one at the noise
/// and the chain ended calibration-only at 690 nT (bench run 21 at fde328d,
/// tests/data/sparse_5s_noise_of_the_scale_fit.json). With the noise of the 9-parameter fit
/// whose scale was applied (299 nT), the first start reaches 301 nT.
#[test]
fn a_log_with_a_scale_error_is_searched_at_the_noise_of_the_scale_fit() {
    assert_at_global_minimum("sparse_5s_noise_of_the_scale_fit.json");
}

/// A 30 s log at 4.0 deg/s without gyro (two orbits, model errors): every start of the two
/// search rounds lost the motion, with the right noise level too (calibration-only, 1.6–1.7 µT;
/// bench run 61 at fde328d, tests/data/sparse_30s_half_first_window.json). The third round,
/// the residual dipole in a first window of half the length, reaches 286 nT.
#[test]
fn a_30_s_log_needs_a_shorter_first_window_with_the_dipole() {
    assert_at_global_minimum("sparse_30s_half_first_window.json");
}
