//! Passes: uploads, their samples, frames and original bodies.
use super::created;
use crate::db::{self, passes::PassRow};
use crate::domain::clock::{self, ClockOffset};
use crate::http::dto;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Operator, RawBody, Require, Viewer};
use crate::http::page::{self, List, PageQuery};
use crate::http::routes::satellites::require_satellite;
use crate::http::AppState;
use crate::ingest;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, Uri};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use utoipa::{IntoParams, ToSchema};

#[derive(Deserialize, IntoParams)]
pub struct UploadQuery {
    /// For application/octet-stream: ax25-hex, kiss or satnogs.
    #[param(pattern = "^(ax25-hex|kiss|satnogs)$")]
    pub format: Option<String>,
    /// The receiving ground station.
    #[param(minimum = 1)]
    pub station_id: Option<i64>,
    /// `allow` stores bytes already stored for the satellite as one more pass (otherwise 409).
    #[param(pattern = "^allow$")]
    pub duplicate: Option<String>,
}

#[derive(Serialize, ToSchema)]
pub struct UploadOut {
    pub id: i64,
    pub samples: usize,
    pub format: String,
    /// Per-frame outcome of a raw-frame upload.
    pub frames: Vec<dto::FrameReport>,
    /// The run queued for the pass, if it has samples, the satellite has a TLE and the
    /// on-board clock held steady.
    pub run_id: Option<i64>,
    /// The on-board clock's offset, where the frames carry reception times (the samples are
    /// stored at on-board time + `offset_s`); `null` otherwise.
    pub clock: Option<dto::ClockOffset>,
    /// What to look at: no samples, no run queued and why, an unsteady on-board clock, a TLE
    /// more than 7 days from the pass start.
    pub warnings: Vec<String>,
}

/// Uploads one pass's telemetry: `text/csv`, `application/json`, or `application/octet-stream`
/// with `?format=ax25-hex|kiss|satnogs`. Stored whole in one transaction (raw body verbatim) or
/// refused whole; a reconstruction run is queued (operator).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/passes", params(("id" = i64, Path), UploadQuery), request_body(description = "telemetry: CSV (docs/CONVENTIONS.md), JSON (docs/telemetry-json.md) or frames (`?format=`)", content(("text/csv"), ("application/json"), ("application/octet-stream"))), responses((status = 201, body = UploadOut), (status = 409, body = Problem, description = "the bytes are stored already: `existing_id` is that pass"), (status = 413, body = Problem), (status = 415, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn upload_pass(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    RawBody(bytes): RawBody,
) -> ApiResult<Response> {
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    require_satellite(&s, id).await?;
    // Parsing is CPU work: off the async runtime.
    let (ct, fmt, body) = (content_type, q.format.clone(), bytes.clone());
    let parsed =
        tokio::task::spawn_blocking(move || ingest::parse_upload(&ct, fmt.as_deref(), &body))
            .await
            .map_err(ApiError::internal)??;
    ingest::check_limits(&parsed, s.config.max_pass_span_s)?;
    let upload = crate::app::passes::Upload {
        satellite_id: id,
        station_id: q.station_id,
        user_id: user.id,
        body: &bytes,
        parsed: &parsed,
        duplicate: q.duplicate.as_deref(),
    };
    let up = crate::app::passes::upload(&s.pool, upload, s.config.max_queued_runs).await?;
    let (pass_id, run_id, mut warnings) = (up.pass_id, up.run_id, up.warnings);
    if run_id.is_some() {
        s.notify.notify_waiters();
    }
    // The TLE the run took, or would take: the one nearest the (corrected) pass start.
    let start = parsed.telemetry.samples.first().map(|x| x.time);
    let tles = db::tles::epochs(&s.pool, id).await?;
    let start_utc = start.as_ref().map(estimator::time::format_utc);
    if let Some((tle, age)) = tle_age(
        start_utc.as_deref(),
        db::tles::pick_nearest(&tles, start_utc.as_deref()),
    ) {
        warnings.extend(clock::tle_warning(tle, age));
    }
    let out = UploadOut {
        id: pass_id,
        samples: parsed.telemetry.samples.len(),
        format: parsed.format.into(),
        frames: parsed.frames.into_iter().map(Into::into).collect(),
        run_id,
        clock: parsed.clock.map(Into::into),
        warnings,
    };
    Ok(created(format!("/api/v1/passes/{pass_id}"), out))
}

/// The latest run of a pass.
#[derive(Serialize, ToSchema)]
pub struct LatestRun {
    pub id: i64,
    pub status: dto::RunStatus,
}

/// A pass: its span, sample count, frames by kind and latest run.
#[derive(Serialize, ToSchema)]
pub struct PassOut {
    pub id: i64,
    pub satellite_id: i64,
    pub station_id: Option<i64>,
    pub format: String,
    pub start_utc: Option<String>,
    pub end_utc: Option<String>,
    pub samples: i64,
    pub has_gyro: bool,
    pub has_dipole: bool,
    /// The columns beyond the conventions' ones, in the file's order (kept, not used).
    pub extra_columns: Vec<String>,
    pub created_at: String,
    /// A pass still taking frames live (SiDS) closes at this time, 10 minutes after its last
    /// frame's reception or its arrival, whichever is later; then its samples are assembled
    /// and a run queued.
    pub live_until: Option<String>,
    /// Frames by kind: `{"extended_beacon": 120, "beacon": 3}`.
    #[schema(value_type = Object)]
    pub frames: Map<String, Value>,
    pub latest_run: Option<LatestRun>,
    /// The on-board clock's offset, where the frames carried reception times (the samples
    /// are at on-board time + `offset_s`); `null` otherwise, and while a live pass is open.
    pub clock: Option<dto::ClockOffset>,
    /// The TLE the pass's orbit comes from: its latest run's, or the one a run would take (the
    /// satellite's nearest the pass start).
    pub tle_id: Option<i64>,
    /// Days from that TLE's epoch to the pass start (negative: the TLE is later).
    pub tle_age_days: Option<f64>,
    /// An unsteady on-board clock (no run is queued), a TLE more than 7 days from the start.
    pub warnings: Vec<String>,
}

/// The TLE and its age [days] at the pass start, when both times are known.
fn tle_age(start_utc: Option<&str>, tle: Option<(i64, &str)>) -> Option<(i64, f64)> {
    let (id, epoch) = tle?;
    let start = estimator::time::parse_utc(start_utc?).ok()?;
    let epoch = estimator::time::parse_utc(epoch).ok()?;
    Some((id, clock::tle_age_days(&start, &epoch)))
}

impl PassOut {
    /// The pass of a row, `tles` the satellite's (id, epoch) for a pass without a run.
    fn of(r: PassRow, tles: &[(i64, String)]) -> Self {
        let latest_run = match (r.latest_run_id, r.latest_run_status) {
            (Some(id), Some(status)) => Some(LatestRun {
                id,
                status: status.into(),
            }),
            _ => None,
        };
        let clock = r.clock();
        let tle = match (r.latest_run_tle_id, r.latest_run_tle_epoch_utc.as_deref()) {
            (Some(id), Some(epoch)) => Some((id, epoch)),
            _ => db::tles::pick_nearest(tles, r.start_utc.as_deref()),
        };
        let age = tle_age(r.start_utc.as_deref(), tle);
        let mut warnings: Vec<String> = clock
            .as_ref()
            .and_then(ClockOffset::warning)
            .into_iter()
            .collect();
        warnings.extend(age.and_then(|(id, days)| clock::tle_warning(id, days)));
        Self {
            id: r.id,
            satellite_id: r.satellite_id,
            station_id: r.station_id,
            format: r.format,
            start_utc: r.start_utc,
            end_utc: r.end_utc,
            samples: r.samples,
            has_gyro: r.has_gyro != 0,
            has_dipole: r.has_dipole != 0,
            extra_columns: serde_json::from_str(&r.extra_columns).unwrap_or_default(),
            created_at: r.created_at,
            live_until: r.live_until,
            frames: serde_json::from_str(&r.frame_kinds).unwrap_or_default(),
            latest_run,
            clock: clock.map(Into::into),
            tle_id: tle.map(|(id, _)| id),
            tle_age_days: age.map(|(_, days)| days),
            warnings,
        }
    }
}

/// 404 unless the pass exists.
pub async fn require_pass(s: &AppState, id: i64) -> ApiResult<()> {
    if db::passes::exists(&s.pool, id).await? {
        Ok(())
    } else {
        Err(ApiError::not_found(&format!("pass {id}")))
    }
}

/// A pass: its span, sample count, frames by kind, latest run, on-board clock offset, TLE age
/// and warnings.
#[utoipa::path(get, path = "/api/v1/passes/{id}", params(("id" = i64, Path)), responses((status = 200, body = PassOut), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_pass(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<PassOut>> {
    let row = db::passes::by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {id}")))?;
    let tles = db::tles::epochs(&s.pool, row.satellite_id).await?;
    Ok(Json(PassOut::of(row, &tles)))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PassFilter {
    /// Only passes received by this station (its id).
    #[param(value_type = Option<i64>)]
    pub station_id: Option<String>,
    /// The older name of `station_id`, accepted for one release.
    #[param(value_type = Option<i64>)]
    pub station: Option<String>,
}

/// A page of the satellite's passes, newest first; `from`/`to` on the pass's start (one query).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/passes", params(("id" = i64, Path), PageQuery, PassFilter), responses((status = 200, body = List<PassOut>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_passes(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    Query(f): Query<PassFilter>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    let station = page::id_param_or_alias(
        f.station_id.as_deref(),
        "station_id",
        f.station.as_deref(),
        "station",
    )?;
    require_satellite(&s, id).await?;
    let rows = db::passes::list(&s.pool, id, station, &page).await?;
    // One more query a page, not a pass: the TLEs of the satellite.
    let tles = db::tles::epochs(&s.pool, id).await?;
    let items: Vec<PassOut> = rows.into_iter().map(|r| PassOut::of(r, &tles)).collect();
    Ok(page::respond(&uri, &page, items, |p| p.id))
}

#[derive(Deserialize, IntoParams)]
pub struct TelemetryQuery {
    /// `csv` for the CSV without an Accept header (links in a browser).
    pub format: Option<String>,
}

/// One sample in the JSON format (docs/telemetry-json.md).
fn sample_json(x: &estimator::telemetry::Sample, t: &estimator::telemetry::Telemetry) -> Value {
    let mut o = json!({"time_utc": estimator::time::format_utc(&x.time), "mag_nT": x.mag_nt});
    if t.has_gyro {
        o["gyro_dps"] = json!(x.gyro_dps);
    }
    if t.has_dipole {
        o["dipole_Am2"] = json!(x.dipole_am2);
    }
    if !t.extra_columns.is_empty() {
        o["extra"] = json!(x.extra);
    }
    o
}

/// The parsed samples: CSV (CONVENTIONS.md) with `Accept: text/csv` or `?format=csv`, otherwise
/// the JSON format.
#[utoipa::path(get, path = "/api/v1/passes/{id}/telemetry", params(("id" = i64, Path), TelemetryQuery), responses((status = 200, description = "the samples as CONVENTIONS.md CSV, or JSON (docs/telemetry-json.md) by `format`", content((String = "text/csv"), (serde_json::Value = "application/json"))), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_telemetry(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<TelemetryQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let t = crate::app::passes::load_telemetry(&s.pool, id).await?;
    let accept = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if accept.contains("text/csv") || q.format.as_deref() == Some("csv") {
        let csv_type = [(header::CONTENT_TYPE, "text/csv; charset=utf-8")];
        return Ok((csv_type, t.to_csv()).into_response());
    }
    let samples: Vec<Value> = t.samples.iter().map(|x| sample_json(x, &t)).collect();
    Ok(Json(json!({"extra_columns": t.extra_columns, "samples": samples})).into_response())
}

/// One frame of a raw-frame upload with its decoded fields or error.
#[derive(Serialize, ToSchema)]
pub struct FrameOut {
    pub index: i64,
    pub received_utc: Option<String>,
    pub kind: String,
    pub error: Option<String>,
    #[schema(value_type = Option<Object>)]
    pub decoded: Option<Value>,
    pub hex: String,
}

/// A page of the frames of a raw-frame upload, in their order, with their decoded fields
/// (housekeeping included) or error; `from`/`to` on the reception time.
#[utoipa::path(get, path = "/api/v1/passes/{id}/frames", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<FrameOut>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_frames(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    require_pass(&s, id).await?;
    let page = q.checked()?;
    let rows = db::passes::frames(&s.pool, id, &page).await?;
    let out: Vec<FrameOut> = rows
        .into_iter()
        .map(|r| FrameOut {
            index: r.idx,
            received_utc: r.received_utc,
            kind: r.kind,
            error: r.error,
            decoded: r.decoded.and_then(|d| serde_json::from_str(&d).ok()),
            hex: hex::encode(r.raw),
        })
        .collect();
    // The cursor is the index after the last frame given (frames count from 0).
    Ok(page::respond(&uri, &page, out, |f: &FrameOut| f.index + 1))
}

/// A page of the pass's receptions: which station heard each frame, when, and where it said it
/// was (a SiDS frame heard by two stations has two receptions; a file upload has one per frame,
/// by the pass's station). No source MagOps takes carries a ground RSSI, so none is given.
#[utoipa::path(get, path = "/api/v1/passes/{id}/receptions", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<dto::ReceptionRow>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_receptions(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    require_pass(&s, id).await?;
    let page = q.checked()?;
    let rows: Vec<dto::ReceptionRow> = db::passes::receptions(&s.pool, id, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |r: &dto::ReceptionRow| {
        r.key
    }))
}

/// The upload exactly as it was received, as a download (`application/octet-stream`,
/// `attachment`): never as a type the uploader chose, so that no browser renders it. Its strong
/// `ETag` is the SHA-256 of the bytes; `If-None-Match` with it gives 304.
#[utoipa::path(get, path = "/api/v1/passes/{id}/raw", params(("id" = i64, Path)), responses((status = 200, description = "the original body, as a download", body = Vec<u8>, content_type = "application/octet-stream"), (status = 304, description = "not modified (If-None-Match)"), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_raw(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    request: HeaderMap,
) -> ApiResult<Response> {
    let r = db::passes::upload(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {id}")))?;
    let etag = format!("\"{}\"", r.sha256);
    if crate::http::etag::matches(&request, &etag) {
        return Ok(crate::http::etag::not_modified(&etag));
    }
    let ext = match r.content_type.as_str() {
        "text/csv" => "csv",
        "application/json" => "json",
        _ => "bin",
    };
    let headers = [
        (header::CONTENT_TYPE, "application/octet-stream".to_string()),
        (
            header::CONTENT_DISPOSITION,
            format!("attachment; filename=\"pass-{id}.{ext}\""),
        ),
        (header::ETAG, etag),
    ];
    Ok((headers, r.body).into_response())
}
