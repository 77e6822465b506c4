//! Liveness (`/healthz`), readiness (`/readyz`) and the metrics (`/metrics`), all without
//! authentication, for probes and scrapers.
use crate::http::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::json;

/// Liveness and database check (no authentication).
#[utoipa::path(get, path = "/healthz", security(()), responses((status = 200, description = "healthy: `{\"status\": \"ok\"}`", body = serde_json::Value), (status = 503, description = "the database does not answer", body = serde_json::Value)), extensions(("x-min-role" = json!("none"))))]
pub async fn healthz(State(s): State<AppState>) -> Response {
    match sqlx::query_scalar::<_, i64>("SELECT 1")
        .fetch_one(&s.pool)
        .await
    {
        Ok(_) => Json(json!({"status": "ok"})).into_response(),
        Err(e) => (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(json!({"status": "unavailable", "detail": e.to_string()})),
        )
            .into_response(),
    }
}

/// Readiness: the database answers, every migration is applied, and (unless this instance
/// serves the API only) a worker showed life within the last 30 s. 503 with the reasons
/// otherwise.
#[utoipa::path(get, path = "/readyz", security(()), responses((status = 200, description = "ready: status, migrations, workers, worker_heartbeat_age_s", body = serde_json::Value), (status = 503, body = crate::http::error::Problem)), extensions(("x-min-role" = json!("none"))))]
pub async fn readyz(
    State(s): State<AppState>,
) -> Result<Json<serde_json::Value>, crate::http::error::ApiError> {
    let mut reasons = Vec::new();
    let applied = match crate::db::migrations_applied(&s.pool).await {
        Ok((applied, known)) => {
            if applied < known {
                reasons.push(format!("{applied} of {known} migrations applied"));
            }
            applied
        }
        Err(e) => {
            reasons.push(format!("the database does not answer: {e}"));
            0
        }
    };
    let workers = s.config.workers;
    let heartbeat = s.metrics.heartbeat_age_s();
    if workers > 0 && heartbeat.is_none_or(|age| age > WORKER_SILENCE_S) {
        reasons.push(format!(
            "no worker showed life in the last {WORKER_SILENCE_S} s ({workers} configured)"
        ));
    }
    if !reasons.is_empty() {
        return Err(crate::http::error::ApiError::of(
            crate::http::problems::NOT_READY,
            reasons.join("; "),
        )
        .reasons(reasons));
    }
    Ok(Json(
        json!({"status": "ready", "migrations": applied, "workers": workers, "worker_heartbeat_age_s": heartbeat}),
    ))
}

/// How long the workers may be silent before the instance is not ready [s] (they look at the
/// queue every 5 s, and every 0.5 s while a run works).
const WORKER_SILENCE_S: i64 = 30;

/// Prometheus metrics: OpenMetrics when the Accept header asks for
/// `application/openmetrics-text`, the classic text format (`text/plain; version=0.0.4`)
/// otherwise. Requests by route and status, the run queue, run durations and outcomes, and the
/// mission's state read at scrape time (docs/metrics.md lists them all).
#[utoipa::path(get, path = "/metrics", security(()), params(("Accept" = Option<String>, Header, description = "`application/openmetrics-text` for OpenMetrics 1.0; anything else gives the classic text format")), responses((status = 200, description = "the metrics, as OpenMetrics (`application/openmetrics-text; version=1.0.0`) or classic text (`text/plain; version=0.0.4`)", content((String = "text/plain"), (String = "application/openmetrics-text")))), extensions(("x-min-role" = json!("none"))))]
pub async fn metrics(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
) -> Result<Response, crate::http::error::ApiError> {
    let format = crate::metrics::Format::negotiate(
        headers
            .get(axum::http::header::ACCEPT)
            .and_then(|v| v.to_str().ok()),
    );
    let (queued, oldest_s) = crate::db::runs::queue_stats(&s.pool).await?;
    let mission = crate::db::metrics::mission_stats(&s.pool).await?;
    let text = s.metrics.scrape(queued, oldest_s, Some(&mission), format);
    Ok((
        [
            (axum::http::header::CONTENT_TYPE, format.content_type()),
            // The answer depends on Accept: a cache must not hand one format to the other.
            (axum::http::header::VARY, "accept"),
        ],
        text,
    )
        .into_response())
}
