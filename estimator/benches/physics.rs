//! Speed of the physics core: `cargo bench -p estimator --bench physics`.
use criterion::{criterion_group, criterion_main, Criterion};
use estimator::attitude::{AttitudeState, Inertia, Propagator, Quat};
use estimator::environment::{
    Environment, OrbitEnvironment, SampledEnvironment, DEFAULT_TABLE_STEP_S,
};
use estimator::geomag::Coefficients;
use estimator::integrate::Tolerance;
use estimator::orbit::Tle;
use estimator::time::parse_utc;
use nalgebra::Vector3;
use std::hint::black_box;

const TLE: &str = "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869";

fn benches(c: &mut Criterion) {
    let coeffs = Coefficients::at(2019.8).unwrap();
    c.bench_function("igrf14_field_geocentric_degree13", |b| {
        b.iter(|| {
            coeffs
                .field_geocentric(black_box(6790.0), black_box(0.9), black_box(2.1))
                .unwrap()
        })
    });
    c.bench_function("igrf14_coefficients_and_field_geodetic", |b| {
        b.iter(|| {
            Coefficients::at(black_box(2019.8))
                .unwrap()
                .field_geodetic(black_box(0.5), black_box(1.0), black_box(420.0))
                .unwrap()
        })
    });

    let full = OrbitEnvironment::new(
        Tle::parse(TLE).unwrap(),
        parse_utc("2019-10-24T18:30:00Z").unwrap(),
    )
    .unwrap();
    c.bench_function("orbit_environment_point_sgp4_igrf", |b| {
        b.iter(|| full.at(black_box(1234.5)).unwrap())
    });
    c.bench_function("environment_table_1h_5s", |b| {
        b.iter(|| SampledEnvironment::new(&full, 3600.0, DEFAULT_TABLE_STEP_S).unwrap())
    });

    let table = SampledEnvironment::new(&full, 3600.0, DEFAULT_TABLE_STEP_S).unwrap();
    let inertia = Inertia::siriussat();
    let times: Vec<f64> = (0..=3600).map(f64::from).collect();
    let s0 = AttitudeState::from_relative(
        Quat::new(0.3, -0.5, 0.2, 0.78),
        Vector3::new(2.0, -3.0, 4.0).map(f64::to_radians),
        1.13e-3,
    );
    let mut group = c.benchmark_group("propagate_1h_1hz");
    group.sample_size(20);
    group.bench_function("truth_tolerance_table_env", |b| {
        b.iter(|| {
            Propagator::new(&inertia, &table, Tolerance::TRUTH)
                .propagate(&s0, &times, &[])
                .unwrap()
        })
    });
    group.bench_function("tolerance_1e-8_table_env", |b| {
        b.iter(|| {
            Propagator::new(
                &inertia,
                &table,
                Tolerance {
                    abs: 1e-8,
                    rel: 1e-8,
                },
            )
            .propagate(&s0, &times, &[])
            .unwrap()
        })
    });
    group.sample_size(10);
    group.bench_function("truth_tolerance_full_sgp4_igrf_env", |b| {
        b.iter(|| {
            Propagator::new(&inertia, &full, Tolerance::TRUTH)
                .propagate(&s0, &times, &[])
                .unwrap()
        })
    });
    group.finish();
}

criterion_group!(physics, benches);
criterion_main!(physics);
