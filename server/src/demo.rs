//! The embedded default: on an empty database, SiriusSat-1 (preset), a ground station, one
//! simulated pass with its run queued, and an admin user whose token is printed once.
use crate::db::{self, Role};
use crate::ingest;
use crate::worker;
use estimator::pipeline::Options;
use estimator::sim::{simulate, Scenario};
use sqlx::SqlitePool;

const SCENARIO: &str = include_str!("../../examples/tumble.json");

/// Seeds the demo when the database has no satellite; returns the admin token then.
pub async fn seed(pool: &SqlitePool) -> anyhow::Result<Option<String>> {
    let satellites: i64 = sqlx::query_scalar("SELECT count(*) FROM satellites")
        .fetch_one(pool)
        .await?;
    if satellites > 0 {
        return Ok(None);
    }
    let (admin, token) = db::create_token(pool, "admin", Role::Admin).await?;
    let (sat, tle) = crate::api::preset("siriussat-1").expect("built-in preset");
    let scenario: Scenario = serde_json::from_str(SCENARIO)?;
    let sim = tokio::task::spawn_blocking(move || simulate(&scenario)).await??;
    let csv = sim.telemetry.to_csv();
    let parsed = ingest::Parsed {
        format: "csv",
        telemetry: sim.telemetry,
        frames: Vec::new(),
    };
    let mut tx = crate::db::begin_write(pool).await?;
    let sat_id = crate::api::store_satellite(&mut tx, admin.id, &sat, &[tle])
        .await
        .map_err(|e| anyhow::anyhow!(e.0.detail))?;
    let station: i64 = sqlx::query_scalar("INSERT INTO stations (name, lat_deg, lon_deg, alt_m, min_elevation_deg, callsign, created_at) VALUES ('Sirius, Sochi', 43.4139, 39.9508, 30.0, 5.0, 'R2ANF', ?) RETURNING id")
        .bind(db::now())
        .fetch_one(&mut *tx)
        .await?;
    let pass = ingest::store_pass(
        &mut tx,
        sat_id,
        Some(station),
        admin.id,
        "text/csv",
        csv.as_bytes(),
        &parsed,
    )
    .await
    .map_err(|e| anyhow::anyhow!(e.0.detail))?;
    worker::create_run(&mut tx, pass, None, Options::default(), Some(admin.id))
        .await
        .map_err(|e| anyhow::anyhow!(e.0.detail))?;
    tx.commit().await?;
    Ok(Some(token))
}
