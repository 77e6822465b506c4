//! The workers: they claim runs from the queue and do the CPU work on blocking threads so that
//! the async runtime stays free. A run that was `running` when the process died is queued again
//! at start-up.
use crate::db::{self, audit, DbResult};
use crate::domain::runs::RunParams;
use estimator::pipeline;
use sqlx::SqlitePool;
use std::sync::Arc;
use tokio::sync::{watch, Notify};

/// The least time between two progress writes of one run.
pub const PROGRESS_INTERVAL: std::time::Duration = std::time::Duration::from_millis(500);
/// How often an idle worker looks at the queue without being woken.
pub const IDLE_POLL: std::time::Duration = std::time::Duration::from_secs(5);
/// How often storing a finished run is retried on a busy database.
const FINISH_RETRIES: u32 = 5;

/// Puts back in the queue every run left `running` by a process that died.
pub async fn requeue_interrupted(pool: &SqlitePool) -> DbResult<u64> {
    db::runs::requeue_running(pool).await
}

struct Claimed {
    id: i64,
    pass_id: i64,
    tle: db::tles::TleRow,
    params: String,
}

/// Claims the oldest queued run with its TLE.
async fn claim(pool: &SqlitePool) -> DbResult<Option<Claimed>> {
    let Some(row) = db::runs::claim(pool).await? else {
        return Ok(None);
    };
    let tle = db::tles::by_id(pool, row.tle_id).await?;
    Ok(Some(Claimed {
        id: row.id,
        pass_id: row.pass_id,
        tle,
        params: row.params,
    }))
}

async fn execute(pool: &SqlitePool, c: &Claimed) -> Result<serde_json::Value, String> {
    let telemetry = db::passes::telemetry(pool, c.pass_id)
        .await
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("pass {} does not exist", c.pass_id))?;
    let tle = c.tle.parse().map_err(|e| e.to_string())?;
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
            let _ = db::runs::set_progress(&progress_pool, id, p).await;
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
pub async fn run_next(pool: &SqlitePool) -> DbResult<bool> {
    let Some(c) = claim(pool).await? else {
        return Ok(false);
    };
    let outcome = execute(pool, &c).await;
    // A finished reconstruction is not thrown away on a busy database: when the write lock stays
    // taken beyond the busy timeout, try again rather than leave the run `running`.
    let mut attempt = 0;
    loop {
        match finish(pool, c.id, &outcome).await {
            Err(e) if e.is_busy() && attempt < FINISH_RETRIES => {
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
) -> DbResult<()> {
    let mut tx = db::begin_write(pool).await?;
    match outcome {
        Ok(result) => {
            db::runs::succeed(&mut tx, id, &result.to_string()).await?;
            audit(&mut tx, None, "run.succeeded", &format!("run/{}", id), None).await?;
        }
        Err(e) => {
            db::runs::fail(&mut tx, id, e).await?;
            audit(&mut tx, None, "run.failed", &format!("run/{}", id), Some(e)).await?;
        }
    }
    Ok(tx.commit().await?)
}

/// Starts `n` workers (none for 0). They wake on `notify` (new runs) or every few seconds, and stop when
/// `shutdown` turns true, after finishing the run in hand.
pub fn spawn(
    pool: SqlitePool,
    n: usize,
    notify: Arc<Notify>,
    shutdown: watch::Receiver<bool>,
) -> Vec<tokio::task::JoinHandle<()>> {
    (0..n)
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
                        _ = tokio::time::sleep(IDLE_POLL) => {}
                    }
                }
            })
        })
        .collect()
}
