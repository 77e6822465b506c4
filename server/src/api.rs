//! The REST API under `/api/v1`, JSON in and out, described by the OpenAPI document at
//! `/api/v1/openapi.json` (Swagger UI at `/api/v1/docs`).
use crate::auth::{Caller, SESSION_COOKIE};
use crate::db::{self, audit, now, Role};
use crate::error::{ApiError, ApiResult, Problem};
use crate::ingest::{self, FrameReport};
use crate::worker;
use crate::AppState;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use estimator::orbit::Tle;
use estimator::pipeline::{Options, Satellite};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use serde_json::{json, Value};
use sqlx::Row;
use utoipa::{IntoParams, OpenApi, ToSchema};

/// The `/api/v1` routes.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/login", post(login))
        .route("/logout", post(logout))
        .route("/me", get(me))
        .route("/users", post(create_user).get(list_users))
        .route("/satellites", post(create_satellite).get(list_satellites))
        .route("/satellites/presets/{preset}", post(create_preset))
        .route("/satellites/{id}", get(get_satellite))
        .route("/satellites/{id}/tles", post(upload_tles).get(list_tles))
        .route(
            "/satellites/{id}/passes",
            post(upload_pass).get(list_passes),
        )
        .route("/stations", post(create_station).get(list_stations))
        .route("/passes/{id}", get(get_pass))
        .route("/passes/{id}/telemetry", get(get_telemetry))
        .route("/passes/{id}/frames", get(get_frames))
        .route("/passes/{id}/raw", get(get_raw))
        .route("/passes/{id}/runs", post(create_run).get(list_runs))
        .route("/runs/{id}", get(get_run))
        .route("/runs/compare", get(compare_runs))
        .route("/runs/{id}/plots/{file}", get(run_plot))
        .route("/audit", get(list_audit))
        .route(
            "/satellites/{id}/uplinks",
            post(crate::uplinks_api::create_uplink).get(crate::uplinks_api::list_uplinks),
        )
        .route(
            "/satellites/{id}/gains/proposal",
            get(crate::uplinks_api::proposal),
        )
        .route(
            "/satellites/{id}/predicted-passes",
            get(crate::uplinks_api::predicted_passes),
        )
        .route("/uplinks/decode", post(crate::uplinks_api::decode))
        .route("/uplinks/{id}", get(crate::uplinks_api::get_uplink))
        .route("/uplinks/{id}/approve", post(crate::uplinks_api::approve))
        .route("/uplinks/{id}/sent", post(crate::uplinks_api::mark_sent))
        .route("/uplinks/{id}/cancel", post(crate::uplinks_api::cancel))
        .route("/uplinks/{id}/download", get(crate::uplinks_api::download))
}

#[derive(OpenApi)]
#[openapi(
    info(title = "MagOps API", description = "Mission control for magnetically controlled satellites: satellites, TLEs, ground stations, pass telemetry, reconstruction runs. Every call but /healthz needs `Authorization: Bearer TOKEN` (or the dashboard's session cookie). Errors are application/problem+json."),
    paths(healthz, login, logout, me, create_user, list_users, create_satellite, create_preset, list_satellites, get_satellite, upload_tles, list_tles, upload_pass, list_passes, create_station, list_stations, get_pass, get_telemetry, get_frames, get_raw, create_run, list_runs, get_run, compare_runs, run_plot, list_audit,
        crate::uplinks_api::create_uplink, crate::uplinks_api::list_uplinks, crate::uplinks_api::get_uplink, crate::uplinks_api::approve, crate::uplinks_api::mark_sent,
        crate::uplinks_api::cancel, crate::uplinks_api::download, crate::uplinks_api::decode, crate::uplinks_api::proposal, crate::uplinks_api::predicted_passes),
    components(schemas(Problem, crate::uplinks_api::UplinkIn, crate::uplinks_api::Limits, SatelliteIn, SatelliteOut, StationIn, StationOut, TleOut, UploadOut, FrameReport, RunIn, RunOut, UserIn, LoginIn, db::User, db::Role)),
    modifiers(&BearerAuth)
)]
pub struct ApiDoc;

struct BearerAuth;
impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
        openapi.security = Some(vec![utoipa::openapi::security::SecurityRequirement::new(
            "bearer",
            Vec::<String>::new(),
        )]);
    }
}

/// Reads a JSON body: 415 for another content type, 413 past the limit, 400 naming the line and
/// column of a syntax error, 422 naming the field of a wrong value.
pub fn json_body<T: DeserializeOwned>(
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
    limit: usize,
) -> ApiResult<T> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if !ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .eq_ignore_ascii_case("application/json")
    {
        return Err(ApiError::unsupported(format!(
            "Content-Type must be application/json, not `{ct}`"
        )));
    }
    let bytes = body_bytes(body, limit)?;
    crate::error::from_json(&bytes)
}

fn body_bytes(body: Result<Bytes, BytesRejection>, limit: usize) -> ApiResult<Bytes> {
    body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(limit)
        } else {
            ApiError::bad_request(e.body_text())
        }
    })
}

fn created(location: String, body: Value) -> Response {
    (
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(body),
    )
        .into_response()
}

/// Liveness and database check (no authentication).
#[utoipa::path(get, path = "/healthz", security(()), responses((status = 200, description = "healthy"), (status = 503, description = "the database does not answer")))]
pub async fn healthz(State(s): State<AppState>) -> Response {
    match sqlx::query_scalar::<_, i64>("SELECT 1")
        .fetch_one(&s.pool)
        .await
    {
        Ok(_) => Json(json!({"status": "ok"})).into_response(),
        Err(e) => (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(json!({"status": "unavailable", "detail": e.to_string()})),
        )
            .into_response(),
    }
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginIn {
    /// An API token; the session cookie then stands for it.
    pub token: String,
}

/// Exchanges a token for an HttpOnly, SameSite=Strict session cookie (the dashboard's login).
#[utoipa::path(post, path = "/api/v1/login", security(()), request_body = LoginIn, responses((status = 200, body = db::User), (status = 401, body = Problem)))]
pub async fn login(
    State(s): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let input: LoginIn = json_body(&headers, body, 4096)?;
    let user = db::user_by_token(&s.pool, input.token.trim())
        .await?
        .ok_or_else(|| ApiError::unauthorized("the token is not valid"))?;
    let cookie = db::create_session(&s.pool, &user, 12).await?;
    let set =
        format!("{SESSION_COOKIE}={cookie}; HttpOnly; SameSite=Strict; Path=/; Max-Age=43200");
    Ok(([(header::SET_COOKIE, set)], Json(user)).into_response())
}

/// Ends the session of the cookie sent.
#[utoipa::path(post, path = "/api/v1/logout", responses((status = 204)))]
pub async fn logout(State(s): State<AppState>, headers: HeaderMap) -> ApiResult<Response> {
    let cookie = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| {
            c.trim()
                .strip_prefix(&format!("{SESSION_COOKIE}="))
                .map(String::from)
        });
    if let Some(c) = cookie {
        db::delete_session(&s.pool, &c).await?;
    }
    Ok((
        StatusCode::NO_CONTENT,
        [(
            header::SET_COOKIE,
            format!("{SESSION_COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0"),
        )],
    )
        .into_response())
}

/// The caller.
#[utoipa::path(get, path = "/api/v1/me", responses((status = 200, body = db::User), (status = 401, body = Problem)))]
pub async fn me(caller: Caller) -> Json<db::User> {
    Json(caller.0)
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserIn {
    pub name: String,
    pub role: Role,
}

/// Creates a user (or changes its role) and issues a token, shown only in this answer (admin).
#[utoipa::path(post, path = "/api/v1/users", request_body = UserIn, responses((status = 201, description = "{\"user\", \"token\"}"), (status = 403, body = Problem)))]
pub async fn create_user(
    State(s): State<AppState>,
    caller: Caller,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    caller.require(Role::Admin)?;
    let input: UserIn = json_body(&headers, body, 4096)?;
    let name = input.name.trim();
    if name.is_empty() || name.len() > 64 {
        return Err(ApiError::unprocessable("`name` must be 1–64 characters").field("name"));
    }
    let (user, token) = db::create_token(&s.pool, name, input.role)
        .await
        .map_err(ApiError::internal)?;
    Ok(created(
        format!("/api/v1/users/{}", user.id),
        json!({"user": user, "token": token}),
    ))
}

/// Users and their roles (admin).
#[utoipa::path(get, path = "/api/v1/users", responses((status = 200, body = [db::User])))]
pub async fn list_users(State(s): State<AppState>, caller: Caller) -> ApiResult<Json<Vec<Value>>> {
    caller.require(Role::Admin)?;
    let rows = sqlx::query("SELECT id, name, role, created_at FROM users ORDER BY id")
        .fetch_all(&s.pool)
        .await?;
    Ok(Json(rows.iter().map(|r| json!({"id": r.get::<i64, _>(0), "name": r.get::<String, _>(1), "role": r.get::<String, _>(2), "created_at": r.get::<String, _>(3)})).collect()))
}

/// A satellite as created: the keys of `SAT.json` (unknown keys are kept).
#[derive(Deserialize, Serialize, ToSchema)]
pub struct SatelliteIn {
    pub name: String,
    #[serde(default)]
    pub norad_id: Option<u64>,
    #[serde(default)]
    pub callsign: Option<String>,
    pub inertia_kgm2: [[f64; 3]; 3],
    #[serde(rename = "dipole_max_Am2")]
    pub dipole_max_am2: f64,
    #[serde(default = "d300", rename = "mag_noise_nT")]
    pub mag_noise_nt: f64,
    #[serde(default = "d01")]
    pub gyro_noise_dps: f64,
    /// Current gains on board: `{"k_omega", "k_a"}`.
    #[serde(default)]
    #[schema(value_type = Object)]
    pub gains: Option<Value>,
    /// What uplink packages must respect (σ and value bounds); defaults when absent.
    #[serde(default)]
    pub limits: Option<crate::uplinks_api::Limits>,
}
fn d300() -> f64 {
    300.0
}
fn d01() -> f64 {
    0.1
}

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

impl SatelliteIn {
    /// The estimator's view of the satellite (what runs are told).
    pub fn params(&self) -> Satellite {
        Satellite {
            name: Some(self.name.clone()),
            norad_id: self.norad_id,
            callsign: self.callsign.clone(),
            inertia_kgm2: self.inertia_kgm2,
            dipole_max_am2: self.dipole_max_am2,
            mag_noise_nt: self.mag_noise_nt,
            gyro_noise_dps: self.gyro_noise_dps,
        }
    }
}

/// Validates and stores a satellite with its TLEs in the caller's transaction; returns its id.
pub async fn store_satellite(
    tx: &mut db::Tx<'_>,
    user: i64,
    input: &SatelliteIn,
    tles: &[&str],
) -> ApiResult<i64> {
    if input.name.trim().is_empty() {
        return Err(ApiError::unprocessable("`name` is empty").field("name"));
    }
    let sat = input.params();
    sat.validate()?;
    let id: i64 = sqlx::query_scalar("INSERT INTO satellites (name, norad_id, callsign, params, gains, limits, created_at) VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id")
        .bind(input.name.trim())
        .bind(input.norad_id.map(|n| n as i64))
        .bind(&input.callsign)
        .bind(serde_json::to_string(&sat).map_err(ApiError::internal)?)
        .bind(input.gains.as_ref().map(|g| g.to_string()))
        .bind(input.limits.as_ref().map(|l| serde_json::to_string(l).unwrap_or_default()))
        .bind(now())
        .fetch_one(&mut **tx)
        .await?;
    for t in tles {
        insert_tle(tx, id, &Tle::parse(t)?).await?;
    }
    audit(
        tx,
        Some(user),
        "satellite.create",
        &format!("satellite/{id}"),
        Some(input.name.trim()),
    )
    .await?;
    Ok(id)
}

async fn insert_satellite(
    s: &AppState,
    user: i64,
    input: SatelliteIn,
    tles: &[&str],
) -> ApiResult<Response> {
    let mut tx = db::begin_write(&s.pool).await?;
    let id = store_satellite(&mut tx, user, &input, tles).await?;
    tx.commit().await?;
    let out = satellite_by_id(s, id).await?;
    Ok(created(
        format!("/api/v1/satellites/{id}"),
        serde_json::to_value(out).map_err(ApiError::internal)?,
    ))
}

/// Creates a satellite (operator).
#[utoipa::path(post, path = "/api/v1/satellites", request_body = SatelliteIn, responses((status = 201, body = SatelliteOut), (status = 409, body = Problem), (status = 422, body = Problem)))]
pub async fn create_satellite(
    State(s): State<AppState>,
    caller: Caller,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let input: SatelliteIn = json_body(&headers, body, 65_536)?;
    insert_satellite(&s, user, input, &[]).await
}

/// The built-in presets: SiriusSat-1 and -2 (seed inertia, air-core magnetorquers) with their
/// TLEs of 2019-10-24.
pub fn preset(name: &str) -> Option<(SatelliteIn, &'static str)> {
    let base = |n: &str, norad: u64, call: &str| SatelliteIn {
        name: n.into(),
        norad_id: Some(norad),
        callsign: Some(call.into()),
        inertia_kgm2: [
            [6.9e-3, 0.3e-3, 0.0],
            [0.3e-3, 6.9e-3, 0.0],
            [0.0, 0.0, 2.9e-3],
        ],
        dipole_max_am2: 0.1,
        mag_noise_nt: 300.0,
        gyro_noise_dps: 0.1,
        gains: None,
        limits: None,
    };
    match name {
        "siriussat-1" => Some((base("SIRIUSSAT-1", 43595, "RS13S"), "SIRIUSSAT-1\n1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869")),
        "siriussat-2" => Some((base("SIRIUSSAT-2", 43596, "RS14S"), "SIRIUSSAT-2\n1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876")),
        _ => None,
    }
}

/// Creates SiriusSat-1 or -2 from the built-in preset, with its TLE (operator).
#[utoipa::path(post, path = "/api/v1/satellites/presets/{preset}", params(("preset" = String, Path, description = "siriussat-1 or siriussat-2")), responses((status = 201, body = SatelliteOut), (status = 404, body = Problem), (status = 409, body = Problem)))]
pub async fn create_preset(
    State(s): State<AppState>,
    caller: Caller,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let (input, tle) = preset(&name).ok_or_else(|| {
        ApiError::not_found(&format!("preset `{name}` (siriussat-1, siriussat-2)"))
    })?;
    insert_satellite(&s, user, input, &[tle]).await
}

async fn satellite_by_id(s: &AppState, id: i64) -> ApiResult<SatelliteOut> {
    let r = sqlx::query("SELECT id, name, norad_id, callsign, params, gains, created_at FROM satellites WHERE id = ?").bind(id).fetch_optional(&s.pool).await?.ok_or_else(|| ApiError::not_found(&format!("satellite {id}")))?;
    Ok(SatelliteOut {
        id: r.try_get(0)?,
        name: r.try_get(1)?,
        norad_id: r.try_get(2)?,
        callsign: r.try_get(3)?,
        params: serde_json::from_str(&r.try_get::<String, _>(4)?).unwrap_or(Value::Null),
        gains: r
            .try_get::<Option<String>, _>(5)?
            .and_then(|g| serde_json::from_str(&g).ok()),
        created_at: r.try_get(6)?,
    })
}

/// Satellites.
#[utoipa::path(get, path = "/api/v1/satellites", responses((status = 200, body = [SatelliteOut])))]
pub async fn list_satellites(
    State(s): State<AppState>,
    caller: Caller,
) -> ApiResult<Json<Vec<SatelliteOut>>> {
    caller.require(Role::Viewer)?;
    let ids: Vec<i64> = sqlx::query_scalar("SELECT id FROM satellites ORDER BY id")
        .fetch_all(&s.pool)
        .await?;
    let mut out = Vec::with_capacity(ids.len());
    for id in ids {
        out.push(satellite_by_id(&s, id).await?);
    }
    Ok(Json(out))
}

/// One satellite.
#[utoipa::path(get, path = "/api/v1/satellites/{id}", params(("id" = i64, Path)), responses((status = 200, body = SatelliteOut), (status = 404, body = Problem)))]
pub async fn get_satellite(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<SatelliteOut>> {
    caller.require(Role::Viewer)?;
    Ok(Json(satellite_by_id(&s, id).await?))
}

#[derive(Serialize, ToSchema)]
pub struct TleOut {
    pub id: i64,
    pub name: Option<String>,
    pub line1: String,
    pub line2: String,
    pub epoch_utc: String,
}

async fn insert_tle(tx: &mut db::Tx<'_>, satellite_id: i64, tle: &Tle) -> ApiResult<Option<i64>> {
    let norad: Option<i64> = sqlx::query_scalar("SELECT norad_id FROM satellites WHERE id = ?")
        .bind(satellite_id)
        .fetch_optional(&mut **tx)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("satellite {satellite_id}")))?;
    if let Some(n) = norad {
        if n as u64 != tle.norad_id() {
            return Err(ApiError::unprocessable(format!(
                "the TLE is for NORAD {}, the satellite is NORAD {n}",
                tle.norad_id()
            ))
            .field("tle"));
        }
    }
    let id: Option<i64> = sqlx::query_scalar("INSERT INTO tles (satellite_id, name, line1, line2, epoch_utc, created_at) VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (satellite_id, line1, line2) DO NOTHING RETURNING id")
        .bind(satellite_id)
        .bind(&tle.name)
        .bind(&tle.line1)
        .bind(&tle.line2)
        .bind(estimator::time::format_utc(&tle.epoch()))
        .bind(now())
        .fetch_optional(&mut **tx)
        .await?;
    Ok(id)
}

/// Adds one or many TLEs (2- or 3-line sets back to back, text/plain); checksums verified, all
/// or none stored, duplicates ignored (operator).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path)), request_body(content = String, content_type = "text/plain"), responses((status = 201, description = "{\"added\", \"ids\"}"), (status = 422, body = Problem)))]
pub async fn upload_tles(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let bytes = body_bytes(body, s.config.max_body_bytes)?;
    let text = ingest::utf8(&bytes)?;
    let tles = Tle::parse_many(text)?;
    let mut tx = db::begin_write(&s.pool).await?;
    let mut ids = Vec::new();
    for t in &tles {
        if let Some(i) = insert_tle(&mut tx, id, t).await? {
            ids.push(i);
        }
    }
    audit(
        &mut tx,
        Some(user),
        "tle.upload",
        &format!("satellite/{id}"),
        Some(&format!("{} new of {}", ids.len(), tles.len())),
    )
    .await?;
    tx.commit().await?;
    Ok(created(
        format!("/api/v1/satellites/{id}/tles"),
        json!({"added": ids.len(), "received": tles.len(), "ids": ids}),
    ))
}

/// The satellite's TLE history, newest epoch first.
#[utoipa::path(get, path = "/api/v1/satellites/{id}/tles", params(("id" = i64, Path)), responses((status = 200, body = [TleOut])))]
pub async fn list_tles(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Vec<TleOut>>> {
    caller.require(Role::Viewer)?;
    satellite_by_id(&s, id).await?;
    let rows = sqlx::query("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE satellite_id = ? ORDER BY epoch_utc DESC").bind(id).fetch_all(&s.pool).await?;
    Ok(Json(
        rows.iter()
            .map(|r| TleOut {
                id: r.get(0),
                name: r.get(1),
                line1: r.get(2),
                line2: r.get(3),
                epoch_utc: r.get(4),
            })
            .collect(),
    ))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StationIn {
    pub name: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub alt_m: f64,
    #[serde(default)]
    pub min_elevation_deg: f64,
    #[serde(default)]
    pub callsign: Option<String>,
}

#[derive(Serialize, ToSchema)]
pub struct StationOut {
    pub id: i64,
    pub name: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub min_elevation_deg: f64,
    pub callsign: Option<String>,
}

/// Creates a ground station (operator).
#[utoipa::path(post, path = "/api/v1/stations", request_body = StationIn, responses((status = 201, body = StationOut), (status = 422, body = Problem)))]
pub async fn create_station(
    State(s): State<AppState>,
    caller: Caller,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let i: StationIn = json_body(&headers, body, 4096)?;
    for (field, v, lo, hi) in [
        ("lat_deg", i.lat_deg, -90.0, 90.0),
        ("lon_deg", i.lon_deg, -180.0, 360.0),
        ("alt_m", i.alt_m, -500.0, 10_000.0),
        ("min_elevation_deg", i.min_elevation_deg, -5.0, 90.0),
    ] {
        if !(v.is_finite() && (lo..=hi).contains(&v)) {
            return Err(
                ApiError::unprocessable(format!("`{field}` {v} is outside {lo}..{hi}"))
                    .field(field),
            );
        }
    }
    if i.name.trim().is_empty() {
        return Err(ApiError::unprocessable("`name` is empty").field("name"));
    }
    let mut tx = db::begin_write(&s.pool).await?;
    let id: i64 = sqlx::query_scalar("INSERT INTO stations (name, lat_deg, lon_deg, alt_m, min_elevation_deg, callsign, created_at) VALUES (?, ?, ?, ?, ?, ?, ?) RETURNING id")
        .bind(i.name.trim())
        .bind(i.lat_deg)
        .bind(i.lon_deg)
        .bind(i.alt_m)
        .bind(i.min_elevation_deg)
        .bind(&i.callsign)
        .bind(now())
        .fetch_one(&mut *tx)
        .await?;
    audit(
        &mut tx,
        Some(user),
        "station.create",
        &format!("station/{id}"),
        Some(i.name.trim()),
    )
    .await?;
    tx.commit().await?;
    Ok(created(
        format!("/api/v1/stations/{id}"),
        json!({"id": id, "name": i.name.trim(), "lat_deg": i.lat_deg, "lon_deg": i.lon_deg, "alt_m": i.alt_m, "min_elevation_deg": i.min_elevation_deg, "callsign": i.callsign}),
    ))
}

/// Ground stations.
#[utoipa::path(get, path = "/api/v1/stations", responses((status = 200, body = [StationOut])))]
pub async fn list_stations(
    State(s): State<AppState>,
    caller: Caller,
) -> ApiResult<Json<Vec<StationOut>>> {
    caller.require(Role::Viewer)?;
    let rows = sqlx::query("SELECT id, name, lat_deg, lon_deg, alt_m, min_elevation_deg, callsign FROM stations ORDER BY id").fetch_all(&s.pool).await?;
    Ok(Json(
        rows.iter()
            .map(|r| StationOut {
                id: r.get(0),
                name: r.get(1),
                lat_deg: r.get(2),
                lon_deg: r.get(3),
                alt_m: r.get(4),
                min_elevation_deg: r.get(5),
                callsign: r.get(6),
            })
            .collect(),
    ))
}

#[derive(Deserialize, IntoParams)]
pub struct UploadQuery {
    /// For application/octet-stream: ax25-hex, kiss or satnogs.
    pub format: Option<String>,
    /// The receiving ground station.
    pub station_id: Option<i64>,
}

#[derive(Serialize, ToSchema)]
pub struct UploadOut {
    pub id: i64,
    pub samples: usize,
    pub format: String,
    /// Per-frame outcome of a raw-frame upload.
    pub frames: Vec<FrameReport>,
    /// The run queued for the pass, if it has samples and the satellite has a TLE.
    pub run_id: Option<i64>,
    pub warnings: Vec<String>,
}

/// Uploads one pass's telemetry: `text/csv`, `application/json`, or `application/octet-stream`
/// with `?format=ax25-hex|kiss|satnogs`. Stored whole in one transaction (raw body verbatim) or
/// refused whole; a reconstruction run is queued (operator).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/passes", params(("id" = i64, Path), UploadQuery), request_body(content = String, description = "telemetry"), responses((status = 201, body = UploadOut), (status = 413, body = Problem), (status = 415, body = Problem), (status = 422, body = Problem)))]
pub async fn upload_pass(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let bytes = body_bytes(body, s.config.max_body_bytes)?;
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    satellite_by_id(&s, id).await?;
    // Parsing is CPU work: off the async runtime.
    let (ct, fmt, body_copy) = (content_type.clone(), q.format.clone(), bytes.clone());
    let parsed =
        tokio::task::spawn_blocking(move || ingest::parse_upload(&ct, fmt.as_deref(), &body_copy))
            .await
            .map_err(ApiError::internal)??;
    let mut tx = db::begin_write(&s.pool).await?;
    let pass_id = ingest::store_pass(
        &mut tx,
        id,
        q.station_id,
        user,
        &content_type,
        &bytes,
        &parsed,
    )
    .await?;
    let mut warnings = Vec::new();
    let run_id = if parsed.telemetry.samples.is_empty() {
        warnings.push("no magnetometer samples: nothing to reconstruct".to_string());
        None
    } else {
        match worker::create_run(&mut tx, pass_id, None, Options::default(), Some(user)).await {
            Ok(r) => Some(r),
            Err(e) if e.status == StatusCode::CONFLICT => {
                warnings.push(e.0.detail);
                None
            }
            Err(e) => return Err(e),
        }
    };
    tx.commit().await?;
    if run_id.is_some() {
        s.notify.notify_waiters();
    }
    let out = UploadOut {
        id: pass_id,
        samples: parsed.telemetry.samples.len(),
        format: parsed.format.into(),
        frames: parsed.frames,
        run_id,
        warnings,
    };
    Ok(created(
        format!("/api/v1/passes/{pass_id}"),
        serde_json::to_value(out).map_err(ApiError::internal)?,
    ))
}

async fn pass_json(s: &AppState, id: i64) -> ApiResult<Value> {
    let r = sqlx::query("SELECT id, satellite_id, station_id, format, start_utc, end_utc, samples, has_gyro, has_dipole, extra_columns, created_at FROM passes WHERE id = ?")
        .bind(id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {id}")))?;
    let kinds = sqlx::query("SELECT kind, count(*) FROM frames WHERE pass_id = ? GROUP BY kind")
        .bind(id)
        .fetch_all(&s.pool)
        .await?;
    let latest: Option<(i64, String)> =
        sqlx::query_as("SELECT id, status FROM runs WHERE pass_id = ? ORDER BY id DESC LIMIT 1")
            .bind(id)
            .fetch_optional(&s.pool)
            .await?;
    Ok(json!({
        "id": r.get::<i64, _>(0), "satellite_id": r.get::<i64, _>(1), "station_id": r.get::<Option<i64>, _>(2),
        "format": r.get::<String, _>(3), "start_utc": r.get::<Option<String>, _>(4), "end_utc": r.get::<Option<String>, _>(5),
        "samples": r.get::<i64, _>(6), "has_gyro": r.get::<bool, _>(7), "has_dipole": r.get::<bool, _>(8),
        "extra_columns": serde_json::from_str::<Value>(&r.get::<String, _>(9)).unwrap_or(Value::Null), "created_at": r.get::<String, _>(10),
        "frames": kinds.iter().map(|k| (k.get::<String, _>(0), json!(k.get::<i64, _>(1)))).collect::<serde_json::Map<_, _>>(),
        "latest_run": latest.map(|(id, status)| json!({"id": id, "status": status})),
    }))
}

/// A pass: its span, sample count, frames by kind and latest run.
#[utoipa::path(get, path = "/api/v1/passes/{id}", params(("id" = i64, Path)), responses((status = 200, description = "the pass"), (status = 404, body = Problem)))]
pub async fn get_pass(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    caller.require(Role::Viewer)?;
    Ok(Json(pass_json(&s, id).await?))
}

/// The satellite's passes, newest first.
#[utoipa::path(get, path = "/api/v1/satellites/{id}/passes", params(("id" = i64, Path)), responses((status = 200, description = "passes")))]
pub async fn list_passes(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Vec<Value>>> {
    caller.require(Role::Viewer)?;
    satellite_by_id(&s, id).await?;
    let ids: Vec<i64> = sqlx::query_scalar(
        "SELECT id FROM passes WHERE satellite_id = ? ORDER BY id DESC LIMIT 500",
    )
    .bind(id)
    .fetch_all(&s.pool)
    .await?;
    let mut out = Vec::new();
    for p in ids {
        out.push(pass_json(&s, p).await?);
    }
    Ok(Json(out))
}

#[derive(Deserialize, IntoParams)]
pub struct TelemetryQuery {
    /// `csv` for the CSV without an Accept header (links in a browser).
    pub format: Option<String>,
}

/// The parsed samples: CSV (CONVENTIONS.md) with `Accept: text/csv` or `?format=csv`, otherwise
/// the JSON format.
#[utoipa::path(get, path = "/api/v1/passes/{id}/telemetry", params(("id" = i64, Path), TelemetryQuery), responses((status = 200, description = "text/csv or application/json"), (status = 404, body = Problem)))]
pub async fn get_telemetry(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<TelemetryQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    caller.require(Role::Viewer)?;
    let t = ingest::load_telemetry(&s.pool, id).await?;
    let accept = headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    if accept.contains("text/csv") || q.format.as_deref() == Some("csv") {
        return Ok((
            [(header::CONTENT_TYPE, "text/csv; charset=utf-8")],
            t.to_csv(),
        )
            .into_response());
    }
    let samples: Vec<Value> = t
        .samples
        .iter()
        .map(|x| {
            let mut o =
                json!({"time_utc": estimator::time::format_utc(&x.time), "mag_nT": x.mag_nt});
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
        })
        .collect();
    Ok(Json(json!({"extra_columns": t.extra_columns, "samples": samples})).into_response())
}

/// Every frame of a raw-frame upload with its decoded fields (housekeeping included) or error.
#[utoipa::path(get, path = "/api/v1/passes/{id}/frames", params(("id" = i64, Path)), responses((status = 200, description = "frames")))]
pub async fn get_frames(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Vec<Value>>> {
    caller.require(Role::Viewer)?;
    pass_json(&s, id).await?;
    let rows = sqlx::query("SELECT idx, received_utc, kind, error, decoded, raw FROM frames WHERE pass_id = ? ORDER BY idx").bind(id).fetch_all(&s.pool).await?;
    Ok(Json(
        rows.iter()
            .map(|r| {
                json!({"index": r.get::<i64, _>(0), "received_utc": r.get::<Option<String>, _>(1), "kind": r.get::<String, _>(2), "error": r.get::<Option<String>, _>(3),
                "decoded": r.get::<Option<String>, _>(4).and_then(|d| serde_json::from_str::<Value>(&d).ok()), "hex": hex::encode(r.get::<Vec<u8>, _>(5))})
            })
            .collect(),
    ))
}

/// The upload exactly as it was received.
#[utoipa::path(get, path = "/api/v1/passes/{id}/raw", params(("id" = i64, Path)), responses((status = 200, description = "the original body")))]
pub async fn get_raw(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Response> {
    caller.require(Role::Viewer)?;
    let r = sqlx::query("SELECT content_type, body, sha256 FROM uploads WHERE pass_id = ?")
        .bind(id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {id}")))?;
    let ct: String = r.get(0);
    let body: Vec<u8> = r.get(1);
    let sha: String = r.get(2);
    Ok((
        [
            (header::CONTENT_TYPE, ct),
            (header::ETAG, format!("\"{sha}\"")),
        ],
        body,
    )
        .into_response())
}

#[derive(Deserialize, ToSchema, Default)]
#[serde(deny_unknown_fields)]
pub struct RunIn {
    /// The TLE to use; by default the satellite's TLE nearest the pass start.
    #[serde(default)]
    pub tle_id: Option<i64>,
    /// Estimator options (full_calibration, estimate_residual_dipole, estimate_inertia,
    /// estimate_coupling, attitude_starts in 1..=72).
    #[serde(default)]
    #[schema(value_type = Object)]
    pub options: Option<Options>,
}

#[derive(Serialize, ToSchema)]
pub struct RunOut {
    pub id: i64,
    pub pass_id: i64,
    pub tle_id: i64,
    /// queued, running, succeeded or failed.
    pub status: String,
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

/// Queues a reconstruction run of the pass (another TLE, other options, or a rerun after an
/// estimator upgrade) (operator).
#[utoipa::path(post, path = "/api/v1/passes/{id}/runs", params(("id" = i64, Path)), request_body = RunIn, responses((status = 202, body = RunOut), (status = 404, body = Problem), (status = 409, body = Problem)))]
pub async fn create_run(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let bytes = body_bytes(body, 65_536)?;
    let input: RunIn = if bytes.is_empty() {
        RunIn::default()
    } else {
        json_body(&headers, Ok(bytes), 65_536)?
    };
    if let Some(o) = &input.options {
        o.validate()
            .map_err(|e| ApiError::unprocessable(e.to_string()).field("options.attitude_starts"))?;
    }
    let mut tx = db::begin_write(&s.pool).await?;
    let run = worker::create_run(
        &mut tx,
        id,
        input.tle_id,
        input.options.unwrap_or_default(),
        Some(user),
    )
    .await?;
    tx.commit().await?;
    s.notify.notify_waiters();
    let out = run_by_id(&s, run, false).await?;
    Ok((
        StatusCode::ACCEPTED,
        [(header::LOCATION, format!("/api/v1/runs/{run}"))],
        Json(out),
    )
        .into_response())
}

pub async fn run_by_id(s: &AppState, id: i64, with_result: bool) -> ApiResult<RunOut> {
    let r = sqlx::query("SELECT id, pass_id, tle_id, status, progress, attempts, error, result, params, estimator_version, created_at, started_at, finished_at FROM runs WHERE id = ?")
        .bind(id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))?;
    let result: Option<String> = r.get(7);
    Ok(RunOut {
        id: r.get(0),
        pass_id: r.get(1),
        tle_id: r.get(2),
        status: r.get(3),
        progress: r.get(4),
        attempts: r.get(5),
        error: r.get(6),
        result: if with_result {
            result.and_then(|x| serde_json::from_str(&x).ok())
        } else {
            None
        },
        params: serde_json::from_str(&r.get::<String, _>(8)).unwrap_or(Value::Null),
        estimator_version: r.get(9),
        created_at: r.get(10),
        started_at: r.get(11),
        finished_at: r.get(12),
    })
}

/// A run with its status, progress and, once it succeeded, the result document.
#[utoipa::path(get, path = "/api/v1/runs/{id}", params(("id" = i64, Path)), responses((status = 200, body = RunOut), (status = 404, body = Problem)))]
pub async fn get_run(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<RunOut>> {
    caller.require(Role::Viewer)?;
    Ok(Json(run_by_id(&s, id, true).await?))
}

/// The runs of a pass, newest first (without their result documents).
#[utoipa::path(get, path = "/api/v1/passes/{id}/runs", params(("id" = i64, Path)), responses((status = 200, body = [RunOut])))]
pub async fn list_runs(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Vec<RunOut>>> {
    caller.require(Role::Viewer)?;
    pass_json(&s, id).await?;
    let ids: Vec<i64> =
        sqlx::query_scalar("SELECT id FROM runs WHERE pass_id = ? ORDER BY id DESC")
            .bind(id)
            .fetch_all(&s.pool)
            .await?;
    let mut out = Vec::new();
    for r in ids {
        out.push(run_by_id(&s, r, false).await?);
    }
    Ok(Json(out))
}

#[derive(Deserialize, IntoParams)]
pub struct CompareQuery {
    pub a: i64,
    pub b: i64,
}

/// A JSON array of three numbers.
pub(crate) fn vec3(v: &Value) -> Option<[f64; 3]> {
    let a = v.as_array()?;
    Some([
        a.first()?.as_f64()?,
        a.get(1)?.as_f64()?,
        a.get(2)?.as_f64()?,
    ])
}

/// Two runs side by side: the differences of their estimates (b − a) with the combined σ and
/// the difference in σ units.
#[utoipa::path(get, path = "/api/v1/runs/compare", params(CompareQuery), responses((status = 200, description = "differences"), (status = 409, body = Problem)))]
pub async fn compare_runs(
    State(s): State<AppState>,
    caller: Caller,
    Query(q): Query<CompareQuery>,
) -> ApiResult<Json<Value>> {
    caller.require(Role::Viewer)?;
    let (a, b) = (
        run_by_id(&s, q.a, true).await?,
        run_by_id(&s, q.b, true).await?,
    );
    let (Some(ra), Some(rb)) = (&a.result, &b.result) else {
        return Err(ApiError::conflict(
            "both runs must have succeeded to be compared",
        ));
    };
    let mut out = serde_json::Map::new();
    for (name, value, sigma) in [
        (
            "calibration.mag_bias_nT",
            "/calibration/mag_bias_nT",
            "/calibration/mag_bias_sigma_nT",
        ),
        (
            "batch.mag_bias_nT",
            "/batch/mag_bias_nT",
            "/batch/mag_bias_sigma_nT",
        ),
        (
            "batch.initial_omega_abs_dps",
            "/batch/initial_omega_abs_dps",
            "/batch/initial_omega_sigma_dps",
        ),
        ("gyro_bias_dps", "/gyro_bias_dps", "/gyro_bias_sigma_dps"),
        (
            "ekf.final_mag_bias_nT",
            "/ekf/final_mag_bias_nT",
            "/ekf/final_mag_bias_sigma_nT",
        ),
    ] {
        let get = |r: &Value, p: &str| r.pointer(p).and_then(vec3);
        if let (Some(va), Some(vb), Some(sa), Some(sb)) = (
            get(ra, value),
            get(rb, value),
            get(ra, sigma),
            get(rb, sigma),
        ) {
            let diff: Vec<f64> = (0..3).map(|i| vb[i] - va[i]).collect();
            let sig: Vec<f64> = (0..3)
                .map(|i| (sa[i] * sa[i] + sb[i] * sb[i]).sqrt())
                .collect();
            let z: Vec<f64> = (0..3)
                .map(|i| {
                    if sig[i] > 0.0 {
                        diff[i] / sig[i]
                    } else {
                        f64::NAN
                    }
                })
                .collect();
            out.insert(
                name.into(),
                json!({"a": va, "b": vb, "difference": diff, "sigma": sig, "z": z}),
            );
        }
    }
    for (name, p) in [
        ("batch.residual_rms_nT", "/batch/residual_rms_nT"),
        ("batch.attitude_sigma_deg", "/batch/attitude_sigma_deg"),
    ] {
        if let (Some(x), Some(y)) = (
            ra.pointer(p).and_then(Value::as_f64),
            rb.pointer(p).and_then(Value::as_f64),
        ) {
            out.insert(name.into(), json!({"a": x, "b": y, "difference": y - x}));
        }
    }
    // Attitude difference over the common samples.
    if let (Some(qa), Some(qb)) = (
        ra.pointer("/series/batch_q").and_then(Value::as_array),
        rb.pointer("/series/batch_q").and_then(Value::as_array),
    ) {
        let angles: Vec<f64> = qa
            .iter()
            .zip(qb)
            .filter_map(|(x, y)| {
                let x: Vec<f64> = x.as_array()?.iter().filter_map(Value::as_f64).collect();
                let y: Vec<f64> = y.as_array()?.iter().filter_map(Value::as_f64).collect();
                let dot: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
                Some(2.0 * dot.abs().min(1.0).acos().to_degrees())
            })
            .collect();
        if !angles.is_empty() {
            let rms = (angles.iter().map(|a| a * a).sum::<f64>() / angles.len() as f64).sqrt();
            out.insert(
                "batch.attitude_difference_deg".into(),
                json!({"rms": rms, "max": angles.iter().cloned().fold(0.0, f64::max)}),
            );
        }
    }
    Ok(Json(
        json!({"a": {"id": a.id, "params": a.params, "estimator_version": a.estimator_version}, "b": {"id": b.id, "params": b.params, "estimator_version": b.estimator_version}, "differences": out}),
    ))
}

#[derive(Deserialize, IntoParams)]
pub struct AuditQuery {
    /// Only entries after this id (for paging).
    pub after: Option<i64>,
    pub limit: Option<i64>,
    /// Only entries about this object, e.g. `uplink/3`.
    pub object: Option<String>,
}

/// The audit log: who did what, when.
#[utoipa::path(get, path = "/api/v1/audit", params(AuditQuery), responses((status = 200, description = "entries, oldest first")))]
pub async fn list_audit(
    State(s): State<AppState>,
    caller: Caller,
    Query(q): Query<AuditQuery>,
) -> ApiResult<Json<Vec<Value>>> {
    caller.require(Role::Viewer)?;
    let rows = sqlx::query("SELECT a.id, a.at, u.name, a.action, a.object, a.detail FROM audit a LEFT JOIN users u ON u.id = a.user_id WHERE a.id > ? AND (?2 IS NULL OR a.object = ?2) ORDER BY a.id LIMIT ?3")
        .bind(q.after.unwrap_or(0))
        .bind(q.object.clone())
        .bind(q.limit.unwrap_or(200).clamp(1, 1000))
        .fetch_all(&s.pool)
        .await?;
    Ok(Json(rows.iter().map(|r| json!({"id": r.get::<i64, _>(0), "at": r.get::<String, _>(1), "user": r.get::<Option<String>, _>(2), "action": r.get::<String, _>(3), "object": r.get::<String, _>(4), "detail": r.get::<Option<String>, _>(5)})).collect()))
}

#[derive(Deserialize, IntoParams)]
pub struct PlotQuery {
    /// Window start [s from the pass start].
    pub from_s: Option<f64>,
    /// Window end [s from the pass start].
    pub to_s: Option<f64>,
    pub width: Option<u32>,
    pub height: Option<u32>,
}

/// A plot of a succeeded run as SVG: `field_magnitude`, `field_components`, `unit_vectors`, `residuals`,
/// `quaternion`, `angular_velocity`, `ekf_bias` (±3σ) or `attitude_sigma`, e.g.
/// `/api/v1/runs/2/plots/ekf_bias.svg?from_s=600&to_s=1200`.
#[utoipa::path(get, path = "/api/v1/runs/{id}/plots/{file}", params(("id" = i64, Path), ("file" = String, Path, description = "NAME.svg"), PlotQuery), responses((status = 200, description = "image/svg+xml"), (status = 404, body = Problem), (status = 409, body = Problem)))]
pub async fn run_plot(
    State(s): State<AppState>,
    caller: Caller,
    Path((id, file)): Path<(i64, String)>,
    Query(q): Query<PlotQuery>,
) -> ApiResult<Response> {
    caller.require(Role::Viewer)?;
    let name = file
        .strip_suffix(".svg")
        .ok_or_else(|| ApiError::not_found(&format!("plot `{file}` (NAME.svg)")))?
        .to_string();
    if !crate::plots::NAMES.contains(&name.as_str()) {
        return Err(ApiError::not_found(&format!(
            "plot `{name}` ({})",
            crate::plots::NAMES.join(", ")
        )));
    }
    let run = run_by_id(&s, id, true).await?;
    let result = run.result.ok_or_else(|| {
        ApiError::conflict(format!("run {id} is {}: no result to plot", run.status))
    })?;
    let telemetry = ingest::load_telemetry(&s.pool, run.pass_id).await?;
    let size = (
        q.width.unwrap_or(900).clamp(200, 4000),
        q.height.unwrap_or(420).clamp(150, 3000),
    );
    let svg = tokio::task::spawn_blocking(move || {
        crate::plots::render(&name, &result, &telemetry, (q.from_s, q.to_s), size)
    })
    .await
    .map_err(ApiError::internal)?
    .ok_or_else(|| ApiError::internal("plot rendering failed"))?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            (header::CACHE_CONTROL, "private, max-age=60"),
        ],
        svg,
    )
        .into_response())
}
