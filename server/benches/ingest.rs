//! Server-side ingest of one 3601-row CSV pass: parse, then store samples and the raw body in one
//! transaction on an on-disk SQLite file (WAL, full sync). `cargo bench -p magops --bench ingest`.
use criterion::{criterion_group, criterion_main, Criterion};
use magops::app::passes::{upload, Upload};
use magops::ingest::parse_upload;

fn bench(c: &mut Criterion) {
    let sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../../examples/tumble.json")).unwrap();
    let csv = estimator::sim::simulate(&sc).unwrap().telemetry.to_csv();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let pool = rt
        .block_on(magops::db::open(
            dir.path().join("bench.db").to_str().unwrap(),
        ))
        .unwrap();
    let (admin, _) = rt
        .block_on(magops::db::create_token(
            &pool,
            "bench",
            magops::db::Role::Admin,
            magops::config::DEFAULT_TOKEN_DAYS,
        ))
        .unwrap();
    let sat: i64 = rt
        .block_on(sqlx::query_scalar("INSERT INTO satellites (name, params, created_at) VALUES ('B', '{}', '2020-01-01T00:00:00Z') RETURNING id").fetch_one(&pool))
        .unwrap();
    let mut g = c.benchmark_group("ingest_csv_3601_rows");
    g.sample_size(20);
    g.bench_function("parse", |b| {
        b.iter(|| parse_upload("text/csv", None, csv.as_bytes()).unwrap())
    });
    g.bench_function("parse_and_store_one_transaction", |b| {
        b.iter(|| {
            rt.block_on(async {
                let parsed = parse_upload("text/csv", None, csv.as_bytes()).unwrap();
                // The upload's own write transaction; `allow`: the same bytes each iteration.
                let up = Upload {
                    satellite_id: sat,
                    station_id: None,
                    user_id: admin.id,
                    body: csv.as_bytes(),
                    parsed: &parsed,
                    duplicate: Some("allow"),
                };
                upload(&pool, up, i64::MAX).await.unwrap();
            })
        })
    });
    g.finish();

    // The pass page of a 3601-sample pass, server-side: the run's JSON and every plot.
    let sim = estimator::sim::simulate(&sc).unwrap();
    let report = estimator::pipeline::run(
        &sim.telemetry,
        &sim.tle,
        &estimator::pipeline::Satellite::siriussat1(),
        &estimator::pipeline::Options::default(),
        &mut |_| {},
    )
    .unwrap();
    let result = serde_json::to_value(&report).unwrap();
    let mut g = c.benchmark_group("pass_page_3601_samples");
    g.sample_size(10);
    g.bench_function("run_json_and_all_plots", |b| {
        b.iter(|| {
            let body = serde_json::to_string(&result).unwrap();
            let svgs: usize = magops::plots::PlotName::ALL
                .into_iter()
                .map(|n| {
                    magops::plots::render(n, &report, &sim.telemetry, (None, None), (900, 420))
                        .unwrap()
                        .len()
                })
                .sum();
            body.len() + svgs
        })
    });
    g.finish();
}

criterion_group!(ingest, bench);
criterion_main!(ingest);
