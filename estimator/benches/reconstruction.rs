//! Speed of the per-pass estimators on one simulated 60-minute, 3601-sample pass:
//! `cargo bench -p estimator --bench reconstruction`.
use criterion::{criterion_group, criterion_main, Criterion};
use estimator::attitude::Inertia;
use estimator::calibration::calibrate;
use estimator::ekf::{filter_magnetometer, Initial, Tuning};
use estimator::reconstruction::{reconstruct, BatchOptions, Extras, Pass};
use estimator::sim::{simulate, Scenario};
use nalgebra::{Matrix3, Vector3};

fn benches(c: &mut Criterion) {
    let path = format!("{}/../examples/tumble.json", env!("CARGO_MANIFEST_DIR"));
    let sc: Scenario = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let sim = simulate(&sc).unwrap();
    let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
    let j = Matrix3::from_fn(|i, k| sc.inertia_kgm2[i][k]);
    let (meas, refs) = pass.calibration_pairs();
    let cal = calibrate(&meas, &refs, false).unwrap();
    let mut g = c.benchmark_group("pass_3601_samples");
    g.sample_size(10);
    g.bench_function("scalar_calibration", |b| {
        b.iter(|| calibrate(&meas, &refs, false).unwrap())
    });
    g.bench_function("prepare_pass_sgp4_igrf_table", |b| {
        b.iter(|| Pass::new(&sim.telemetry, &sim.tle).unwrap())
    });
    g.bench_function("batch_global_search_9_params", |b| {
        b.iter(|| reconstruct(&pass, &j, &cal, &BatchOptions::default()).unwrap())
    });
    let with_extras = BatchOptions {
        extras: Extras {
            residual_dipole: true,
            inertia: true,
        },
        ..BatchOptions::default()
    };
    g.bench_function("batch_global_search_17_params", |b| {
        b.iter(|| reconstruct(&pass, &j, &cal, &with_extras).unwrap())
    });
    let batch = reconstruct(&pass, &j, &cal, &BatchOptions::default()).unwrap();
    let initial = Initial {
        q: batch.q0,
        omega_abs_rad_s: batch.omega0_abs_rad_s,
        mag_bias_nt: cal.bias_nt,
        gyro_bias_rad_s: Vector3::zeros(),
        attitude_sigma_rad: 0.2,
        rate_sigma_rad_s: 0.01,
        bias_sigma_nt: 300.0,
        gyro_bias_sigma_rad_s: 0.1,
    };
    let inertia = Inertia::new(j).unwrap();
    g.bench_function("ekf_and_rts_smoother", |b| {
        b.iter(|| filter_magnetometer(&pass, &inertia, &initial, &Tuning::default()).unwrap())
    });
    g.finish();
}

criterion_group!(reconstruction, benches);
criterion_main!(reconstruction);
