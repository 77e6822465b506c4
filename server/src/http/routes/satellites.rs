//! Satellites, their presets and their TLEs.
use super::{created, json_column};
use crate::db::{self, satellites::SatelliteRow, tles::TleRow};
use crate::domain::satellites::{preset, SatelliteIn, PRESETS};
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Operator, RawBody, Require, Viewer, DOCUMENT_JSON};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use crate::{ingest, service};
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, Uri};
use axum::response::Response;
use axum::Json;
use estimator::orbit::Tle;
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

#[derive(Serialize, ToSchema)]
pub struct SatelliteOut {
    pub id: i64,
    pub name: String,
    pub norad_id: Option<i64>,
    pub callsign: Option<String>,
    #[schema(value_type = Object)]
    pub params: Value,
    #[schema(value_type = Object)]
    pub gains: Option<Value>,
    pub created_at: String,
}

impl From<SatelliteRow> for SatelliteOut {
    fn from(r: SatelliteRow) -> Self {
        Self {
            id: r.id,
            name: r.name,
            norad_id: r.norad_id,
            callsign: r.callsign,
            params: json_column(Some(&r.params)),
            gains: r.gains.and_then(|g| serde_json::from_str(&g).ok()),
            created_at: r.created_at,
        }
    }
}

/// The satellite, or 404.
pub async fn satellite(s: &AppState, id: i64) -> ApiResult<SatelliteOut> {
    db::satellites::by_id(&s.pool, id)
        .await?
        .map(SatelliteOut::from)
        .ok_or_else(|| ApiError::not_found(&format!("satellite {id}")))
}

/// 404 unless the satellite exists.
pub async fn require_satellite(s: &AppState, id: i64) -> ApiResult<()> {
    if db::satellites::exists(&s.pool, id).await? {
        Ok(())
    } else {
        Err(ApiError::not_found(&format!("satellite {id}")))
    }
}

async fn insert(s: &AppState, user: i64, input: SatelliteIn, tles: &[&str]) -> ApiResult<Response> {
    let mut tx = db::begin_write(&s.pool).await?;
    let id = service::store_satellite(&mut tx, user, input, tles).await?;
    tx.commit().await?;
    Ok(created(
        format!("/api/v1/satellites/{id}"),
        satellite(s, id).await?,
    ))
}

/// Creates a satellite (operator).
#[utoipa::path(post, path = "/api/v1/satellites", request_body = SatelliteIn, responses((status = 201, body = SatelliteOut), (status = 409, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn create_satellite(
    State(s): State<AppState>,
    user: Require<Operator>,
    JsonBody(input): JsonBody<SatelliteIn, DOCUMENT_JSON>,
) -> ApiResult<Response> {
    insert(&s, user.id, input, &[]).await
}

/// Creates SiriusSat-1 or -2 from the built-in preset, with its TLE (operator).
#[utoipa::path(post, path = "/api/v1/satellites/presets/{preset}", params(("preset" = String, Path, description = "siriussat-1 or siriussat-2")), responses((status = 201, body = SatelliteOut), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn create_preset(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let (input, tle) = preset(&name)
        .ok_or_else(|| ApiError::not_found(&format!("preset `{name}` ({PRESETS})")))?;
    insert(&s, user.id, input, &[tle]).await
}

/// A page of the satellites, newest first; `from`/`to` on their creation (one query).
#[utoipa::path(get, path = "/api/v1/satellites", params(PageQuery), responses((status = 200, body = List<SatelliteOut>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_satellites(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    let rows = db::satellites::list(&s.pool, &page).await?;
    let items: Vec<SatelliteOut> = rows.into_iter().map(SatelliteOut::from).collect();
    Ok(page::respond(&uri, &page, items, |x| x.id))
}

/// One satellite.
#[utoipa::path(get, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), responses((status = 200, body = SatelliteOut), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_satellite(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<SatelliteOut>> {
    Ok(Json(satellite(&s, id).await?))
}

/// What a TLE upload did.
#[derive(Serialize, ToSchema)]
pub struct TlesAdded {
    pub added: usize,
    pub received: usize,
    pub ids: Vec<i64>,
}

/// The TLEs of CelesTrak OMM JSON (one object or a list): 422 naming the element and keyword
/// that does not read.
fn omm_tles(bytes: &[u8]) -> ApiResult<Vec<Tle>> {
    let value: Value = crate::error::from_json(bytes)?;
    let list = match value {
        Value::Array(list) => list,
        one => vec![one],
    };
    list.into_iter()
        .enumerate()
        .map(|(i, v)| {
            let e: sgp4::Elements = serde_path_to_error::deserialize(v).map_err(|e| {
                let field = format!("[{i}].{}", e.path());
                ApiError::unprocessable(format!("OMM {field}: {}", e.into_inner())).field(field)
            })?;
            Tle::from_omm(&e).map_err(|e| {
                ApiError::unprocessable(format!("OMM [{i}]: {e}")).field(format!("[{i}]"))
            })
        })
        .collect()
}

/// Adds one or many TLEs: 2- or 3-line sets back to back (`text/plain`), or CelesTrak OMM JSON,
/// one object or a list (`application/json`); checksums verified, all or none stored,
/// duplicates ignored (operator).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path)), request_body(description = "TLEs (two or three lines each) or OMM JSON", content(("text/plain"), ("application/json"))), responses((status = 201, body = TlesAdded), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn upload_tles(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    headers: axum::http::HeaderMap,
    RawBody(bytes): RawBody,
) -> ApiResult<Response> {
    let json = headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|ct| ct.trim_start().starts_with("application/json"));
    let tles = if json {
        omm_tles(&bytes)?
    } else {
        Tle::parse_many(ingest::utf8(&bytes)?)?
    };
    let mut tx = db::begin_write(&s.pool).await?;
    let mut ids = Vec::new();
    for t in &tles {
        ids.extend(service::add_tle(&mut tx, id, t).await?);
    }
    let detail = format!("{} new of {}", ids.len(), tles.len());
    let object = format!("satellite/{id}");
    db::audit(&mut tx, Some(user.id), "tle.upload", &object, Some(&detail)).await?;
    tx.commit().await?;
    let out = TlesAdded {
        added: ids.len(),
        received: tles.len(),
        ids,
    };
    Ok(created(format!("/api/v1/satellites/{id}/tles"), out))
}

/// A page of the satellite's TLE history, newest epoch first; `from`/`to` on the epoch (one
/// query).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<TleRow>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_tles(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    require_satellite(&s, id).await?;
    let rows = db::tles::list(&s.pool, id, &page).await?;
    Ok(page::respond(&uri, &page, rows, |t: &TleRow| {
        (t.epoch_utc.clone(), t.id)
    }))
}

/// Edits a satellite with a JSON merge patch (RFC 7396) of the creation document: name, NORAD
/// id (while it has no TLEs), callsign, inertia, noise, on-board gains; its uplink `limits`
/// need an admin (operator).
#[utoipa::path(patch, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), request_body(content = Object, description = "merge patch of SatelliteIn"), responses((status = 200, body = SatelliteOut), (status = 403, body = Problem), (status = 404, body = Problem), (status = 409, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn patch_satellite(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    JsonBody(patch): JsonBody<Value, DOCUMENT_JSON>,
) -> ApiResult<Json<SatelliteOut>> {
    let mut tx = db::begin_write(&s.pool).await?;
    crate::manage::patch_satellite(&mut tx, &user, id, &patch).await?;
    tx.commit().await?;
    Ok(Json(satellite(&s, id).await?))
}

/// Deletes a satellite that has no TLEs, passes or packages (admin).
#[utoipa::path(delete, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), responses((status = 204), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn delete_satellite(
    State(s): State<AppState>,
    user: Require<Admin>,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    let mut tx = db::begin_write(&s.pool).await?;
    crate::manage::delete_satellite(&mut tx, user.id, id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Deletes a TLE that no run used (operator).
#[utoipa::path(delete, path = "/api/v1/tles/{id}", params(("id" = i64, Path)), responses((status = 204), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn delete_tle(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    let mut tx = db::begin_write(&s.pool).await?;
    crate::manage::delete_tle(&mut tx, user.id, id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// One entry of what is on board: the values a sent package set.
#[derive(Serialize, ToSchema)]
pub struct OnboardOut {
    pub id: i64,
    pub uplink_id: i64,
    /// k_omega, k_a, mag_bias_nT, gyro_bias_dps and the package's validity.
    #[schema(value_type = Object)]
    pub values: Value,
    pub set_by: Option<String>,
    pub set_at: String,
}

/// What is on board and since when: the values of each package marked sent, newest first (the
/// first is what the satellite flies with now).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/onboard", params(("id" = i64, Path)), responses((status = 200, body = [OnboardOut]), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn onboard(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<Vec<OnboardOut>>> {
    require_satellite(&s, id).await?;
    let rows = db::uplinks::onboard(&s.pool, id).await?;
    Ok(Json(
        rows.into_iter()
            .map(|r| OnboardOut {
                id: r.id,
                uplink_id: r.uplink_id,
                values: json_column(Some(&r.fields)),
                set_by: r.set_by,
                set_at: r.set_at,
            })
            .collect(),
    ))
}
