//! Reconstruction runs: queueing, status and results, comparison.
use super::json_column;
use crate::db::{self, runs::RunRow};
use crate::domain::runs::{compare, stored_report, RunStatus};
use crate::exports;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Operator, OptionalJsonBody, Require, Viewer, DOCUMENT_JSON};
use crate::http::routes::passes::require_pass;
use crate::http::AppState;
use crate::http::{body_cache, etag};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use estimator::pipeline::{Options, Series};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use serde_json::{json, Value};
use utoipa::{IntoParams, ToSchema};

#[derive(Deserialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct RunIn {
    /// The TLE to use; by default the satellite's TLE nearest the pass start.
    #[serde(default)]
    #[schema(minimum = 1)]
    pub tle_id: Option<i64>,
    /// Estimator options (full_calibration, estimate_residual_dipole, estimate_inertia,
    /// estimate_coupling, attitude_starts in 1..=64).
    #[serde(default)]
    #[schema(value_type = Option<RunOptionsDoc>)]
    pub options: Option<Options>,
}

/// The estimator's options as `RunIn.options` takes them (the document of
/// `estimator::pipeline::Options`; absent members take their defaults).
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct RunOptionsDoc {
    /// Also try the 9-parameter calibration (default true).
    full_calibration: Option<bool>,
    /// Try to estimate a residual dipole in the batch (default true).
    estimate_residual_dipole: Option<bool>,
    /// Try to estimate the inertia ratios in the batch (default true).
    estimate_inertia: Option<bool>,
    /// Estimate the torquers' field on the magnetometer (default true).
    estimate_coupling: Option<bool>,
    /// Attitude starts of the global search.
    #[schema(minimum = 1, maximum = 64)]
    attitude_starts: Option<u32>,
}

#[derive(Serialize, ToSchema)]
pub struct RunOut {
    pub id: i64,
    pub pass_id: i64,
    pub tle_id: i64,
    pub status: crate::http::dto::RunStatus,
    pub progress: f64,
    pub attempts: i64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The reconstruction document (docs/result.md); from `GET /api/v1/runs/{id}` without
    /// `series` (that is `GET /api/v1/runs/{id}/series`).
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
            status: r.status.into(),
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
#[utoipa::path(post, path = "/api/v1/passes/{id}/runs", params(("id" = i64, Path)), request_body = RunIn, responses((status = 202, body = RunOut), (status = 404, body = Problem), (status = 409, body = Problem), (status = 422, body = Problem, description = "`field` `clock`: the pass's on-board clock offset did not hold still (`clock.spread_s` above `clock.max_spread_s`)")), extensions(("x-min-role" = json!("operator"))))]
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
    let run_id = crate::app::runs::create_run(
        &s.pool,
        id,
        input.tle_id,
        options,
        Some(user.id),
        s.config.max_queued_runs,
    )
    .await?;
    s.notify.notify_waiters();
    let mut out = run(&s, run_id).await?;
    out.result = None;
    let location = [(header::LOCATION, format!("/api/v1/runs/{run_id}"))];
    Ok((StatusCode::ACCEPTED, location, Json(out)).into_response())
}

/// A run with its status, progress and, once it succeeded, the result document without its
/// time series (docs/result.md; the series is `GET /api/v1/runs/{id}/series`). A finished run
/// carries a strong `ETag` and answers `If-None-Match` with 304.
#[utoipa::path(get, path = "/api/v1/runs/{id}", params(("id" = i64, Path)), responses((status = 200, body = RunOut), (status = 304, description = "not modified"), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_run(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let tag = finished_tag(&s, id, "summary").await?;
    if let Some(t) = tag.as_deref().filter(|t| etag::matches(&headers, t)) {
        return Ok(etag::not_modified(t));
    }
    let row = db::runs::summary_by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))?;
    let summary = match (row.summary, row.has_result != 0) {
        (Some(text), _) => Some(serde_json::from_str(&text).map_err(|e| {
            ApiError::unprocessable(format!("run {id}'s stored summary is unreadable ({e})"))
                .field("id")
        })?),
        // A run stored before summaries were: split its document once and keep the summary.
        (None, true) => {
            let full = db::runs::by_id(&s.pool, id).await?.and_then(|r| r.result);
            let summary = full.map(|r| summary_of(id, &r)).transpose()?;
            if let Some(v) = &summary {
                db::runs::store_summary(&s.pool, id, &v.to_string()).await?;
            }
            summary
        }
        (None, false) => None,
    };
    let mut out = RunOut::from(row.run);
    out.result = summary;
    let res = Json(out).into_response();
    Ok(match tag {
        Some(t) => etag::with_tag(res, &t),
        None => res,
    })
}

/// A stored result document without its `series`, its other values exactly as stored (the
/// document is split at its top level without parsing the series; SQLite's `json_remove`
/// would rewrite some numbers in their last digit).
fn summary_of(id: i64, text: &str) -> ApiResult<Value> {
    let unreadable = |e: serde_json::Error| {
        ApiError::unprocessable(format!(
            "run {id}'s stored result is unreadable ({e}); rerun it"
        ))
        .field("id")
    };
    let mut top: std::collections::BTreeMap<&str, &RawValue> =
        serde_json::from_str(text).map_err(unreadable)?;
    top.remove("series");
    serde_json::to_value(top).map_err(unreadable)
}

/// The stored `series` of a result document, its text exactly as stored.
fn series_of(id: i64, text: &str) -> ApiResult<String> {
    #[derive(Deserialize)]
    struct OnlySeries<'a> {
        #[serde(borrow)]
        series: &'a RawValue,
    }
    let doc: OnlySeries = serde_json::from_str(text).map_err(|e| {
        ApiError::unprocessable(format!(
            "run {id}'s stored result has no series ({e}); rerun it"
        ))
        .field("id")
    })?;
    Ok(doc.series.get().to_string())
}

/// The strong tag of a finished run's `variant`, `None` while it is queued or running, 404
/// for no such run.
async fn finished_tag(s: &AppState, id: i64, variant: &str) -> ApiResult<Option<String>> {
    let (status, finished_at) = db::runs::state(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))?;
    Ok(match (status, finished_at) {
        (RunStatus::Succeeded | RunStatus::Failed, Some(at)) => {
            Some(etag::finished_run(id, &at, variant))
        }
        _ => None,
    })
}

#[derive(Deserialize, IntoParams)]
pub struct SeriesQuery {
    /// `csv` for CSV, as `Accept: text/csv` (for links, which cannot set headers).
    #[param(pattern = "^(csv|json)$")]
    pub format: Option<String>,
    /// JSON only: every fractional number rounded to this many significant digits (3–17), for
    /// plotting: `digits=6` is 0.1 nT in 40 000 nT and 10⁻⁶ in a quaternion, and about a third
    /// of the bytes. Without it, the numbers exactly as stored.
    #[param(minimum = 3, maximum = 17)]
    pub digits: Option<u8>,
}

/// Significant digits a `digits` query may ask for.
const SERIES_DIGITS: std::ops::RangeInclusive<u8> = 3..=17;

/// `value` with every fractional number rounded to `digits` significant digits (integers, text
/// and structure untouched). A rounded number is printed in its shortest form that reads back
/// the same (ryu), so `0.123456789` at 6 digits is written `0.123457`.
fn round_numbers(value: &mut Value, digits: u8) {
    match value {
        Value::Number(n) if n.is_f64() => {
            if let Some(x) = n.as_f64() {
                let rounded: f64 = format!("{:.*e}", usize::from(digits - 1), x)
                    .parse()
                    .unwrap_or(x);
                if let Some(r) = serde_json::Number::from_f64(rounded) {
                    *n = r;
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(|v| round_numbers(v, digits)),
        Value::Object(map) => map.values_mut().for_each(|v| round_numbers(v, digits)),
        _ => {}
    }
}

/// Whether the request asks for CSV (`Accept: text/csv` or `?format=csv`); 400 naming
/// `format` for another value than `csv` or `json`.
fn wants_csv(headers: &HeaderMap, q: &SeriesQuery) -> ApiResult<bool> {
    match q.format.as_deref() {
        Some("csv") => return Ok(true),
        Some("json") => return Ok(false),
        Some(other) => {
            return Err(
                ApiError::bad_request(format!("format `{other}`: csv or json")).field("format"),
            )
        }
        None => {}
    }
    Ok(headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.contains("text/csv")))
}

/// The stored result document of a succeeded run: 404 without the run, 409 (naming `what`)
/// before it succeeded.
async fn succeeded_result(s: &AppState, id: i64, what: &str) -> ApiResult<String> {
    let row = db::runs::by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))?;
    row.result
        .filter(|_| row.status == RunStatus::Succeeded)
        .ok_or_else(|| ApiError::conflict(format!("run {id} is {}: no {what}", row.status)))
}

/// The time series of a succeeded run (docs/result.md, `series.*`): JSON, or CSV with
/// `Accept: text/csv` (one row per sample, components in columns, units in the names; RFC 4180
/// quoting). Strong `ETag`; 304 on `If-None-Match`; 409 before the run succeeded. A finished
/// run's body is built once and kept, with its gzip and br encodings, under its tag
/// (`http/body_cache.rs`): a page of plots fetches it without a compression each time.
#[utoipa::path(get, path = "/api/v1/runs/{id}/series", params(("id" = i64, Path), SeriesQuery), responses((status = 200, description = "the series as JSON, or CSV by Accept or format=csv", content((serde_json::Value = "application/json"), (String = "text/csv"))), (status = 304, description = "not modified"), (status = 400, body = Problem), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_series(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<SeriesQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let csv = wants_csv(&headers, &q)?;
    let digits = match q.digits {
        Some(_) if csv => {
            return Err(ApiError::bad_request(
                "digits applies to the JSON series only; the CSV has the numbers as stored",
            )
            .field("digits"))
        }
        Some(d) if !SERIES_DIGITS.contains(&d) => {
            return Err(ApiError::unprocessable(format!(
                "digits {d}: from {} to {} significant digits",
                SERIES_DIGITS.start(),
                SERIES_DIGITS.end()
            ))
            .field("digits"))
        }
        d => d,
    };
    let variant = match (csv, digits) {
        (true, _) => "series.csv".to_string(),
        (false, None) => "series.json".to_string(),
        (false, Some(d)) => format!("series.json.d{d}"),
    };
    let tag = finished_tag(&s, id, &variant).await?;
    if let Some(t) = tag.as_deref().filter(|t| etag::matches(&headers, t)) {
        return Ok(etag::not_modified(t));
    }
    let build = || async {
        let result = succeeded_result(&s, id, "series").await?;
        let series = series_of(id, &result)?;
        if !csv {
            let bytes = match digits {
                None => series.into(),
                Some(d) => {
                    let mut v: Value = serde_json::from_str(&series).map_err(|e| {
                        ApiError::unprocessable(format!(
                            "run {id}'s stored series is unreadable ({e}); rerun it"
                        ))
                        .field("id")
                    })?;
                    round_numbers(&mut v, d);
                    v.to_string().into()
                }
            };
            return Ok(body_cache::Body {
                bytes,
                content_type: "application/json",
                disposition: None,
            });
        }
        let parsed: Series = serde_json::from_str(&series).map_err(|e| {
            ApiError::unprocessable(format!(
                "run {id}'s stored series is not one this estimator reads ({e}); rerun it"
            ))
            .field("id")
        })?;
        Ok(body_cache::Body {
            bytes: exports::series::to_csv(&parsed).into(),
            content_type: "text/csv; charset=utf-8",
            disposition: Some(format!("attachment; filename=\"run-{id}-series.csv\"")),
        })
    };
    match tag {
        Some(t) => s.bodies.respond(&t, &headers, build).await,
        // Not finished: 409 from `succeeded_result`, nothing to keep.
        None => {
            let b = build().await?;
            let mut res = b.bytes.into_response();
            res.headers_mut().insert(
                header::CONTENT_TYPE,
                header::HeaderValue::from_static(b.content_type),
            );
            Ok(res)
        }
    }
}

/// The whole stored result document of a succeeded run (summary and series) as a file
/// download (`Content-Disposition: attachment; filename="run-ID-result.json"`).
#[utoipa::path(get, path = "/api/v1/runs/{id}/result.json", params(("id" = i64, Path)), responses((status = 200, description = "the whole result document, as an attachment", body = serde_json::Value), (status = 304, description = "not modified"), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_result_file(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let tag = finished_tag(&s, id, "result.json").await?;
    if let Some(t) = tag.as_deref().filter(|t| etag::matches(&headers, t)) {
        return Ok(etag::not_modified(t));
    }
    let result = succeeded_result(&s, id, "result").await?;
    let disposition = format!("attachment; filename=\"run-{id}-result.json\"");
    let res = (
        [
            (header::CONTENT_TYPE, "application/json".to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        result,
    )
        .into_response();
    Ok(match tag {
        Some(t) => etag::with_tag(res, &t),
        None => res,
    })
}

/// The reconstructed attitude of a succeeded run (the batch quaternion series) as a CCSDS
/// Attitude Ephemeris Message, KVN (CCSDS 504.0-B-1 §4): RTN → SC_BODY_1, scalar-last
/// quaternions, UTC (see `exports::aem` for the frames). A file download.
#[utoipa::path(get, path = "/api/v1/runs/{id}/attitude.aem", params(("id" = i64, Path)), responses((status = 200, description = "CCSDS AEM (KVN), as an attachment", body = String, content_type = "text/plain"), (status = 304, description = "not modified"), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_attitude_aem(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let tag = finished_tag(&s, id, "attitude.aem").await?;
    if let Some(t) = tag.as_deref().filter(|t| etag::matches(&headers, t)) {
        return Ok(etag::not_modified(t));
    }
    let run = run(&s, id).await?;
    let (Some(result), Some(finished)) = (&run.result, &run.finished_at) else {
        return Err(ApiError::conflict(format!(
            "run {id} is {}: no attitude to export",
            run.status
        )));
    };
    let report = stored_report(id, result)?;
    // The satellite as the run stored it (its parameters at queueing), not the satellite's
    // current name: the message is the finished run's document, as its ETag says, and a later
    // rename changes neither (F12 of the security review).
    let stored = &run.params["satellite"];
    let object_name = stored["name"].as_str().unwrap_or("UNKNOWN");
    // The creation date is the run's finish, so that the file (and its tag) never changes.
    let text = exports::aem::write(&exports::aem::AemInput {
        object_name,
        object_id: stored["norad_id"]
            .as_u64()
            .map_or("UNKNOWN".into(), |n| n.to_string()),
        creation_utc: finished,
        times_utc: &report.series.time_utc,
        q_orbital_to_body: &report.series.batch_q,
        comments: vec![format!(
            "MagOps run {id} of pass {}, estimator {}",
            run.pass_id, report.estimator_version
        )],
    })
    .ok_or_else(|| ApiError::conflict(format!("run {id} has no attitude samples")))?;
    let disposition = format!("attachment; filename=\"run-{id}-attitude.aem\"");
    let res = (
        [
            (
                header::CONTENT_TYPE,
                "text/plain; charset=utf-8".to_string(),
            ),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        text,
    )
        .into_response();
    Ok(match tag {
        Some(t) => etag::with_tag(res, &t),
        None => res,
    })
}

/// A page of the runs of a pass, newest first, without their result documents; `from`/`to` on
/// their creation (one query).
#[utoipa::path(get, path = "/api/v1/passes/{id}/runs", params(("id" = i64, Path), crate::http::page::PageQuery, RunFilter), responses((status = 200, body = crate::http::page::List<RunOut>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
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
#[utoipa::path(get, path = "/api/v1/runs/compare", params(CompareQuery), responses((status = 200, description = "a, b and the differences (b − a) with combined σ", body = serde_json::Value), (status = 409, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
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
#[utoipa::path(post, path = "/api/v1/runs/{id}/cancel", params(("id" = i64, Path)), responses((status = 202, body = RunOut), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn cancel_run(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<Response> {
    crate::app::runs::cancel(&s.pool, user.id, &user.name, id).await?;
    let mut out = run(&s, id).await?;
    out.result = None;
    Ok((StatusCode::ACCEPTED, Json(out)).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fractional numbers keep `digits` significant digits, each within half a unit of the last
    /// one kept; integers, text and nesting are untouched.
    #[test]
    fn series_numbers_round_to_significant_digits() {
        let mut v = json!({
            "time_utc": ["2026-12-14T10:00:00.000Z"],
            "batch_q": [[0.123456789012345, -0.987654321098765, 1.0e-9, 2]],
            "igrf_total_nT": [41234.56789012, -7.0],
        });
        round_numbers(&mut v, 6);
        assert_eq!(
            v.to_string(),
            r#"{"batch_q":[[0.123457,-0.987654,1e-9,2]],"igrf_total_nT":[41234.6,-7.0],"time_utc":["2026-12-14T10:00:00.000Z"]}"#
        );
        let x = 0.123456789012345_f64;
        for digits in SERIES_DIGITS {
            let mut n = json!(x);
            round_numbers(&mut n, digits);
            let r = n.as_f64().unwrap();
            let half_unit = 0.5 * 10f64.powi(-i32::from(digits));
            assert!((r - x).abs() <= half_unit * 1.000_001, "{digits}: {r}");
        }
    }
}
