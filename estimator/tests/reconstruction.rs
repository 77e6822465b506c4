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
    assert!(rms < 0.2, "{rms}");
    assert!((b.mag_bias_nt - Vector3::from(sc.mag_bias_nt)).amax() < 60.0);
    assert!((gb - Vector3::from(sc.gyro_bias_dps)).amax() < 0.02);
}
