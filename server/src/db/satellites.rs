//! Satellites.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;

/// A satellite as stored (`params`, `gains` and `limits` are JSON text).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SatelliteRow {
    pub id: i64,
    pub name: String,
    pub norad_id: Option<i64>,
    pub callsign: Option<String>,
    pub params: String,
    pub gains: Option<String>,
    pub limits: Option<String>,
    pub created_at: String,
}

const COLUMNS: &str = "id, name, norad_id, callsign, params, gains, limits, created_at";

/// What a new satellite row holds.
pub struct NewSatellite<'a> {
    pub name: &'a str,
    pub norad_id: Option<i64>,
    pub callsign: Option<&'a str>,
    pub params: String,
    pub gains: Option<String>,
    pub limits: Option<String>,
}

pub async fn insert(tx: &mut Tx<'_>, s: &NewSatellite<'_>) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO satellites (name, norad_id, callsign, params, gains, limits, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id")
        .bind(s.name)
        .bind(s.norad_id)
        .bind(s.callsign)
        .bind(&s.params)
        .bind(&s.gains)
        .bind(&s.limits)
        .bind(now())
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<SatelliteRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM satellites WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

pub async fn exists(pool: &Pool, id: i64) -> DbResult<bool> {
    let n: i64 = sqlx::query_scalar("SELECT count(*) FROM satellites WHERE id = $1")
        .bind(id)
        .fetch_one(pool)
        .await?;
    Ok(n > 0)
}

/// Every satellite, by id (one query).
/// A page of the satellites, newest first, created within the page's time range (one query).
pub async fn list(pool: &Pool, page: &Page) -> DbResult<Vec<SatelliteRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM satellites WHERE TRUE AND ($1 IS NULL OR created_at >= $1) AND ($2 IS NULL OR created_at < $2) AND ($3 IS NULL OR id < $3) ORDER BY id DESC LIMIT $4"))
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

pub async fn count(pool: &Pool) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM satellites")
        .fetch_one(pool)
        .await
        .map_err(Into::into)
}

/// The NORAD id of a satellite: `None` if there is no such satellite, `Some(None)` if it has none.
pub async fn norad_of(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<Option<i64>>> {
    sqlx::query_scalar("SELECT norad_id FROM satellites WHERE id = $1")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The next uplink sequence number of a satellite (a write: it takes the write lock first).
pub async fn next_uplink_seq(tx: &mut Tx<'_>, id: i64) -> DbResult<i64> {
    sqlx::query_scalar(
        "UPDATE satellites SET uplink_seq = uplink_seq + 1 WHERE id = $1 RETURNING uplink_seq",
    )
    .bind(id)
    .fetch_one(&mut **tx)
    .await
    .map_err(Into::into)
}

/// Replaces a satellite's values (not its uplink sequence); whether it exists.
pub async fn update(tx: &mut Tx<'_>, id: i64, s: &NewSatellite<'_>) -> DbResult<bool> {
    let n = sqlx::query("UPDATE satellites SET name = $1, norad_id = $2, callsign = $3, params = $4, gains = $5, limits = $6 WHERE id = $7")
        .bind(s.name)
        .bind(s.norad_id)
        .bind(s.callsign)
        .bind(&s.params)
        .bind(&s.gains)
        .bind(&s.limits)
        .bind(id)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}

/// What depends on a satellite: (TLEs, passes, uplink packages).
pub async fn dependents(tx: &mut Tx<'_>, id: i64) -> DbResult<(i64, i64, i64)> {
    sqlx::query_as("SELECT (SELECT count(*) FROM tles WHERE satellite_id = $1), (SELECT count(*) FROM passes WHERE satellite_id = $1), (SELECT count(*) FROM uplinks WHERE satellite_id = $1)")
        .bind(id)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The satellite other than `except` with this NORAD id, if any (the column is unique: this
/// lets the answer name it before the insert would fail).
pub async fn with_norad(tx: &mut Tx<'_>, norad: i64, except: Option<i64>) -> DbResult<Option<i64>> {
    sqlx::query_scalar(
        "SELECT id FROM satellites WHERE norad_id = $1 AND id <> $2 ORDER BY id LIMIT 1",
    )
    .bind(norad)
    .bind(except.unwrap_or(0))
    .fetch_optional(&mut **tx)
    .await
    .map_err(Into::into)
}

/// Another satellite (not `except`) with this callsign, if any: the lowest id. (`except` is
/// bound as 0, never as NULL: ids start at 1, and PostgreSQL types a statement's NULL
/// parameter at its first execution on a connection.)
pub async fn with_callsign(
    tx: &mut Tx<'_>,
    callsign: &str,
    except: Option<i64>,
) -> DbResult<Option<i64>> {
    sqlx::query_scalar(
        "SELECT id FROM satellites WHERE callsign = $1 AND id <> $2 ORDER BY id LIMIT 1",
    )
    .bind(callsign)
    .bind(except.unwrap_or(0))
    .fetch_optional(&mut **tx)
    .await
    .map_err(Into::into)
}

/// The stored row in a transaction.
pub async fn by_id_in(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<SatelliteRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM satellites WHERE id = $1"))
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Deletes a satellite; whether it existed.
pub async fn delete(tx: &mut Tx<'_>, id: i64) -> DbResult<bool> {
    let n = sqlx::query("DELETE FROM satellites WHERE id = $1")
        .bind(id)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}
