//! The mission's webhook (admin): where events go, the secret they are signed with, and which
//! kinds (see `crate::webhooks`, docs/webhooks.md).
use crate::db;
use crate::http::dto::WebhookRow;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Require};
use crate::http::AppState;
use crate::outbound::{redacted, Outbound};
use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Shortest and longest secret an admin may give.
const SECRET_CHARS: std::ops::RangeInclusive<usize> = 16..=256;
/// Most entries of an event filter.
const MAX_FILTER: usize = 32;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WebhookIn {
    /// Where to `POST` the events (http or https; a public address unless the service runs
    /// with `--allow-private-targets`); `null` removes the webhook (events then wait in the
    /// outbox).
    #[schema(format = "uri", max_length = 2000, pattern = r"^https?://[^/\s]\S*$")]
    pub url: Option<String>,
    /// The HMAC-SHA256 key deliveries are signed with (16–256 printable ASCII characters).
    /// Left out: one is generated and returned once, in this answer.
    #[serde(default)]
    #[schema(min_length = 16, max_length = 256, pattern = r"^[!-~]{16,256}$")]
    pub secret: Option<String>,
    /// The event kinds to deliver (`run.failed`, or a family: `run.*`); left out or `null`:
    /// every kind. A `test` event always goes.
    #[serde(default)]
    #[schema(max_items = 32)]
    pub events: Option<Vec<String>>,
}

/// The `secret` of the answer, when it was not given.
fn new_secret() -> ApiResult<String> {
    Ok(db::new_secret("mgw_")?)
}

/// The webhook, if one is set (admin); its secret is never shown.
#[utoipa::path(get, path = "/api/v1/webhook", responses((status = 200, body = Option<WebhookRow>)), extensions(("x-min-role" = json!("admin"))))]
pub async fn get_webhook(
    State(s): State<AppState>,
    _admin: Require<Admin>,
) -> ApiResult<Json<Option<WebhookRow>>> {
    Ok(Json(db::webhooks::get(&s.pool).await?.map(Into::into)))
}

/// Sets or removes the webhook (admin): events (a package waiting for approval, a run failed, a
/// TLE older than 7 days, a pass within 15 minutes with an approved package not sent) are
/// `POST`ed to it as JSON, signed (`X-MagOps-Signature: t=…,v1=…`, HMAC-SHA256 over
/// `t.body`), retried with back-off, every delivery audited. The secret given is kept, or one
/// is generated and returned in this answer only. The audit keeps only the URL's scheme and
/// host. Internal addresses (loopback, private, link-local, CGNAT, ULA) are refused, unless
/// the service runs with `--allow-private-targets`.
#[utoipa::path(put, path = "/api/v1/webhook", request_body = WebhookIn, responses((status = 200, body = Option<WebhookRow>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn put_webhook(
    State(s): State<AppState>,
    admin: Require<Admin>,
    JsonBody(input): JsonBody<WebhookIn>,
) -> ApiResult<Json<Option<WebhookRow>>> {
    let Some(url) = input.url else {
        if input.secret.is_some() || input.events.is_some() {
            return Err(ApiError::unprocessable(
                "`secret` and `events` need a `url`; `{\"url\": null}` removes the webhook",
            )
            .field("url"));
        }
        crate::app::webhooks::set(&s.pool, admin.id, None, "removed").await?;
        return Ok(Json(None));
    };
    let outbound = Outbound::new(s.config.allow_private_targets);
    crate::jobs::webhooks::check_url(&url, &outbound)
        .map_err(|e| ApiError::unprocessable(e).field("url"))?;
    // A name that resolves only to internal addresses now is refused now; one that changes
    // later is refused at each delivery by the resolver.
    outbound
        .check_now(&url)
        .await
        .map_err(|e| ApiError::unprocessable(e).field("url"))?;
    if let Some(secret) = &input.secret {
        if !SECRET_CHARS.contains(&secret.chars().count())
            || !secret.chars().all(|c| c.is_ascii_graphic())
        {
            return Err(ApiError::unprocessable(format!(
                "a secret has {}–{} printable ASCII characters without spaces; leave it out to have one generated",
                SECRET_CHARS.start(),
                SECRET_CHARS.end()
            ))
            .field("secret"));
        }
    }
    if let Some(events) = &input.events {
        if events.is_empty() || events.len() > MAX_FILTER {
            return Err(ApiError::unprocessable(format!(
                "`events` lists 1–{MAX_FILTER} kinds; leave it out for every kind"
            ))
            .field("events"));
        }
        if let Some((i, bad)) = events
            .iter()
            .enumerate()
            .find(|(_, e)| !crate::jobs::webhooks::known_filter(e))
        {
            return Err(ApiError::unprocessable(format!(
                "`{}` is not an event kind or family; the kinds are {}",
                bad.chars().take(64).collect::<String>(),
                crate::jobs::webhooks::KINDS.join(", ")
            ))
            .field(format!("events[{i}]")));
        }
    }
    let generated = input.secret.is_none();
    let secret = match input.secret {
        Some(given) => given,
        None => new_secret()?,
    };
    let target = db::webhooks::Target {
        url: url.clone(),
        secret: Some(secret.clone()),
        events: input.events.clone(),
    };
    // Only the scheme and host: a URL's user, path or query may be the receiver's secret.
    let mut detail = format!(
        "{} (secret {})",
        redacted(&url),
        if generated { "generated" } else { "given" }
    );
    if let Some(events) = &input.events {
        detail += &format!(", events {}", events.join(" "));
    }
    crate::app::webhooks::set(&s.pool, admin.id, Some(&target), &detail).await?;
    let mut row = db::webhooks::get(&s.pool).await?;
    if let Some(r) = row.as_mut().filter(|_| generated) {
        r.secret = Some(secret);
    }
    Ok(Json(row.map(Into::into)))
}

/// The test event queued.
#[derive(Serialize, ToSchema)]
pub struct TestQueued {
    /// The outbox event: its delivery (within seconds) is audited as `webhook.delivered` or
    /// `webhook.failed` on `webhook_event/{event_id}`.
    pub event_id: i64,
}

/// Queues a `test` event to the webhook (admin), signed and delivered as every event is,
/// whatever the webhook's event filter; 409 when no webhook is set.
#[utoipa::path(post, path = "/api/v1/webhook/test", responses((status = 202, body = TestQueued), (status = 409, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn test_webhook(
    State(s): State<AppState>,
    admin: Require<Admin>,
) -> ApiResult<(StatusCode, Json<TestQueued>)> {
    let id = crate::app::webhooks::test(&s.pool, admin.id, &admin.name).await?;
    Ok((StatusCode::ACCEPTED, Json(TestQueued { event_id: id })))
}
