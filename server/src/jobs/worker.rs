//! The workers: they claim runs from the queue and do the CPU work on blocking threads so that
//! the async runtime stays free. A run that was `running` when the process died is queued again
//! at start-up.
use crate::db::{self, audit, DbResult};
use crate::domain::runs::RunParams;
use estimator::pipeline;
use sqlx::SqlitePool;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{watch, Notify};

/// The least time between two progress writes of one run.
pub const PROGRESS_INTERVAL: std::time::Duration = std::time::Duration::from_millis(500);
/// How often an idle worker looks at the queue without being woken.
pub const IDLE_POLL: std::time::Duration = std::time::Duration::from_secs(5);
/// How often storing a finished run is retried on a busy database.
const FINISH_RETRIES: u32 = 5;

/// Puts back in the queue every run left `running` by a process that died, or gives it up
/// after [`db::runs::MAX_ATTEMPTS`] starts. Returns (requeued, given up).
pub async fn requeue_interrupted(pool: &SqlitePool) -> DbResult<(u64, u64)> {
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

/// How a run in hand ended.
enum Outcome {
    Done(Result<serde_json::Value, String>),
    /// The service is stopping: back in the queue, for the next start.
    Requeue,
}

/// What a worker needs besides the pool: the wall-clock limit of a run, and the shutdown
/// (none when the queue is driven by hand, as tests do).
#[derive(Clone)]
pub struct Limits {
    pub run_timeout: Duration,
    pub shutdown: Option<watch::Receiver<bool>>,
    /// Where the worker reports its runs and its heartbeat.
    pub metrics: Option<Arc<crate::metrics::Metrics>>,
}

impl Limits {
    /// The default limit and no shutdown.
    pub fn standalone() -> Self {
        Self {
            run_timeout: Duration::from_secs(crate::config::DEFAULT_RUN_TIMEOUT_S),
            shutdown: None,
            metrics: None,
        }
    }

    fn heartbeat(&self) {
        if let Some(m) = &self.metrics {
            m.heartbeat();
        }
    }

    fn finished(&self, outcome: &str, started: std::time::Instant) {
        if let Some(m) = &self.metrics {
            m.run_finished(outcome, started.elapsed().as_secs_f64());
        }
    }

    fn stopping(&self) -> bool {
        self.shutdown.as_ref().is_some_and(|s| *s.borrow())
    }

    /// Resolves when the shutdown begins (never without one).
    async fn shutdown(&mut self) {
        match &mut self.shutdown {
            Some(rx) => {
                if rx.changed().await.is_err() {
                    std::future::pending::<()>().await
                }
            }
            None => std::future::pending().await,
        }
    }
}

/// Runs the chain on a blocking thread and watches it: every [`PROGRESS_INTERVAL`] it stores
/// the progress and looks for a cancellation, the run's deadline, and the shutdown. A run
/// stopped for any of them raises `stop`, which the estimator reads between its steps, and the
/// worker stops waiting for it at once: the service never waits on a run it gave up.
async fn execute(pool: &SqlitePool, c: &Claimed, limits: &mut Limits) -> Outcome {
    let prepared = async {
        let telemetry = db::passes::telemetry(pool, c.pass_id)
            .await
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("pass {} does not exist", c.pass_id))?;
        let tle = c.tle.parse().map_err(|e| e.to_string())?;
        let params: RunParams = serde_json::from_str(&c.params).map_err(|e| e.to_string())?;
        Ok::<_, String>((telemetry, tle, params))
    };
    let (telemetry, tle, params) = match prepared.await {
        Ok(p) => p,
        Err(e) => return Outcome::Done(Err(e)),
    };
    let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
    let stop = Arc::new(AtomicBool::new(false));
    let (p, st) = (progress.clone(), stop.clone());
    let mut job = tokio::task::spawn_blocking(move || {
        test_fault(&params.satellite);
        pipeline::run_until(
            &telemetry,
            &tle,
            &params.satellite,
            &params.options,
            &mut |f| p.store(f.to_bits(), Ordering::Relaxed),
            &|| st.load(Ordering::Relaxed),
        )
    });
    let deadline = tokio::time::Instant::now() + limits.run_timeout;
    // Often enough to keep a short time limit, as rarely as the progress writes allow.
    let mut tick = tokio::time::interval(PROGRESS_INTERVAL.min(limits.run_timeout / 2));
    let mut reported = 0.0;
    let stopped = loop {
        tokio::select! {
            result = &mut job => {
                let report = match result {
                    Err(e) => Err(format!("the estimator crashed: {e}")),
                    Ok(r) => r.map_err(|e| e.to_string()).and_then(|r| serde_json::to_value(&r).map_err(|e| e.to_string())),
                };
                return Outcome::Done(report);
            }
            _ = tick.tick() => {
                limits.heartbeat();
                let f = f64::from_bits(progress.load(Ordering::Relaxed));
                if f > reported {
                    reported = f;
                    let _ = db::runs::set_progress(pool, c.id, f).await;
                }
                if tokio::time::Instant::now() >= deadline {
                    break Outcome::Done(Err(format!(
                        "stopped after the run time limit of {} s (MAGOPS_RUN_TIMEOUT_S)",
                        limits.run_timeout.as_secs_f64()
                    )));
                }
                if let Ok(Some(by)) = db::runs::cancel_requested(pool, c.id).await {
                    break Outcome::Done(Err(format!("cancelled by {by}")));
                }
            }
            _ = limits.shutdown() => break Outcome::Requeue,
        }
    };
    stop.store(true, Ordering::Relaxed);
    stopped
}

/// Fault injection for the tests, compiled into debug builds only (never into `--release`): a
/// run of a satellite named as `MAGOPS_TEST_PANIC_SATELLITE` panics inside the estimator's
/// thread, as a bug in the estimator would.
#[cfg(debug_assertions)]
fn test_fault(satellite: &estimator::pipeline::Satellite) {
    if let (Ok(name), Some(sat)) = (
        std::env::var("MAGOPS_TEST_PANIC_SATELLITE"),
        satellite.name.as_deref(),
    ) {
        assert!(name != sat, "injected estimator panic for satellite {sat}");
    }
}

#[cfg(not(debug_assertions))]
fn test_fault(_: &estimator::pipeline::Satellite) {}

/// Claims and completes one run with the default limits; `false` when the queue was empty.
pub async fn run_next(pool: &SqlitePool) -> DbResult<bool> {
    run_next_within(pool, &mut Limits::standalone()).await
}

/// Claims and completes one run within `limits`; `false` when the queue was empty.
pub async fn run_next_within(pool: &SqlitePool, limits: &mut Limits) -> DbResult<bool> {
    limits.heartbeat();
    let Some(c) = claim(pool).await? else {
        return Ok(false);
    };
    let started = std::time::Instant::now();
    let outcome = match execute(pool, &c, limits).await {
        Outcome::Done(outcome) => outcome,
        Outcome::Requeue => {
            tracing::info!("run {} goes back to the queue for the next start", c.id);
            db::runs::requeue(pool, c.id).await?;
            limits.finished("requeued", started);
            return Ok(true);
        }
    };
    limits.finished(
        if outcome.is_ok() {
            "succeeded"
        } else {
            "failed"
        },
        started,
    );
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
            let event = serde_json::json!({"run_id": id, "error": e});
            db::webhooks::enqueue(&mut tx, "run.failed", &format!("run/{id}"), None, &event)
                .await?;
        }
    }
    Ok(tx.commit().await?)
}

/// Starts `n` workers (none for 0). They wake on `notify` (new runs) or every few seconds, and
/// stop when `limits.shutdown` turns true, putting the run in hand back in the queue.
pub fn spawn(
    pool: SqlitePool,
    n: usize,
    notify: Arc<Notify>,
    limits: Limits,
) -> Vec<tokio::task::JoinHandle<()>> {
    (0..n)
        .map(|_| {
            let (pool, notify, mut limits) = (pool.clone(), notify.clone(), limits.clone());
            tokio::spawn(async move {
                loop {
                    if limits.stopping() {
                        break;
                    }
                    match run_next_within(&pool, &mut limits).await {
                        Ok(true) => continue,
                        Ok(false) => {}
                        Err(e) => tracing::error!("worker: {e}"),
                    }
                    tokio::select! {
                        _ = notify.notified() => {}
                        _ = limits.shutdown() => {}
                        _ = tokio::time::sleep(IDLE_POLL) => {}
                    }
                }
            })
        })
        .collect()
}
