//! Physics checks that can fail: equilibria, kinematics along real trajectories, simulator
//! output consistency.
use estimator::attitude::{
    attitude_error_rad, attitude_matrix, canonical, quat_from_matrix, quat_mul, skew,
    AttitudeState, Inertia, Propagator, Quat,
};
use estimator::environment::{Environment, OrbitEnvironment};
use estimator::integrate::Tolerance;
use estimator::orbit::Tle;
use estimator::sim::{simulate, Scenario};
use estimator::telemetry::Telemetry;
use estimator::time::parse_utc;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

const TLE: &str = "SIRIUSSAT-1\n1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869\n";

fn env() -> OrbitEnvironment {
    OrbitEnvironment::new(
        Tle::parse(TLE).unwrap(),
        parse_utc("2019-10-24T18:30:00Z").unwrap(),
    )
    .unwrap()
}

fn scenario() -> Scenario {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Largest attitude excursion [deg] over an hour from a small tilt about the orbital frame,
/// with the gravity gradient as the only torque.
fn gg_excursion_deg(diag: [f64; 3]) -> f64 {
    let inertia = Inertia::new(Matrix3::from_diagonal(&Vector3::from(diag))).unwrap();
    let env = env();
    let tilt = Quat::new(
        0.5f64.to_radians().sin() * 0.6,
        0.5f64.to_radians().sin() * 0.8,
        0.0,
        0.5f64.to_radians().cos(),
    );
    let s0 = AttitudeState::from_relative(tilt, Vector3::zeros(), env.at(0.0).unwrap().w_orb_rad_s);
    let times: Vec<f64> = (0..=360).map(|k| k as f64 * 10.0).collect();
    let states = Propagator::new(
        &inertia,
        &env,
        Tolerance {
            abs: 1e-11,
            rel: 1e-11,
        },
    )
    .propagate(&s0, &times, &[])
    .unwrap();
    let identity = Quat::new(0.0, 0.0, 0.0, 1.0);
    states
        .iter()
        .map(|s| attitude_error_rad(&s.q, &identity).to_degrees())
        .fold(0.0, f64::max)
}

#[test]
fn gravity_gradient_stable_inertia_stays_in_the_orbital_frame() {
    // Lagrange region: J_pitch (orbit normal, y) > J_roll (along-track, x) > J_yaw (radial, z).
    let stable = gg_excursion_deg([6.0e-3, 8.0e-3, 2.0e-3]);
    assert!(
        stable < 2.0,
        "stable inertia drifted {stable:.3} deg from a 1 deg tilt"
    );
    // The same start with the radial axis the major axis is unstable and must leave.
    let unstable = gg_excursion_deg([6.0e-3, 2.0e-3, 8.0e-3]);
    assert!(
        unstable > 10.0,
        "unstable inertia stayed within {unstable:.3} deg"
    );
}

#[test]
fn a_dot_equals_minus_omega_cross_a_along_a_trajectory() {
    let inertia = Inertia::siriussat();
    let env = env();
    let w = env.at(0.0).unwrap().w_orb_rad_s;
    let s0 = AttitudeState::from_relative(
        Quat::new(0.3, -0.5, 0.2, 0.78),
        Vector3::new(2.0, -3.0, 4.0).map(f64::to_radians),
        w,
    );
    let mut prop = Propagator::new(&inertia, &env, Tolerance::TRUTH);
    let m = Vector3::new(0.02, -0.01, 0.015);
    let h = 1e-3;
    for t in [100.0, 1000.0, 2500.0] {
        // Difference over 2h from one state, so the long integration's error cancels.
        let before = prop.step(&s0, 0.0, t - h, &m).unwrap();
        let s = prop.step(&before, t - h, t, &m).unwrap();
        let after = prop.step(&before, t - h, t + h, &m).unwrap();
        let a_dot = (attitude_matrix(&after.q) - attitude_matrix(&before.q)) / (2.0 * h);
        let omega = s.omega_rel_rad_s(env.at(t).unwrap().w_orb_rad_s);
        let expect = -skew(&omega) * attitude_matrix(&s.q);
        assert!(
            (a_dot - expect).norm() < 1e-8 * expect.norm().max(1e-3),
            "t={t}: {}",
            (a_dot - expect).norm()
        );
    }
}

#[test]
fn simulator_round_trips_through_the_csv_reader() {
    let mut sc = scenario();
    sc.duration_s = 300.0;
    sc.k_omega = Some(2.0e4);
    sc.k_a = Some(5.0);
    sc.dipole_max_am2 = Some(0.05);
    let sim = simulate(&sc).unwrap();
    let back = Telemetry::parse_csv(&sim.telemetry.to_csv()).unwrap();
    assert_eq!(back.samples.len(), 301);
    assert!(back.has_gyro && back.has_dipole);
    for (a, b) in sim.telemetry.samples.iter().zip(&back.samples) {
        assert_eq!(a.time, b.time);
        for i in 0..3 {
            assert!((a.mag_nt[i].unwrap() - b.mag_nt[i].unwrap()).abs() <= 5e-4);
            assert!((a.gyro_dps[i].unwrap() - b.gyro_dps[i].unwrap()).abs() <= 5e-7);
            assert_eq!(a.dipole_am2[i], b.dipole_am2[i]);
        }
    }
    // The noise matches the scenario's standard deviation.
    let resid: Vec<f64> = sim
        .telemetry
        .samples
        .iter()
        .zip(&sim.truth)
        .flat_map(|(s, t)| {
            let model = attitude_matrix(&Quat::from(t.q)) * Vector3::from(t.b_orb_nt)
                + Vector3::from(t.mag_bias_nt);
            (0..3).map(move |i| s.mag_nt[i].unwrap() - model[i])
        })
        .collect();
    let sd = (resid.iter().map(|r| r * r).sum::<f64>() / resid.len() as f64).sqrt();
    assert!((sd / sc.mag_noise_nt - 1.0).abs() < 0.1, "noise sd {sd}");
}

#[test]
fn onboard_damping_slows_a_tumble() {
    let mut sc = scenario();
    sc.duration_s = 1800.0;
    sc.mag_noise_nt = 0.0;
    sc.gyro_noise_dps = 0.0;
    sc.k_omega = Some(3.0e4);
    sc.k_a = Some(0.0);
    sc.dipole_max_am2 = Some(0.1);
    let sim = simulate(&sc).unwrap();
    let rate = |k: usize| Vector3::from(sim.truth[k].omega_rel_dps).norm();
    assert!(rate(1800) < 0.5 * rate(0), "{} -> {}", rate(0), rate(1800));
}

proptest! {
    #[test]
    fn quaternion_matrix_round_trip(v in prop::array::uniform4(-1.0f64..1.0), u in prop::array::uniform4(-1.0f64..1.0)) {
        let q = Quat::from(v);
        let p = Quat::from(u);
        prop_assume!(q.norm() > 0.1 && p.norm() > 0.1);
        let (q, p) = (q.normalize(), p.normalize());
        let a = attitude_matrix(&q);
        prop_assert!((a * a.transpose() - Matrix3::identity()).norm() < 1e-12);
        prop_assert!((quat_from_matrix(&a) - canonical(&q)).norm() < 1e-12);
        prop_assert!((attitude_matrix(&quat_mul(&p, &q)) - attitude_matrix(&p) * a).norm() < 1e-12);
        prop_assert!(canonical(&q).w >= 0.0);
    }
}

/// The proposed gains bring SiriusSat-1 tumbling at 5 deg/s to within 10° of the orbital frame.
#[test]
fn designed_gains_settle_a_5_dps_tumble() {
    use estimator::control::{design_gains, DesignSpec};
    use estimator::environment::SampledEnvironment;
    let full = env();
    let mut spec = DesignSpec::new(Inertia::siriussat().j_kgm2, 0.1);
    spec.starts = 2;
    spec.k_omega_grid = vec![1e4, 2e4];
    spec.k_a_grid = vec![10.0, 20.0];
    let table = SampledEnvironment::new(&full, spec.duration_s + 10.0, 5.0).unwrap();
    let (best, sweep) = design_gains(&table, full.at(0.0).unwrap().w_orb_rad_s, &spec).unwrap();
    assert_eq!(sweep.len(), 4);
    assert_eq!(best.settled, best.starts, "{best:?}");
    assert!(best.settle_time_s.is_some());
    assert!(best.steady_error_deg < 10.0);
}
