//! The whole chain on passes where the satellite is not the model: model errors, spikes, a
//! bias step, time-tag jitter and gaps, the torquers' field on the magnetometer; and the gate
//! that must refuse what is not safe to uplink. Truth from the simulator, the estimators told
//! only the nominal model.
use estimator::attitude::{attitude_error_rad, Quat};
use estimator::pipeline::{self, FullReport, Options, Satellite};
use estimator::sim::{add_model_errors, simulate, BiasStep, Scenario, Simulation, Spikes};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The example tumble with model errors drawn from `seed`.
fn scenario(seed: u64) -> Scenario {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    let mut sc: Scenario = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    sc.seed = seed;
    add_model_errors(&mut sc, &mut ChaCha8Rng::seed_from_u64(seed));
    sc
}

fn run(sc: &Scenario) -> (Simulation, FullReport) {
    let sim = simulate(sc).unwrap();
    let r = pipeline::run(
        &sim.telemetry,
        &sim.tle,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    )
    .unwrap();
    (sim, r.try_into().unwrap())
}

fn attitude_rms(qs: &[[f64; 4]], sim: &Simulation, from: usize) -> f64 {
    let e: Vec<f64> = (from..sim.truth.len())
        .map(|k| attitude_error_rad(&Quat::from(qs[k]), &Quat::from(sim.truth[k].q)).to_degrees())
        .collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
}

fn bias_error(b: [f64; 3], sim: &Simulation, k: usize) -> f64 {
    (Vector3::from(b) - Vector3::from(sim.truth[k].mag_bias_nt)).amax()
}

#[test]
fn filters_hold_under_model_errors_and_the_run_may_be_uplinked() {
    for seed in [3, 8] {
        let (sim, r) = run(&scenario(seed));
        let last = sim.truth.len() - 1;
        let n = sim.truth.len();
        let (bb, ba) = (
            bias_error(r.batch.mag_bias_nt, &sim, 0),
            attitude_rms(&r.series.batch_q, &sim, 0),
        );
        let (eb, ea) = (
            bias_error(r.ekf.final_mag_bias_nt, &sim, last),
            attitude_rms(&r.series.ekf_q, &sim, n - 1200),
        );
        eprintln!("seed {seed}: batch {bb:.1} nT {ba:.3}°, EKF {eb:.1} nT {ea:.3}°, NIS {:.2}, steps {:?}", r.ekf.mean_nis, r.ekf.bias_steps_at);
        // 1.5× the worst seeded figures (batch 11.6 nT, 0.053°; EKF 17.8 nT, 0.214°); the
        // README's targets (50 nT, 0.3°, 100 nT, 1°) are the bench's.
        assert!(
            bb <= 17.5 && ba <= 0.08,
            "seed {seed}: batch {bb} nT, {ba}°"
        );
        assert!(eb <= 27.0 && ea <= 0.32, "seed {seed}: EKF {eb} nT, {ea}°");
        assert!(r.ekf.bias_steps_at.is_empty() && r.ekf.gyro_variant_bias_steps_at.is_empty());
        // The filter's σ is honest: its bias error within 3σ, its innovations at the noise.
        for i in 0..3 {
            let e = r.ekf.final_mag_bias_nt[i] - sim.truth[last].mag_bias_nt[i];
            assert!(
                e.abs() < 3.5 * r.ekf.final_mag_bias_sigma_nt[i],
                "seed {seed} axis {i}: {e} vs σ {}",
                r.ekf.final_mag_bias_sigma_nt[i]
            );
        }
        assert!((0.8..1.25).contains(&r.ekf.mean_nis), "{}", r.ekf.mean_nis);
        assert_eq!(
            r.consistency.verdict, "consistent",
            "{:?}",
            r.consistency.disagreeing
        );
        assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
        assert_eq!(r.uplink.source, "batch");
        assert_eq!(r.uplink.mag_bias_nt, r.batch.mag_bias_nt);
    }
}

#[test]
fn spikes_are_set_aside_and_cost_little() {
    let clean = scenario(5);
    let mut spiky = clean.clone();
    spiky.mag_spikes = Some(Spikes {
        fraction: 0.01,
        min_nt: 10_000.0,
        max_nt: 30_000.0,
    });
    let (sim0, r0) = run(&clean);
    let (sim, r) = run(&spiky);
    let spiked: Vec<usize> = (0..sim.truth.len())
        .filter(|k| {
            (0..3).any(|i| {
                (sim.telemetry.samples[*k].mag_nt[i].unwrap()
                    - sim0.telemetry.samples[*k].mag_nt[i].unwrap())
                .abs()
                    > 1.0
            })
        })
        .collect();
    assert!(spiked.len() > 20, "{}", spiked.len());
    // Every spike is found (one axis each), and few good readings go with them.
    assert!(
        r.outliers.count >= spiked.len(),
        "{} of {}",
        r.outliers.count,
        spiked.len()
    );
    assert!(
        r.outliers.count <= spiked.len() + 10,
        "{} for {}",
        r.outliers.count,
        spiked.len()
    );
    let times: Vec<&str> = r
        .outliers
        .readings
        .iter()
        .map(|o| o.time_utc.as_str())
        .collect();
    for k in &spiked {
        let t = estimator::time::format_utc(&sim.telemetry.samples[*k].time);
        assert!(times.contains(&t.as_str()), "spike at {t} not reported");
    }
    let floor = |x: f64, f: f64| x.max(f);
    let b0 = floor(bias_error(r0.batch.mag_bias_nt, &sim0, 0), 10.0);
    let b1 = floor(bias_error(r.batch.mag_bias_nt, &sim, 0), 10.0);
    let a0 = attitude_rms(&r0.series.batch_q, &sim0, 0);
    let a1 = attitude_rms(&r.series.batch_q, &sim, 0);
    let last = sim.truth.len() - 1;
    let e0 = floor(bias_error(r0.ekf.final_mag_bias_nt, &sim0, last), 20.0);
    let e1 = floor(bias_error(r.ekf.final_mag_bias_nt, &sim, last), 20.0);
    eprintln!(
        "batch bias {b0:.1} → {b1:.1} nT, attitude {a0:.3} → {a1:.3}°, EKF {e0:.1} → {e1:.1} nT"
    );
    assert!(b1 <= 1.5 * b0 && a1 <= 1.5 * a0 && e1 <= 1.5 * e0);
    assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
}

#[test]
fn a_bias_step_under_model_errors_is_found_followed_and_modelled() {
    let mut sc = scenario(11);
    sc.mag_bias_step = Some(BiasStep {
        at_s: 1800.0,
        delta_nt: [-1000.0, 0.0, 0.0],
    });
    let (sim, r) = run(&sc);
    let start = estimator::time::parse_utc(&sc.start).unwrap();
    let found: Vec<f64> = r
        .ekf
        .bias_steps_at
        .iter()
        .map(|t| estimator::time::seconds_between(&start, &estimator::time::parse_utc(t).unwrap()))
        .collect();
    eprintln!(
        "steps found at {found:?} s; batch steps {:?}",
        r.batch.bias_steps
    );
    assert_eq!(found.len(), 1, "{found:?}");
    // Found 12 s after the step.
    assert!((1800.0..1820.0).contains(&found[0]), "{found:?}");
    // Followed to within 300 nT 10 minutes after.
    assert!(bias_error(r.series.ekf_mag_bias_nt[2400], &sim, 2400) < 300.0);
    // The batch models it, at the right time, and gives the bias now for the uplink.
    assert_eq!(r.batch.bias_steps.len(), 1);
    let at = estimator::time::seconds_between(
        &start,
        &estimator::time::parse_utc(&r.batch.bias_steps[0].time_utc).unwrap(),
    );
    assert!((at - 1800.0).abs() <= 3.0, "{at}");
    // 19 nT off with σ 10.5 nT: within 3σ.
    assert!(
        (r.batch.bias_steps[0].delta_nt[0] + 1000.0).abs()
            < 3.0 * r.batch.bias_steps[0].delta_sigma_nt[0],
        "{:?}",
        r.batch.bias_steps[0]
    );
    let last = sim.truth.len() - 1;
    assert_eq!(r.uplink.source, "batch_final");
    assert!(bias_error(r.uplink.mag_bias_nt, &sim, last) < 50.0);
    assert_eq!(
        r.consistency.verdict, "consistent",
        "{:?}",
        r.consistency.disagreeing
    );
    assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
}

#[test]
fn the_gate_refuses_a_late_step_and_a_model_that_does_not_fit() {
    // A step 5 minutes before the end: found, and the package refused.
    let mut sc = scenario(13);
    sc.mag_bias_step = Some(BiasStep {
        at_s: 3300.0,
        delta_nt: [0.0, 1500.0, 0.0],
    });
    let (_, r) = run(&sc);
    assert!(
        !r.uplink.steps_in_last_10_min.is_empty(),
        "{:?}",
        r.ekf.bias_steps_at
    );
    assert!(
        r.uplink
            .refusals
            .iter()
            .any(|x| x.contains("last 10 minutes")),
        "{:?}",
        r.uplink.refusals
    );
    // The pass of one satellite reconstructed against another's orbit (a TLE mix-up): the
    // residual is far above the noise and every estimate is refused.
    let sc = scenario(17);
    let sim = simulate(&sc).unwrap();
    let other = estimator::orbit::Tle::parse(
        "SIRIUSSAT-2\n1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876",
    )
    .unwrap();
    let wrong = pipeline::run(
        &sim.telemetry,
        &other,
        &Satellite::siriussat1(),
        &Options::default(),
        &mut |_| {},
    );
    // Either a document whose uplink is refused, or a failed run naming the residual: never a
    // package, and never an unexplained filter error.
    match wrong {
        Ok(r) => assert!(
            r.uplink.refusals.iter().any(|x| x.contains("residual")),
            "{:?}",
            r.uplink.refusals
        ),
        Err(e) => assert!(e.to_string().contains("residual"), "{e}"),
    }
}

#[test]
fn jitter_and_a_gap_cost_only_their_information() {
    let clean = scenario(19);
    let mut jittery = clean.clone();
    jittery.time_jitter_s = Some(0.03);
    jittery.gap_s = Some([1200.0, 1380.0]);
    let (sim0, r0) = run(&clean);
    let (sim, r) = run(&jittery);
    assert_eq!(
        sim.telemetry.samples.len(),
        sim0.telemetry.samples.len() - 180
    );
    let (b0, b1) = (
        bias_error(r0.batch.mag_bias_nt, &sim0, 0),
        bias_error(r.batch.mag_bias_nt, &sim, 0),
    );
    let (a0, a1) = (
        attitude_rms(&r0.series.batch_q, &sim0, 0),
        attitude_rms(&r.series.batch_q, &sim, 0),
    );
    eprintln!("bias {b0:.1} → {b1:.1} nT, attitude {a0:.3} → {a1:.3}°");
    // 5 % fewer samples: the bias σ grows by ~2.5 %. 1.5× the seeded 9.9 nT and 0.044°, and
    // within 3σ.
    assert!(b1 <= 15.0 && a1 <= 0.066, "{b1} nT, {a1}°");
    assert!(
        b1 <= 3.0
            * r.batch
                .final_mag_bias_sigma_nt
                .iter()
                .cloned()
                .fold(0.0, f64::max)
    );
    assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
}

#[test]
fn the_torquers_field_is_estimated_where_the_telemetry_has_the_dipole() {
    // Detumbling under the designed gains; the torquers' field on the magnetometer is
    // C·m with C about 60 000 nT per A·m² (3 000 nT at 0.05 A·m²).
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    let mut sc: Scenario = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    sc.k_omega = Some(2.32e4);
    sc.k_a = Some(13.4);
    sc.dipole_max_am2 = Some(0.1);
    let c = Matrix3::new(
        62_000.0, 3_000.0, -1_500.0, 2_000.0, 58_000.0, 2_500.0, -1_000.0, 1_200.0, 61_000.0,
    );
    sc.torquer_coupling_nt_per_am2 =
        Some(std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)])));
    let (sim, r) = run(&sc);
    let est = Matrix3::from_fn(|i, j| r.batch.coupling_nt_per_am2.expect("estimated")[i][j]);
    let sig = Matrix3::from_fn(|i, j| r.batch.coupling_sigma_nt_per_am2.unwrap()[i][j]);
    let b = bias_error(r.batch.mag_bias_nt, &sim, 0);
    let a = attitude_rms(&r.series.batch_q, &sim, 0);
    eprintln!(
        "C error {:.0} (σ up to {:.0}), bias {b:.1} nT, attitude {a:.3}°",
        (est - c).amax(),
        sig.amax()
    );
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (est[(i, j)] - c[(i, j)]).abs() < 4.0 * sig[(i, j)] + 500.0,
                "C[{i}{j}] {} vs {} ± {}",
                est[(i, j)],
                c[(i, j)],
                sig[(i, j)]
            );
        }
    }
    // 1.5× the seeded 13.6 nT and 0.036°.
    assert!(b <= 20.5 && a <= 0.054, "{b} nT, {a}°");
    // Without the dipole column the coupling cannot be estimated, and the document says so.
    let (_, r) = run(&scenario(3));
    assert!(r.batch.coupling_nt_per_am2.is_none());
    assert!(r.unobservable.contains_key("torquer_coupling"));
}

/// A bias that drifts by 700 nT/h plus an orbital thermal term of 150 nT, under model errors:
/// the batch models the drift, the filter follows it, the estimates agree at their own epochs
/// and the uplink carries the bias at the pass's end within 3σ of the truth there.
#[test]
fn a_drifting_bias_is_followed_to_the_end_of_the_pass() {
    let mut sc = scenario(31);
    sc.mag_bias_drift = Some(estimator::sim::BiasDrift {
        rate_nt_per_h: [700.0, -400.0, 300.0],
        orbital_nt: [150.0, 80.0, -100.0],
    });
    let (sim, r) = run(&sc);
    let last = sim.truth.len() - 1;
    let truth_end = sim.truth[last].mag_bias_nt;
    let drift = r.batch.bias_drift_nt_per_h.expect("the drift is modelled");
    let ekf = bias_error(r.ekf.final_mag_bias_nt, &sim, last);
    eprintln!(
        "drift {drift:?} ± {:?}; EKF end {ekf:.1} nT; uplink {:?} ± {:?} vs {truth_end:?}; {:?} {:?}",
        r.batch.bias_drift_sigma_nt_per_h,
        r.uplink.mag_bias_nt,
        r.uplink.mag_bias_sigma_nt,
        r.consistency.disagreeing,
        r.uplink.refusals
    );
    // The line through a drift with an orbital term is not its rate: 460 nT/h here.
    assert!(drift[0] > 300.0 && drift[0] < 900.0, "{drift:?}");
    // 1.5× the seeded 26 nT.
    assert!(ekf < 39.0, "{ekf}");
    assert_eq!(r.uplink.source, "ekf_final");
    assert_eq!(
        r.uplink.epoch_utc.as_deref(),
        r.series.time_utc.last().map(String::as_str)
    );
    for (i, t) in truth_end.iter().enumerate() {
        let e = r.uplink.mag_bias_nt[i] - t;
        assert!(
            e.abs() < 3.0 * r.uplink.mag_bias_sigma_nt[i],
            "axis {i}: {e}"
        );
    }
    assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
}
