//! The embedded default: on an empty database, SiriusSat-1 (preset), a ground station, one
//! simulated pass with its run queued, and an admin user whose token goes to a file only its owner can read.
use crate::db::{self, Role};
use crate::domain::satellites::preset;
use crate::domain::stations::StationIn;
use crate::{ingest, jobs, service};
use estimator::pipeline::Options;
use estimator::sim::{simulate, Scenario};
use sqlx::SqlitePool;

const SCENARIO: &str = include_str!("../../examples/tumble.json");

/// The demo's ground station.
fn station() -> StationIn {
    StationIn {
        name: "Sirius, Sochi".into(),
        lat_deg: 43.4139,
        lon_deg: 39.9508,
        alt_m: 30.0,
        min_elevation_deg: 5.0,
        callsign: Some("R2ANF".into()),
    }
}

/// Seeds the demo when the database has no satellite; returns the admin token (valid
/// `token_days`) then.
pub async fn seed(pool: &SqlitePool, token_days: u32) -> anyhow::Result<Option<String>> {
    if db::satellites::count(pool).await? > 0 {
        return Ok(None);
    }
    let (admin, token) = db::create_token(pool, "admin", Role::Admin, token_days).await?;
    let (sat, tle) = preset("siriussat-1").expect("built-in preset");
    let scenario: Scenario = serde_json::from_str(SCENARIO)?;
    let sim = tokio::task::spawn_blocking(move || simulate(&scenario)).await??;
    let csv = sim.telemetry.to_csv();
    let parsed = ingest::Parsed {
        format: "csv",
        media_type: "text/csv",
        telemetry: sim.telemetry,
        frames: Vec::new(),
    };
    let mut tx = db::begin_write(pool).await?;
    let sat_id = service::store_satellite(&mut tx, admin.id, sat, &[tle]).await?;
    let station = station().validated()?;
    // As seeded before: the demo station is not in the audit log.
    let station = db::stations::insert(&mut tx, &station).await?;
    let (user, body) = (admin.id, csv.as_bytes());
    let pass = ingest::store_pass(&mut tx, sat_id, Some(station), user, body, &parsed).await?;
    jobs::create_run(
        &mut tx,
        pass,
        None,
        Options::default(),
        Some(admin.id),
        i64::MAX,
    )
    .await?;
    tx.commit().await?;
    Ok(Some(token))
}
