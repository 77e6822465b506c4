//! Server-side ingest of one 3601-row CSV pass: parse, then store samples and the raw body in one
//! transaction on an on-disk SQLite file (WAL, full sync). `cargo bench -p magops --bench ingest`.
use criterion::{criterion_group, criterion_main, Criterion};
use magops::ingest::{parse_upload, store_pass};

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
                let mut tx = pool.begin().await.unwrap();
                store_pass(
                    &mut tx,
                    sat,
                    None,
                    admin.id,
                    "text/csv",
                    csv.as_bytes(),
                    &parsed,
                )
                .await
                .unwrap();
                tx.commit().await.unwrap();
            })
        })
    });
    g.finish();
}

criterion_group!(ingest, bench);
criterion_main!(ingest);
