//! A finished run's plot drawn (what the first request for it costs besides loading) against
//! the same plot from the cache (what every later request costs): all eight plots of a
//! one-hour simulated pass (the demo's length, 3601 samples) at the dashboard's size.
//! `cargo bench -p magops --bench plots`.
use criterion::{criterion_group, criterion_main, Criterion};
use magops::http::plot_cache::{Key, PlotCache};
use magops::plots::{self, PlotName};
use std::sync::Arc;

fn bench(c: &mut Criterion) {
    let sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../../examples/tumble.json")).unwrap();
    let sim = estimator::sim::simulate(&sc).unwrap();
    let sat: estimator::pipeline::Satellite = serde_json::from_value(serde_json::json!({
        "inertia_kgm2": sc.inertia_kgm2,
        "dipole_max_Am2": 0.01,
        "mag_noise_nT": sc.mag_noise_nt,
        "gyro_noise_dps": sc.gyro_noise_dps,
    }))
    .unwrap();
    let report = estimator::pipeline::run(
        &sim.telemetry,
        &sim.tle,
        &sat,
        &Default::default(),
        &mut |_| {},
    )
    .unwrap();
    let size = (900, 420);
    let cache = PlotCache::default();
    let mut g = c.benchmark_group("plot_one_hour_pass");
    g.sample_size(10);
    g.bench_function("render_all_8", |b| {
        b.iter(|| {
            for name in PlotName::ALL {
                let svg = plots::render(name, &report, &sim.telemetry, (None, None), size).unwrap();
                cache.put(
                    Key::new(1, "2024-01-01T00:00:00Z", name, (None, None), size),
                    Arc::new(svg),
                );
            }
        })
    });
    g.bench_function("cached_all_8", |b| {
        b.iter(|| {
            for name in PlotName::ALL {
                let svg = cache
                    .get(&Key::new(
                        1,
                        "2024-01-01T00:00:00Z",
                        name,
                        (None, None),
                        size,
                    ))
                    .unwrap();
                // What the handler does with a hit: one copy into the response body.
                std::hint::black_box(svg.as_str().to_owned());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
