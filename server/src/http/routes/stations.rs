//! Ground stations.
use super::created;
use crate::db::{self, stations::StationRow};
use crate::domain::stations::StationIn;
use crate::error::{ApiResult, Problem};
use crate::http::extract::{JsonBody, Operator, Require, Viewer};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use crate::service;
use axum::extract::{Query, State};
use axum::http::Uri;
use axum::response::Response;

/// Creates a ground station (operator).
#[utoipa::path(post, path = "/api/v1/stations", request_body = StationIn, responses((status = 201, body = StationRow), (status = 422, body = Problem)))]
pub async fn create_station(
    State(s): State<AppState>,
    user: Require<Operator>,
    JsonBody(input): JsonBody<StationIn>,
) -> ApiResult<Response> {
    let i = input.validated()?;
    let mut tx = db::begin_write(&s.pool).await?;
    let id = service::store_station(&mut tx, user.id, &i).await?;
    tx.commit().await?;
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
#[utoipa::path(get, path = "/api/v1/stations", params(PageQuery), responses((status = 200, body = List<StationRow>), (status = 422, body = Problem)))]
pub async fn list_stations(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    let rows = db::stations::list(&s.pool, &page).await?;
    Ok(page::respond(&uri, &page, rows, |x: &StationRow| x.id))
}
