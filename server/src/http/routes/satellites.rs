//! Satellites, their presets and their TLEs.
use super::{created, json_column};
use crate::db::{self, satellites::SatelliteRow, tles::TleRow};
use crate::domain::satellites::{preset, SatelliteIn, PRESETS};
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{JsonBody, Operator, RawBody, Require, Viewer, DOCUMENT_JSON};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use crate::{ingest, service};
use axum::extract::{Path, Query, State};
use axum::http::Uri;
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
#[utoipa::path(post, path = "/api/v1/satellites", request_body = SatelliteIn, responses((status = 201, body = SatelliteOut), (status = 409, body = Problem), (status = 422, body = Problem)))]
pub async fn create_satellite(
    State(s): State<AppState>,
    user: Require<Operator>,
    JsonBody(input): JsonBody<SatelliteIn, DOCUMENT_JSON>,
) -> ApiResult<Response> {
    insert(&s, user.id, input, &[]).await
}

/// Creates SiriusSat-1 or -2 from the built-in preset, with its TLE (operator).
#[utoipa::path(post, path = "/api/v1/satellites/presets/{preset}", params(("preset" = String, Path, description = "siriussat-1 or siriussat-2")), responses((status = 201, body = SatelliteOut), (status = 404, body = Problem), (status = 409, body = Problem)))]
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
#[utoipa::path(get, path = "/api/v1/satellites", params(PageQuery), responses((status = 200, body = List<SatelliteOut>), (status = 422, body = Problem)))]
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
#[utoipa::path(get, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), responses((status = 200, body = SatelliteOut), (status = 404, body = Problem)))]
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

/// Adds one or many TLEs (2- or 3-line sets back to back, text/plain); checksums verified, all
/// or none stored, duplicates ignored (operator).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path)), request_body(content = String, content_type = "text/plain"), responses((status = 201, body = TlesAdded), (status = 422, body = Problem)))]
pub async fn upload_tles(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    RawBody(bytes): RawBody,
) -> ApiResult<Response> {
    let tles = Tle::parse_many(ingest::utf8(&bytes)?)?;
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
#[utoipa::path(get, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<TleRow>), (status = 404, body = Problem), (status = 422, body = Problem)))]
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
