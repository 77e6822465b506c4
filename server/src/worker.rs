//! Reconstruction runs: a durable queue in the `runs` table, claimed by a pool of workers that
//! do the CPU work on blocking threads so that the async runtime stays free. A run that was
//! `running` when the process died is queued again at start-up.
use crate::db::{audit, now, Tx};
use crate::error::{ApiError, ApiResult};
use estimator::orbit::Tle;
use estimator::pipeline::{self, Options, Satellite, ESTIMATOR_VERSION};
use sqlx::{Row, SqlitePool};
use std::sync::Arc;
use tokio::sync::{watch, Notify};

/// The least time between two progress writes of one run.
pub const PROGRESS_INTERVAL: std::time::Duration = std::time::Duration::from_millis(500);

/// What a run was asked to do, stored with it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RunParams {
    pub satellite: Satellite,
    pub options: Options,
}

/// Queues a run for a pass. The TLE is the one named, or the satellite's TLE whose epoch is
/// nearest the pass start.
pub async fn create_run(
    tx: &mut Tx<'_>,
    pass_id: i64,
    tle_id: Option<i64>,
    options: Options,
    user_id: Option<i64>,
) -> ApiResult<i64> {
    let pass = sqlx::query("SELECT p.satellite_id, p.start_utc, p.samples, s.params FROM passes p JOIN satellites s ON s.id = p.satellite_id WHERE p.id = ?")
        .bind(pass_id)
        .fetch_optional(&mut **tx)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {pass_id}")))?;
    let satellite_id: i64 = pass.try_get("satellite_id")?;
    let samples: i64 = pass.try_get("samples")?;
    if samples == 0 {
        return Err(ApiError::conflict(format!(
            "pass {pass_id} has no magnetometer samples to reconstruct"
        )));
    }
    let start: Option<String> = pass.try_get("start_utc")?;
    let tle_id = match tle_id {
        Some(id) => sqlx::query_scalar::<_, i64>("SELECT id FROM tles WHERE id = ? AND satellite_id = ?")
            .bind(id)
            .bind(satellite_id)
            .fetch_optional(&mut **tx)
            .await?
            .ok_or_else(|| ApiError::unprocessable(format!("TLE {id} does not belong to satellite {satellite_id}")).field("tle_id"))?,
        None => sqlx::query_scalar::<_, i64>("SELECT id FROM tles WHERE satellite_id = ? ORDER BY abs(julianday(epoch_utc) - julianday(?)) LIMIT 1")
            .bind(satellite_id)
            .bind(start)
            .fetch_optional(&mut **tx)
            .await?
            .ok_or_else(|| ApiError::conflict(format!("satellite {satellite_id} has no TLE: upload one to POST /api/v1/satellites/{satellite_id}/tles")))?,
    };
    let satellite: Satellite =
        serde_json::from_str(&pass.try_get::<String, _>("params")?).map_err(ApiError::internal)?;
    let params =
        serde_json::to_string(&RunParams { satellite, options }).map_err(ApiError::internal)?;
    let id: i64 = sqlx::query_scalar("INSERT INTO runs (pass_id, tle_id, status, params, estimator_version, requested_by, created_at) VALUES (?, ?, 'queued', ?, ?, ?, ?) RETURNING id")
        .bind(pass_id)
        .bind(tle_id)
        .bind(params)
        .bind(ESTIMATOR_VERSION)
        .bind(user_id)
        .bind(now())
        .fetch_one(&mut **tx)
        .await?;
    audit(
        tx,
        user_id,
        "run.queue",
        &format!("run/{id}"),
        Some(&format!("pass {pass_id}, TLE {tle_id}")),
    )
    .await?;
    Ok(id)
}

/// Puts back in the queue every run left `running` by a process that died.
pub async fn requeue_interrupted(pool: &SqlitePool) -> sqlx::Result<u64> {
    Ok(sqlx::query("UPDATE runs SET status = 'queued', progress = 0, started_at = NULL WHERE status = 'running'").execute(pool).await?.rows_affected())
}

struct Claimed {
    id: i64,
    pass_id: i64,
    tle: String,
    params: String,
}

/// Claims the oldest queued run (one UPDATE, so two workers never take the same run).
async fn claim(pool: &SqlitePool) -> sqlx::Result<Option<Claimed>> {
    let row = sqlx::query(
        "UPDATE runs SET status = 'running', started_at = ?, attempts = attempts + 1 WHERE id = (SELECT id FROM runs WHERE status = 'queued' ORDER BY id LIMIT 1) AND status = 'queued' RETURNING id, pass_id, tle_id, params",
    )
    .bind(now())
    .fetch_optional(pool)
    .await?;
    let Some(row) = row else { return Ok(None) };
    let tle_id: i64 = row.try_get("tle_id")?;
    let t = sqlx::query("SELECT name, line1, line2 FROM tles WHERE id = ?")
        .bind(tle_id)
        .fetch_one(pool)
        .await?;
    let name: Option<String> = t.try_get("name")?;
    let tle = format!(
        "{}\n{}\n{}",
        name.unwrap_or_else(|| "SAT".into()),
        t.try_get::<String, _>("line1")?,
        t.try_get::<String, _>("line2")?
    );
    Ok(Some(Claimed {
        id: row.try_get("id")?,
        pass_id: row.try_get("pass_id")?,
        tle,
        params: row.try_get("params")?,
    }))
}

async fn execute(pool: &SqlitePool, c: &Claimed) -> Result<serde_json::Value, String> {
    let telemetry = crate::ingest::load_telemetry(pool, c.pass_id)
        .await
        .map_err(|e| e.0.detail)?;
    let tle = Tle::parse(&c.tle).map_err(|e| e.to_string())?;
    let params: RunParams = serde_json::from_str(&c.params).map_err(|e| e.to_string())?;
    let (progress_tx, mut progress_rx) = tokio::sync::mpsc::unbounded_channel::<f64>();
    let job = tokio::task::spawn_blocking(move || {
        // Progress goes to the database at most every PROGRESS_INTERVAL: each report is a write,
        // and a worker that wrote on every callback would crowd API writes out of the lock.
        let mut last: Option<std::time::Instant> = None;
        pipeline::run(
            &telemetry,
            &tle,
            &params.satellite,
            &params.options,
            &mut |p| {
                if last.is_none_or(|t| t.elapsed() >= PROGRESS_INTERVAL) {
                    last = Some(std::time::Instant::now());
                    let _ = progress_tx.send(p);
                }
            },
        )
    });
    let progress_pool = pool.clone();
    let id = c.id;
    let reporter = tokio::spawn(async move {
        while let Some(p) = progress_rx.recv().await {
            // One autocommit UPDATE: it holds the write lock only for itself.
            let _ = sqlx::query("UPDATE runs SET progress = ? WHERE id = ? AND status = 'running'")
                .bind(p)
                .bind(id)
                .execute(&progress_pool)
                .await;
        }
    });
    let result = job
        .await
        .map_err(|e| format!("the estimator crashed: {e}"))?;
    let _ = reporter.await;
    let report = result.map_err(|e| e.to_string())?;
    serde_json::to_value(&report).map_err(|e| e.to_string())
}

/// Claims and completes one run; `false` when the queue was empty.
pub async fn run_next(pool: &SqlitePool) -> sqlx::Result<bool> {
    let Some(c) = claim(pool).await? else {
        return Ok(false);
    };
    let outcome = execute(pool, &c).await;
    // A finished reconstruction is not thrown away on a busy database: when the write lock stays
    // taken beyond the busy timeout, try again rather than leave the run `running`.
    let mut attempt = 0;
    loop {
        match finish(pool, c.id, &outcome).await {
            Err(e) if crate::db::is_busy(&e) && attempt < 5 => {
                attempt += 1;
                tracing::warn!("worker: storing run {} waits for the database: {e}", c.id);
            }
            other => return other.map(|()| true),
        }
    }
}

/// Stores a run's outcome and its audit entry in one write transaction.
async fn finish(
    pool: &SqlitePool,
    id: i64,
    outcome: &Result<serde_json::Value, String>,
) -> sqlx::Result<()> {
    let mut tx = crate::db::begin_write(pool).await?;
    match outcome {
        Ok(result) => {
            sqlx::query("UPDATE runs SET status = 'succeeded', progress = 1, result = ?, error = NULL, finished_at = ? WHERE id = ?").bind(result.to_string()).bind(now()).bind(id).execute(&mut *tx).await?;
            audit(&mut tx, None, "run.succeeded", &format!("run/{}", id), None).await?;
        }
        Err(e) => {
            sqlx::query(
                "UPDATE runs SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
            )
            .bind(e)
            .bind(now())
            .bind(id)
            .execute(&mut *tx)
            .await?;
            audit(&mut tx, None, "run.failed", &format!("run/{}", id), Some(e)).await?;
        }
    }
    tx.commit().await
}

/// Starts `n` workers. They wake on `notify` (new runs) or every few seconds, and stop when
/// `shutdown` turns true, after finishing the run in hand.
pub fn spawn(
    pool: SqlitePool,
    n: usize,
    notify: Arc<Notify>,
    shutdown: watch::Receiver<bool>,
) -> Vec<tokio::task::JoinHandle<()>> {
    (0..n.max(1))
        .map(|_| {
            let (pool, notify, mut shutdown) = (pool.clone(), notify.clone(), shutdown.clone());
            tokio::spawn(async move {
                loop {
                    if *shutdown.borrow() {
                        break;
                    }
                    match run_next(&pool).await {
                        Ok(true) => continue,
                        Ok(false) => {}
                        Err(e) => tracing::error!("worker: {e}"),
                    }
                    tokio::select! {
                        _ = notify.notified() => {}
                        _ = shutdown.changed() => {}
                        _ = tokio::time::sleep(std::time::Duration::from_secs(5)) => {}
                    }
                }
            })
        })
        .collect()
}
