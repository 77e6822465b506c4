//! The mission's webhook (admin): where events go (see `crate::webhooks`).
use crate::db::{self, webhooks::WebhookRow};
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Require};
use crate::http::AppState;
use axum::extract::State;
use axum::Json;
use serde::Deserialize;
use utoipa::ToSchema;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WebhookIn {
    /// Where to `POST` the events (http or https); `null` removes the webhook (events then wait
    /// in the outbox).
    #[schema(format = "uri", max_length = 2000, pattern = r"^https?://[^/\s]\S*$")]
    pub url: Option<String>,
}

/// The webhook, if one is set (admin).
#[utoipa::path(get, path = "/api/v1/webhook", responses((status = 200, body = Option<WebhookRow>)), extensions(("x-min-role" = json!("admin"))))]
pub async fn get_webhook(
    State(s): State<AppState>,
    _admin: Require<Admin>,
) -> ApiResult<Json<Option<WebhookRow>>> {
    Ok(Json(db::webhooks::get(&s.pool).await?))
}

/// Sets or removes the webhook (admin): events (a package waiting for approval, a run failed, a
/// TLE older than 7 days, a pass within 15 minutes with an approved package not sent) are
/// `POST`ed to it as JSON, retried with back-off, every delivery audited.
#[utoipa::path(put, path = "/api/v1/webhook", request_body = WebhookIn, responses((status = 200, body = Option<WebhookRow>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn put_webhook(
    State(s): State<AppState>,
    admin: Require<Admin>,
    JsonBody(input): JsonBody<WebhookIn>,
) -> ApiResult<Json<Option<WebhookRow>>> {
    if let Some(url) = &input.url {
        crate::webhooks::check_url(url).map_err(|e| ApiError::unprocessable(e).field("url"))?;
    }
    let mut tx = db::begin_write(&s.pool).await?;
    db::webhooks::set(&mut tx, input.url.as_deref(), admin.id).await?;
    let detail = input.url.as_deref().unwrap_or("removed");
    db::audit(
        &mut tx,
        Some(admin.id),
        "webhook.set",
        "webhook",
        Some(detail),
    )
    .await?;
    tx.commit().await?;
    Ok(Json(db::webhooks::get(&s.pool).await?))
}
