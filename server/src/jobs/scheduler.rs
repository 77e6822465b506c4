//! The periodic tasks of an instance, on one timer loop: webhook delivery (every
//! [`DELIVER_EVERY`]), and every [`CHECK_EVERY`] the checks that raise events (stale TLEs,
//! approved packages not sent, passes soon) and the closing of live SiDS passes (a run for
//! each, within the quota).
use super::webhooks::{check, deliver_due, Deliverer, CHECK_EVERY, DELIVER_EVERY};
use crate::config::Config;
use crate::db::Pool;
use chrono::Utc;
use tokio::sync::watch;

/// Runs the periodic tasks in the background until `shutdown` turns true.
/// With the webhooks, the closing of live SiDS passes (a run for each, within the quota).
pub fn spawn(
    pool: Pool,
    mut shutdown: watch::Receiver<bool>,
    config: &Config,
) -> tokio::task::JoinHandle<()> {
    let via = Deliverer::new(config.allow_private_targets, config.public_url.clone());
    let (max_queued, max_span_s) = (config.max_queued_runs, config.max_pass_span_s);
    tokio::spawn(async move {
        let mut deliver = tokio::time::interval(DELIVER_EVERY);
        let mut check_tick = tokio::time::interval(CHECK_EVERY);
        loop {
            tokio::select! {
                _ = deliver.tick() => {
                    if let Err(e) = deliver_due(&pool, &via, Utc::now()).await {
                        tracing::warn!("webhook delivery: {e}");
                    }
                }
                _ = check_tick.tick() => {
                    if let Err(e) = check(&pool, Utc::now()).await {
                        tracing::warn!("webhook checks: {e}");
                    }
                    if let Err(e) = crate::app::live::close_due(&pool, Utc::now(), max_queued, max_span_s).await {
                        tracing::warn!("closing live passes: {}", e.public_detail());
                    }
                }
                _ = shutdown.changed() => break,
            }
        }
    })
}
