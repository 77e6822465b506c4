//! The accuracy cases: exact-model passes, passes with model errors, and the filter alone.
use super::*;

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
