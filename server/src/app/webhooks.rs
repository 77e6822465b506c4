//! The webhook and its outbox: set or removed by an admin, a test event queued, and each
//! event's delivery (or its skipping) recorded; each in one write transaction, audited in it.
use crate::app::AppResult;
use crate::db::webhooks::Target;
use crate::db::{self, audit, DbResult, Pool};
use crate::domain::RuleError;
use serde_json::Value;

/// Sets (or, with `None`, removes) the webhook as `admin`, audited `webhook.set` with
/// `detail` (the URL's scheme and host and how the secret came, or `removed`).
pub async fn set(pool: &Pool, admin: i64, target: Option<&Target>, detail: &str) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    db::webhooks::set(&mut tx, target, admin).await?;
    audit(&mut tx, Some(admin), "webhook.set", "webhook", Some(detail)).await?;
    tx.commit().await?;
    Ok(())
}

/// Queues a `test` event requested by `admin` (`name`), audited `webhook.test`: 409 when no
/// webhook is set. The event's id.
pub async fn test(pool: &Pool, admin: i64, name: &str) -> AppResult<i64> {
    let mut tx = db::begin_write(pool).await?;
    if !db::webhooks::is_set(&mut tx).await? {
        return Err(
            RuleError::conflict("no webhook is set: PUT /api/v1/webhook {\"url\"} first").into(),
        );
    }
    let event = serde_json::json!({"requested_by": name});
    let id = db::webhooks::enqueue_one(&mut tx, "test", "webhook", &event).await?;
    audit(
        &mut tx,
        Some(admin),
        "webhook.test",
        &format!("webhook_event/{id}"),
        None,
    )
    .await?;
    tx.commit().await?;
    Ok(id)
}

/// Queues events, each once per dedupe key: (kind, object, dedupe key, payload), all in one
/// write transaction. How many were new.
pub async fn enqueue_all(pool: &Pool, events: &[(&str, String, String, Value)]) -> DbResult<usize> {
    let mut tx = db::begin_write(pool).await?;
    let mut queued = 0;
    for (kind, object, key, event) in events {
        queued +=
            usize::from(db::webhooks::enqueue(&mut tx, kind, object, Some(key), event).await?);
    }
    tx.commit().await?;
    Ok(queued)
}

/// Closes event `id` at `at` without a delivery: the webhook's filter does not take its kind.
pub async fn skip(pool: &Pool, id: i64, at: &str) -> DbResult<()> {
    let mut tx = db::begin_write(pool).await?;
    db::webhooks::skipped(&mut tx, id, at).await?;
    tx.commit().await?;
    Ok(())
}

/// How one delivery went.
pub enum Delivery<'a> {
    Delivered,
    /// Failed at its `attempt`-th try with `error`; retried at `next`, or given up without.
    Failed {
        attempt: i64,
        next: Option<&'a str>,
        error: &'a str,
    },
}

/// Records the delivery of event `id` (of `kind`) at `at`, audited `webhook.delivered`,
/// `webhook.failed` or `webhook.gave_up`.
pub async fn record(
    pool: &Pool,
    id: i64,
    kind: &str,
    at: &str,
    outcome: Delivery<'_>,
) -> DbResult<()> {
    let mut tx = db::begin_write(pool).await?;
    let object = format!("webhook_event/{id}");
    match outcome {
        Delivery::Delivered => {
            db::webhooks::delivered(&mut tx, id, at).await?;
            audit(&mut tx, None, "webhook.delivered", &object, Some(kind)).await?;
        }
        Delivery::Failed {
            attempt,
            next,
            error,
        } => {
            db::webhooks::failed(&mut tx, id, error, next, at).await?;
            let action = if next.is_some() {
                "webhook.failed"
            } else {
                "webhook.gave_up"
            };
            let detail = format!("{kind} (attempt {attempt}): {error}");
            audit(&mut tx, None, action, &object, Some(&detail)).await?;
        }
    }
    tx.commit().await?;
    Ok(())
}
