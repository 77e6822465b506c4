//! Reconstruction runs: the durable queue and its results.
use super::{now, DbResult, Page, Tx};
use crate::domain::runs::RunStatus;
use sqlx::SqlitePool;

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

pub async fn by_id(pool: &SqlitePool, id: i64) -> DbResult<Option<RunRow>> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM runs WHERE id = ?"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// A run's status and finish time, without its documents (for `If-None-Match`).
pub async fn state(pool: &SqlitePool, id: i64) -> DbResult<Option<(RunStatus, Option<String>)>> {
    sqlx::query_as("SELECT status, finished_at FROM runs WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// A page of the pass's runs, newest first, without their results, with `status` if given,
/// created within the page's time range (one query).
pub async fn list(
    pool: &SqlitePool,
    pass_id: i64,
    status: Option<RunStatus>,
    page: &Page,
) -> DbResult<Vec<RunRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS_NO_RESULT} FROM runs WHERE pass_id = ?1 AND (?2 IS NULL OR status = ?2) AND (?3 IS NULL OR created_at >= ?3) AND (?4 IS NULL OR created_at < ?4) AND (?5 IS NULL OR id < ?5) ORDER BY id DESC LIMIT ?6"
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
    sqlx::query_as("SELECT p.satellite_id, p.start_utc, p.samples, s.params FROM passes p JOIN satellites s ON s.id = p.satellite_id WHERE p.id = ?")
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
    sqlx::query_scalar("INSERT INTO runs (pass_id, tle_id, status, params, estimator_version, requested_by, created_at) VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id")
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

/// At start-up, for every run left running by a process that died: `failed` once it has been
/// started [`MAX_ATTEMPTS`] times, else back in the queue. Returns (requeued, given up).
pub async fn requeue_running(pool: &SqlitePool) -> DbResult<(u64, u64)> {
    let mut tx = super::begin_write(pool).await?;
    let given_up = sqlx::query("UPDATE runs SET status = ?1, error = ?2, finished_at = ?3 WHERE status = ?4 AND attempts >= ?5")
        .bind(RunStatus::Failed)
        .bind(format!("the service stopped during this run {MAX_ATTEMPTS} times (a crash, or killed for memory or time): not retried"))
        .bind(now())
        .bind(RunStatus::Running)
        .bind(MAX_ATTEMPTS)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    let requeued =
        sqlx::query("UPDATE runs SET status = ?, progress = 0, started_at = NULL WHERE status = ?")
            .bind(RunStatus::Queued)
            .bind(RunStatus::Running)
            .execute(&mut *tx)
            .await?
            .rows_affected();
    tx.commit().await?;
    Ok((requeued, given_up))
}

/// Puts a running run back in the queue without counting the attempt (the service is shutting
/// down: not the run's fault).
pub async fn requeue(pool: &SqlitePool, id: i64) -> DbResult<()> {
    sqlx::query("UPDATE runs SET status = ?, progress = 0, started_at = NULL, attempts = max(attempts - 1, 0) WHERE id = ? AND status = ?")
        .bind(RunStatus::Queued)
        .bind(id)
        .bind(RunStatus::Running)
        .execute(pool)
        .await?;
    Ok(())
}

/// Runs queued or running at a user's request.
pub async fn pending_of(tx: &mut Tx<'_>, user_id: i64) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM runs WHERE requested_by = ? AND status IN (?, ?)")
        .bind(user_id)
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
    let status: Option<RunStatus> = sqlx::query_scalar("SELECT status FROM runs WHERE id = ?")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await?;
    match status {
        Some(RunStatus::Queued) => {
            sqlx::query("UPDATE runs SET status = ?, error = ?, finished_at = ?, cancel_requested_by = ? WHERE id = ?")
                .bind(RunStatus::Failed)
                .bind(reason)
                .bind(now())
                .bind(user_id)
                .bind(id)
                .execute(&mut **tx)
                .await?;
        }
        Some(RunStatus::Running) => {
            sqlx::query("UPDATE runs SET cancel_requested_by = ? WHERE id = ?")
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
pub async fn cancel_requested(pool: &SqlitePool, id: i64) -> DbResult<Option<String>> {
    sqlx::query_scalar(
        "SELECT u.name FROM runs r JOIN users u ON u.id = r.cancel_requested_by WHERE r.id = ?",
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

/// Claims the oldest queued run (one UPDATE, so two workers never take the same run).
pub async fn claim(pool: &SqlitePool) -> DbResult<Option<ClaimedRow>> {
    sqlx::query_as(
        "UPDATE runs SET status = ?1, started_at = ?2, attempts = attempts + 1 WHERE id = (SELECT id FROM runs WHERE status = ?3 ORDER BY id LIMIT 1) AND status = ?3 RETURNING id, pass_id, tle_id, params",
    )
    .bind(RunStatus::Running)
    .bind(now())
    .bind(RunStatus::Queued)
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}

/// Records a running run's progress (one autocommit UPDATE: it holds the write lock only for
/// itself).
pub async fn set_progress(pool: &SqlitePool, id: i64, progress: f64) -> DbResult<()> {
    sqlx::query("UPDATE runs SET progress = ? WHERE id = ? AND status = ?")
        .bind(progress)
        .bind(id)
        .bind(RunStatus::Running)
        .execute(pool)
        .await?;
    Ok(())
}

pub async fn succeed(tx: &mut Tx<'_>, id: i64, result: &str) -> DbResult<()> {
    sqlx::query("UPDATE runs SET status = ?, progress = 1, result = ?, error = NULL, finished_at = ? WHERE id = ?")
        .bind(RunStatus::Succeeded)
        .bind(result)
        .bind(now())
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

pub async fn fail(tx: &mut Tx<'_>, id: i64, error: &str) -> DbResult<()> {
    sqlx::query("UPDATE runs SET status = ?, error = ?, finished_at = ? WHERE id = ?")
        .bind(RunStatus::Failed)
        .bind(error)
        .bind(now())
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// What the gain design needs from a run of a satellite.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DesignInputs {
    pub status: RunStatus,
    pub result: Option<String>,
    pub tle_name: Option<String>,
    pub line1: String,
    pub line2: String,
    pub start_utc: Option<String>,
    /// The satellite's parameters (JSON text).
    pub params: String,
}

/// The run, its TLE, its pass start and its satellite, if the run belongs to the satellite.
pub async fn design_inputs(
    pool: &SqlitePool,
    run_id: i64,
    satellite_id: i64,
) -> DbResult<Option<DesignInputs>> {
    sqlx::query_as("SELECT r.status, r.result, t.name AS tle_name, t.line1, t.line2, p.start_utc, sat.params FROM runs r JOIN tles t ON t.id = r.tle_id JOIN passes p ON p.id = r.pass_id JOIN satellites sat ON sat.id = p.satellite_id WHERE r.id = ? AND p.satellite_id = ?")
        .bind(run_id)
        .bind(satellite_id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// The queue: runs queued, and the age of the oldest [s] (0 when none).
pub async fn queue_stats(pool: &SqlitePool) -> DbResult<(i64, f64)> {
    let (n, oldest): (i64, Option<String>) =
        sqlx::query_as("SELECT count(*), min(created_at) FROM runs WHERE status = ?")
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
