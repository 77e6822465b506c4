//! The sparse table's rules (NaN and empty figures) and the bias bound.
use super::*;

#[test]
fn nan_and_empty_figures_are_never_met() {
    assert!(worst_strict([1.0, f64::NAN, 3.0].into_iter()).is_nan());
    assert!(worst_strict(std::iter::empty()).is_nan());
    assert_eq!(worst_strict([1.0, 3.0, 2.0].into_iter()), 3.0);
    assert!(mean_strict([1.0, f64::NAN].into_iter()).is_nan());
    assert!(mean_strict(std::iter::empty()).is_nan());
    for t in [
        Target::AtMost(1.0),
        Target::AtLeast(1.0),
        Target::Within(0.3, 3.0),
    ] {
        assert!(!met(f64::NAN, t));
    }
    // A failed run makes its cadence's figures NaN, hence not met.
    let ok = CadenceRun {
        sample_s: 10.0,
        global_minimum: true,
        batch_bias_error_nt: 10.0,
        batch_attitude_rms_deg: 0.1,
        batch_nees: 1.0,
        ekf_final_bias_error_nt: 10.0,
        ekf_attitude_rms_last20_deg: 0.1,
        ..CadenceRun::default()
    };
    let rows = cadence_rows(std::slice::from_ref(&ok));
    assert!(rows.iter().all(|r| r.met != Some(false)), "{rows:#?}");
    let failed = CadenceRun {
        sample_s: 10.0,
        error: Some("boom".into()),
        ..CadenceRun::default()
    };
    let rows = cadence_rows(&[ok.clone(), failed]);
    assert!(rows
        .iter()
        .filter(|r| r.target.is_some())
        .all(|r| r.met == Some(false)));
    // A full run whose EKF figure is NaN fails that figure only.
    let nan = CadenceRun {
        ekf_attitude_rms_last20_deg: f64::NAN,
        ..ok
    };
    let rows = cadence_rows(&[nan]);
    let bad: Vec<&str> = rows
        .iter()
        .filter(|r| r.met == Some(false))
        .map(|r| r.key.as_str())
        .collect();
    assert_eq!(bad, ["cadence_10s.ekf_attitude_rms_last20"]);
    assert!(beacon_rows(&[BeaconRun {
        bias_z: f64::NAN,
        calibration_only: true,
        bias_nees: 1.0,
        ..BeaconRun::default()
    }])[1]
        .met
        .is_some_and(|m| !m));
}

/// The bound of readings spread over all directions is σ·√(3/n) per axis.
#[test]
fn the_bias_bound_of_isotropic_readings() {
    let b = Vector3::new(100.0, -50.0, 20.0);
    let dirs = [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ];
    let meas: Vec<Vector3<f64>> = dirs.iter().map(|d| b + d * 30_000.0).collect();
    let bound = bias_bound(&meas, &b, 300.0);
    for x in bound {
        assert!((x - 300.0 / 2f64.sqrt()).abs() < 1e-9, "{x}");
    }
}
