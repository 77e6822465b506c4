//! EKF and smoother on simulated passes against the truth.
use estimator::attitude::{attitude_error_rad, Inertia, Quat};
use estimator::ekf::{filter_magnetometer, filter_with_gyro, FilterModel, Initial, Tuning};
use estimator::reconstruction::{quat_exp, Pass};
use estimator::sim::{simulate, BiasStep, Scenario};
use nalgebra::Vector3;

fn scenario() -> Scenario {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn ekf_converges_from_30_degrees_tracks_a_step_and_the_smoother_wins() {
    let mut sc = scenario();
    sc.mag_bias_step = Some(BiasStep {
        at_s: 2400.0,
        delta_nt: [2000.0, 0.0, 0.0],
    });
    let sim = simulate(&sc).unwrap();
    let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
    let inertia = FilterModel::nominal(Inertia::from_rows(&sc.inertia_kgm2).unwrap());
    let t0 = &sim.truth[0];
    let q_true = Quat::from(t0.q);
    let q_start = estimator::attitude::quat_mul(
        &quat_exp(&(Vector3::new(1.0, -2.0, 0.5).normalize() * 30f64.to_radians())),
        &q_true,
    );
    let initial = Initial {
        q: q_start,
        omega_abs_rad_s: Vector3::from(t0.omega_abs_dps).map(|w| (w + 0.2).to_radians()),
        mag_bias_nt: Vector3::from(sc.mag_bias_nt) + Vector3::new(150.0, -100.0, 120.0),
        gyro_bias_rad_s: Vector3::zeros(),
        attitude_sigma_rad: 30f64.to_radians(),
        rate_sigma_rad_s: 1f64.to_radians(),
        bias_sigma_nt: 500.0,
        gyro_bias_sigma_rad_s: 10f64.to_radians(),
    };
    for with_gyro in [false, true] {
        let t = std::time::Instant::now();
        let out = if with_gyro {
            filter_with_gyro(&pass, &inertia, &initial, &Tuning::default())
        } else {
            filter_magnetometer(&pass, &inertia, &initial, &Tuning::default())
        }
        .unwrap();
        eprintln!(
            "gyro {with_gyro}: {:?}, steps detected at {:?}",
            t.elapsed(),
            out.steps_detected
        );
        let att = |series: &[estimator::ekf::Estimate], k: usize| {
            attitude_error_rad(&series[k].q, &Quat::from(sim.truth[k].q)).to_degrees()
        };
        let bias = |series: &[estimator::ekf::Estimate], k: usize| {
            (series[k].mag_bias_nt - Vector3::from(sim.truth[k].mag_bias_nt)).amax()
        };
        // The 2000 nT step at 2400 s is found within 30 s, by both variants (found at 2402).
        // The detector also fires once at 125 s while the filter converges from 30° and 150 nT
        // off (both variants; reported, not asserted away): none other after that.
        let late: Vec<usize> = out
            .steps_detected
            .iter()
            .copied()
            .filter(|k| *k >= 300)
            .collect();
        assert_eq!(late.len(), 1, "{:?}", out.steps_detected);
        assert!((2400..2430).contains(&late[0]), "{:?}", out.steps_detected);
        // Bounds at 1.5× the seeded figures, worst of the two variants: at 20 min 0.079° and
        // 14 nT; at 1500/2000/2399 s 0.095° and 13 nT; 10 min after the step 23 nT; smoother
        // RMS 0.051° (the filter's 0.099°).
        let k20 = 1200;
        eprintln!(
            "  at 20 min: att {:.3} deg, bias {:.0} nT",
            att(&out.filtered, k20),
            bias(&out.filtered, k20)
        );
        assert!(att(&out.filtered, k20) < 0.12 && bias(&out.filtered, k20) < 21.0);
        for k in [1500, 2000, 2399] {
            eprintln!(
                "  k={k}: att {:.3} deg, bias {:.0} nT",
                att(&out.filtered, k),
                bias(&out.filtered, k)
            );
            assert!(
                att(&out.filtered, k) < 0.143 && bias(&out.filtered, k) < 20.0,
                "k={k}"
            );
        }
        // 10 minutes after the 2000 nT step.
        let k_step = 2400 + 600;
        eprintln!(
            "  10 min after the step: bias error {:.0} nT, att {:.3}",
            bias(&out.filtered, k_step),
            att(&out.filtered, k_step)
        );
        assert!(bias(&out.filtered, k_step) < 35.0);
        // The smoother beats the filter over the pass after convergence.
        let range = 600..3601;
        let f: Vec<f64> = range.clone().map(|k| att(&out.filtered, k)).collect();
        let s: Vec<f64> = range.map(|k| att(&out.smoothed, k)).collect();
        eprintln!(
            "  attitude rms filter {:.4} deg, smoother {:.4} deg",
            rms(&f),
            rms(&s)
        );
        assert!(rms(&s) < rms(&f));
        assert!(
            rms(&s) < 0.077 && rms(&f) < 0.148,
            "{} {}",
            rms(&s),
            rms(&f)
        );
        // With the gyro, its bias is estimated with an honest σ: learnt from the 10 deg/s start,
        // and the truth within 4σ on every axis at the end of the pass.
        if with_gyro {
            let last = out.filtered.last().unwrap();
            let truth = Vector3::from(sc.gyro_bias_dps).map(f64::to_radians);
            for i in 0..3 {
                let (est, sigma) = (last.gyro_bias_rad_s[i], last.gyro_bias_sigma_rad_s[i]);
                assert!(
                    sigma > 0.0 && sigma < 0.1 * initial.gyro_bias_sigma_rad_s,
                    "gyro bias σ {sigma} on axis {i}"
                );
                assert!(
                    (est - truth[i]).abs() < 4.0 * sigma,
                    "gyro bias {est} vs {} ± {sigma} on axis {i}",
                    truth[i]
                );
            }
        }
    }
}
