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
    let params = estimator::pipeline::Satellite {
        name: Some(sat.name.clone()),
        norad_id: sat.norad_id,
        callsign: sat.callsign.clone(),
        inertia_kgm2: sat.inertia_kgm2,
        dipole_max_am2: sat.dipole_max_am2,
        mag_noise_nt: sat.mag_noise_nt,
        gyro_noise_dps: sat.gyro_noise_dps,
    };
    let t = estimator::orbit::Tle::parse(tle)?;
    let mut tx = pool.begin().await?;
    let sat_id: i64 = sqlx::query_scalar("INSERT INTO satellites (name, norad_id, callsign, params, gains, created_at) VALUES (?, ?, ?, ?, NULL, ?) RETURNING id")
        .bind(&sat.name)
        .bind(sat.norad_id.map(|n| n as i64))
        .bind(&sat.callsign)
        .bind(serde_json::to_string(&params)?)
        .bind(db::now())
        .fetch_one(&mut *tx)
        .await?;
    sqlx::query("INSERT INTO tles (satellite_id, name, line1, line2, epoch_utc, created_at) VALUES (?, ?, ?, ?, ?, ?)")
        .bind(sat_id)
        .bind(&t.name)
        .bind(&t.line1)
        .bind(&t.line2)
        .bind(estimator::time::format_utc(&t.epoch()))
        .bind(db::now())
        .execute(&mut *tx)
        .await?;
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
