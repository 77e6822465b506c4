//! Reconstruction runs: queueing, status and results, comparison.
use super::json_column;
use crate::db::{self, runs::RunRow};
use crate::domain::runs::{compare, stored_report, RunStatus};
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Operator, OptionalJsonBody, Require, Viewer, DOCUMENT_JSON};
use crate::http::routes::passes::require_pass;
use crate::http::AppState;
use crate::jobs;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use estimator::pipeline::Options;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use utoipa::{IntoParams, ToSchema};

#[derive(Deserialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct RunIn {
    /// The TLE to use; by default the satellite's TLE nearest the pass start.
    #[serde(default)]
    pub tle_id: Option<i64>,
    /// Estimator options (full_calibration, estimate_residual_dipole, estimate_inertia,
    /// estimate_coupling, attitude_starts in 1..=64).
    #[serde(default)]
    #[schema(value_type = Object)]
    pub options: Option<Options>,
}

#[derive(Serialize, ToSchema)]
pub struct RunOut {
    pub id: i64,
    pub pass_id: i64,
    pub tle_id: i64,
    pub status: RunStatus,
    pub progress: f64,
    pub attempts: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The reconstruction document (docs/result.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Object)]
    pub result: Option<Value>,
    #[schema(value_type = Object)]
    pub params: Value,
    pub estimator_version: String,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

impl From<RunRow> for RunOut {
    fn from(r: RunRow) -> Self {
        Self {
            id: r.id,
            pass_id: r.pass_id,
            tle_id: r.tle_id,
            status: r.status,
            progress: r.progress,
            attempts: r.attempts,
            error: r.error,
            result: r.result.and_then(|x| serde_json::from_str(&x).ok()),
            params: json_column(Some(&r.params)),
            estimator_version: r.estimator_version,
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
        }
    }
}

/// The run with its result, or 404.
pub async fn run(s: &AppState, id: i64) -> ApiResult<RunOut> {
    db::runs::by_id(&s.pool, id)
        .await?
        .map(RunOut::from)
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))
}

/// Queues a reconstruction run of the pass (another TLE, other options, or a rerun after an
/// estimator upgrade) (operator).
#[utoipa::path(post, path = "/api/v1/passes/{id}/runs", params(("id" = i64, Path)), request_body = RunIn, responses((status = 202, body = RunOut), (status = 404, body = Problem), (status = 409, body = Problem)))]
pub async fn create_run(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    OptionalJsonBody(input): OptionalJsonBody<RunIn, DOCUMENT_JSON>,
) -> ApiResult<Response> {
    let input = input.unwrap_or_default();
    if let Some(o) = &input.options {
        o.validate()
            .map_err(|e| ApiError::unprocessable(e.to_string()).field("options.attitude_starts"))?;
    }
    let options = input.options.unwrap_or_default();
    let mut tx = db::begin_write(&s.pool).await?;
    let run_id = jobs::create_run(
        &mut tx,
        id,
        input.tle_id,
        options,
        Some(user.id),
        s.config.max_queued_runs,
    )
    .await?;
    tx.commit().await?;
    s.notify.notify_waiters();
    let mut out = run(&s, run_id).await?;
    out.result = None;
    let location = [(header::LOCATION, format!("/api/v1/runs/{run_id}"))];
    Ok((StatusCode::ACCEPTED, location, Json(out)).into_response())
}

/// A run with its status, progress and, once it succeeded, the result document.
#[utoipa::path(get, path = "/api/v1/runs/{id}", params(("id" = i64, Path)), responses((status = 200, body = RunOut), (status = 404, body = Problem)))]
pub async fn get_run(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<RunOut>> {
    Ok(Json(run(&s, id).await?))
}

/// A page of the runs of a pass, newest first, without their result documents; `from`/`to` on
/// their creation (one query).
#[utoipa::path(get, path = "/api/v1/passes/{id}/runs", params(("id" = i64, Path), crate::http::page::PageQuery, RunFilter), responses((status = 200, body = crate::http::page::List<RunOut>), (status = 404, body = Problem), (status = 422, body = Problem)))]
pub async fn list_runs(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<crate::http::page::PageQuery>,
    Query(f): Query<RunFilter>,
    uri: axum::http::Uri,
) -> ApiResult<Response> {
    use crate::http::page;
    let page = q.checked()?;
    let status = page::enum_param(f.status.as_deref(), "status", RunFilter::STATUSES)?;
    require_pass(&s, id).await?;
    let rows = db::runs::list(&s.pool, id, status, &page).await?;
    let items: Vec<RunOut> = rows.into_iter().map(RunOut::from).collect();
    Ok(page::respond(&uri, &page, items, |r| r.id))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct RunFilter {
    /// Only runs in this state: queued, running, succeeded or failed.
    pub status: Option<String>,
}

impl RunFilter {
    const STATUSES: &str = "queued, running, succeeded, failed";
}

#[derive(Deserialize, IntoParams)]
pub struct CompareQuery {
    pub a: i64,
    pub b: i64,
}

/// Two runs side by side: the differences of their estimates (b − a) with the combined σ and
/// the difference in σ units.
#[utoipa::path(get, path = "/api/v1/runs/compare", params(CompareQuery), responses((status = 200, description = "a, b and the differences (b − a) with combined σ", body = serde_json::Value), (status = 409, body = Problem)))]
pub async fn compare_runs(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(q): Query<CompareQuery>,
) -> ApiResult<Json<Value>> {
    let (a, b) = (run(&s, q.a).await?, run(&s, q.b).await?);
    let (Some(ra), Some(rb)) = (&a.result, &b.result) else {
        return Err(ApiError::conflict(
            "both runs must have succeeded to be compared",
        ));
    };
    let (ra, rb) = (stored_report(a.id, ra)?, stored_report(b.id, rb)?);
    let side = |r: &RunOut| json!({"id": r.id, "params": r.params, "estimator_version": r.estimator_version});
    Ok(Json(
        json!({"a": side(&a), "b": side(&b), "differences": compare(&ra, &rb)}),
    ))
}

/// Cancels a run (operator): a queued run ends `failed` ("cancelled by …") at once; a running
/// one within a second or so, when its worker next looks. 409 for a finished run.
#[utoipa::path(post, path = "/api/v1/runs/{id}/cancel", params(("id" = i64, Path)), responses((status = 202, body = RunOut), (status = 404, body = Problem), (status = 409, body = Problem)))]
pub async fn cancel_run(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<Response> {
    let mut tx = db::begin_write(&s.pool).await?;
    let reason = format!("cancelled by {}", user.name);
    let status = db::runs::cancel(&mut tx, id, user.id, &reason)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))?;
    if !matches!(status, RunStatus::Queued | RunStatus::Running) {
        return Err(ApiError::conflict(format!(
            "run {id} is {status}: only a queued or running run can be cancelled"
        )));
    }
    db::audit(
        &mut tx,
        Some(user.id),
        "run.cancel",
        &format!("run/{id}"),
        Some(status.as_str()),
    )
    .await?;
    tx.commit().await?;
    let mut out = run(&s, id).await?;
    out.result = None;
    Ok((StatusCode::ACCEPTED, Json(out)).into_response())
}
