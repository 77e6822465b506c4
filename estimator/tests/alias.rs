//! Aliasing on regularly spaced logs: a body spinning about a principal axis by whole turns
//! between samples gives the readings of one that does not. Truth from the simulator; the
//! estimators told only the nominal model.
use estimator::attitude::{attitude_error_rad, Quat};
use estimator::pipeline::{self, Mode, Options, Report, Satellite};
use estimator::sim::{simulate, Scenario, Simulation};

fn scenario(duration_s: f64, sample_s: f64, rate_dps: [f64; 3], seed: u64) -> Scenario {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    let mut sc: Scenario = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    sc.duration_s = duration_s;
    sc.sample_s = sample_s;
    sc.omega_rel0_dps = rate_dps;
    sc.seed = seed;
    sc
}

/// The whole chain on the simulated log, with its gyro or without it.
fn run_chain(sim: &Simulation, gyro: bool) -> Report {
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
    .unwrap()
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

/// The largest per-axis error of the uplink's bias in units of its own σ.
fn bias_z(r: &Report, sim: &Simulation) -> f64 {
    let truth = sim.truth[0].mag_bias_nt;
    (0..3)
        .map(|i| (r.uplink.mag_bias_nt[i] - truth[i]).abs() / r.uplink.mag_bias_sigma_nt[i])
        .fold(0.0, f64::max)
}

fn why(r: &Report) -> &str {
    r.unobservable.get("attitude").map_or("", |s| s.as_str())
}

/// 60 s apart at 6 deg/s about the symmetry axis: one turn per sample, so the body looks still.
/// Before the alias check the chain returned a full result 50° off at 1.12× the noise, with or
/// without the gyro (whose bias found, 7.26 deg/s on z, absorbed the spin), its uplink bias
/// 340σ off (a 9-parameter scale of 0.47, applied, had traded scale for bias). Now it is a
/// calibration-only run that names the alias, and its bias (the 3-parameter one) is 1.16σ from
/// the truth.
#[test]
fn a_spin_of_one_turn_per_sample_is_aliased_with_or_without_gyro() {
    let sim = simulate(&scenario(3600.0, 60.0, [0.0, 0.0, 6.0], 21)).unwrap();
    for gyro in [true, false] {
        let r = run_chain(&sim, gyro);
        let why = why(&r);
        eprintln!(
            "gyro {gyro}: {:?}, z {:.2}: {why}",
            r.mode,
            bias_z(&r, &sim)
        );
        assert_eq!(
            r.mode,
            Mode::CalibrationOnly,
            "gyro {gyro}: attitude {:.1}° off",
            attitude_rms_deg(&r, &sim)
        );
        assert!(
            why.starts_with("samples 60.0 s apart, regular within 0.0")
                && why.contains("a spin of 6.0 deg/s (one turn per sample)")
                && why.contains("indistinguishable from rest")
                && why.ends_with("the attitude is aliased"),
            "gyro {gyro}: {why}"
        );
        assert_eq!(
            why.contains("the gyro cannot tell them apart"),
            gyro,
            "{why}"
        );
        assert_eq!(r.uplink.source, "calibration");
        assert!(r.uplink.refusals.is_empty(), "{:?}", r.uplink.refusals);
        let z = bias_z(&r, &sim);
        assert!(z < 3.0, "gyro {gyro}: bias {z:.2}σ off");
    }
}

/// 30 s apart at 12 deg/s about the symmetry axis: the gyro bias found absorbs the spin
/// (13.3 deg/s on z, beyond the 10 deg/s a gyro is taken to be off at most), and the reason
/// says so, with the alias's bias (1.3 deg/s, the truth's).
#[test]
fn a_gyro_bias_beyond_its_bound_is_flagged() {
    let sim = simulate(&scenario(5400.0, 30.0, [0.0, 0.0, 12.0], 21)).unwrap();
    let r = run_chain(&sim, true);
    let why = why(&r);
    eprintln!("{:?}, z {:.2}: {why}", r.mode, bias_z(&r, &sim));
    assert_eq!(r.mode, Mode::CalibrationOnly);
    assert!(
        why.contains("a spin of 12.0 deg/s (one turn per sample)")
            && why.contains("beyond the bound of 10 deg/s per axis")
            && why.ends_with("the attitude is aliased"),
        "{why}"
    );
    assert!(bias_z(&r, &sim) < 3.0);
}

/// Negative controls, not aliased:
/// - the same spin at times up to ±3 s off the grid: the alias's turn at those times would
///   misfit every sample (calibration-only as before, because the batch loses the motion, not
///   for aliasing);
/// - a tumble (60 s, 5.1 deg/s, not about a principal axis): the alias has other dynamics, the
///   full result stands, at the truth;
/// - a pure spin at 10 s (4 deg/s about the symmetry axis): its aliases, 32 deg/s and more,
///   are no CubeSat's tumble; the full result stands.
#[test]
fn irregular_times_a_tumble_or_a_fast_alias_are_not_aliased() {
    let mut jittered = scenario(3600.0, 60.0, [0.0, 0.0, 6.0], 21);
    jittered.time_jitter_s = Some(3.0);
    let sim = simulate(&jittered).unwrap();
    for gyro in [true, false] {
        let r = run_chain(&sim, gyro);
        assert!(!why(&r).contains("aliased"), "gyro {gyro}: {}", why(&r));
    }
    for (sc, what) in [
        (
            scenario(3600.0, 60.0, [3.0, -2.0, 3.5], 7),
            "tumble at 60 s",
        ),
        (scenario(3600.0, 10.0, [0.0, 0.0, 4.0], 21), "spin at 10 s"),
        (
            scenario(5400.0, 60.0, [0.15, -0.1, 0.5], 21),
            "slow tumble near the axis at 60 s",
        ),
    ] {
        let sim = simulate(&sc).unwrap();
        for gyro in [true, false] {
            let r = run_chain(&sim, gyro);
            let att = attitude_rms_deg(&r, &sim);
            assert_eq!(r.mode, Mode::Full, "{what}, gyro {gyro}: {}", why(&r));
            assert!(att < 1.0, "{what}, gyro {gyro}: attitude {att:.2}° off");
        }
    }
}

/// What the check costs: a pure spin whose alias is a plausible tumble is refused too. 60 s apart
/// at 5 deg/s about the symmetry axis, without gyro, the batch found the truth (0.27° RMS), but
/// the spin 1 deg/s the other way gives the same samples; and at 1 deg/s (0.30° before) the
/// alias is 7 deg/s. Both are calibration-only, naming the spin found.
#[test]
fn a_pure_spin_with_a_plausible_alias_is_refused_too() {
    for (rate, found) in [
        (5.0, "from the spin found (4.9"),
        (1.0, "from the spin found (0.9"),
    ] {
        let sim = simulate(&scenario(3600.0, 60.0, [0.0, 0.0, rate], 21)).unwrap();
        let r = run_chain(&sim, false);
        let why = why(&r);
        assert_eq!(r.mode, Mode::CalibrationOnly, "{rate} deg/s");
        assert!(
            why.contains(found) && why.ends_with("the attitude is aliased"),
            "{rate} deg/s: {why}"
        );
        assert!(bias_z(&r, &sim) < 3.0, "{rate} deg/s");
    }
}
