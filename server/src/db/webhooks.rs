//! The mission's webhook and its outbox.
use super::{now, DbResult, Tx};
use crate::db::Pool;
use serde::Serialize;

/// The webhook as configured (its secret is never read back into it).
#[derive(Debug, Clone, Serialize)]
pub struct WebhookRow {
    pub url: String,
    pub set_by: Option<String>,
    pub set_at: String,
    /// The event kinds delivered (`run.failed`, or a family, `run.*`); `null`: every kind.
    pub events: Option<Vec<String>>,
    /// The signing secret, in the answer to the `PUT` that generated it only: it is never
    /// shown again.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub secret: Option<String>,
}

#[derive(sqlx::FromRow)]
struct Stored {
    url: String,
    set_by: Option<String>,
    set_at: String,
    events: Option<String>,
}

pub async fn get(pool: &Pool) -> DbResult<Option<WebhookRow>> {
    let row: Option<Stored> = sqlx::query_as("SELECT w.url, u.name AS set_by, w.set_at, w.events FROM webhook w LEFT JOIN users u ON u.id = w.set_by WHERE w.id = 1")
        .fetch_optional(pool)
        .await?;
    Ok(row.map(|r| WebhookRow {
        url: r.url,
        set_by: r.set_by,
        set_at: r.set_at,
        events: r.events.and_then(|e| serde_json::from_str(&e).ok()),
        secret: None,
    }))
}

/// Where and how deliveries go: the URL, the signing secret and the kinds delivered.
#[derive(Debug, Clone)]
pub struct Target {
    pub url: String,
    pub secret: Option<String>,
    pub events: Option<Vec<String>>,
}

pub async fn target(pool: &Pool) -> DbResult<Option<Target>> {
    let row: Option<(String, Option<String>, Option<String>)> =
        sqlx::query_as("SELECT url, secret, events FROM webhook WHERE id = 1")
            .fetch_optional(pool)
            .await?;
    Ok(row.map(|(url, secret, events)| Target {
        url,
        secret,
        events: events.and_then(|e| serde_json::from_str(&e).ok()),
    }))
}

/// Sets (or with `None` removes) the webhook, with its signing secret and event filter.
pub async fn set(tx: &mut Tx<'_>, target: Option<&Target>, by: i64) -> DbResult<()> {
    match target {
        Some(t) => sqlx::query("INSERT INTO webhook (id, url, set_by, set_at, secret, events) VALUES (1, $1, $2, $3, $4, $5) ON CONFLICT (id) DO UPDATE SET url = excluded.url, set_by = excluded.set_by, set_at = excluded.set_at, secret = excluded.secret, events = excluded.events")
            .bind(&t.url)
            .bind(by)
            .bind(now())
            .bind(&t.secret)
            .bind(t.events.as_ref().map(|e| serde_json::Value::from(e.clone()).to_string()))
            .execute(&mut **tx)
            .await?,
        None => sqlx::query("DELETE FROM webhook").execute(&mut **tx).await?,
    };
    Ok(())
}

/// The dashboard page of a run: its pass.
pub async fn pass_of_run(pool: &Pool, run: i64) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT pass_id FROM runs WHERE id = $1")
        .bind(run)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Queues an event in the caller's transaction; one with a `dedupe` key already queued is not
/// queued again. Whether it was queued.
pub async fn enqueue(
    tx: &mut Tx<'_>,
    kind: &str,
    object: &str,
    dedupe: Option<&str>,
    payload: &serde_json::Value,
) -> DbResult<bool> {
    let at = now();
    let n = sqlx::query("INSERT INTO webhook_events (kind, object, dedupe, payload, created_at, next_attempt_at) VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (dedupe) DO NOTHING")
        .bind(kind)
        .bind(object)
        .bind(dedupe)
        .bind(payload.to_string())
        .bind(&at)
        .bind(&at)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}

/// Queues an event that is never de-duplicated (a test) in the caller's transaction: its id.
pub async fn enqueue_one(
    tx: &mut Tx<'_>,
    kind: &str,
    object: &str,
    payload: &serde_json::Value,
) -> DbResult<i64> {
    let at = now();
    sqlx::query_scalar("INSERT INTO webhook_events (kind, object, payload, created_at, next_attempt_at) VALUES ($1, $2, $3, $4, $5) RETURNING id")
        .bind(kind)
        .bind(object)
        .bind(payload.to_string())
        .bind(&at)
        .bind(&at)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Whether a webhook is set, in the caller's transaction.
pub async fn is_set(tx: &mut Tx<'_>) -> DbResult<bool> {
    let n: i64 = sqlx::query_scalar("SELECT count(*) FROM webhook")
        .fetch_one(&mut **tx)
        .await?;
    Ok(n > 0)
}

/// An event due for delivery.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct EventRow {
    pub id: i64,
    pub kind: String,
    pub object: String,
    pub payload: String,
    pub created_at: String,
    pub attempts: i64,
}

/// Claims the oldest event due at `at` for one delivery attempt: its next attempt moves to
/// `lease_until`, so that no other instance delivers it meanwhile, and an instance that dies
/// mid-delivery leaves it due again then (at least once). One UPDATE; on PostgreSQL the row is
/// taken `FOR UPDATE SKIP LOCKED`, so that instances delivering at once take different events.
pub async fn claim_due(pool: &Pool, at: &str, lease_until: &str) -> DbResult<Option<EventRow>> {
    let lock = if super::is_postgres(pool) {
        " FOR UPDATE SKIP LOCKED"
    } else {
        ""
    };
    sqlx::query_as(&format!("UPDATE webhook_events SET next_attempt_at = $2 WHERE id = (SELECT id FROM webhook_events WHERE delivered_at IS NULL AND gave_up_at IS NULL AND next_attempt_at <= $1 ORDER BY id LIMIT 1{lock}) AND delivered_at IS NULL AND gave_up_at IS NULL AND next_attempt_at <= $1 RETURNING id, kind, object, payload, created_at, attempts"))
        .bind(at)
        .bind(lease_until)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

pub async fn delivered(tx: &mut Tx<'_>, id: i64, at: &str) -> DbResult<()> {
    sqlx::query("UPDATE webhook_events SET delivered_at = $1, attempts = attempts + 1, last_error = NULL WHERE id = $2")
        .bind(at)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// A failed attempt: retried at `next`, or given up (`next` = `None`).
pub async fn failed(
    tx: &mut Tx<'_>,
    id: i64,
    error: &str,
    next: Option<&str>,
    at: &str,
) -> DbResult<()> {
    sqlx::query("UPDATE webhook_events SET attempts = attempts + 1, last_error = $1, next_attempt_at = coalesce($2, next_attempt_at), gave_up_at = CASE WHEN $3 IS NULL THEN $4 END WHERE id = $5")
        .bind(error)
        .bind(next)
        .bind(next)
        .bind(at)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// An event the webhook's filter does not take: closed without a delivery (not retried).
pub async fn skipped(tx: &mut Tx<'_>, id: i64, at: &str) -> DbResult<()> {
    sqlx::query("UPDATE webhook_events SET gave_up_at = $1, last_error = 'not among the webhook''s events' WHERE id = $2")
        .bind(at)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// Satellites whose newest TLE is older than `before`: (satellite id, name, TLE id, epoch).
pub async fn stale_tles(pool: &Pool, before: &str) -> DbResult<Vec<(i64, String, i64, String)>> {
    sqlx::query_as("SELECT s.id, s.name, t.id, t.epoch_utc FROM satellites s JOIN tles t ON t.id = (SELECT id FROM tles WHERE satellite_id = s.id ORDER BY epoch_utc DESC LIMIT 1) WHERE t.epoch_utc < $1")
        .bind(before)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// Approved packages not yet sent: (uplink id, satellite id, sending station's callsign).
pub async fn approved_unsent(pool: &Pool) -> DbResult<Vec<(i64, i64, String)>> {
    sqlx::query_as("SELECT id, satellite_id, station_call FROM uplinks WHERE state = 'approved'")
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
