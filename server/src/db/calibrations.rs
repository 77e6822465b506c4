//! Multi-pass calibrations (docs/calibrations.md): a queue like the runs' (a claim with a lease
//! the worker renews), the passes of a span with their TLEs, and the run they are checked
//! against.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use crate::domain::runs::RunStatus;

/// A calibration as stored (`result` is JSON text).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct CalibrationRow {
    pub id: i64,
    pub satellite_id: i64,
    pub from_utc: String,
    pub to_utc: String,
    pub status: RunStatus,
    pub attempts: i64,
    pub error: Option<String>,
    pub result: Option<String>,
    pub estimator_version: String,
    pub requested_by: Option<i64>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

const COLUMNS: &str = "id, satellite_id, from_utc, to_utc, status, attempts, error, result, estimator_version, requested_by, created_at, started_at, finished_at";

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<CalibrationRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM calibrations WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// The same inside a transaction (the uplink draft reads it with the rest of its checks).
pub async fn by_id_in(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<CalibrationRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM calibrations WHERE id = $1"))
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// A page of the satellite's calibrations, newest first, with their results, created within the
/// page's time range.
pub async fn list(pool: &Pool, satellite_id: i64, page: &Page) -> DbResult<Vec<CalibrationRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM calibrations WHERE satellite_id = $1 AND ($2 IS NULL OR created_at >= $2) AND ($3 IS NULL OR created_at < $3) AND ($4 IS NULL OR id < $4) ORDER BY id DESC LIMIT $5"
    ))
    .bind(satellite_id)
    .bind(&page.from)
    .bind(&page.to)
    .bind(page.after)
    .bind(page.fetch())
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// Passes of the satellite with magnetometer samples that start in `[from, to)`.
pub async fn passes_in_span(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    from: &str,
    to: &str,
) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM passes WHERE satellite_id = $1 AND start_utc >= $2 AND start_utc < $3 AND samples > 0")
        .bind(satellite_id)
        .bind(from)
        .bind(to)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Queues a calibration.
pub async fn insert(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    from: &str,
    to: &str,
    estimator_version: &str,
    user_id: Option<i64>,
) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO calibrations (satellite_id, from_utc, to_utc, status, estimator_version, requested_by, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id")
        .bind(satellite_id)
        .bind(from)
        .bind(to)
        .bind(RunStatus::Queued)
        .bind(estimator_version)
        .bind(user_id)
        .bind(now())
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Calibrations whose lease expired go back to the queue, or end failed after
/// [`super::runs::MAX_ATTEMPTS`] starts (as runs do). Returns (requeued, given up).
pub async fn expire_leases(pool: &Pool) -> DbResult<(u64, u64)> {
    let at = now();
    let expired: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM calibrations WHERE status = $1 AND (lease_until IS NULL OR lease_until < $2)",
    )
    .bind(RunStatus::Running)
    .bind(&at)
    .fetch_one(pool)
    .await?;
    if expired == 0 {
        return Ok((0, 0));
    }
    let max = super::runs::MAX_ATTEMPTS;
    let mut tx = super::begin_write(pool).await?;
    let given_up = sqlx::query("UPDATE calibrations SET status = $1, error = $2, finished_at = $3, lease_owner = NULL, lease_until = NULL WHERE status = $4 AND (lease_until IS NULL OR lease_until < $3) AND attempts >= $5")
        .bind(RunStatus::Failed)
        .bind(format!("the service stopped during this calibration {max} times: not retried"))
        .bind(&at)
        .bind(RunStatus::Running)
        .bind(max)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    let requeued = sqlx::query("UPDATE calibrations SET status = $1, started_at = NULL, lease_owner = NULL, lease_until = NULL WHERE status = $2 AND (lease_until IS NULL OR lease_until < $3)")
        .bind(RunStatus::Queued)
        .bind(RunStatus::Running)
        .bind(&at)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    tx.commit().await?;
    Ok((requeued, given_up))
}

/// A claimed calibration.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct ClaimedRow {
    pub id: i64,
    pub satellite_id: i64,
    pub from_utc: String,
    pub to_utc: String,
}

/// Claims the oldest queued calibration for `owner` until `lease_until` (one UPDATE, as
/// [`super::runs::claim`]).
pub async fn claim(pool: &Pool, owner: &str, lease_until: &str) -> DbResult<Option<ClaimedRow>> {
    let lock = if super::is_postgres(pool) {
        " FOR UPDATE SKIP LOCKED"
    } else {
        ""
    };
    sqlx::query_as(&format!(
        "UPDATE calibrations SET status = $1, started_at = $2, attempts = attempts + 1, lease_owner = $4, lease_until = $5 WHERE id = (SELECT id FROM calibrations WHERE status = $3 ORDER BY id LIMIT 1{lock}) AND status = $3 RETURNING id, satellite_id, from_utc, to_utc",
    ))
    .bind(RunStatus::Running)
    .bind(now())
    .bind(RunStatus::Queued)
    .bind(owner)
    .bind(lease_until)
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}

/// Renews `owner`'s lease; `false` when it no longer holds the calibration.
pub async fn renew_lease(pool: &Pool, id: i64, owner: &str, lease_until: &str) -> DbResult<bool> {
    let done = sqlx::query(
        "UPDATE calibrations SET lease_until = $1 WHERE id = $2 AND status = $3 AND lease_owner = $4",
    )
    .bind(lease_until)
    .bind(id)
    .bind(RunStatus::Running)
    .bind(owner)
    .execute(pool)
    .await?
    .rows_affected();
    Ok(done == 1)
}

/// Puts a running calibration back in the queue without counting the attempt (shutdown).
pub async fn requeue(pool: &Pool, id: i64, owner: &str) -> DbResult<()> {
    sqlx::query("UPDATE calibrations SET status = $1, started_at = NULL, lease_owner = NULL, lease_until = NULL, attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END WHERE id = $2 AND status = $3 AND lease_owner = $4")
        .bind(RunStatus::Queued)
        .bind(id)
        .bind(RunStatus::Running)
        .bind(owner)
        .execute(pool)
        .await?;
    Ok(())
}

/// Stores the result of a calibration `owner` still holds; `false` when it does not.
pub async fn succeed(tx: &mut Tx<'_>, id: i64, owner: &str, result: &str) -> DbResult<bool> {
    let done = sqlx::query("UPDATE calibrations SET status = $1, result = $2, error = NULL, finished_at = $3, lease_until = NULL WHERE id = $4 AND status = $5 AND lease_owner = $6")
        .bind(RunStatus::Succeeded)
        .bind(result)
        .bind(now())
        .bind(id)
        .bind(RunStatus::Running)
        .bind(owner)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(done == 1)
}

/// Ends a calibration `owner` still holds `failed`; `false` when it does not.
pub async fn fail(tx: &mut Tx<'_>, id: i64, owner: &str, error: &str) -> DbResult<bool> {
    let done = sqlx::query("UPDATE calibrations SET status = $1, error = $2, finished_at = $3, lease_until = NULL WHERE id = $4 AND status = $5 AND lease_owner = $6")
        .bind(RunStatus::Failed)
        .bind(error)
        .bind(now())
        .bind(id)
        .bind(RunStatus::Running)
        .bind(owner)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(done == 1)
}

/// A pass of the span with the TLE nearest its start.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct SpanPass {
    pub id: i64,
    pub station_id: Option<i64>,
    pub start_utc: Option<String>,
    pub samples: i64,
}

/// The satellite's passes with samples that start in `[from, to)`, oldest first.
pub async fn span_passes(
    pool: &Pool,
    satellite_id: i64,
    from: &str,
    to: &str,
) -> DbResult<Vec<SpanPass>> {
    sqlx::query_as("SELECT id, station_id, start_utc, samples FROM passes WHERE satellite_id = $1 AND start_utc >= $2 AND start_utc < $3 AND samples > 0 ORDER BY start_utc, id")
        .bind(satellite_id)
        .bind(from)
        .bind(to)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// The satellite's TLEs.
pub async fn tles(pool: &Pool, satellite_id: i64) -> DbResult<Vec<super::tles::TleRow>> {
    sqlx::query_as(
        "SELECT id, name, line1, line2, epoch_utc, omm FROM tles WHERE satellite_id = $1 ORDER BY id",
    )
    .bind(satellite_id)
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// A succeeded run of the satellite with its summary (the result without its series; the
/// whole result for a run stored before summaries were).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RunSummary {
    pub id: i64,
    pub pass_id: i64,
    pub start_utc: Option<String>,
    pub summary: Option<String>,
}

/// The satellite's succeeded runs, the latest pass first, at most `limit`.
pub async fn latest_runs(pool: &Pool, satellite_id: i64, limit: i64) -> DbResult<Vec<RunSummary>> {
    sqlx::query_as("SELECT r.id, r.pass_id, p.start_utc, COALESCE(r.summary, r.result) AS summary FROM runs r JOIN passes p ON p.id = r.pass_id WHERE p.satellite_id = $1 AND r.status = $2 ORDER BY p.start_utc DESC, r.id DESC LIMIT $3")
        .bind(satellite_id)
        .bind(RunStatus::Succeeded)
        .bind(limit)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
