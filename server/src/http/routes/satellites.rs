//! Satellites, their presets and their TLEs.
use super::{created, json_column};
use crate::db::{self, satellites::SatelliteRow};
use crate::domain::satellites::{
    is_xml, omm_orbits, preset, xml_refused, Gains, SatelliteIn, PRESETS,
};
use crate::domain::uplinks::Limits;
use crate::http::dto;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Operator, RawBody, Require, Viewer, DOCUMENT_JSON};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use crate::ingest;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, Uri};
use axum::response::Response;
use axum::Json;
use estimator::orbit::Tle;
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

/// A satellite as shown: what an approver reviews a package against is all here, the uplink
/// limits in force (defaults filled in), the noise figures the run gates scale with
/// (`params.mag_noise_nT`, `params.gyro_noise_dps`) and the on-board gains.
#[derive(Serialize, ToSchema)]
pub struct SatelliteOut {
    pub id: i64,
    pub name: String,
    pub norad_id: Option<i64>,
    pub callsign: Option<String>,
    #[schema(value_type = Object)]
    pub params: Value,
    /// The gains on board (the baseline of the gain design's comparison); none when unknown.
    pub gains: Option<dto::Gains>,
    /// The uplink limits in force (admin-set; the defaults where none were set).
    pub limits: dto::Limits,
    /// Whether `limits` are the defaults (none set, or set to the defaults).
    pub limits_default: bool,
    pub created_at: String,
}

impl From<SatelliteRow> for SatelliteOut {
    fn from(r: SatelliteRow) -> Self {
        // The column is written only from a `Limits` (service::stored_satellite), so it reads.
        let limits: Option<Limits> = r
            .limits
            .as_deref()
            .and_then(|l| serde_json::from_str(l).ok());
        Self {
            id: r.id,
            name: r.name,
            norad_id: r.norad_id,
            callsign: r.callsign,
            params: json_column(Some(&r.params)),
            gains: Gains::from_column(r.gains.as_deref()).map(Into::into),
            limits_default: limits.as_ref().is_none_or(|l| {
                serde_json::to_value(l).ok() == serde_json::to_value(Limits::default()).ok()
            }),
            limits: limits.unwrap_or_default().into(),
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

async fn insert(
    s: &AppState,
    user: &db::User,
    input: SatelliteIn,
    tles: &[&str],
) -> ApiResult<Response> {
    let id = crate::app::satellites::create_satellite(&s.pool, user, input, tles).await?;
    Ok(created(
        format!("/api/v1/satellites/{id}"),
        satellite(s, id).await?,
    ))
}

/// Creates a satellite (operator). The uplink `limits`, the noise figures (`mag_noise_nT`,
/// `gyro_noise_dps`) and the on-board `gains` need an admin unless left at their defaults
/// (403 naming the member); the callsign is unique among satellites (409 naming `callsign`).
#[utoipa::path(post, path = "/api/v1/satellites", request_body = dto::SatelliteIn, responses((status = 201, body = SatelliteOut), (status = 403, body = Problem), (status = 409, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn create_satellite(
    State(s): State<AppState>,
    user: Require<Operator>,
    JsonBody(input): JsonBody<dto::SatelliteIn, DOCUMENT_JSON>,
) -> ApiResult<Response> {
    insert(&s, &user, input.into(), &[]).await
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
    insert(&s, &user, input, &[tle]).await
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

/// Adds one or many TLEs: 2- or 3-line sets back to back (`text/plain`), or CelesTrak OMM JSON,
/// one object or a list (`application/json`, at most 100 000 elements); checksums verified,
/// duplicates ignored (operator). OMM elements are kept as they came and propagated as they
/// are, so a NORAD id above 99 999 (which no TLE holds) works; their TLE lines are shown where
/// they fit. OMM XML (CCSDS NDM/XML: an XML content type, or a body starting with `<`) is
/// answered 415. Every TLE is read and checked against the satellite's NORAD
/// id before any is stored (a bad one: 422, nothing stored). They are then stored 500 per
/// write transaction, so that a large upload does not hold the database's write lock for
/// seconds: each batch is all or nothing, the upload as a whole is not. Should a batch fail
/// (503 when the database stays busy), the batches before it stay stored, and sending the same
/// upload again stores only what is missing. The answer counts what was received and stored.
#[utoipa::path(post, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path)), request_body(description = "TLEs (two or three lines each) or OMM JSON", content(("text/plain"), ("application/json"))), responses((status = 201, body = TlesAdded), (status = 404, body = Problem), (status = 415, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn upload_tles(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    headers: axum::http::HeaderMap,
    RawBody(bytes): RawBody,
) -> ApiResult<Response> {
    let content_type = headers
        .get(axum::http::header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok());
    if is_xml(content_type, &bytes) {
        return Err(xml_refused().into());
    }
    let json = content_type.is_some_and(|ct| ct.trim_start().starts_with("application/json"));
    // Parsing a 32 MiB body takes a second or more of CPU: off the async runtime.
    let tles = tokio::task::spawn_blocking(move || {
        if json {
            omm_orbits(&bytes)
        } else {
            Ok(Tle::parse_many(ingest::utf8(&bytes)?)?)
        }
    })
    .await
    .map_err(ApiError::internal)??;
    let norad = db::satellites::by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("satellite {id}")))?
        .norad_id;
    // The NORAD id is fixed once a satellite has TLEs, so this check holds for every batch.
    for (i, t) in tles.iter().enumerate() {
        crate::app::tles::check_tle_norad(norad, t, i)?;
    }
    let ids = db::tles::insert_batched(
        &s.pool,
        id,
        Some(user.id),
        &tles,
        json,
        db::tles::UPLOAD_BATCH,
        |_| async {},
    )
    .await?;
    let out = TlesAdded {
        added: ids.len(),
        received: tles.len(),
        ids,
    };
    Ok(created(format!("/api/v1/satellites/{id}/tles"), out))
}

/// A page of the satellite's TLE history, newest epoch first; `from`/`to` on the epoch (one
/// query).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<dto::TleRow>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_tles(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    require_satellite(&s, id).await?;
    let rows: Vec<dto::TleRow> = db::tles::list(&s.pool, id, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |t: &dto::TleRow| {
        (t.epoch_utc.clone(), t.id)
    }))
}

/// Edits a satellite with a JSON merge patch (RFC 7396) of the creation document: name, NORAD
/// id (while it has no TLEs), callsign (unique: 409 naming `callsign`), inertia, dipole; its
/// uplink `limits`, noise figures and on-board `gains` need an admin (403 naming the member);
/// each change of those is audited old → new (operator).
#[utoipa::path(patch, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), request_body(content = Object, description = "merge patch of SatelliteIn"), responses((status = 200, body = SatelliteOut), (status = 403, body = Problem), (status = 404, body = Problem), (status = 409, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn patch_satellite(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    JsonBody(patch): JsonBody<Value, DOCUMENT_JSON>,
) -> ApiResult<Json<SatelliteOut>> {
    crate::app::satellites::patch_satellite(&s.pool, &user, id, &patch).await?;
    Ok(Json(satellite(&s, id).await?))
}

/// Deletes a satellite that has no TLEs, passes or packages (admin).
#[utoipa::path(delete, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), responses((status = 204), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn delete_satellite(
    State(s): State<AppState>,
    user: Require<Admin>,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    crate::app::satellites::delete_satellite(&s.pool, user.id, id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// Deletes a TLE that no run used (operator).
#[utoipa::path(delete, path = "/api/v1/tles/{id}", params(("id" = i64, Path)), responses((status = 204), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn delete_tle(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<StatusCode> {
    crate::app::tles::delete_tle(&s.pool, user.id, id).await?;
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
/// first is what the satellite flies with now), paged like every list; `from`/`to` on when
/// each was set.
#[utoipa::path(get, path = "/api/v1/satellites/{id}/onboard", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<OnboardOut>), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn onboard(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    require_satellite(&s, id).await?;
    let rows = db::uplinks::onboard_page(&s.pool, id, &page).await?;
    let out: Vec<OnboardOut> = rows
        .into_iter()
        .map(|r| OnboardOut {
            id: r.id,
            uplink_id: r.uplink_id,
            values: json_column(Some(&r.fields)),
            set_by: r.set_by,
            set_at: r.set_at,
        })
        .collect();
    Ok(page::respond(&uri, &page, out, |o: &OnboardOut| o.id))
}

#[cfg(test)]
mod tests {
    /// What `SatelliteOut` and `SatelliteIn` refer to is in the document's components (a
    /// dangling `$ref` would make the document invalid for every client generator).
    #[test]
    fn the_satellite_schemas_refer_to_known_components() {
        let (_, doc) = crate::http::api(1024).split_for_parts();
        let schemas = &doc.components.as_ref().unwrap().schemas;
        for name in ["SatelliteOut", "SatelliteIn", "Gains", "Limits"] {
            assert!(schemas.contains_key(name), "{name} not in the components");
        }
        let text = serde_json::to_string(&doc).unwrap();
        for r in text.split("\"$ref\":\"#/components/schemas/").skip(1) {
            let name = &r[..r.find('"').unwrap()];
            assert!(schemas.contains_key(name), "dangling $ref {name}");
        }
    }
}
