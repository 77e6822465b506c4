//! Speed of the per-pass estimators on one simulated 60-minute, 3601-sample pass:
//! `cargo bench -p estimator --bench reconstruction`. The pass is the example tumble with the
//! model errors of the accuracy targets (`sim::add_model_errors`, seed 3), so every stage does
//! the work it does on a real pass: the whole chain with the default options, and its stages.
use criterion::{criterion_group, criterion_main, Criterion};
use estimator::attitude::Inertia;
use estimator::calibration::{calibrate, calibrate_robust};
use estimator::ekf::{filter_magnetometer, filter_with_gyro, FilterModel, Initial, Tuning};
use estimator::pipeline::{self, Options, Satellite};
use estimator::reconstruction::{gyro_bias, reconstruct, BatchOptions, Extras, Pass};
use estimator::sim::{add_model_errors, simulate, Scenario};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;

fn benches(c: &mut Criterion) {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    let mut sc: Scenario = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    add_model_errors(&mut sc, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    let sim = simulate(&sc).unwrap();
    let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
    let j = Matrix3::from_fn(|i, k| sc.inertia_kgm2[i][k]);
    let (meas, refs) = pass.calibration_pairs();
    let cal = calibrate(&meas, &refs, false).unwrap();
    let mut g = c.benchmark_group("pass_3601_samples");
    g.sample_size(10);
    g.bench_function("whole_chain_default_options", |b| {
        b.iter(|| {
            pipeline::run(
                &sim.telemetry,
                &sim.tle,
                &Satellite::siriussat1(),
                &Options::default(),
                &mut |_| {},
            )
            .unwrap()
        })
    });
    g.bench_function("prepare_pass_sgp4_igrf_table", |b| {
        b.iter(|| Pass::new(&sim.telemetry, &sim.tle).unwrap())
    });
    g.bench_function("scalar_calibration_robust_bias_and_full", |b| {
        b.iter(|| {
            calibrate_robust(&meas, &refs, None, &[], false).unwrap();
            calibrate_robust(&meas, &refs, None, &[], true).unwrap()
        })
    });
    g.bench_function("batch_global_search_9_params", |b| {
        b.iter(|| reconstruct(&pass, &j, &cal, &BatchOptions::default()).unwrap())
    });
    let with_extras = BatchOptions {
        extras: Extras {
            residual_dipole: true,
            inertia: true,
            ..Extras::default()
        },
        ..BatchOptions::default()
    };
    g.bench_function("batch_global_search_17_params", |b| {
        b.iter(|| reconstruct(&pass, &j, &cal, &with_extras).unwrap())
    });
    let batch = reconstruct(&pass, &j, &cal, &with_extras).unwrap();
    let gyro = gyro_bias(&pass, &batch).unwrap();
    let initial = Initial {
        q: batch.q0,
        omega_abs_rad_s: batch.omega0_abs_rad_s,
        mag_bias_nt: batch.mag_bias_nt,
        gyro_bias_rad_s: gyro.0.map(f64::to_radians),
        attitude_sigma_rad: 0.17,
        rate_sigma_rad_s: 0.01,
        bias_sigma_nt: 300.0,
        gyro_bias_sigma_rad_s: 0.017,
    };
    let model = FilterModel {
        inertia: Inertia::new(batch.inertia_kgm2.unwrap_or(j)).unwrap(),
        residual_dipole_am2: batch.residual_dipole_am2.unwrap_or_else(Vector3::zeros),
        coupling_nt_per_am2: Matrix3::zeros(),
        mag_scale: Matrix3::zeros(),
        model_rate_density: batch.torque_noise_density,
    };
    g.bench_function("ekf_and_rts_smoother_9_states", |b| {
        b.iter(|| filter_magnetometer(&pass, &model, &initial, &Tuning::default()).unwrap())
    });
    g.bench_function("ekf_and_rts_smoother_12_states_gyro", |b| {
        b.iter(|| filter_with_gyro(&pass, &model, &initial, &Tuning::default()).unwrap())
    });
    g.finish();
}

criterion_group!(reconstruction, benches);
criterion_main!(reconstruction);
