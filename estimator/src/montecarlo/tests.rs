//! The harness's handling of failed figures (NaN) in rows and summaries.
use super::*;

fn trust_run() -> TrustRun {
    TrustRun {
        batch_bias_error_nt: 10.0,
        batch_attitude_rms_deg: 0.05,
        batch_nees: 1.0,
        ekf_final_bias_error_nt: 30.0,
        ekf_final_bias_nees: 1.0,
        ekf_attitude_rms_last20_deg: 0.5,
        smoother_attitude_nees: 1.0,
        spikes_batch_bias_error_nt: 10.0,
        spikes_batch_attitude_rms_deg: 0.05,
        spikes_ekf_final_bias_error_nt: 30.0,
        step_found_after_s: Some(100.0),
        step_ekf_bias_error_10min_nt: 50.0,
        step_uplink_bias_error_nt: 20.0,
        jitter_batch_bias_error_nt: 10.0,
        jitter_batch_attitude_rms_deg: 0.05,
        coupling_batch_bias_error_nt: 10.0,
        coupling_batch_attitude_rms_deg: 0.05,
        ..TrustRun::default()
    }
}

/// `worst` keeps a NaN wherever it is (the old `fold(0.0, f64::max)` returned 3 here).
#[test]
fn the_worst_of_values_with_a_nan_is_nan() {
    assert_eq!(worst([1.0, 3.0, 2.0].into_iter()), 3.0);
    for v in [
        [f64::NAN, 1.0, 3.0],
        [1.0, f64::NAN, 3.0],
        [1.0, 3.0, f64::NAN],
    ] {
        assert!(worst(v.into_iter()).is_nan(), "{v:?}");
    }
    assert!(mean([1.0, f64::NAN].into_iter(), 2).is_nan());
    assert!(rms(&[1.0, f64::NAN]).is_nan());
}

/// One pass whose figure is NaN fails that figure's row and the table, whatever the
/// other passes gave, for every kind of reduction (worst, ratio, mean, sum); the clean
/// passes meet every row. Fails on the old `worst`, which dropped the NaN.
#[test]
fn a_nan_figure_in_one_pass_fails_its_trust_row() {
    let clean = trust_summary(&[trust_run(), trust_run()]);
    assert!(clean.all_met, "{:?}", clean.rows);
    type Poison = (&'static str, fn(&mut TrustRun));
    let cases: [Poison; 5] = [
        ("batch bias error", |r| r.batch_bias_error_nt = f64::NAN),
        ("EKF attitude RMS, last 20 min", |r| {
            r.ekf_attitude_rms_last20_deg = f64::NAN
        }),
        ("spikes: batch attitude RMS / without spikes", |r| {
            r.spikes_batch_attitude_rms_deg = f64::NAN
        }),
        ("mean NEES per dof, batch (9 parameters)", |r| {
            r.batch_nees = f64::NAN
        }),
        ("1000 nT step: found after", |r| r.step_found_after_s = None),
    ];
    for (row, poison) in cases {
        let mut bad = trust_run();
        poison(&mut bad);
        let s = trust_summary(&[trust_run(), bad, trust_run()]);
        let r = s.rows.iter().find(|r| r.what == row).expect(row);
        assert!(!r.met, "{row}: {}", r.value);
        assert!(!s.all_met, "{row}");
        assert_eq!(s.rows.iter().filter(|r| !r.met).count(), 1, "{row}");
    }
}

/// The exact-model and EKF summaries keep a NaN too: the bench's `value <= target` checks
/// are then false.
#[test]
fn the_summaries_keep_a_nan() {
    let run = |att: f64| Run {
        global_minimum: true,
        attitude_rms_deg: att,
        ..Run::default()
    };
    let s = exact_summary(&[run(0.01), run(f64::NAN), run(0.02)]).unwrap();
    assert!(s.attitude_rms_worst_deg.is_nan() && s.attitude_rms_mean_deg.is_nan());
    let me = model_error_summary(&[run(0.01), run(f64::NAN)]).unwrap();
    assert!(me.attitude_rms_worst_deg.is_nan());
    let ekf = |bias: f64| {
        Ok(EkfRun {
            attitude_after_20min_deg: 1.0,
            bias_after_20min_nt: bias,
            bias_10min_after_step_nt: 50.0,
            filter_attitude_rms_deg: 1.0,
            smoother_attitude_rms_deg: 0.5,
            seconds: 1.0,
        })
    };
    let e = ekf_summary(&[ekf(60.0), ekf(f64::NAN)]).unwrap();
    assert!(e.bias_after_20min_worst_nt.is_nan());
    assert_eq!(
        ekf_summary(&[ekf(60.0), ekf(70.0)])
            .unwrap()
            .bias_after_20min_worst_nt,
        70.0
    );
}
