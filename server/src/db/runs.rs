//! Reconstruction runs: the durable queue and its results.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use crate::domain::runs::RunStatus;

/// A run as stored (`params` and `result` are JSON text).
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RunRow {
    pub id: i64,
    pub pass_id: i64,
    pub tle_id: i64,
    pub status: RunStatus,
    pub progress: f64,
    pub attempts: i64,
    pub error: Option<String>,
    pub result: Option<String>,
    pub params: String,
    pub estimator_version: String,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

const COLUMNS: &str = "id, pass_id, tle_id, status, progress, attempts, error, result, params, estimator_version, created_at, started_at, finished_at";
/// The same without the result document (lists).
const COLUMNS_NO_RESULT: &str = "id, pass_id, tle_id, status, progress, attempts, error, NULL AS result, params, estimator_version, created_at, started_at, finished_at";

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<RunRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM runs WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// A run with its summary instead of its result document (`result` is None); the summary is
/// None for a run stored before summaries were, when `has_result` says whether it has one.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RunSummaryRow {
    #[sqlx(flatten)]
    pub run: RunRow,
    pub summary: Option<String>,
    pub has_result: i64,
}

pub async fn summary_by_id(pool: &Pool, id: i64) -> DbResult<Option<RunSummaryRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS_NO_RESULT}, summary, CAST(CASE WHEN result IS NULL THEN 0 ELSE 1 END AS BIGINT) AS has_result FROM runs WHERE id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Stores the summary of a run stored before summaries were (once).
pub async fn store_summary(pool: &Pool, id: i64, summary: &str) -> DbResult<()> {
    sqlx::query("UPDATE runs SET summary = $1 WHERE id = $2 AND summary IS NULL")
        .bind(summary)
        .bind(id)
        .execute(pool)
        .await?;
    Ok(())
}

/// A run's status and finish time, without its documents (for `If-None-Match`).
pub async fn state(pool: &Pool, id: i64) -> DbResult<Option<(RunStatus, Option<String>)>> {
    sqlx::query_as("SELECT status, finished_at FROM runs WHERE id = $1")
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// A page of the pass's runs, newest first, without their results, with `status` if given,
/// created within the page's time range (one query).
pub async fn list(
    pool: &Pool,
    pass_id: i64,
    status: Option<RunStatus>,
    page: &Page,
) -> DbResult<Vec<RunRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS_NO_RESULT} FROM runs WHERE pass_id = $1 AND ($2 IS NULL OR status = $2) AND ($3 IS NULL OR created_at >= $3) AND ($4 IS NULL OR created_at < $4) AND ($5 IS NULL OR id < $5) ORDER BY id DESC LIMIT $6"
    ))
    .bind(pass_id)
    .bind(status)
    .bind(&page.from)
    .bind(&page.to)
    .bind(page.after)
    .bind(page.fetch())
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// What a new run needs from its pass.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct PassForRun {
    pub satellite_id: i64,
    pub start_utc: Option<String>,
    pub samples: i64,
    /// The satellite's parameters (JSON text).
    pub params: String,
}

pub async fn pass_for_run(tx: &mut Tx<'_>, pass_id: i64) -> DbResult<Option<PassForRun>> {
    sqlx::query_as("SELECT p.satellite_id, p.start_utc, p.samples, s.params FROM passes p JOIN satellites s ON s.id = p.satellite_id WHERE p.id = $1")
        .bind(pass_id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Queues a run.
pub async fn insert(
    tx: &mut Tx<'_>,
    pass_id: i64,
    tle_id: i64,
    params: &str,
    estimator_version: &str,
    user_id: Option<i64>,
) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO runs (pass_id, tle_id, status, params, estimator_version, requested_by, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id")
        .bind(pass_id)
        .bind(tle_id)
        .bind(RunStatus::Queued)
        .bind(params)
        .bind(estimator_version)
        .bind(user_id)
        .bind(now())
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Times a run may be started before it is given up: a pass that kills the process every time
/// must not kill it forever.
pub const MAX_ATTEMPTS: i64 = 3;

/// Runs whose lease expired: their instance died (or lost the database) mid-run. Each goes
/// back to the queue, or ends `failed` once it has been started [`MAX_ATTEMPTS`] times. A read
/// first, so that a worker looking at the queue takes the write lock only when there is
/// something to expire. Returns (requeued, given up).
pub async fn expire_leases(pool: &Pool) -> DbResult<(u64, u64)> {
    let at = now();
    let expired: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM runs WHERE status = $1 AND (lease_until IS NULL OR lease_until < $2)",
    )
    .bind(RunStatus::Running)
    .bind(&at)
    .fetch_one(pool)
    .await?;
    if expired == 0 {
        return Ok((0, 0));
    }
    let mut tx = super::begin_write(pool).await?;
    let given_up = sqlx::query("UPDATE runs SET status = $1, error = $2, finished_at = $3, lease_owner = NULL, lease_until = NULL WHERE status = $4 AND (lease_until IS NULL OR lease_until < $3) AND attempts >= $5")
        .bind(RunStatus::Failed)
        .bind(format!("the service stopped during this run {MAX_ATTEMPTS} times (a crash, or killed for memory or time): not retried"))
        .bind(&at)
        .bind(RunStatus::Running)
        .bind(MAX_ATTEMPTS)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    let requeued = sqlx::query("UPDATE runs SET status = $1, progress = 0, started_at = NULL, lease_owner = NULL, lease_until = NULL WHERE status = $2 AND (lease_until IS NULL OR lease_until < $3)")
        .bind(RunStatus::Queued)
        .bind(RunStatus::Running)
        .bind(&at)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    tx.commit().await?;
    Ok((requeued, given_up))
}

/// Puts a running run back in the queue without counting the attempt (the service is shutting
/// down: not the run's fault), if `owner` still holds it.
pub async fn requeue(pool: &Pool, id: i64, owner: &str) -> DbResult<()> {
    sqlx::query("UPDATE runs SET status = $1, progress = 0, started_at = NULL, lease_owner = NULL, lease_until = NULL, attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END WHERE id = $2 AND status = $3 AND lease_owner = $4")
        .bind(RunStatus::Queued)
        .bind(id)
        .bind(RunStatus::Running)
        .bind(owner)
        .execute(pool)
        .await?;
    Ok(())
}

/// Runs queued or running at a user's request.
pub async fn pending_of(tx: &mut Tx<'_>, user_id: i64) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM runs WHERE requested_by = $1 AND status IN ($2, $3)")
        .bind(user_id)
        .bind(RunStatus::Queued)
        .bind(RunStatus::Running)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Runs queued or running for the live passes a station opened (its own quota: they are
/// queued with no `requested_by`, so that they never count against the issuer's).
pub async fn pending_of_station(tx: &mut Tx<'_>, station_id: i64) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM runs r WHERE r.requested_by IS NULL AND r.status IN ($2, $3) AND (SELECT s.station_id FROM sids_receptions s WHERE s.pass_id = r.pass_id ORDER BY s.id LIMIT 1) = $1")
        .bind(station_id)
        .bind(RunStatus::Queued)
        .bind(RunStatus::Running)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Cancels a run on behalf of `user_id`: a queued run ends `failed` at once; a running one is
/// marked, and its worker stops it. The status it had, `None` if there is no such run.
pub async fn cancel(
    tx: &mut Tx<'_>,
    id: i64,
    user_id: i64,
    reason: &str,
) -> DbResult<Option<RunStatus>> {
    let status: Option<RunStatus> = sqlx::query_scalar("SELECT status FROM runs WHERE id = $1")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await?;
    match status {
        Some(RunStatus::Queued) => {
            sqlx::query("UPDATE runs SET status = $1, error = $2, finished_at = $3, cancel_requested_by = $4 WHERE id = $5")
                .bind(RunStatus::Failed)
                .bind(reason)
                .bind(now())
                .bind(user_id)
                .bind(id)
                .execute(&mut **tx)
                .await?;
        }
        Some(RunStatus::Running) => {
            sqlx::query("UPDATE runs SET cancel_requested_by = $1 WHERE id = $2")
                .bind(user_id)
                .bind(id)
                .execute(&mut **tx)
                .await?;
        }
        _ => {}
    }
    Ok(status)
}

/// Who asked for a running run to be cancelled, with their name.
pub async fn cancel_requested(pool: &Pool, id: i64) -> DbResult<Option<String>> {
    sqlx::query_scalar(
        "SELECT u.name FROM runs r JOIN users u ON u.id = r.cancel_requested_by WHERE r.id = $1",
    )
    .bind(id)
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}

/// A claimed run.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct ClaimedRow {
    pub id: i64,
    pub pass_id: i64,
    pub tle_id: i64,
    pub params: String,
}

/// Claims the oldest queued run for `owner` with a lease until `lease_until`: one UPDATE, so
/// two workers never take the same run. On SQLite the statement holds the one write lock; on
/// PostgreSQL the row is locked `FOR UPDATE SKIP LOCKED`, so that workers of several instances
/// claiming at once each take another run instead of waiting for one another.
pub async fn claim(pool: &Pool, owner: &str, lease_until: &str) -> DbResult<Option<ClaimedRow>> {
    let lock = if super::is_postgres(pool) {
        " FOR UPDATE SKIP LOCKED"
    } else {
        ""
    };
    sqlx::query_as(&format!(
        "UPDATE runs SET status = $1, started_at = $2, attempts = attempts + 1, lease_owner = $4, lease_until = $5 WHERE id = (SELECT id FROM runs WHERE status = $3 ORDER BY id LIMIT 1{lock}) AND status = $3 RETURNING id, pass_id, tle_id, params",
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

/// Renews `owner`'s lease on a running run; `false` when it no longer holds it (it expired and
/// another instance took the run, or the run was given up): the run must then stop.
pub async fn renew_lease(pool: &Pool, id: i64, owner: &str, lease_until: &str) -> DbResult<bool> {
    let done = sqlx::query(
        "UPDATE runs SET lease_until = $1 WHERE id = $2 AND status = $3 AND lease_owner = $4",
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

/// Records a running run's progress (one autocommit UPDATE: it holds the write lock only for
/// itself).
pub async fn set_progress(pool: &Pool, id: i64, progress: f64) -> DbResult<()> {
    sqlx::query("UPDATE runs SET progress = $1 WHERE id = $2 AND status = $3")
        .bind(progress)
        .bind(id)
        .bind(RunStatus::Running)
        .execute(pool)
        .await?;
    Ok(())
}

/// Stores the result of a run `owner` still holds, with its summary (the result without its
/// series); `false` (nothing stored) when it does not: only the holder of the lease finishes a
/// run, so that it succeeds once.
pub async fn succeed(
    tx: &mut Tx<'_>,
    id: i64,
    owner: &str,
    result: &str,
    summary: &str,
) -> DbResult<bool> {
    let done = sqlx::query("UPDATE runs SET status = $1, progress = 1, result = $2, summary = $7, error = NULL, finished_at = $3, lease_until = NULL WHERE id = $4 AND status = $5 AND lease_owner = $6")
        .bind(RunStatus::Succeeded)
        .bind(result)
        .bind(now())
        .bind(id)
        .bind(RunStatus::Running)
        .bind(owner)
        .bind(summary)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(done == 1)
}

/// Ends a run `owner` still holds `failed`; `false` when it does not.
pub async fn fail(tx: &mut Tx<'_>, id: i64, owner: &str, error: &str) -> DbResult<bool> {
    let done = sqlx::query("UPDATE runs SET status = $1, error = $2, finished_at = $3, lease_until = NULL WHERE id = $4 AND status = $5 AND lease_owner = $6")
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

/// What the gain design needs from a run of a satellite.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DesignInputs {
    pub status: RunStatus,
    pub result: Option<String>,
    pub tle_name: Option<String>,
    pub line1: Option<String>,
    pub line2: Option<String>,
    /// The TLE's OMM, when it came as one (`db::tles::tle_of`).
    pub tle_omm: Option<String>,
    pub start_utc: Option<String>,
    /// The satellite's parameters (JSON text).
    pub params: String,
    /// The gains on board (JSON text `{"k_omega", "k_a"}`), where known.
    pub gains: Option<String>,
}

/// The run, its TLE, its pass start and its satellite, if the run belongs to the satellite.
pub async fn design_inputs(
    pool: &Pool,
    run_id: i64,
    satellite_id: i64,
) -> DbResult<Option<DesignInputs>> {
    sqlx::query_as("SELECT r.status, r.result, t.name AS tle_name, t.line1, t.line2, t.omm AS tle_omm, p.start_utc, sat.params, sat.gains FROM runs r JOIN tles t ON t.id = r.tle_id JOIN passes p ON p.id = r.pass_id JOIN satellites sat ON sat.id = p.satellite_id WHERE r.id = $1 AND p.satellite_id = $2")
        .bind(run_id)
        .bind(satellite_id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// The queue: runs queued, and the age of the oldest [s] (0 when none).
pub async fn queue_stats(pool: &Pool) -> DbResult<(i64, f64)> {
    let (n, oldest): (i64, Option<String>) =
        sqlx::query_as("SELECT count(*), min(created_at) FROM runs WHERE status = $1")
            .bind(RunStatus::Queued)
            .fetch_one(pool)
            .await?;
    let age = oldest
        .and_then(|t| estimator::time::parse_utc(&t).ok())
        .map_or(0.0, |t| {
            (chrono::Utc::now() - t).num_milliseconds().max(0) as f64 / 1e3
        });
    Ok((n, age))
}
