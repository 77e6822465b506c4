//! What a worker needs besides the pool, shared by the run and the calibration workers: the
//! wall-clock limit of a job, the shutdown, where it reports, and its lease.
use crate::config::DEFAULT_RUN_LEASE;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// An instance's name as a lease owner: unique per process (pid and random bits).
pub fn new_owner() -> String {
    let mut bytes = [0u8; 6];
    let _ = getrandom::fill(&mut bytes);
    format!("{}-{}", std::process::id(), hex::encode(bytes))
}

/// The time a lease taken or renewed now lasts until.
pub(super) fn lease_until(lease: Duration) -> String {
    let lease = chrono::Duration::from_std(lease).unwrap_or(chrono::Duration::seconds(30));
    estimator::time::format_utc(&(chrono::Utc::now() + lease))
}

/// What a worker needs besides the pool: the wall-clock limit of a run, and the shutdown
/// (none when the queue is driven by hand, as tests do).
#[derive(Clone)]
pub struct WorkerSetup {
    pub run_timeout: Duration,
    pub shutdown: Option<watch::Receiver<bool>>,
    /// Where the worker reports its runs and its heartbeat.
    pub metrics: Option<Arc<crate::metrics::Metrics>>,
    /// How long a claim holds a run without renewal.
    pub lease: Duration,
    /// This instance's name on the runs it holds ([`new_owner`]).
    pub owner: Arc<str>,
}

impl WorkerSetup {
    /// The default limit and no shutdown.
    pub fn standalone() -> Self {
        Self {
            run_timeout: Duration::from_secs(crate::config::DEFAULT_RUN_TIMEOUT_S),
            shutdown: None,
            metrics: None,
            lease: DEFAULT_RUN_LEASE,
            owner: new_owner().into(),
        }
    }

    pub(super) fn heartbeat(&self) {
        if let Some(m) = &self.metrics {
            m.heartbeat();
        }
    }

    pub(super) fn finished(&self, outcome: &str, started: std::time::Instant) {
        if let Some(m) = &self.metrics {
            m.run_finished(outcome, started.elapsed().as_secs_f64());
        }
    }

    pub(super) fn stopping(&self) -> bool {
        self.shutdown.as_ref().is_some_and(|s| *s.borrow())
    }

    /// Resolves when the shutdown begins (never without one).
    pub(super) async fn shutdown(&mut self) {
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
