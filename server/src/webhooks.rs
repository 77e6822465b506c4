//! The mission's webhook: a `POST` of a small JSON document for what needs someone — a package
//! waiting for approval, a run failed, a TLE older than 7 days, a pass starting within 15
//! minutes with an approved package not yet sent. Events wait in a durable outbox (written in
//! the transaction of their cause), are delivered with retries and exponential back-off, and
//! every delivery, failure and give-up is in the audit log.
use crate::db::Pool;
use crate::db::{self, audit, DbResult};
use chrono::{DateTime, Utc};
use estimator::passes::{predict_passes, Station};
use estimator::time::format_utc;
use serde_json::{json, Value};
use std::time::Duration;
use tokio::sync::watch;

/// Attempts before an event is given up.
pub const MAX_ATTEMPTS: i64 = 8;
/// First retry delay; each next one doubles, up to [`MAX_BACKOFF`].
pub const FIRST_BACKOFF: Duration = Duration::from_secs(5);
/// Longest retry delay.
pub const MAX_BACKOFF: Duration = Duration::from_secs(3600);
/// How long a receiver may take to answer.
pub const DELIVERY_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a claimed event is held by the instance delivering it.
const DELIVERY_LEASE: chrono::Duration = chrono::Duration::seconds(30);
/// A TLE older than this is reported [days].
pub const STALE_TLE_DAYS: i64 = 7;
/// A pass starting within this with an approved, unsent package is reported.
pub const PASS_WARNING: Duration = Duration::from_secs(15 * 60);
/// How often the outbox is delivered and the conditions are checked.
pub const DELIVER_EVERY: Duration = Duration::from_secs(5);
pub const CHECK_EVERY: Duration = Duration::from_secs(60);

/// The delay before retry number `attempt` (1-based): 5 s · 2^(attempt−1), at most 1 h.
pub fn backoff(attempt: i64) -> Duration {
    let factor = 2u32.saturating_pow(u32::try_from(attempt - 1).unwrap_or(0).min(20));
    (FIRST_BACKOFF * factor).min(MAX_BACKOFF)
}

/// The URL a webhook may have: http or https, with a host.
pub fn check_url(url: &str) -> Result<(), String> {
    let rest = url
        .strip_prefix("https://")
        .or_else(|| url.strip_prefix("http://"))
        .ok_or_else(|| format!("`{url}` is not an http:// or https:// URL"))?;
    if rest.is_empty()
        || rest.starts_with('/')
        || url.len() > 2000
        || url.chars().any(char::is_whitespace)
    {
        return Err(format!("`{url}` has no host or is malformed"));
    }
    Ok(())
}

/// Delivers every event due at `now` to the webhook (none configured: they wait). Returns how
/// many were delivered.
pub async fn deliver_due(
    pool: &Pool,
    http: &reqwest::Client,
    now: DateTime<Utc>,
) -> DbResult<usize> {
    let Some(hook) = db::webhooks::get(pool).await? else {
        return Ok(0);
    };
    let at = format_utc(&now);
    let lease_until = format_utc(&(now + DELIVERY_LEASE));
    let mut delivered = 0;
    for _ in 0..100 {
        let Some(e) = db::webhooks::claim_due(pool, &at, &lease_until).await? else {
            break;
        };
        let payload: Value = serde_json::from_str(&e.payload).unwrap_or(Value::Null);
        let body = json!({"id": e.id, "kind": e.kind, "object": e.object, "created_at": e.created_at, "data": payload});
        let outcome = http
            .post(&hook.url)
            .header("x-magops-event", &e.kind)
            .timeout(DELIVERY_TIMEOUT)
            .json(&body)
            .send()
            .await
            .map_err(|err| err.without_url().to_string())
            .and_then(|r| {
                if r.status().is_success() {
                    Ok(())
                } else {
                    Err(format!("the receiver answered {}", r.status()))
                }
            });
        let mut tx = db::begin_write(pool).await?;
        let object = format!("webhook_event/{}", e.id);
        match outcome {
            Ok(()) => {
                db::webhooks::delivered(&mut tx, e.id, &at).await?;
                audit(&mut tx, None, "webhook.delivered", &object, Some(&e.kind)).await?;
                delivered += 1;
            }
            Err(err) => {
                let attempt = e.attempts + 1;
                let next = (attempt < MAX_ATTEMPTS).then(|| {
                    format_utc(
                        &(now + chrono::Duration::from_std(backoff(attempt)).unwrap_or_default()),
                    )
                });
                db::webhooks::failed(&mut tx, e.id, &err, next.as_deref(), &at).await?;
                let action = if next.is_some() {
                    "webhook.failed"
                } else {
                    "webhook.gave_up"
                };
                let detail = format!("{} (attempt {attempt}): {err}", e.kind);
                audit(&mut tx, None, action, &object, Some(&detail)).await?;
            }
        }
        tx.commit().await?;
    }
    Ok(delivered)
}

/// Queues the events that come from the state of things at `now`: TLEs older than
/// [`STALE_TLE_DAYS`] (once per TLE), and passes starting within [`PASS_WARNING`] over the
/// station an approved package is to be sent from (once per package and pass).
pub async fn check(pool: &Pool, now: DateTime<Utc>) -> DbResult<usize> {
    // The events first (reads and the pass predictions), so that the write lock is held only
    // for the inserts: (kind, object, dedupe key, payload).
    let mut events: Vec<(&str, String, String, Value)> = Vec::new();
    let before = format_utc(&(now - chrono::Duration::days(STALE_TLE_DAYS)));
    for (sat, name, tle, epoch) in db::webhooks::stale_tles(pool, &before).await? {
        let event =
            json!({"satellite_id": sat, "satellite": name, "tle_id": tle, "epoch_utc": epoch});
        events.push((
            "tle.stale",
            format!("satellite/{sat}"),
            format!("tle.stale/{tle}"),
            event,
        ));
    }
    for (uplink, sat, call) in db::webhooks::approved_unsent(pool).await? {
        let Some(st) = db::stations::with_callsign(pool, &call).await? else {
            continue;
        };
        let Some(tle) = db::tles::newest(pool, sat)
            .await?
            .and_then(|t| t.parse().ok())
        else {
            continue;
        };
        let station = Station {
            lat_deg: st.lat_deg,
            lon_deg: st.lon_deg,
            alt_m: st.alt_m,
            min_elevation_deg: st.min_elevation_deg,
        };
        let hours = PASS_WARNING.as_secs_f64() / 3600.0;
        let Ok(passes) = predict_passes(&tle, &station, &now, hours) else {
            continue;
        };
        for p in passes {
            let key = format!("pass.unsent_package/{uplink}/{}", p.aos_utc);
            let event = json!({"uplink_id": uplink, "satellite_id": sat, "station": st.name, "aos_utc": p.aos_utc});
            events.push((
                "pass.unsent_package",
                format!("uplink/{uplink}"),
                key,
                event,
            ));
        }
    }
    if events.is_empty() {
        return Ok(0);
    }
    let mut tx = db::begin_write(pool).await?;
    let mut queued = 0;
    for (kind, object, key, event) in &events {
        queued +=
            usize::from(db::webhooks::enqueue(&mut tx, kind, object, Some(key), event).await?);
    }
    tx.commit().await?;
    Ok(queued)
}

/// Delivers and checks in the background until `shutdown` turns true.
/// With the webhooks, the closing of live SiDS passes (a run for each, within `max_queued`).
pub fn spawn(
    pool: Pool,
    mut shutdown: watch::Receiver<bool>,
    max_queued: i64,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let http = reqwest::Client::new();
        let mut deliver = tokio::time::interval(DELIVER_EVERY);
        let mut check_tick = tokio::time::interval(CHECK_EVERY);
        loop {
            tokio::select! {
                _ = deliver.tick() => {
                    if let Err(e) = deliver_due(&pool, &http, Utc::now()).await {
                        tracing::warn!("webhook delivery: {e}");
                    }
                }
                _ = check_tick.tick() => {
                    if let Err(e) = check(&pool, Utc::now()).await {
                        tracing::warn!("webhook checks: {e}");
                    }
                    if let Err(e) = crate::sids::close_due(&pool, Utc::now(), max_queued).await {
                        tracing::warn!("closing live passes: {}", e.0.detail);
                    }
                }
                _ = shutdown.changed() => break,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn backoff_doubles_up_to_an_hour() {
        let s = |a| super::backoff(a).as_secs();
        assert_eq!((s(1), s(2), s(3), s(8)), (5, 10, 20, 640));
        assert_eq!(s(30), 3600);
        assert!(super::check_url("https://ops.example/hook").is_ok());
        for bad in [
            "ftp://x",
            "http://",
            "http:///x",
            "javascript:alert(1)",
            "http://a b",
        ] {
            assert!(super::check_url(bad).is_err(), "{bad}");
        }
    }
}
