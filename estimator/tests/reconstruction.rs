//! Batch reconstruction on simulated passes, checked against the simulator's truth.
use estimator::attitude::{attitude_error_rad, Quat};
use estimator::calibration::calibrate;
use estimator::reconstruction::{gyro_bias, reconstruct, BatchOptions, Pass};
use estimator::sim::{simulate, Scenario};
use nalgebra::{Matrix3, Vector3};

fn scenario() -> Scenario {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn batch_recovers_the_seed_scenario_without_a_guess() {
    let sc = scenario();
    let sim = simulate(&sc).unwrap();
    let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
    let (meas, refs) = pass.calibration_pairs();
    let cal = calibrate(&meas, &refs, false).unwrap();
    let t0 = std::time::Instant::now();
    let b = reconstruct(
        &pass,
        &Matrix3::from_fn(|i, j| sc.inertia_kgm2[i][j]),
        &cal,
        &BatchOptions::default(),
    )
    .unwrap();
    eprintln!(
        "batch took {:?}, {} iterations, rms {:.1} nT, {:?}",
        t0.elapsed(),
        b.iterations,
        b.residual_rms_nt,
        b.termination
    );
    let errs: Vec<f64> = b
        .states
        .iter()
        .zip(&sim.truth)
        .map(|(s, t)| attitude_error_rad(&s.q, &Quat::from(t.q)).to_degrees())
        .collect();
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    eprintln!(
        "attitude error rms {rms:.4} deg, sigma {:.4} deg; bias {:?} sigma {:?}",
        b.attitude_sigma_rad.to_degrees(),
        b.mag_bias_nt,
        b.covariance.diagonal().rows(6, 3).map(f64::sqrt)
    );
    let (gb, gs) = gyro_bias(&pass, &b).unwrap();
    eprintln!("gyro bias {gb:?} ± {gs:?}");
    assert!(b.converged);
    // Bounds at 1.5× the seeded figures (attitude 0.0228°, bias 10.2 nT = 2.0σ, gyro bias
    // 0.0031 deg/s = 1.9σ) or 3σ of the estimate's own σ.
    assert!(rms < 0.034, "{rms}");
    let sigma = b.covariance.diagonal().rows(6, 3).map(f64::sqrt);
    let e = b.mag_bias_nt - Vector3::from(sc.mag_bias_nt);
    assert!(e.amax() < 15.0, "{e:?}");
    for i in 0..3 {
        assert!(
            e[i].abs() < 3.0 * sigma[i],
            "bias axis {i}: {} vs σ {}",
            e[i],
            sigma[i]
        );
        let eg = gb[i] - sc.gyro_bias_dps[i];
        assert!(eg.abs() < 3.0 * gs[i], "gyro axis {i}: {eg} vs σ {}", gs[i]);
    }
}

fn run_pipeline(
    tel: &estimator::telemetry::Telemetry,
    tle: &estimator::orbit::Tle,
) -> estimator::Result<estimator::pipeline::Report> {
    estimator::pipeline::run(
        tel,
        tle,
        &estimator::pipeline::Satellite::siriussat1(),
        &estimator::pipeline::Options::default(),
        &mut |_| {},
    )
}

#[test]
fn gaps_missing_cells_and_uneven_sampling_are_handled() {
    let mut sc = scenario();
    sc.duration_s = 1800.0;
    let sim = simulate(&sc).unwrap();
    let mut tel = sim.telemetry.clone();
    let mut truth = sim.truth.clone();
    // A 90 s gap, every 7th sample dropped (uneven spacing), and empty cells.
    let keep: Vec<bool> = (0..tel.samples.len())
        .map(|k| !(600..690).contains(&k) && k % 7 != 3)
        .collect();
    let mut it = keep.iter();
    tel.samples.retain(|_| *it.next().unwrap());
    let mut it = keep.iter();
    truth.retain(|_| *it.next().unwrap());
    for (k, s) in tel.samples.iter_mut().enumerate() {
        if k % 11 == 5 {
            s.mag_nt[1] = None;
        }
        if k % 13 == 2 {
            s.gyro_dps = [None; 3];
        }
    }
    let r =
        estimator::pipeline::FullReport::try_from(run_pipeline(&tel, &sim.tle).unwrap()).unwrap();
    assert!(
        r.batch.converged && r.batch.residual_rms_nt < 330.0,
        "{}",
        r.batch.residual_rms_nt
    );
    let errs: Vec<f64> = r
        .series
        .batch_q
        .iter()
        .zip(&truth)
        .map(|(q, t)| attitude_error_rad(&Quat::from(*q), &Quat::from(t.q)).to_degrees())
        .collect();
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let gb = Vector3::from(r.gyro_bias_dps.unwrap());
    eprintln!(
        "gaps: residual {:.1} nT, attitude rms {rms:.4} deg, bias error {:?} ± {:?}, gyro bias error {:?} ± {:?}",
        r.batch.residual_rms_nt,
        Vector3::from(r.batch.mag_bias_nt) - Vector3::from(sc.mag_bias_nt),
        r.batch.mag_bias_sigma_nt,
        gb - Vector3::from(sc.gyro_bias_dps),
        r.gyro_bias_sigma_dps
    );
    // 1.5× the seeded 0.0455°; bias (at most 0.6σ here) and gyro bias (0.4σ) within 3σ.
    assert!(rms < 0.068, "{rms}");
    assert_eq!(r.series.time_utc.len(), tel.samples.len());
    let gs = r.gyro_bias_sigma_dps.unwrap();
    for i in 0..3 {
        let e = r.batch.mag_bias_nt[i] - sc.mag_bias_nt[i];
        assert!(
            e.abs() < 3.0 * r.batch.mag_bias_sigma_nt[i],
            "bias axis {i}: {e}"
        );
        let eg = gb[i] - sc.gyro_bias_dps[i];
        assert!(eg.abs() < 3.0 * gs[i], "gyro axis {i}: {eg} vs σ {}", gs[i]);
    }
}

#[test]
fn a_poor_pass_says_what_it_cannot_observe() {
    let mut sc = scenario();
    sc.duration_s = 600.0;
    let sim = simulate(&sc).unwrap();
    // Without gyro readings there is no gyro bias to give.
    let mut tel = sim.telemetry.clone();
    tel.has_gyro = false;
    for s in &mut tel.samples {
        s.gyro_dps = [None; 3];
    }
    let r = run_pipeline(&tel, &sim.tle).unwrap();
    assert!(r.gyro_bias_dps.is_none() && r.unobservable.contains_key("gyro_bias"));
    assert!(r.batch.as_ref().is_some_and(|b| b.converged));
    // Twenty samples are too few for the attitude, not for the bias: a calibration-only
    // result whose reason gives the numbers, and nothing of the batch or the filters.
    let mut short = sim.telemetry.clone();
    short.samples.truncate(20);
    let r = run_pipeline(&short, &sim.tle).unwrap();
    assert_eq!(r.mode, estimator::pipeline::Mode::CalibrationOnly);
    assert!(r.batch.is_none() && r.ekf.is_none() && r.gyro_bias_dps.is_none());
    let why = &r.unobservable["attitude"];
    assert!(
        why.starts_with("20 magnetometer samples over 19 s"),
        "{why}"
    );
    assert_eq!(r.uplink.source, "calibration");
    assert_eq!(r.uplink.mag_bias_nt, r.calibration.mag_bias_nt);
    assert_eq!(r.series.time_utc.len(), 20);
    // Nine are too few even for the calibration's three parameters and their σ.
    short.samples.truncate(9);
    assert!(matches!(
        run_pipeline(&short, &sim.tle),
        Err(estimator::Error::TooFewSamples {
            usable: 9,
            needed: 10,
            ..
        })
    ));
    // A satellite that does not turn shows one field direction: the bias is not observable.
    let mut still = scenario();
    still.duration_s = 300.0;
    still.omega_rel0_dps = [0.0, 0.0, 0.0];
    still.inertia_kgm2 = [[6.9e-3, 0.0, 0.0], [0.0, 6.9e-3, 0.0], [0.0, 0.0, 6.9e-3]];
    let sim = simulate(&still).unwrap();
    match run_pipeline(&sim.telemetry, &sim.tle) {
        Err(estimator::Error::NotObservable { .. })
        | Err(estimator::Error::NotConverged { .. }) => {}
        Ok(r) => assert!(
            r.calibration.mag_bias_sigma_nt.iter().any(|s| *s > 500.0),
            "a still satellite gave a confident bias: {:?}",
            r.calibration
        ),
        Err(e) => panic!("{e}"),
    }
}
