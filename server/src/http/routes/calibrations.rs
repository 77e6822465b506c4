//! Multi-pass calibrations (docs/calibrations.md): a satellite's magnetometer bias from all its
//! passes of a span, queued like a run and worked by the same workers.
use super::json_column;
use crate::db::{self, calibrations::CalibrationRow};
use crate::domain::calibrations::span;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{JsonBody, Operator, Require, Viewer};
use crate::http::page::{self, List, PageQuery};
use crate::http::routes::satellites::require_satellite;
use crate::http::AppState;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;

/// The span of passes to calibrate from: those that start in `[from, to)`.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CalibrationIn {
    /// The span's start (RFC 3339, inclusive).
    #[schema(value_type = String, required = true, format = DateTime, example = "2019-10-24T00:00:00Z")]
    #[serde(default)]
    pub from: Option<String>,
    /// The span's end (RFC 3339, exclusive), after `from` and at most 31 days from it.
    #[schema(value_type = String, required = true, format = DateTime, example = "2019-10-25T00:00:00Z")]
    #[serde(default)]
    pub to: Option<String>,
}

#[derive(Serialize, ToSchema)]
pub struct CalibrationOut {
    pub id: i64,
    pub satellite_id: i64,
    pub from: String,
    pub to: String,
    pub status: crate::http::dto::RunStatus,
    pub attempts: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The calibration document (docs/calibrations.md), once it succeeded.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>)]
    pub result: Option<Value>,
    pub estimator_version: String,
    pub requested_by: Option<i64>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

impl From<CalibrationRow> for CalibrationOut {
    fn from(r: CalibrationRow) -> Self {
        Self {
            id: r.id,
            satellite_id: r.satellite_id,
            from: r.from_utc,
            to: r.to_utc,
            status: r.status.into(),
            attempts: r.attempts,
            error: r.error,
            result: r.result.as_deref().map(|t| json_column(Some(t))),
            estimator_version: r.estimator_version,
            requested_by: r.requested_by,
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
        }
    }
}

/// Queues a multi-pass calibration of the satellite over its passes that start in
/// `[from, to)` (operator): at most 31 days, at least one pass with samples in it, else 422
/// naming the field. Answers 202 with the calibration (`GET /api/v1/calibrations/{id}` follows
/// it).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/calibrations", params(("id" = i64, Path)), request_body = CalibrationIn, responses((status = 202, body = CalibrationOut), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn create_calibration(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    JsonBody(input): JsonBody<CalibrationIn>,
) -> ApiResult<Response> {
    // Both required, each named when missing (the extractor would name the body).
    let required = |v: Option<String>, name: &str| {
        v.ok_or_else(|| {
            ApiError::unprocessable(format!("`{name}` is required (RFC 3339)")).field(name)
        })
    };
    let (from, to) = span(&required(input.from, "from")?, &required(input.to, "to")?)?;
    require_satellite(&s, id).await?;
    let cal = crate::app::calibrations::queue(&s.pool, user.id, id, &from, &to).await?;
    s.notify.notify_waiters();
    let out = calibration(&s, cal).await?;
    let location = [(header::LOCATION, format!("/api/v1/calibrations/{cal}"))];
    Ok((StatusCode::ACCEPTED, location, Json(out)).into_response())
}

async fn calibration(s: &AppState, id: i64) -> ApiResult<CalibrationOut> {
    db::calibrations::by_id(&s.pool, id)
        .await?
        .map(CalibrationOut::from)
        .ok_or_else(|| ApiError::not_found(&format!("calibration {id}")))
}

/// A calibration with its status and, once it succeeded, its document (docs/calibrations.md):
/// the pooled bias and σ, the scale where observable, the passes used and set aside with the
/// reason, the readings set aside, the residual and the consistency with the latest full run.
#[utoipa::path(get, path = "/api/v1/calibrations/{id}", params(("id" = i64, Path)), responses((status = 200, body = CalibrationOut), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_calibration(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<CalibrationOut>> {
    Ok(Json(calibration(&s, id).await?))
}

/// A page of the satellite's calibrations, newest first, with their documents; `from`/`to` on
/// their creation.
#[utoipa::path(get, path = "/api/v1/satellites/{id}/calibrations", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<CalibrationOut>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_calibrations(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: axum::http::Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    require_satellite(&s, id).await?;
    let rows = db::calibrations::list(&s.pool, id, &page).await?;
    let items: Vec<CalibrationOut> = rows.into_iter().map(CalibrationOut::from).collect();
    Ok(page::respond(&uri, &page, items, |c| c.id))
}
