//! The workers: they claim runs from the queue and do the CPU work on blocking threads so that
//! the async runtime stays free. A claimed run holds a lease the worker renews while it works;
//! a run whose lease expired (its instance died) is queued again by whichever worker of any
//! instance looks at the queue next, so start-up requeues nothing.
use super::setup::{lease_until, WorkerSetup};
use crate::db::Pool;
use crate::db::{self, DbResult};
use crate::domain::runs::RunParams;
use estimator::pipeline;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use tokio::sync::Notify;

/// The least time between two progress writes of one run.
pub const PROGRESS_INTERVAL: std::time::Duration = std::time::Duration::from_millis(500);
/// How often an idle worker looks at the queue without being woken: new runs queued through
/// another instance (a worker-only one hears of none) wait at most this.
pub const IDLE_POLL: std::time::Duration = std::time::Duration::from_secs(1);
/// How often storing a finished run is retried on a busy database.
const FINISH_RETRIES: u32 = 5;

pub use crate::config::DEFAULT_RUN_LEASE as DEFAULT_LEASE;

/// Puts back in the queue every running run whose lease expired, or gives it up after
/// [`db::runs::MAX_ATTEMPTS`] starts. Returns (requeued, given up).
pub async fn expire_leases(pool: &Pool) -> DbResult<(u64, u64)> {
    let (requeued, given_up) = db::runs::expire_leases(pool).await?;
    if requeued > 0 {
        tracing::warn!("requeued {requeued} run(s) whose instance stopped renewing its lease");
    }
    if given_up > 0 {
        tracing::warn!("gave up {given_up} run(s) an instance died in too often");
    }
    Ok((requeued, given_up))
}

struct Claimed {
    id: i64,
    pass_id: i64,
    tle: db::tles::TleRow,
    params: String,
}

/// Claims the oldest queued run with its TLE, after expiring the leases of dead instances.
async fn claim(pool: &Pool, limits: &WorkerSetup) -> DbResult<Option<Claimed>> {
    expire_leases(pool).await?;
    let Some(row) = db::runs::claim(pool, &limits.owner, &lease_until(limits.lease)).await? else {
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
    /// The service is stopping: back in the queue, for any worker.
    Requeue,
    /// The lease was lost (it expired and another instance took the run): drop the work.
    Lost,
}

/// Runs the chain on a blocking thread and watches it: every [`PROGRESS_INTERVAL`] it stores
/// the progress and looks for a cancellation, the run's deadline, and the shutdown. A run
/// stopped for any of them raises `stop`, which the estimator reads between its steps, and the
/// worker stops waiting for it at once: the service never waits on a run it gave up.
async fn execute(pool: &Pool, c: &Claimed, limits: &mut WorkerSetup) -> Outcome {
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
    // Often enough to keep a short time limit and the lease, as rarely as the progress writes
    // allow.
    let renew_every = limits.lease / 3;
    let mut tick = tokio::time::interval(
        PROGRESS_INTERVAL
            .min(limits.run_timeout / 2)
            .min(renew_every),
    );
    let mut renewed = tokio::time::Instant::now();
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
                if renewed.elapsed() >= renew_every {
                    match db::runs::renew_lease(pool, c.id, &limits.owner, &lease_until(limits.lease)).await {
                        Ok(true) => renewed = tokio::time::Instant::now(),
                        Ok(false) => break Outcome::Lost,
                        // A busy database: try again at the next tick, while the lease lasts.
                        Err(e) => tracing::warn!("worker: renewing the lease of run {}: {e}", c.id),
                    }
                }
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

/// Claims and completes one run (or else one calibration) with the default limits; `false` when
/// both queues were empty.
pub async fn run_next(pool: &Pool) -> DbResult<bool> {
    run_next_within(pool, &mut WorkerSetup::standalone()).await
}

/// Claims and completes one run within `limits`, or else one multi-pass calibration; `false`
/// when both queues were empty.
pub async fn run_next_within(pool: &Pool, limits: &mut WorkerSetup) -> DbResult<bool> {
    limits.heartbeat();
    let Some(c) = claim(pool, limits).await? else {
        // No run queued: a multi-pass calibration, if one is.
        return super::calibrations::run_next_within(pool, limits).await;
    };
    let started = std::time::Instant::now();
    let outcome = match execute(pool, &c, limits).await {
        Outcome::Done(outcome) => outcome,
        Outcome::Requeue => {
            tracing::info!("run {} goes back to the queue (shutting down)", c.id);
            db::runs::requeue(pool, c.id, &limits.owner).await?;
            limits.finished("requeued", started);
            return Ok(true);
        }
        Outcome::Lost => {
            tracing::warn!(
                "run {}: the lease was lost to another instance; dropped",
                c.id
            );
            limits.finished("lost", started);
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
        match crate::app::runs::finish(pool, c.id, &limits.owner, &outcome).await {
            Err(e) if e.is_busy() && attempt < FINISH_RETRIES => {
                attempt += 1;
                tracing::warn!("worker: storing run {} waits for the database: {e}", c.id);
            }
            other => return other.map(|()| true),
        }
    }
}

/// Starts `n` workers (none for 0). They wake on `notify` (new runs) or every few seconds, and
/// stop when `limits.shutdown` turns true, putting the run in hand back in the queue.
pub fn spawn(
    pool: Pool,
    n: usize,
    notify: Arc<Notify>,
    limits: WorkerSetup,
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
