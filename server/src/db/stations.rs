//! Ground stations.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use crate::domain::stations::StationIn;
use serde::Serialize;

#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct StationRow {
    pub id: i64,
    pub name: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub min_elevation_deg: f64,
    pub callsign: Option<String>,
}

const COLUMNS: &str = "id, name, lat_deg, lon_deg, alt_m, min_elevation_deg, callsign";

pub async fn insert(tx: &mut Tx<'_>, s: &StationIn) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO stations (name, lat_deg, lon_deg, alt_m, min_elevation_deg, callsign, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id")
        .bind(&s.name)
        .bind(s.lat_deg)
        .bind(s.lon_deg)
        .bind(s.alt_m)
        .bind(s.min_elevation_deg)
        .bind(&s.callsign)
        .bind(now())
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// A page of the stations, newest first, created within the page's time range (one query).
pub async fn list(pool: &Pool, page: &Page) -> DbResult<Vec<StationRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM stations WHERE TRUE AND ($1 IS NULL OR created_at >= $1) AND ($2 IS NULL OR created_at < $2) AND ($3 IS NULL OR id < $3) ORDER BY id DESC LIMIT $4"))
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<StationRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM stations WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// The first station (by id) with a callsign.
pub async fn first_with_callsign(pool: &Pool) -> DbResult<Option<StationRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM stations WHERE callsign IS NOT NULL ORDER BY id LIMIT 1"
    ))
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}

/// Replaces a station's values; whether it exists.
pub async fn update(tx: &mut Tx<'_>, id: i64, s: &StationIn) -> DbResult<bool> {
    let n = sqlx::query("UPDATE stations SET name = $1, lat_deg = $2, lon_deg = $3, alt_m = $4, min_elevation_deg = $5, callsign = $6 WHERE id = $7")
        .bind(&s.name)
        .bind(s.lat_deg)
        .bind(s.lon_deg)
        .bind(s.alt_m)
        .bind(s.min_elevation_deg)
        .bind(&s.callsign)
        .bind(id)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}

/// How many passes were received by the station (a station with passes is not deleted).
pub async fn passes_of(tx: &mut Tx<'_>, id: i64) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM passes WHERE station_id = $1")
        .bind(id)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Deletes a station; whether it existed.
pub async fn delete(tx: &mut Tx<'_>, id: i64) -> DbResult<bool> {
    let n = sqlx::query("DELETE FROM stations WHERE id = $1")
        .bind(id)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}

/// A station in a transaction.
pub async fn by_id_in(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<StationRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM stations WHERE id = $1"))
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The station that sends with a callsign.
pub async fn with_callsign(pool: &Pool, call: &str) -> DbResult<Option<StationRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM stations WHERE callsign = $1 ORDER BY id LIMIT 1"
    ))
    .bind(call)
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}
