//! The mission's webhook: a `POST` of a small JSON document for what needs someone — a package
//! waiting for approval, a run failed, a TLE older than 7 days, a pass starting within 15
//! minutes with an approved package not yet sent. Events wait in a durable outbox (written in
//! the transaction of their cause), are delivered with retries and exponential back-off, and
//! every delivery, failure and give-up is in the audit log. Each delivery is signed
//! (HMAC-SHA256 over `t.body`), carries a severity, a one-line summary and the dashboard page,
//! and goes out under the outbound rule of `crate::outbound` (docs/webhooks.md).
use crate::app::webhooks::Delivery;
use crate::db::Pool;
use crate::db::{self, DbResult};
use crate::outbound::Outbound;
use chrono::{DateTime, Utc};
use estimator::passes::{predict_passes, Station};
use estimator::time::format_utc;
use serde_json::{json, Value};
use std::time::Duration;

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

/// The URL a webhook may have: http or https, with a host, at most 2000 characters, and under
/// the outbound rule of `outbound` (a literal internal address is refused here, a name that
/// resolves to one at every delivery).
pub fn check_url(url: &str, outbound: &Outbound) -> Result<(), String> {
    if url.len() > 2000 || url.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(format!("`{url}` is malformed"));
    }
    let rest = url
        .strip_prefix("https://")
        .or_else(|| url.strip_prefix("http://"))
        .ok_or_else(|| format!("`{url}` is not an http:// or https:// URL"))?;
    if rest.is_empty() || rest.starts_with('/') {
        return Err(format!("`{url}` has no host or is malformed"));
    }
    outbound.check(url).map(|_| ())
}

/// Every event kind MagOps sends (filters name these, or a family: `run.*`).
pub const KINDS: [&str; 7] = [
    "uplink.awaiting_approval",
    "telemetry.limit",
    "run.failed",
    "tle.stale",
    "tle.fetch_failed",
    "pass.unsent_package",
    "test",
];

/// Whether a filter entry is a kind of [`KINDS`] or a family of them (`run.*`).
pub fn known_filter(entry: &str) -> bool {
    match entry.strip_suffix(".*") {
        Some(family) => KINDS.iter().any(|k| k.split('.').next() == Some(family)),
        None => KINDS.contains(&entry),
    }
}

/// Whether the filter takes `kind`: no filter takes every kind, and a test event always goes.
pub fn wanted(filter: Option<&[String]>, kind: &str) -> bool {
    let Some(filter) = filter else {
        return true;
    };
    kind == "test"
        || filter.iter().any(|f| match f.strip_suffix(".*") {
            Some(family) => kind
                .strip_prefix(family)
                .is_some_and(|rest| rest.starts_with('.')),
            None => f == kind,
        })
}

/// How much an event needs someone: `critical` (act now), `warning` (act today), `info`. A
/// housekeeping alarm's is its limit's.
pub fn severity(kind: &str, data: &Value) -> &'static str {
    match kind {
        "telemetry.limit" => match data.get("severity").and_then(Value::as_str) {
            Some("critical") => "critical",
            _ => "warning",
        },
        "pass.unsent_package" => "critical",
        "run.failed" | "tle.stale" | "tle.fetch_failed" => "warning",
        _ => "info",
    }
}

/// One line for a chat channel, from the event's kind and data.
pub fn summary(kind: &str, data: &Value) -> String {
    let text = |k: &str| {
        data.get(k)
            .and_then(Value::as_str)
            .unwrap_or("?")
            .to_string()
    };
    let num = |k: &str| {
        data.get(k)
            .and_then(Value::as_i64)
            .map_or("?".to_string(), |n| n.to_string())
    };
    let line = match kind {
        "uplink.awaiting_approval" => format!(
            "Package {} (sequence {}) for satellite {} awaits approval",
            num("uplink_id"),
            num("sequence"),
            num("satellite_id")
        ),
        "run.failed" => format!("Run {} failed: {}", num("run_id"), text("error")),
        "tle.stale" => format!(
            "The newest TLE of {} is from {}: older than {STALE_TLE_DAYS} days",
            text("satellite"),
            text("epoch_utc")
        ),
        "tle.fetch_failed" => format!("Fetching a TLE failed: {}", text("error")),
        "telemetry.limit" => format!(
            "{} alarm on satellite {}: {} = {} outside {} (pass {}, frame {})",
            text("severity"),
            num("satellite_id"),
            text("field"),
            data.get("value")
                .and_then(Value::as_f64)
                .map_or("?".to_string(), |v| v.to_string()),
            text("limit"),
            num("pass_id"),
            num("frame")
        ),
        "pass.unsent_package" => format!(
            "Pass over {} at {}: approved package {} is not sent yet",
            text("station"),
            text("aos_utc"),
            num("uplink_id")
        ),
        "test" => "Test event from MagOps: the webhook works".to_string(),
        other => format!("MagOps event {other}"),
    };
    // One line, short enough for any chat.
    let line: String = line
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    match line.char_indices().nth(280) {
        Some((i, _)) => format!("{}…", &line[..i]),
        None => line,
    }
}

/// The dashboard page of an event's object under `public_url`: a package, a run (on its
/// pass), a pass, a satellite, or the overview.
async fn page(pool: &Pool, public_url: &str, object: &str) -> DbResult<String> {
    let base = public_url.trim_end_matches('/');
    let (what, id) = object.split_once('/').unwrap_or((object, ""));
    let id: Option<i64> = id.parse().ok();
    let hash = match (what, id) {
        ("uplink", Some(id)) => format!("#/uplinks/{id}"),
        ("run", Some(id)) => match db::webhooks::pass_of_run(pool, id).await? {
            Some(pass) => format!("#/pass/{pass}/run/{id}"),
            None => "#/".into(),
        },
        ("pass", Some(id)) => format!("#/pass/{id}"),
        ("satellite", Some(id)) => format!("#/satellite/{id}"),
        ("alarm", Some(_)) => "#/alarms".into(),
        _ => "#/".into(),
    };
    Ok(format!("{base}/{hash}"))
}

/// The `X-MagOps-Signature` of a body sent at `t` (Unix seconds): HMAC-SHA256, keyed by the
/// secret's bytes, over `"{t}.{body}"`, as `t=<t>,v1=<hex>`.
pub fn signature(secret: &str, t: i64, body: &[u8]) -> String {
    use hmac::{Hmac, Mac};
    let mut mac =
        Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes()).expect("HMAC takes any key");
    mac.update(t.to_string().as_bytes());
    mac.update(b".");
    mac.update(body);
    format!("t={t},v1={}", hex::encode(mac.finalize().into_bytes()))
}

/// What deliveries need: the client under the outbound rule, and the dashboard's public URL
/// for each event's `url`.
#[derive(Clone)]
pub struct Deliverer {
    pub outbound: Outbound,
    pub public_url: Option<String>,
}

impl Deliverer {
    pub fn new(allow_private_targets: bool, public_url: Option<String>) -> Self {
        Self {
            outbound: Outbound::new(allow_private_targets),
            public_url,
        }
    }
}

/// What an attempt came to; the cause stays in the server log, never in what a viewer reads
/// (the audit would otherwise tell an open port from a closed one).
const FAILED: &str = "delivery failed";

/// Delivers every event due at `now` to the webhook (none configured: they wait), each signed,
/// under the outbound rule (no internal address unless allowed, no redirect). Events the
/// webhook's filter does not take are closed without a delivery. Returns how many were
/// delivered.
pub async fn deliver_due(pool: &Pool, via: &Deliverer, now: DateTime<Utc>) -> DbResult<usize> {
    let Some(hook) = db::webhooks::target(pool).await? else {
        return Ok(0);
    };
    let at = format_utc(&now);
    let lease_until = format_utc(&(now + DELIVERY_LEASE));
    let mut delivered = 0;
    for _ in 0..100 {
        let Some(e) = db::webhooks::claim_due(pool, &at, &lease_until).await? else {
            break;
        };
        if !wanted(hook.events.as_deref(), &e.kind) {
            crate::app::webhooks::skip(pool, e.id, &at).await?;
            continue;
        }
        let payload: Value = serde_json::from_str(&e.payload).unwrap_or(Value::Null);
        let url = match &via.public_url {
            Some(base) => Some(page(pool, base, &e.object).await?),
            None => None,
        };
        let body = json!({
            "id": e.id,
            "kind": e.kind,
            "severity": severity(&e.kind, &payload),
            "summary": summary(&e.kind, &payload),
            "url": url,
            "object": e.object,
            "created_at": e.created_at,
            "data": payload,
        });
        let outcome = send(via, &hook, &e.kind, e.id, &body).await;
        if let Err(why) = &outcome {
            tracing::warn!("webhook event {} ({}): {why}", e.id, e.kind);
        }
        let next;
        let record = match outcome {
            Ok(()) => {
                delivered += 1;
                Delivery::Delivered
            }
            Err(_) => {
                let attempt = e.attempts + 1;
                next = (attempt < MAX_ATTEMPTS).then(|| {
                    format_utc(
                        &(now + chrono::Duration::from_std(backoff(attempt)).unwrap_or_default()),
                    )
                });
                Delivery::Failed {
                    attempt,
                    next: next.as_deref(),
                    error: FAILED,
                }
            }
        };
        crate::app::webhooks::record(pool, e.id, &e.kind, &at, record).await?;
    }
    Ok(delivered)
}

/// One signed `POST`; the cause of a failure (for the server log only).
async fn send(
    via: &Deliverer,
    hook: &db::webhooks::Target,
    kind: &str,
    id: i64,
    body: &Value,
) -> Result<(), String> {
    // The literal-address check at every delivery too: the rule may have changed since the
    // URL was set (a restart without --allow-private-targets).
    via.outbound.check(&hook.url)?;
    let bytes = serde_json::to_vec(body).map_err(|e| e.to_string())?;
    let mut request = via
        .outbound
        .client()
        .post(&hook.url)
        .header(reqwest::header::CONTENT_TYPE, "application/json")
        .header("x-magops-event", kind)
        .header("x-magops-delivery", id.to_string())
        .timeout(DELIVERY_TIMEOUT);
    if let Some(secret) = &hook.secret {
        let t = Utc::now().timestamp();
        request = request.header("x-magops-signature", signature(secret, t, &bytes));
    }
    let answer = request
        .body(bytes)
        .send()
        .await
        .map_err(|err| error_chain(&err.without_url()))?;
    if answer.status().is_success() {
        Ok(())
    } else {
        Err(format!("the receiver answered {}", answer.status()))
    }
}

/// An error and its causes, on one line.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        out += &format!(": {s}");
        source = s.source();
    }
    out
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
    crate::app::webhooks::enqueue_all(pool, &events).await
}

#[cfg(test)]
mod tests {
    /// A housekeeping alarm's event says what broke which limit, at the alarm's severity.
    #[test]
    fn a_limit_event_carries_its_alarms_severity() {
        let data = serde_json::json!({"severity": "critical", "satellite_id": 1, "field": "battery_voltage_mV",
            "value": 6500.0, "limit": "6600 ≤ battery_voltage_mV ≤ 8500", "pass_id": 4, "frame": 3});
        assert_eq!(super::severity("telemetry.limit", &data), "critical");
        let warning = serde_json::json!({"severity": "warning"});
        assert_eq!(super::severity("telemetry.limit", &warning), "warning");
        assert_eq!(
            super::summary("telemetry.limit", &data),
            "critical alarm on satellite 1: battery_voltage_mV = 6500 outside 6600 ≤ battery_voltage_mV ≤ 8500 (pass 4, frame 3)"
        );
        assert!(super::known_filter("telemetry.*") && super::known_filter("telemetry.limit"));
    }

    #[test]
    fn backoff_doubles_up_to_an_hour() {
        let s = |a| super::backoff(a).as_secs();
        assert_eq!((s(1), s(2), s(3), s(8)), (5, 10, 20, 640));
        assert_eq!(s(30), 3600);
        let out = crate::outbound::Outbound::new(false);
        assert!(super::check_url("https://ops.example/hook", &out).is_ok());
        for (bad, why) in [
            ("ftp://x", "is not an http:// or https:// URL"),
            ("http://", "has no host or is malformed"),
            ("http:///x", "has no host or is malformed"),
            ("javascript:alert(1)", "is not an http:// or https:// URL"),
            ("http://a b", "is malformed"),
            (
                "http://127.0.0.1:8080/x",
                "MagOps reaches only public addresses",
            ),
        ] {
            let error = super::check_url(bad, &out).expect_err(bad);
            assert!(error.contains(why), "{bad}: {error}");
        }
    }
}
