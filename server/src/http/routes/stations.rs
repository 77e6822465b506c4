//! Ground stations.
use super::created;
use crate::db;
use crate::domain::stations::StationIn;
use crate::http::dto::{self, StationRow};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Operator, OptionalJsonBody, Require, Viewer};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, Uri};
use axum::response::Response;
use axum::Json;
use serde_json::Value;

/// Creates a ground station (operator).
#[utoipa::path(post, path = "/api/v1/stations", request_body = dto::StationIn, responses((status = 201, body = StationRow), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn create_station(
    State(s): State<AppState>,
    user: Require<Operator>,
    JsonBody(input): JsonBody<dto::StationIn>,
) -> ApiResult<Response> {
    let i = StationIn::from(input).validated()?;
    let id = crate::app::stations::store_station(&s.pool, user.id, &i).await?;
    let out = StationRow {
        id,
        name: i.name,
        lat_deg: i.lat_deg,
        lon_deg: i.lon_deg,
        alt_m: i.alt_m,
        min_elevation_deg: i.min_elevation_deg,
        callsign: i.callsign,
    };
    Ok(created(format!("/api/v1/stations/{id}"), out))
}

/// A page of the ground stations, newest first; `from`/`to` on their creation (one query).
#[utoipa::path(get, path = "/api/v1/stations", params(PageQuery), responses((status = 200, body = List<StationRow>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_stations(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    let rows: Vec<StationRow> = db::stations::list(&s.pool, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |x: &StationRow| x.id))
}

/// One ground station.
#[utoipa::path(get, path = "/api/v1/stations/{id}", params(("id" = i64, Path)), responses((status = 200, body = StationRow), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_station(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<StationRow>> {
    db::stations::by_id(&s.pool, id)
        .await?
        .map(|r| Json(StationRow::from(r)))
        .ok_or_else(|| ApiError::not_found(&format!("station {id}")))
}

/// Edits a station with a JSON merge patch (RFC 7396) of the creation document: name,
/// position, elevation mask, callsign (operator).
#[utoipa::path(patch, path = "/api/v1/stations/{id}", params(("id" = i64, Path)), request_body(content = Object, description = "merge patch of StationIn"), responses((status = 200, body = StationRow), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn patch_station(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    JsonBody(patch): JsonBody<Value>,
) -> ApiResult<Json<StationRow>> {
    crate::app::stations::patch_station(&s.pool, user.id, id, &patch).await?;
    db::stations::by_id(&s.pool, id)
        .await?
        .map(|r| Json(StationRow::from(r)))
        .ok_or_else(|| ApiError::not_found(&format!("station {id}")))
}

/// Deletes a station that received no pass (admin).
#[utoipa::path(delete, path = "/api/v1/stations/{id}", params(("id" = i64, Path)), responses((status = 204), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn delete_station(
    State(s): State<AppState>,
    user: Require<Admin>,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    crate::app::stations::delete_station(&s.pool, user.id, id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// A per-station token's request.
#[derive(serde::Deserialize, utoipa::ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct StationTokenIn {
    /// What the token is for (1–100 characters).
    #[serde(default)]
    #[schema(min_length = 1, max_length = 100)]
    pub label: Option<String>,
}

/// A new per-station token: its secret is shown this once.
#[derive(serde::Serialize, utoipa::ToSchema)]
pub struct StationTokenOut {
    pub id: i64,
    pub station_id: i64,
    pub token: String,
    pub expires_at: String,
}

/// Issues a token for a station's receiver (admin): it may only post SiDS telemetry
/// (`POST /api/v1/sids/telemetry`) with the station's callsign as `source`, and every other
/// route refuses it with 403. The station must have a callsign (422 otherwise). It is the
/// issuing admin's: listed and revoked among theirs, and it stops working when the admin is
/// disabled or demoted below operator.
#[utoipa::path(post, path = "/api/v1/stations/{id}/tokens", params(("id" = i64, Path)), request_body = StationTokenIn, responses((status = 201, body = StationTokenOut), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn create_station_token(
    State(s): State<AppState>,
    user: Require<Admin>,
    Path(id): Path<i64>,
    OptionalJsonBody(input): OptionalJsonBody<StationTokenIn>,
) -> ApiResult<Response> {
    let input = input.unwrap_or_default();
    let label = input.label.map(|l| l.trim().to_string());
    if label
        .as_deref()
        .is_some_and(|l| l.is_empty() || l.chars().count() > 100)
    {
        return Err(ApiError::unprocessable("`label` has 1–100 characters").field("label"));
    }
    let station = db::stations::by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("station {id}")))?;
    // The token's frames are checked against the station's callsign: without one it could
    // speak for any station.
    if station.callsign.is_none() {
        return Err(ApiError::unprocessable(format!(
            "station {id} has no callsign: set one (PATCH /api/v1/stations/{id}) before giving \
             it a token"
        ))
        .field("callsign"));
    }
    crate::domain::stations::check_token_label(label.as_deref())?;
    let (token_id, token, expires_at) =
        db::users::issue_station_token(&s.pool, user.id, id, label.as_deref(), s.config.token_days)
            .await?;
    Ok(created(
        format!("/api/v1/users/{}/tokens", user.id),
        StationTokenOut {
            id: token_id,
            station_id: id,
            token,
            expires_at,
        },
    ))
}
