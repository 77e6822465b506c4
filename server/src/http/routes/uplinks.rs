//! Uplink packages over the API: build from a run (proposed or edited gains), two-person
//! approval, sending, cancelling, downloads, decoding — every action in the audit log.
use super::created;
use crate::db::{self, uplinks::UplinkRow, User};
use crate::domain::uplinks::{expired, may_approve, physical, DownloadFormat, Holder, Transition};
use crate::http::dto::{self, UplinkIn};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{
    Approver, JsonBody, NeedsRole, Operator, RawBody, Require, Viewer, DOCUMENT_JSON,
};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use crate::radio::package::{decode_any, Fields, Layer};
use crate::radio::{ax25, kiss, Callsign};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, Uri};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::collections::hash_map::{Entry, HashMap};
use utoipa::{IntoParams, ToSchema};

/// An uplink: state and decoded fields. Never its bytes: transmit-ready bytes leave only by
/// `/download` or `/transmit` (to the TNC), for an approved, unexpired package, by an
/// operator, audited.
#[derive(Serialize, ToSchema)]
pub struct UplinkOut {
    pub id: i64,
    pub satellite_id: i64,
    pub run_id: i64,
    pub sequence: i64,
    pub state: dto::UplinkState,
    /// The fields in physical units.
    #[schema(value_type = Object)]
    pub fields: Value,
    /// The fields as encoded.
    pub encoded: dto::Fields,
    /// Whether `/download` gives its bytes now (approved and not past `valid_until`).
    pub downloadable: bool,
    pub source: String,
    pub destination: String,
    /// The gain design's figures, when the gains were its proposal; null otherwise.
    #[schema(value_type = Option<Object>)]
    pub design: Option<Value>,
    pub created_by: String,
    /// The author's user id (the two-person rule compares ids).
    pub created_by_id: i64,
    pub created_at: String,
    pub approved_by: Option<String>,
    pub approved_at: Option<String>,
    pub sent_by: Option<String>,
    pub sent_at: Option<String>,
    pub cancelled_at: Option<String>,
    /// Whether the caller may approve it now (`POST /approve` would be taken): an approver
    /// whose account's creation chain shares no account with the author's, on an unexpired
    /// draft. The dashboard offers the button only then.
    pub may_approve: bool,
    /// Why the caller may not approve it (the answer `/approve` would give), when not.
    pub why_not: Option<String>,
}

/// The AX.25 frame (no FCS) of a stored uplink; stored callsigns were validated on the way in.
fn frame_of(r: &UplinkRow) -> Vec<u8> {
    let (dest, src) = (
        Callsign::lenient(&r.satellite_call),
        Callsign::lenient(&r.station_call),
    );
    ax25::ui_frame(&dest, &src, &r.package)
}

/// The possible holders of the caller's account and of each author's, read once per account.
struct Chains<'a> {
    caller: &'a User,
    mine: Vec<Holder>,
    authors: HashMap<i64, Vec<Holder>>,
}

impl<'a> Chains<'a> {
    async fn of(s: &AppState, caller: &'a User) -> ApiResult<Self> {
        Ok(Self {
            caller,
            mine: db::users::holders(&s.pool, caller.id).await?,
            authors: HashMap::new(),
        })
    }

    /// The document of a row as the caller sees it.
    async fn out(&mut self, s: &AppState, r: UplinkRow) -> ApiResult<UplinkOut> {
        let fields = Fields::decode(&r.package).map_err(ApiError::internal)?;
        let now_s = chrono::Utc::now().timestamp();
        let downloadable = r.state.downloadable() && !expired(&fields, now_s);
        let author = match self.authors.entry(r.created_by_id) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => e.insert(db::users::holders(&s.pool, r.created_by_id).await?),
        };
        let verdict = may_approve(
            r.id,
            self.caller.role,
            r.state,
            &fields,
            now_s,
            author,
            &self.mine,
        );
        Ok(UplinkOut {
            id: r.id,
            satellite_id: r.satellite_id,
            run_id: r.run_id,
            sequence: r.sequence,
            state: r.state.into(),
            fields: physical(&fields),
            encoded: fields.into(),
            downloadable,
            source: r.station_call,
            destination: r.satellite_call,
            design: r.design.and_then(|d| serde_json::from_str(&d).ok()),
            created_by: r.created_by,
            created_by_id: r.created_by_id,
            created_at: r.created_at,
            approved_by: r.approved_by,
            approved_at: r.approved_at,
            sent_by: r.sent_by,
            sent_at: r.sent_at,
            cancelled_at: r.cancelled_at,
            may_approve: verdict.is_ok(),
            why_not: verdict.err().map(|e| e.0.detail),
        })
    }
}

async fn uplink(s: &AppState, caller: &User, id: i64) -> ApiResult<UplinkOut> {
    let row = db::uplinks::by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("uplink {id}")))?;
    Chains::of(s, caller).await?.out(s, row).await
}

/// Builds a draft uplink package from a succeeded, converged run (operator). The bias is the
/// run's `uplink` choice (the batch's, or the filter's after a bias step). Refused (422, with
/// every reason in `reasons`) when the run did not converge, its bias estimates disagree, a
/// bias step was found in the last 10 minutes, its residual is above 1.5× the magnetometer
/// noise, a bias σ is missing or above the satellite's limit, or a value is out of bounds.
/// Without gains, the gain design's proposal is used (a few seconds).
#[utoipa::path(post, path = "/api/v1/satellites/{id}/uplinks", params(("id" = i64, Path)), request_body = UplinkIn, responses((status = 201, body = UplinkOut), (status = 422, body = Problem), (status = 503, body = Problem, description = "without gains: no gain design permit free (Retry-After)")), extensions(("x-min-role" = json!("operator"))))]
pub async fn create_uplink(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(sat_id): Path<i64>,
    JsonBody(input): JsonBody<UplinkIn, DOCUMENT_JSON>,
) -> ApiResult<Response> {
    let id = crate::app::uplinks::draft_uplink(
        &s.pool,
        &s.design_permits,
        user.id,
        sat_id,
        &input.into(),
    )
    .await?;
    Ok(created(
        format!("/api/v1/uplinks/{id}"),
        uplink(&s, &user, id).await?,
    ))
}

/// One uplink: state and decoded fields (its bytes only by `/download`).
#[utoipa::path(get, path = "/api/v1/uplinks/{id}", params(("id" = i64, Path)), responses((status = 200, body = UplinkOut), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_uplink(
    State(s): State<AppState>,
    user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<UplinkOut>> {
    Ok(Json(uplink(&s, &user, id).await?))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UplinkFilter {
    /// Only packages in this state: draft, approved, sent or cancelled.
    pub state: Option<String>,
}

/// A page of the satellite's uplinks, newest first; `from`/`to` on their creation (one query).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/uplinks", params(("id" = i64, Path), PageQuery, UplinkFilter), responses((status = 200, body = List<UplinkOut>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_uplinks(
    State(s): State<AppState>,
    user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    Query(f): Query<UplinkFilter>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    let states = "draft, approved, sent, cancelled";
    let state = page::enum_param(f.state.as_deref(), "state", states)?;
    let rows = db::uplinks::list(&s.pool, id, state, &page).await?;
    let mut chains = Chains::of(&s, &user).await?;
    let mut items = Vec::with_capacity(rows.len());
    for r in rows {
        items.push(chains.out(&s, r).await?);
    }
    Ok(page::respond(&uri, &page, items, |u| u.id))
}

/// Takes a transition for a caller who has its role.
async fn take<R: NeedsRole>(
    s: &AppState,
    user: Require<R>,
    id: i64,
    t: Transition,
) -> ApiResult<Json<UplinkOut>> {
    debug_assert_eq!(R::ROLE, t.role());
    crate::app::uplinks::transition(&s.pool, &user, id, t).await?;
    Ok(Json(uplink(s, &user, id).await?))
}

/// Approves an unexpired draft (approver, under the two-person rule: no account up the
/// approver's creation chain may be up the author's, so the approver descends from another
/// root account; 403 saying which account both may be held by). The uplink's `may_approve`
/// and `why_not` say beforehand.
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/approve", params(("id" = i64, Path)), responses((status = 200, body = UplinkOut), (status = 403, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("approver"))))]
pub async fn approve(
    State(s): State<AppState>,
    user: Require<Approver>,
    Path(id): Path<i64>,
) -> ApiResult<Json<UplinkOut>> {
    take(&s, user, id, Transition::Approve).await
}

/// Marks an approved, unexpired uplink as sent (operator); past `valid_until`, 409.
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/sent", params(("id" = i64, Path)), responses((status = 200, body = UplinkOut), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn mark_sent(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<Json<UplinkOut>> {
    take(&s, user, id, Transition::Send).await
}

/// Cancels a draft or approved uplink (operator).
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/cancel", params(("id" = i64, Path)), responses((status = 200, body = UplinkOut), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn cancel(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<Json<UplinkOut>> {
    take(&s, user, id, Transition::Cancel).await
}

#[derive(Deserialize, IntoParams)]
pub struct DownloadQuery {
    /// raw (the package), ax25 (the frame with FCS), kiss (for a TNC) or hex (the package as hex).
    #[param(pattern = "^(raw|ax25|kiss|hex)$")]
    pub format: Option<String>,
}

/// The uplink whose bytes may leave now, for a download or a transmission alike: 404 for none,
/// 409 unless it is approved (not a draft, not sent, not cancelled) and before its
/// `valid_until`. `how` says what was refused ("downloaded", "transmitted").
async fn sendable(s: &AppState, id: i64, how: &str) -> ApiResult<UplinkRow> {
    let r = db::uplinks::by_id(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("uplink {id}")))?;
    if !r.state.downloadable() {
        return Err(ApiError::conflict(format!(
            "uplink {id} is {}: only an approved package can be {how} for sending",
            r.state
        )));
    }
    let fields = Fields::decode(&r.package).map_err(ApiError::internal)?;
    if expired(&fields, chrono::Utc::now().timestamp()) {
        return Err(ApiError::conflict(format!(
            "uplink {id} expired at {} (valid_until): build a new package",
            chrono::DateTime::from_timestamp(fields.valid_until_unix_s.into(), 0)
                .map(|t| estimator::time::format_utc(&t))
                .unwrap_or_default()
        )));
    }
    Ok(r)
}

/// What a transmission handed to the TNC.
#[derive(Serialize, ToSchema)]
pub struct TransmitOut {
    pub uplink_id: i64,
    /// The TNC, `kiss+tcp://HOST:PORT`.
    pub tnc: String,
    /// Bytes the TNC's connection accepted: the whole KISS frame (FEND, command 0x00, the
    /// escaped AX.25 frame without FCS, FEND), the same bytes as `/download?format=kiss`.
    pub bytes_accepted: usize,
    /// The AX.25 UI frame inside it, without FCS (the TNC adds the FCS) [bytes].
    pub ax25_bytes: usize,
    pub source: String,
    pub destination: String,
}

/// Hands an approved, unexpired uplink's KISS frame to the TNC (`--tnc kiss+tcp://HOST:PORT`,
/// e.g. Direwolf's KISS port) over a connection of its own (connect and write each within 5 s),
/// as an operator would send the `/download?format=kiss` file; refused as a download is (409
/// unless approved and unexpired). Audited as `uplink.transmit` before the bytes leave, and
/// as `uplink.transmit_failed` when the TNC does not take them (503). The package stays
/// approved: `POST /sent` says it went up, as after a download.
#[utoipa::path(post, path = "/api/v1/uplinks/{id}/transmit", params(("id" = i64, Path)), responses((status = 200, body = TransmitOut), (status = 403, body = Problem), (status = 404, body = Problem), (status = 409, body = Problem), (status = 503, body = Problem, description = "no TNC configured, or the TNC did not take the frame")), extensions(("x-min-role" = json!("operator"))))]
pub async fn transmit(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<Json<TransmitOut>> {
    let r = sendable(&s, id, "transmitted").await?;
    let Some(tnc) = s.config.tnc.clone() else {
        return Err(ApiError::unavailable(
            "no TNC is configured: start the service with --tnc kiss+tcp://HOST:PORT (MAGOPS_TNC; Direwolf's KISS port is 8001), or download the KISS file",
            60,
        ));
    };
    let frame = frame_of(&r);
    let bytes = kiss::wrap(&frame);
    let detail = format!("kiss, {} bytes to {tnc}", bytes.len());
    crate::app::uplinks::record(&s.pool, user.id, "uplink.transmit", id, &detail).await?;
    match crate::radio::tnc::send(&tnc, &bytes).await {
        Ok(n) => Ok(Json(TransmitOut {
            uplink_id: id,
            tnc: tnc.to_string(),
            bytes_accepted: n,
            ax25_bytes: frame.len(),
            source: r.station_call,
            destination: r.satellite_call,
        })),
        Err(e) => {
            tracing::warn!("uplink {id}: the TNC at {tnc} did not take the frame: {e}");
            let detail = format!("{tnc}: {e}");
            let action = "uplink.transmit_failed";
            crate::app::uplinks::record(&s.pool, user.id, action, id, &detail).await?;
            Err(ApiError::unavailable(
                format!("the TNC at {tnc} did not take uplink {id}'s frame: {e}; the package is unchanged (still approved)"),
                30,
            ))
        }
    }
}

/// The bytes of a download.
fn download_bytes(r: &UplinkRow, format: DownloadFormat) -> Vec<u8> {
    match format {
        DownloadFormat::Raw => r.package.clone(),
        DownloadFormat::Ax25 => ax25::with_fcs(&frame_of(r)),
        DownloadFormat::Kiss => kiss::wrap(&frame_of(r)),
        DownloadFormat::Hex => format!("{}\n", hex::encode_upper(&r.package)).into_bytes(),
    }
}

/// Downloads an approved, unexpired uplink's bytes (operator); every download is in the audit
/// log. Drafts, sent, cancelled and expired packages give 409.
#[utoipa::path(get, path = "/api/v1/uplinks/{id}/download", params(("id" = i64, Path), DownloadQuery), responses((status = 200, description = "the package, AX.25 or KISS bytes, or hex text", body = Vec<u8>, content_type = "application/octet-stream"), (status = 403, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn download(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
    Query(q): Query<DownloadQuery>,
) -> ApiResult<Response> {
    let r = sendable(&s, id, "downloaded").await?;
    let format = DownloadFormat::parse(q.format.as_deref())?;
    let bytes = download_bytes(&r, format);
    crate::app::uplinks::record(&s.pool, user.id, "uplink.download", id, format.as_str()).await?;
    let (ct, ext) = format.media();
    let name = format!("attachment; filename=\"uplink-{id}-{}.{ext}\"", r.sequence);
    let headers = [
        (header::CONTENT_TYPE, ct.to_string()),
        (header::CONTENT_DISPOSITION, name),
    ];
    Ok((headers, bytes).into_response())
}

/// A decoded package, frame or KISS frame.
#[derive(Serialize, ToSchema)]
pub struct DecodedOut {
    #[schema(value_type = String)]
    pub layer: Layer,
    pub source: Option<String>,
    pub destination: Option<String>,
    #[schema(value_type = Object)]
    pub fields: Value,
    pub encoded: dto::Fields,
}

/// Decodes the raw bytes of a package, of its AX.25 frame (with FCS) or of its KISS frame, and
/// says exactly what is wrong with bad ones (bad CRC, bad FCS, wrong version, truncated). A
/// `text/plain` body is read as hex.
#[utoipa::path(post, path = "/api/v1/uplinks/decode", request_body(content = String, content_type = "application/octet-stream"), responses((status = 200, body = DecodedOut), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn decode(
    _user: Require<Viewer>,
    headers: HeaderMap,
    RawBody(bytes): RawBody,
) -> ApiResult<Json<DecodedOut>> {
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
    let d = decode_any(&raw).map_err(|e| ApiError::unprocessable(e.to_string()))?;
    Ok(Json(DecodedOut {
        layer: d.layer,
        source: d.source,
        destination: d.destination,
        fields: physical(&d.fields),
        encoded: d.fields.into(),
    }))
}

#[derive(Deserialize, IntoParams)]
pub struct ProposalQuery {
    pub run_id: i64,
}

/// The gain design's proposal for a satellite from a run's bias uncertainty: closed-loop
/// simulations over a grid of `k_ω`, `k_a` (operator; a few seconds).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/gains/proposal", params(("id" = i64, Path), ProposalQuery), responses((status = 200, description = "`proposal`: the design's gains and figures (GainFigures) with `onboard`, the same figures for the gains on board now where known; `design_seconds`", body = serde_json::Value), (status = 422, body = Problem), (status = 503, body = Problem, description = "no gain design permit free (Retry-After)")), extensions(("x-min-role" = json!("operator"))))]
pub async fn proposal(
    State(s): State<AppState>,
    _user: Require<Operator>,
    Path(id): Path<i64>,
    Query(q): Query<ProposalQuery>,
) -> ApiResult<Json<Value>> {
    let t = std::time::Instant::now();
    let d = crate::app::uplinks::design(&s.pool, &s.design_permits, id, q.run_id).await?;
    Ok(Json(
        json!({"proposal": d, "design_seconds": t.elapsed().as_secs_f64()}),
    ))
}
