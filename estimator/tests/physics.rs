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

/// First time [s] the attitude is within 10° of the orbital frame, from a list of
/// `(t, angle_deg)`.
fn first_within_10_deg(angles: impl IntoIterator<Item = (f64, f64)>) -> Option<f64> {
    angles.into_iter().find(|&(_, a)| a <= 10.0).map(|(t, _)| t)
}

/// The same closed loop as the design's, integrated by code that shares nothing with it but
/// the environment: the direction cosine matrix `A` (orbital → body) with `Ȧ = −[ω_rel×]·A`
/// rather than the quaternion, Euler's equations `J·Ω̇ = −Ω×JΩ + m×B + 3μ/r³·e₃×Je₃` written
/// anew, fixed-step RK4 at 0.25 s rather than adaptive DOPRI5, and the law
/// `m = −k_ω·B×ω − k_a·B×S` with its saturation from `CONVENTIONS.md`, held over each 1 s
/// control period (zero-order hold). Returns `(t, angle to the orbital frame [deg])` per second.
fn rk4_closed_loop(
    env: &impl Environment,
    j: Matrix3<f64>,
    gains: (f64, f64),
    m_max: f64,
    q0: Quat,
    omega_rel0_rad_s: Vector3<f64>,
    duration_s: f64,
) -> Vec<(f64, f64)> {
    const MU_KM3_S2: f64 = 398_600.441_8;
    let w_orb0 = env.at(0.0).unwrap().w_orb_rad_s;
    let mut a = attitude_matrix(&q0);
    let mut omega = omega_rel0_rad_s + a.column(1) * w_orb0;
    let derivative = |t: f64, a: &Matrix3<f64>, omega: &Vector3<f64>, m: &Vector3<f64>| {
        let e = env.at(t).unwrap();
        let omega_rel = omega - a.column(1) * e.w_orb_rad_s;
        let b_t = a * e.b_orb_nt * 1e-9;
        let e3 = a.column(2).into_owned();
        let torque = m.cross(&b_t) + e3.cross(&(j * e3)) * (3.0 * MU_KM3_S2 / e.r_km.powi(3))
            - omega.cross(&(j * omega));
        let a_dot = -skew(&omega_rel) * a;
        let omega_dot = j.lu().solve(&torque).unwrap();
        (a_dot, omega_dot)
    };
    let h = 0.25;
    let mut out = Vec::new();
    for k in 0..duration_s as usize {
        let t = k as f64;
        let angle = ((a.trace() - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        out.push((t, angle));
        // The law at the control instant, from the true field and rate.
        let e = env.at(t).unwrap();
        let b_t = a * e.b_orb_nt * 1e-9;
        let omega_rel = omega - a.column(1) * e.w_orb_rad_s;
        let s = Vector3::new(
            a[(1, 2)] - a[(2, 1)],
            a[(2, 0)] - a[(0, 2)],
            a[(0, 1)] - a[(1, 0)],
        );
        let mut m = -b_t.cross(&omega_rel) * gains.0 - b_t.cross(&s) * gains.1;
        let peak = m.amax();
        if peak > m_max {
            m *= m_max / peak;
        }
        for i in 0..4 {
            let t0 = t + i as f64 * h;
            let (k1a, k1w) = derivative(t0, &a, &omega, &m);
            let (k2a, k2w) = derivative(
                t0 + h / 2.0,
                &(a + k1a * (h / 2.0)),
                &(omega + k1w * (h / 2.0)),
                &m,
            );
            let (k3a, k3w) = derivative(
                t0 + h / 2.0,
                &(a + k2a * (h / 2.0)),
                &(omega + k2w * (h / 2.0)),
                &m,
            );
            let (k4a, k4w) = derivative(t0 + h, &(a + k3a * h), &(omega + k3w * h), &m);
            a += (k1a + k2a * 2.0 + k3a * 2.0 + k4a) * (h / 6.0);
            omega += (k1w + k2w * 2.0 + k3w * 2.0 + k4w) * (h / 6.0);
            // Back onto the rotations (polar decomposition by SVD).
            let svd = a.svd(true, true);
            a = svd.u.unwrap() * svd.v_t.unwrap();
        }
    }
    out
}

/// An outside check of the gain design (issue 26, item 3): the settling time the design grades
/// a gain pair by (`control::closed_loop`: the on-board law on noisy, biased measurements,
/// DOPRI5 on a sampled environment) is met within ±20 % by two other simulations of the same
/// tumble and gains: `sim::simulate` (an ideal controller, SGP4 and IGRF at every integrator
/// stage, DOPRI5 at the truth tolerance) and [`rk4_closed_loop`] above (independent dynamics
/// and kinematics, fixed-step RK4). Both hold the attitude within 10° over the last orbit.
#[test]
fn val_gain_design_settling_resimulated() {
    use estimator::control::{closed_loop, DesignSpec, Gains};
    use estimator::environment::SampledEnvironment;
    use rand::SeedableRng;
    let full = env();
    let j = Inertia::siriussat().j_kgm2;
    let mut spec = DesignSpec::new(j, 0.1);
    spec.duration_s = 4.0 * 5560.0;
    let gains = Gains {
        k_omega: 2e4,
        k_a: 10.0,
    };
    let q0 = Quat::new(0.3, -0.5, 0.2, 0.78).normalize();
    let omega_rel0 =
        Vector3::new(0.6, -0.48, 0.64).normalize() * spec.initial_rate_dps.to_radians();
    let table = SampledEnvironment::new(&full, spec.duration_s + 10.0, 5.0).unwrap();
    let w_orb0 = full.at(0.0).unwrap().w_orb_rad_s;
    let start = AttitudeState::from_relative(q0, omega_rel0, w_orb0);
    let inertia = Inertia::new(j).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (design_t, design_steady, _, _) =
        closed_loop(&table, &inertia, &gains, &spec, &start, &mut rng).unwrap();
    let design_t = design_t.expect("the design's loop settles");
    assert!(design_steady < 10.0, "{design_steady}");

    let rk4 = rk4_closed_loop(
        &table,
        j,
        (gains.k_omega, gains.k_a),
        spec.dipole_max_am2,
        q0,
        omega_rel0,
        spec.duration_s,
    );
    let mut sc = scenario();
    sc.duration_s = spec.duration_s;
    sc.q0 = [q0.x, q0.y, q0.z, q0.w];
    sc.omega_rel0_dps = [omega_rel0.x, omega_rel0.y, omega_rel0.z].map(f64::to_degrees);
    sc.inertia_kgm2 = [
        [j[(0, 0)], j[(0, 1)], j[(0, 2)]],
        [j[(1, 0)], j[(1, 1)], j[(1, 2)]],
        [j[(2, 0)], j[(2, 1)], j[(2, 2)]],
    ];
    (sc.k_omega, sc.k_a, sc.dipole_max_am2) = (Some(gains.k_omega), Some(gains.k_a), Some(0.1));
    let sim = simulate(&sc).unwrap();
    let sim_angles: Vec<(f64, f64)> = sim
        .truth
        .iter()
        .map(|s| {
            let w = s.q[3].abs().min(1.0);
            (s.t_s, (2.0 * w.acos()).to_degrees())
        })
        .collect();
    let last_orbit = spec.duration_s - 5560.0;
    for (name, angles) in [("RK4", &rk4), ("sim", &sim_angles)] {
        let t = first_within_10_deg(angles.iter().copied())
            .unwrap_or_else(|| panic!("{name}: never within 10°"));
        // Measured: the design 8019 s (4.16° RMS after), RK4 and sim both 7898 s (5.22°): 1.5 %.
        assert!(
            (t - design_t).abs() <= 0.2 * design_t,
            "{name}: settles at {t} s, the design at {design_t} s"
        );
        // The design's steady figure: the RMS angle over the last orbit (a NaN fails).
        let last: Vec<f64> = angles
            .iter()
            .filter(|(t, _)| *t >= last_orbit)
            .map(|&(_, a)| a * a)
            .collect();
        let rms = (last.iter().sum::<f64>() / last.len() as f64).sqrt();
        eprintln!("{name}: settles at {t} s (design {design_t} s), last orbit RMS {rms:.2}° (design {design_steady:.2}°)");
        assert!(rms < 10.0, "{name}: {rms:.1}° RMS over the last orbit");
    }
}
