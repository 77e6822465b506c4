//! TLEs of the satellites.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use estimator::orbit::Tle;
use serde::Serialize;

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct TleRow {
    pub id: i64,
    pub name: Option<String>,
    pub line1: String,
    pub line2: String,
    pub epoch_utc: String,
}

impl TleRow {
    /// The TLE, parsed (the one place a stored TLE becomes a [`Tle`]).
    pub fn parse(&self) -> estimator::Result<Tle> {
        tle_of(self.name.as_deref(), &self.line1, &self.line2)
    }
}

/// A TLE from stored columns (a name line of `SAT` when none was stored).
pub fn tle_of(name: Option<&str>, line1: &str, line2: &str) -> estimator::Result<Tle> {
    Tle::parse(&format!("{}\n{line1}\n{line2}", name.unwrap_or("SAT")))
}

/// Stores a TLE unless the satellite has it already; its id when it was new.
pub async fn insert(tx: &mut Tx<'_>, satellite_id: i64, tle: &Tle) -> DbResult<Option<i64>> {
    sqlx::query_scalar("INSERT INTO tles (satellite_id, name, line1, line2, epoch_utc, created_at) VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (satellite_id, line1, line2) DO NOTHING RETURNING id")
        .bind(satellite_id)
        .bind(&tle.name)
        .bind(&tle.line1)
        .bind(&tle.line2)
        .bind(estimator::time::format_utc(&tle.epoch()))
        .bind(now())
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// A page of the satellite's TLEs, newest epoch first (ties by id), with epochs within the
/// page's time range (one query).
pub async fn list(
    pool: &Pool,
    satellite_id: i64,
    page: &Page<(String, i64)>,
) -> DbResult<Vec<TleRow>> {
    let (after_epoch, after_id) = page.after.clone().unzip();
    sqlx::query_as("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE satellite_id = $1 AND ($2 IS NULL OR epoch_utc >= $2) AND ($3 IS NULL OR epoch_utc < $3) AND ($4 IS NULL OR epoch_utc < $4 OR (epoch_utc = $4 AND id < $5)) ORDER BY epoch_utc DESC, id DESC LIMIT $6")
        .bind(satellite_id)
        .bind(&page.from)
        .bind(&page.to)
        .bind(after_epoch)
        .bind(after_id)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<TleRow> {
    sqlx::query_as("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE id = $1")
        .bind(id)
        .fetch_one(pool)
        .await
        .map_err(Into::into)
}

/// The satellite's newest TLE.
pub async fn newest(pool: &Pool, satellite_id: i64) -> DbResult<Option<TleRow>> {
    sqlx::query_as("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE satellite_id = $1 ORDER BY epoch_utc DESC LIMIT 1")
        .bind(satellite_id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// `id` if it is a TLE of the satellite.
pub async fn of_satellite(tx: &mut Tx<'_>, id: i64, satellite_id: i64) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT id FROM tles WHERE id = $1 AND satellite_id = $2")
        .bind(id)
        .bind(satellite_id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The satellite's TLE whose epoch is nearest `at`.
pub async fn nearest(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    at: Option<&str>,
) -> DbResult<Option<i64>> {
    let tles: Vec<(i64, String)> =
        sqlx::query_as("SELECT id, epoch_utc FROM tles WHERE satellite_id = $1 ORDER BY id")
            .bind(satellite_id)
            .fetch_all(&mut **tx)
            .await?;
    Ok(pick_nearest(&tles, at).map(|(id, _)| id))
}

/// The satellite's TLEs as (id, epoch), in id order: what [`pick_nearest`] chooses from.
pub async fn epochs(pool: &Pool, satellite_id: i64) -> DbResult<Vec<(i64, String)>> {
    sqlx::query_as("SELECT id, epoch_utc FROM tles WHERE satellite_id = $1 ORDER BY id")
        .bind(satellite_id)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// The (id, epoch) of `tles` whose epoch is nearest `at` (the first of equals; any one when
/// `at` is `None`): the TLE a run of a pass starting at `at` takes unless told another.
/// Chosen here rather than in SQL: the backends have no common date arithmetic.
pub fn pick_nearest<'a>(tles: &'a [(i64, String)], at: Option<&str>) -> Option<(i64, &'a str)> {
    let at = at.and_then(|t| estimator::time::parse_utc(t).ok());
    let distance = |epoch: &str| match (at, estimator::time::parse_utc(epoch)) {
        (Some(at), Ok(e)) => (e - at).num_milliseconds().unsigned_abs(),
        _ => u64::MAX,
    };
    tles.iter()
        .min_by_key(|(_, epoch)| distance(epoch))
        .map(|(id, epoch)| (*id, epoch.as_str()))
}

/// The satellite of a TLE and how many runs used it.
pub async fn usage(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<(i64, i64)>> {
    sqlx::query_as("SELECT satellite_id, (SELECT count(*) FROM runs WHERE tle_id = $1) FROM tles WHERE id = $1")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Deletes a TLE; whether it existed.
pub async fn delete(tx: &mut Tx<'_>, id: i64) -> DbResult<bool> {
    let n = sqlx::query("DELETE FROM tles WHERE id = $1")
        .bind(id)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}
