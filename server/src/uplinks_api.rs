//! Uplink packages over the API: build from a run (proposed or edited gains), two-person
//! approval, sending, cancelling, downloads, decoding — every action in the audit log.
use crate::api::vec3;
use crate::auth::Caller;
use crate::db::{audit, now, Role};
use crate::error::{ApiError, ApiResult, Problem};
use crate::uplink::{self, Fields};
use crate::AppState;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sqlx::Row;
use utoipa::{IntoParams, ToSchema};

/// What an uplink must respect for a satellite (`limits` of the satellite; these defaults
/// otherwise).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    #[serde(default = "d100", rename = "max_mag_bias_sigma_nT")]
    pub max_mag_bias_sigma_nt: f64,
    #[serde(default = "d005")]
    pub max_gyro_bias_sigma_dps: f64,
    #[serde(default = "d1e6")]
    pub max_k_omega: f64,
    #[serde(default = "d1e4")]
    pub max_k_a: f64,
    #[serde(default = "d2e4", rename = "max_mag_bias_nT")]
    pub max_mag_bias_nt: f64,
    #[serde(default = "d20")]
    pub max_gyro_bias_dps: f64,
}
fn d100() -> f64 {
    100.0
}
fn d005() -> f64 {
    0.05
}
fn d1e6() -> f64 {
    1e6
}
fn d1e4() -> f64 {
    1e4
}
fn d2e4() -> f64 {
    2e4
}
fn d20() -> f64 {
    20.0
}
impl Default for Limits {
    fn default() -> Self {
        serde_json::from_str("{}").expect("defaults")
    }
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UplinkIn {
    pub run_id: i64,
    /// Gains to send; both absent: the gain design's proposal.
    #[serde(default)]
    pub k_omega: Option<f64>,
    #[serde(default)]
    pub k_a: Option<f64>,
    /// Validity window from now [h] (default 24).
    #[serde(default)]
    pub valid_hours: Option<f64>,
    /// The station whose callsign sends it (default: the first with a callsign).
    #[serde(default)]
    pub station_id: Option<i64>,
}

fn utc(unix: u32) -> String {
    chrono::DateTime::from_timestamp(i64::from(unix), 0)
        .map(|t| estimator::time::format_utc(&t))
        .unwrap_or_default()
}

/// The fields in physical units, for people.
pub fn physical(f: &Fields) -> Value {
    json!({
        "version": f.version, "norad_id": f.norad_id, "sequence": f.sequence,
        "created_utc": utc(f.created_unix_s), "valid_from_utc": utc(f.valid_from_unix_s), "valid_until_utc": utc(f.valid_until_unix_s),
        "k_omega": f.k_omega, "k_a": f.k_a,
        "mag_bias_nT": f.mag_bias_nt, "gyro_bias_dps": f.gyro_bias_mdps.map(|v| f64::from(v) / 1000.0),
    })
}

async fn uplink_json(s: &AppState, id: i64) -> ApiResult<Value> {
    let r = sqlx::query(
        "SELECT u.id, u.satellite_id, u.run_id, u.sequence, u.state, u.package, u.station_call, u.satellite_call, u.design, c.name, u.created_at, a.name, u.approved_at, x.name, u.sent_at, u.cancelled_at
         FROM uplinks u JOIN users c ON c.id = u.created_by LEFT JOIN users a ON a.id = u.approved_by LEFT JOIN users x ON x.id = u.sent_by WHERE u.id = ?",
    )
    .bind(id)
    .fetch_optional(&s.pool)
    .await?
    .ok_or_else(|| ApiError::not_found(&format!("uplink {id}")))?;
    let package: Vec<u8> = r.get(5);
    let fields = Fields::decode(&package).map_err(ApiError::internal)?;
    let (station, sat): (String, String) = (r.get(6), r.get(7));
    let frame = uplink::ax25_frame(&sat, &station, &package);
    Ok(json!({
        "id": r.get::<i64, _>(0), "satellite_id": r.get::<i64, _>(1), "run_id": r.get::<i64, _>(2), "sequence": r.get::<i64, _>(3),
        "state": r.get::<String, _>(4), "fields": physical(&fields), "encoded": fields,
        "hex": hex::encode_upper(&package), "ax25_hex": hex::encode_upper(uplink::with_fcs(&frame)), "kiss_hex": hex::encode_upper(uplink::kiss(&frame)),
        "source": station, "destination": sat,
        "design": r.get::<Option<String>, _>(8).and_then(|d| serde_json::from_str::<Value>(&d).ok()),
        "created_by": r.get::<String, _>(9), "created_at": r.get::<String, _>(10),
        "approved_by": r.get::<Option<String>, _>(11), "approved_at": r.get::<Option<String>, _>(12),
        "sent_by": r.get::<Option<String>, _>(13), "sent_at": r.get::<Option<String>, _>(14), "cancelled_at": r.get::<Option<String>, _>(15),
    }))
}

/// Runs the gain design for a satellite and run (CPU work, off the runtime).
async fn design(
    s: &AppState,
    sat_id: i64,
    run_id: i64,
) -> ApiResult<estimator::control::GainFigures> {
    let r = sqlx::query("SELECT r.result, t.name, t.line1, t.line2, p.start_utc, sat.params FROM runs r JOIN tles t ON t.id = r.tle_id JOIN passes p ON p.id = r.pass_id JOIN satellites sat ON sat.id = p.satellite_id WHERE r.id = ? AND p.satellite_id = ?")
        .bind(run_id)
        .bind(sat_id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::unprocessable(format!("run {run_id} is not a run of satellite {sat_id}")).field("run_id"))?;
    let result: Value = r
        .get::<Option<String>, _>(0)
        .and_then(|x| serde_json::from_str(&x).ok())
        .ok_or_else(|| {
            ApiError::unprocessable(format!("run {run_id} has no result")).field("run_id")
        })?;
    let tle = estimator::orbit::Tle::parse(&format!(
        "{}\n{}\n{}",
        r.get::<Option<String>, _>(1).unwrap_or_default(),
        r.get::<String, _>(2),
        r.get::<String, _>(3)
    ))?;
    let start = estimator::time::parse_utc(&r.get::<String, _>(4)).map_err(ApiError::internal)?;
    let sat: estimator::pipeline::Satellite =
        serde_json::from_str(&r.get::<String, _>(5)).map_err(ApiError::internal)?;
    let mut spec = estimator::control::DesignSpec::new(
        nalgebra::Matrix3::from_fn(|i, j| sat.inertia_kgm2[i][j]),
        sat.dipole_max_am2,
    );
    spec.mag_noise_nt = sat.mag_noise_nt;
    if let Some(sig) = result
        .pointer("/uplink/mag_bias_sigma_nT")
        .or_else(|| result.pointer("/ekf/final_mag_bias_sigma_nT"))
        .and_then(vec3)
    {
        spec.residual_bias_sigma_nt = sig.iter().cloned().fold(0.0, f64::max);
    }
    if let Some(sig) = result.pointer("/gyro_bias_sigma_dps").and_then(vec3) {
        spec.residual_gyro_bias_sigma_dps = sig.iter().cloned().fold(0.0, f64::max);
    }
    tokio::task::spawn_blocking(
        move || -> estimator::Result<estimator::control::GainFigures> {
            let env = estimator::environment::OrbitEnvironment::new(tle, start)?;
            let table =
                estimator::environment::SampledEnvironment::new(&env, spec.duration_s + 10.0, 5.0)?;
            let w = estimator::environment::Environment::at(&env, 0.0)?.w_orb_rad_s;
            Ok(estimator::control::design_gains(&table, w, &spec)?.0)
        },
    )
    .await
    .map_err(ApiError::internal)?
    .map_err(ApiError::from)
}

/// Builds a draft uplink package from a succeeded, converged run (operator). The bias is the
/// run's `uplink` choice (the batch's, or the filter's after a bias step). Refused (422, with
/// every reason in `reasons`) when the run did not converge, its bias estimates disagree, a
/// bias step was found in the last 10 minutes, its residual is above 1.5× the magnetometer
/// noise, a bias σ is above the satellite's limit, or a value is out of bounds. Without gains, the gain design's proposal is used (a few seconds).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/uplinks", params(("id" = i64, Path)), request_body = UplinkIn, responses((status = 201, description = "the draft"), (status = 422, body = Problem)))]
pub async fn create_uplink(
    State(s): State<AppState>,
    caller: Caller,
    Path(sat_id): Path<i64>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let input: UplinkIn = crate::api::json_body(&headers, body, 65_536)?;
    let sat = sqlx::query("SELECT norad_id, callsign, limits FROM satellites WHERE id = ?")
        .bind(sat_id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("satellite {sat_id}")))?;
    let norad: Option<i64> = sat.get(0);
    let norad = norad.ok_or_else(|| {
        ApiError::unprocessable("the satellite has no NORAD id").field("norad_id")
    })?;
    let sat_call: String = sat.get::<Option<String>, _>(1).ok_or_else(|| {
        ApiError::unprocessable("the satellite has no callsign to address").field("callsign")
    })?;
    let limits: Limits = sat
        .get::<Option<String>, _>(2)
        .and_then(|l| serde_json::from_str(&l).ok())
        .unwrap_or_default();
    let run = sqlx::query("SELECT r.status, r.result FROM runs r JOIN passes p ON p.id = r.pass_id WHERE r.id = ? AND p.satellite_id = ?")
        .bind(input.run_id)
        .bind(sat_id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::unprocessable(format!("run {} is not a run of satellite {sat_id}", input.run_id)).field("run_id"))?;
    let status: String = run.get(0);
    if status != "succeeded" {
        return Err(ApiError::unprocessable(format!(
            "run {} is {status}, not succeeded",
            input.run_id
        ))
        .field("run_id"));
    }
    let result: Value = run
        .get::<Option<String>, _>(1)
        .and_then(|x| serde_json::from_str(&x).ok())
        .ok_or_else(|| ApiError::internal("succeeded run without result"))?;
    if result.pointer("/batch/converged") != Some(&Value::Bool(true)) {
        return Err(ApiError::unprocessable(format!(
            "run {} did not converge ({})",
            input.run_id,
            result
                .pointer("/batch/termination")
                .and_then(Value::as_str)
                .unwrap_or("?")
        ))
        .field("run_id"));
    }
    // The gate: the estimates must agree, no bias step may be fresh, and the model must
    // explain the data; the estimator says which of these fail (docs/result.md, `uplink`).
    let Some(gate) = result
        .get("uplink")
        .filter(|_| result.get("consistency").is_some())
    else {
        return Err(ApiError::unprocessable(format!(
            "run {} predates the consistency checks ({}); rerun it",
            input.run_id,
            result
                .pointer("/estimator_version")
                .and_then(Value::as_str)
                .unwrap_or("?")
        ))
        .field("run_id"));
    };
    let refusals: Vec<String> = gate
        .get("refusals")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    if !refusals.is_empty() {
        return Err(ApiError::unprocessable(format!(
            "run {} cannot give an uplink: {}",
            input.run_id,
            refusals.join("; ")
        ))
        .field("run_id")
        .reasons(refusals));
    }
    let bias_source = gate
        .get("source")
        .and_then(Value::as_str)
        .unwrap_or("?")
        .to_string();
    let bias = gate
        .get("mag_bias_nT")
        .and_then(vec3)
        .ok_or_else(|| ApiError::unprocessable("the run has no magnetometer bias"))?;
    let bias_sigma = gate
        .get("mag_bias_sigma_nT")
        .and_then(vec3)
        .unwrap_or([f64::INFINITY; 3]);
    let gyro = result
        .pointer("/gyro_bias_dps")
        .and_then(vec3)
        .ok_or_else(|| {
            ApiError::unprocessable("the run could not observe the gyro bias (no gyro data)")
                .field("gyro_bias_dps")
        })?;
    let gyro_sigma = result
        .pointer("/gyro_bias_sigma_dps")
        .and_then(vec3)
        .unwrap_or([f64::INFINITY; 3]);
    for i in 0..3 {
        let axis = ["x", "y", "z"][i];
        if bias_sigma[i] > limits.max_mag_bias_sigma_nt {
            return Err(ApiError::unprocessable(format!(
                "magnetometer bias σ on {axis} is {:.1} nT, above the satellite's limit of {} nT",
                bias_sigma[i], limits.max_mag_bias_sigma_nt
            ))
            .field(format!("mag_bias_{axis}_nT")));
        }
        if gyro_sigma[i] > limits.max_gyro_bias_sigma_dps {
            return Err(ApiError::unprocessable(format!(
                "gyro bias σ on {axis} is {:.4} deg/s, above the satellite's limit of {} deg/s",
                gyro_sigma[i], limits.max_gyro_bias_sigma_dps
            ))
            .field(format!("gyro_bias_{axis}_dps")));
        }
        if bias[i].abs() > limits.max_mag_bias_nt {
            return Err(ApiError::unprocessable(format!(
                "magnetometer bias on {axis} is {:.0} nT, outside ±{} nT",
                bias[i], limits.max_mag_bias_nt
            ))
            .field(format!("mag_bias_{axis}_nT")));
        }
        if gyro[i].abs() > limits.max_gyro_bias_dps {
            return Err(ApiError::unprocessable(format!(
                "gyro bias on {axis} is {:.3} deg/s, outside ±{} deg/s",
                gyro[i], limits.max_gyro_bias_dps
            ))
            .field(format!("gyro_bias_{axis}_dps")));
        }
    }
    let (k_omega, k_a, design_json) = match (input.k_omega, input.k_a) {
        (Some(kw), Some(ka)) => (kw, ka, None),
        (None, None) => {
            let d = design(&s, sat_id, input.run_id).await?;
            (
                d.k_omega,
                d.k_a,
                Some(serde_json::to_string(&d).map_err(ApiError::internal)?),
            )
        }
        _ => {
            return Err(ApiError::unprocessable(
                "give both k_omega and k_a, or neither for the proposal",
            )
            .field("k_a"))
        }
    };
    for (field, v, max) in [
        ("k_omega", k_omega, limits.max_k_omega),
        ("k_a", k_a, limits.max_k_a),
    ] {
        if !(v.is_finite() && v >= 0.0 && v <= max) {
            return Err(ApiError::unprocessable(format!(
                "`{field}` = {v} is outside the satellite's bounds 0..{max}"
            ))
            .field(field));
        }
    }
    let hours = input.valid_hours.unwrap_or(24.0);
    if !(hours.is_finite() && hours > 0.0 && hours <= 24.0 * 30.0) {
        return Err(
            ApiError::unprocessable("`valid_hours` must be in (0, 720]").field("valid_hours")
        );
    }
    let station_call: String = match input.station_id {
        Some(id) => {
            sqlx::query_scalar::<_, Option<String>>("SELECT callsign FROM stations WHERE id = ?")
                .bind(id)
                .fetch_optional(&s.pool)
                .await?
                .ok_or_else(|| {
                    ApiError::unprocessable(format!("station {id} does not exist"))
                        .field("station_id")
                })?
        }
        None => {
            sqlx::query_scalar(
                "SELECT callsign FROM stations WHERE callsign IS NOT NULL ORDER BY id LIMIT 1",
            )
            .fetch_optional(&s.pool)
            .await?
        }
    }
    .ok_or_else(|| {
        ApiError::unprocessable("no ground station with a callsign to send from")
            .field("station_id")
    })?;
    let now_s = chrono::Utc::now().timestamp() as u32;
    let until = now_s.saturating_add((hours * 3600.0) as u32);
    let mut tx = crate::db::begin_write(&s.pool).await?;
    // The write comes first so that concurrent requests queue on SQLite's write lock.
    let seq: i64 = sqlx::query_scalar(
        "UPDATE satellites SET uplink_seq = uplink_seq + 1 WHERE id = ? RETURNING uplink_seq",
    )
    .bind(sat_id)
    .fetch_one(&mut *tx)
    .await?;
    let fields = Fields::new(
        norad as u32,
        seq as u32,
        now_s,
        now_s,
        until,
        k_omega,
        k_a,
        bias,
        gyro,
    )
    .map_err(|e| ApiError::unprocessable(e.to_string()).field(e.field))?;
    let package = fields.encode();
    let id: i64 = sqlx::query_scalar("INSERT INTO uplinks (satellite_id, run_id, sequence, state, fields, design, package, station_call, satellite_call, created_by, created_at) VALUES (?, ?, ?, 'draft', ?, ?, ?, ?, ?, ?, ?) RETURNING id")
        .bind(sat_id)
        .bind(input.run_id)
        .bind(seq)
        .bind(serde_json::to_string(&fields).map_err(ApiError::internal)?)
        .bind(design_json)
        .bind(&package)
        .bind(&station_call)
        .bind(&sat_call)
        .bind(user)
        .bind(now())
        .fetch_one(&mut *tx)
        .await?;
    audit(
        &mut tx,
        Some(user),
        "uplink.create",
        &format!("uplink/{id}"),
        Some(&format!(
            "satellite {sat_id}, sequence {seq}, run {}, magnetometer bias from {bias_source} ({:.0}, {:.0}, {:.0}) ± ({:.1}, {:.1}, {:.1}) nT",
            input.run_id, bias[0], bias[1], bias[2], bias_sigma[0], bias_sigma[1], bias_sigma[2]
        )),
    )
    .await?;
    tx.commit().await?;
    let body = uplink_json(&s, id).await?;
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, format!("/api/v1/uplinks/{id}"))],
        Json(body),
    )
        .into_response())
}

/// One uplink: state, decoded fields, and the bytes (package, AX.25 with FCS, KISS).
#[utoipa::path(get, path = "/api/v1/uplinks/{id}", params(("id" = i64, Path)), responses((status = 200, description = "the uplink"), (status = 404, body = Problem)))]
pub async fn get_uplink(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    caller.require(Role::Viewer)?;
    Ok(Json(uplink_json(&s, id).await?))
}

/// The satellite's uplinks, newest first.
#[utoipa::path(get, path = "/api/v1/satellites/{id}/uplinks", params(("id" = i64, Path)), responses((status = 200, description = "uplinks")))]
pub async fn list_uplinks(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Vec<Value>>> {
    caller.require(Role::Viewer)?;
    let ids: Vec<i64> = sqlx::query_scalar(
        "SELECT id FROM uplinks WHERE satellite_id = ? ORDER BY id DESC LIMIT 200",
    )
    .bind(id)
    .fetch_all(&s.pool)
    .await?;
    let mut out = Vec::new();
    for i in ids {
        out.push(uplink_json(&s, i).await?);
    }
    Ok(Json(out))
}

/// Moves an uplink from one state to the next under the rules.
async fn transition(
    s: &AppState,
    caller: &Caller,
    id: i64,
    action: &str,
) -> ApiResult<Json<Value>> {
    let (role, from, to, who, when) = match action {
        "approve" => (
            Role::Approver,
            &["draft"][..],
            "approved",
            "approved_by",
            "approved_at",
        ),
        "sent" => (
            Role::Operator,
            &["approved"][..],
            "sent",
            "sent_by",
            "sent_at",
        ),
        _ => (
            Role::Operator,
            &["draft", "approved"][..],
            "cancelled",
            "cancelled_by",
            "cancelled_at",
        ),
    };
    let user = caller.require(role)?;
    let mut tx = crate::db::begin_write(&s.pool).await?;
    let row = sqlx::query("SELECT state, created_by FROM uplinks WHERE id = ?")
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("uplink {id}")))?;
    let state: String = row.get(0);
    let author: i64 = row.get(1);
    if action == "approve" && author == user.id {
        return Err(ApiError::forbidden(format!(
            "two-person rule: {} built uplink {id} and cannot approve it",
            user.name
        )));
    }
    if !from.contains(&state.as_str()) {
        return Err(ApiError::conflict(format!(
            "uplink {id} is {state}; `{action}` needs it {}",
            from.join(" or ")
        )));
    }
    sqlx::query(&format!(
        "UPDATE uplinks SET state = ?, {who} = ?, {when} = ? WHERE id = ? AND state = ?"
    ))
    .bind(to)
    .bind(user.id)
    .bind(now())
    .bind(id)
    .bind(&state)
    .execute(&mut *tx)
    .await?;
    audit(
        &mut tx,
        Some(user.id),
        &format!("uplink.{action}"),
        &format!("uplink/{id}"),
        Some(&format!("{state} → {to}")),
    )
    .await?;
    tx.commit().await?;
    Ok(Json(uplink_json(s, id).await?))
}

/// Approves a draft (approver, and not its author: two-person rule).
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/approve", params(("id" = i64, Path)), responses((status = 200, description = "approved"), (status = 403, body = Problem), (status = 409, body = Problem)))]
pub async fn approve(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    transition(&s, &caller, id, "approve").await
}

/// Marks an approved uplink as sent (operator).
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/sent", params(("id" = i64, Path)), responses((status = 200, description = "sent"), (status = 409, body = Problem)))]
pub async fn mark_sent(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    transition(&s, &caller, id, "sent").await
}

/// Cancels a draft or approved uplink (operator).
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/cancel", params(("id" = i64, Path)), responses((status = 200, description = "cancelled"), (status = 409, body = Problem)))]
pub async fn cancel(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Json<Value>> {
    transition(&s, &caller, id, "cancel").await
}

#[derive(Deserialize, IntoParams)]
pub struct DownloadQuery {
    /// raw (the package), ax25 (the frame with FCS), kiss (for a TNC) or hex (the package as hex).
    pub format: Option<String>,
}

/// Downloads an approved or sent uplink's bytes (operator); recorded in the audit log.
#[utoipa::path(get, path = "/api/v1/uplinks/{id}/download", params(("id" = i64, Path), DownloadQuery), responses((status = 200, description = "bytes"), (status = 409, body = Problem)))]
pub async fn download(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<DownloadQuery>,
) -> ApiResult<Response> {
    let user = caller.require(Role::Operator)?.id;
    let r = sqlx::query(
        "SELECT state, package, station_call, satellite_call, sequence FROM uplinks WHERE id = ?",
    )
    .bind(id)
    .fetch_optional(&s.pool)
    .await?
    .ok_or_else(|| ApiError::not_found(&format!("uplink {id}")))?;
    let state: String = r.get(0);
    if state != "approved" && state != "sent" {
        return Err(ApiError::conflict(format!(
            "uplink {id} is {state}: only an approved package can be downloaded for sending"
        )));
    }
    let package: Vec<u8> = r.get(1);
    let frame = uplink::ax25_frame(&r.get::<String, _>(3), &r.get::<String, _>(2), &package);
    let format = q.format.unwrap_or_else(|| "kiss".into());
    let (bytes, ct, ext) = match format.as_str() {
        "raw" => (package, "application/octet-stream", "bin"),
        "ax25" => (uplink::with_fcs(&frame), "application/octet-stream", "ax25"),
        "kiss" => (uplink::kiss(&frame), "application/octet-stream", "kiss"),
        "hex" => (
            format!("{}\n", hex::encode_upper(&package)).into_bytes(),
            "text/plain; charset=utf-8",
            "hex",
        ),
        other => {
            return Err(ApiError::bad_request(format!(
                "unknown format `{other}` (raw, ax25, kiss, hex)"
            ))
            .field("format"))
        }
    };
    let mut tx = crate::db::begin_write(&s.pool).await?;
    audit(
        &mut tx,
        Some(user),
        "uplink.download",
        &format!("uplink/{id}"),
        Some(&format),
    )
    .await?;
    tx.commit().await?;
    let name = format!(
        "attachment; filename=\"uplink-{}-{}.{ext}\"",
        id,
        r.get::<i64, _>(4)
    );
    Ok((
        [
            (header::CONTENT_TYPE, ct.to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        bytes,
    )
        .into_response())
}

/// Decodes the raw bytes of a package, of its AX.25 frame (with FCS) or of its KISS frame, and
/// says exactly what is wrong with bad ones (bad CRC, bad FCS, wrong version, truncated). A
/// `text/plain` body is read as hex.
#[utoipa::path(post, path = "/api/v1/uplinks/decode", request_body(content = String, content_type = "application/octet-stream"), responses((status = 200, description = "fields"), (status = 422, body = Problem)))]
pub async fn decode(
    caller: Caller,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<Value>> {
    caller.require(Role::Viewer)?;
    let bytes = body.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let raw = if ct.starts_with("text/plain") {
        let text: String = String::from_utf8_lossy(&bytes)
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect();
        hex::decode(&text).map_err(|e| ApiError::bad_request(format!("not hex: {e}")))?
    } else {
        bytes.to_vec()
    };
    let d = uplink::decode_any(&raw).map_err(|e| ApiError::unprocessable(e.to_string()))?;
    Ok(Json(
        json!({"layer": d.layer, "source": d.source, "destination": d.destination, "fields": physical(&d.fields), "encoded": d.fields}),
    ))
}

#[derive(Deserialize, IntoParams)]
pub struct ProposalQuery {
    pub run_id: i64,
}

/// The gain design's proposal for a satellite from a run's bias uncertainty: closed-loop
/// simulations over a grid of `k_ω`, `k_a` (operator; a few seconds).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/gains/proposal", params(("id" = i64, Path), ProposalQuery), responses((status = 200, description = "figures")))]
pub async fn proposal(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<ProposalQuery>,
) -> ApiResult<Json<Value>> {
    caller.require(Role::Operator)?;
    let t = std::time::Instant::now();
    let d = design(&s, id, q.run_id).await?;
    Ok(Json(
        json!({"proposal": d, "design_seconds": t.elapsed().as_secs_f64()}),
    ))
}

#[derive(Deserialize, IntoParams)]
pub struct PredictQuery {
    /// Ground station id.
    pub station: i64,
    /// Window length from now (or `from`) [h], at most 240.
    pub hours: Option<f64>,
    /// Window start (UTC, RFC 3339); now by default.
    pub from: Option<String>,
    /// Downlink frequency [Hz] for the Doppler of the look-angle tracks (435.570 MHz by default).
    pub downlink_hz: Option<f64>,
    /// Include look angles every this many seconds for each pass (none by default).
    pub track_step_s: Option<f64>,
}

/// Passes of the satellite (its newest TLE) over a station: AOS/TCA/LOS, azimuths, maximum
/// elevation, duration, above the station's minimum elevation (AOS and LOS at the mask, as
/// gpredict and SatNOGS report; the horizon crossings are given too).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/predicted-passes", params(("id" = i64, Path), PredictQuery), responses((status = 200, description = "passes"), (status = 409, body = Problem)))]
pub async fn predicted_passes(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<PredictQuery>,
) -> ApiResult<Json<Value>> {
    caller.require(Role::Viewer)?;
    let t = sqlx::query("SELECT name, line1, line2 FROM tles WHERE satellite_id = ? ORDER BY epoch_utc DESC LIMIT 1")
        .bind(id)
        .fetch_optional(&s.pool)
        .await?
        .ok_or_else(|| ApiError::conflict(format!("satellite {id} has no TLE")))?;
    let tle = estimator::orbit::Tle::parse(&format!(
        "{}\n{}\n{}",
        t.get::<Option<String>, _>(0).unwrap_or_default(),
        t.get::<String, _>(1),
        t.get::<String, _>(2)
    ))?;
    let st = sqlx::query(
        "SELECT lat_deg, lon_deg, alt_m, min_elevation_deg, name FROM stations WHERE id = ?",
    )
    .bind(q.station)
    .fetch_optional(&s.pool)
    .await?
    .ok_or_else(|| {
        ApiError::unprocessable(format!("station {} does not exist", q.station)).field("station")
    })?;
    let station = estimator::passes::Station {
        lat_deg: st.get(0),
        lon_deg: st.get(1),
        alt_m: st.get(2),
        min_elevation_deg: st.get(3),
    };
    let from = match &q.from {
        Some(f) => estimator::time::parse_utc(f)
            .map_err(|e| ApiError::bad_request(e.to_string()).field("from"))?,
        None => chrono::Utc::now(),
    };
    let hours = q.hours.unwrap_or(24.0);
    let hz = q.downlink_hz.unwrap_or(435.570e6);
    let step = q.track_step_s;
    if let Some(st) = step {
        if !(st.is_finite() && (1.0..=600.0).contains(&st)) {
            return Err(ApiError::bad_request("`track_step_s` must be 1–600").field("track_step_s"));
        }
    }
    let name: String = st.get(4);
    let out = tokio::task::spawn_blocking(move || -> estimator::Result<Value> {
        let passes = estimator::passes::predict_passes(&tle, &station, &from, hours)?;
        let mut list = Vec::with_capacity(passes.len());
        for p in &passes {
            let mut v = serde_json::to_value(p).unwrap_or(Value::Null);
            if let (Some(step), Ok(aos), Ok(los)) = (step, estimator::time::parse_utc(&p.aos_utc), estimator::time::parse_utc(&p.los_utc)) {
                v["track"] = serde_json::to_value(estimator::passes::pass_track(&tle, &station, &aos, &los, step, hz)?).unwrap_or(Value::Null);
            }
            list.push(v);
        }
        Ok(json!({"station": name, "tle_epoch_utc": estimator::time::format_utc(&tle.epoch()), "from_utc": estimator::time::format_utc(&from), "hours": hours, "passes": list}))
    })
    .await
    .map_err(ApiError::internal)??;
    Ok(Json(out))
}
