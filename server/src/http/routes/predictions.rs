//! Predicted passes of a satellite over a station.
use crate::db;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Require, Viewer};
use crate::http::AppState;
use axum::extract::{Path, Query, State};
use axum::Json;
use estimator::orbit::Tle;
use estimator::passes::{pass_track, predict_passes, Station};
use estimator::time::{format_utc, parse_utc};
use serde::Deserialize;
use serde_json::{json, Value};
use utoipa::IntoParams;

/// Default window [h].
const DEFAULT_HOURS: f64 = 24.0;
/// Default downlink frequency [Hz] (SiriusSat's 435.570 MHz).
const DEFAULT_DOWNLINK_HZ: f64 = 435.570e6;
/// Bounds of the look-angle step [s].
const TRACK_STEP_S: std::ops::RangeInclusive<f64> = 1.0..=600.0;

#[derive(Deserialize, IntoParams)]
pub struct PredictQuery {
    /// Ground station id (required, here or as `station`).
    #[param(minimum = 1)]
    pub station_id: Option<i64>,
    /// The older name of `station_id`, accepted for one release.
    #[param(minimum = 1)]
    pub station: Option<i64>,
    /// Window length from now (or `from`) [h], at most 240.
    #[param(exclusive_minimum = 0.0, maximum = 240.0)]
    pub hours: Option<f64>,
    /// Window start (UTC, RFC 3339); now by default.
    #[param(format = DateTime)]
    pub from: Option<String>,
    /// Downlink frequency [Hz] for the Doppler of the look-angle tracks (435.570 MHz by default).
    pub downlink_hz: Option<f64>,
    /// Include look angles every this many seconds for each pass (none by default).
    #[param(minimum = 1.0, maximum = 600.0)]
    pub track_step_s: Option<f64>,
}

/// The passes with their tracks (CPU work).
fn passes(
    tle: &Tle,
    station: &Station,
    from: &chrono::DateTime<chrono::Utc>,
    hours: f64,
    step: Option<f64>,
    hz: f64,
) -> estimator::Result<Vec<Value>> {
    let passes = predict_passes(tle, station, from, hours)?;
    let mut list = Vec::with_capacity(passes.len());
    for p in &passes {
        let mut v = serde_json::to_value(p).unwrap_or(Value::Null);
        if let (Some(step), Ok(aos), Ok(los)) = (step, parse_utc(&p.aos_utc), parse_utc(&p.los_utc))
        {
            let track = pass_track(tle, station, &aos, &los, step, hz)?;
            v["track"] = serde_json::to_value(track).unwrap_or(Value::Null);
        }
        list.push(v);
    }
    Ok(list)
}

/// Passes of the satellite (its newest TLE) over a station: AOS/TCA/LOS, azimuths, maximum
/// elevation, duration, above the station's minimum elevation (AOS and LOS at the mask, as
/// gpredict and SatNOGS report; the horizon crossings are given too).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/predicted-passes", params(("id" = i64, Path), PredictQuery), responses((status = 200, description = "station, tle_epoch_utc, from_utc, hours, passes (AOS/TCA/LOS, azimuths, max_elevation_deg, duration_s, track)", body = serde_json::Value), (status = 409, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn predicted_passes(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PredictQuery>,
) -> ApiResult<Json<Value>> {
    let tle = db::tles::newest(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::conflict(format!("satellite {id} has no TLE")))?
        .parse()?;
    let station_id = match (q.station_id, q.station) {
        (Some(a), Some(b)) if a != b => {
            return Err(ApiError::unprocessable(format!(
                "`station_id` {a} and its alias `station` {b} differ: give `station_id` only"
            ))
            .field("station_id"))
        }
        (Some(a), _) | (None, Some(a)) => a,
        (None, None) => {
            return Err(ApiError::unprocessable(
                "`station_id` is required: the ground station's id",
            )
            .field("station_id"))
        }
    };
    let st = db::stations::by_id(&s.pool, station_id)
        .await?
        .ok_or_else(|| {
            ApiError::unprocessable(format!("station {station_id} does not exist"))
                .field("station_id")
        })?;
    let station = Station {
        lat_deg: st.lat_deg,
        lon_deg: st.lon_deg,
        alt_m: st.alt_m,
        min_elevation_deg: st.min_elevation_deg,
    };
    let from = match &q.from {
        Some(f) => parse_utc(f).map_err(|e| ApiError::bad_request(e.to_string()).field("from"))?,
        None => chrono::Utc::now(),
    };
    let hours = q.hours.unwrap_or(DEFAULT_HOURS);
    let hz = q.downlink_hz.unwrap_or(DEFAULT_DOWNLINK_HZ);
    let step = q.track_step_s;
    if step.is_some_and(|st| !(st.is_finite() && TRACK_STEP_S.contains(&st))) {
        return Err(ApiError::bad_request("`track_step_s` must be 1–600").field("track_step_s"));
    }
    let list = tokio::task::spawn_blocking(move || {
        passes(&tle, &station, &from, hours, step, hz).map(|list| (list, format_utc(&tle.epoch())))
    })
    .await
    .map_err(ApiError::internal)??;
    Ok(Json(
        json!({"station": st.name, "tle_epoch_utc": list.1, "from_utc": format_utc(&from), "hours": hours, "passes": list.0}),
    ))
}
