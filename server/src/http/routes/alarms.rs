//! Housekeeping limits and alarms (`docs/housekeeping.md`).
use crate::db::{self, alarms::AlarmFilter};
use crate::domain::alarms::{AlarmState, Severity};
use crate::http::dto::{AlarmLimits, AlarmRow, Flag, Limit};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Operator, Require, Viewer};
use crate::http::page::{self, enum_param, id_param, List, PageQuery};
use crate::http::AppState;
use axum::extract::{Path, Query, State};
use axum::http::Uri;
use axum::response::Response;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// A satellite's limit set in force.
#[derive(Serialize, ToSchema)]
pub struct AlarmLimitsOut {
    pub satellite_id: i64,
    /// Ranges: a value below `min` or above `max` violates.
    pub limits: Vec<Limit>,
    /// Flags: a value other than 0 violates.
    pub flags: Vec<Flag>,
    /// `true`: no set of its own, these are the SiriusSat defaults.
    pub defaults: bool,
    pub updated_at: Option<String>,
    pub updated_by: Option<i64>,
}

async fn limits_out(s: &AppState, id: i64) -> ApiResult<AlarmLimitsOut> {
    if !db::satellites::exists(&s.pool, id).await? {
        return Err(ApiError::not_found(&format!("satellite {id}")));
    }
    let (set, row) = crate::app::alarms::limits_of(&s.pool, id).await?;
    Ok(AlarmLimitsOut {
        satellite_id: id,
        limits: set.limits.into_iter().map(Into::into).collect(),
        flags: set.flags.into_iter().map(Into::into).collect(),
        defaults: row.is_none(),
        updated_at: row.as_ref().map(|r| r.updated_at.clone()),
        updated_by: row.and_then(|r| r.updated_by),
    })
}

/// The satellite's housekeeping limits: its own set, or the SiriusSat defaults (`defaults:
/// true`) until an admin sets one.
#[utoipa::path(get, path = "/api/v1/satellites/{id}/alarm-limits", params(("id" = i64, Path)), responses((status = 200, body = AlarmLimitsOut), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_alarm_limits(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<AlarmLimitsOut>> {
    Ok(Json(limits_out(&s, id).await?))
}

/// Replaces the satellite's housekeeping limits (admin, audited): ranges `{field, min, max,
/// severity}` and flags `{field, severity}` that alarm when set; fields are the decoder's
/// names. Frames stored from now on are checked against them; `{"limits": [], "flags": []}`
/// checks nothing.
#[utoipa::path(put, path = "/api/v1/satellites/{id}/alarm-limits", params(("id" = i64, Path)), request_body = AlarmLimits, responses((status = 200, body = AlarmLimitsOut), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn put_alarm_limits(
    State(s): State<AppState>,
    user: Require<Admin>,
    Path(id): Path<i64>,
    JsonBody(input): JsonBody<AlarmLimits>,
) -> ApiResult<Json<AlarmLimitsOut>> {
    crate::app::alarms::set_limits(&s.pool, user.id, id, input.into()).await?;
    Ok(Json(limits_out(&s, id).await?))
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct AlarmQuery {
    /// `open` (the default), `acknowledged` or `all`.
    #[param(pattern = "^(open|acknowledged|all)$")]
    pub state: Option<String>,
    /// `warning` or `critical`.
    #[param(pattern = "^(warning|critical)$")]
    pub severity: Option<String>,
    /// Only this satellite's.
    #[param(value_type = Option<i64>)]
    pub satellite_id: Option<String>,
}

/// A page of alarms: critical first, then warnings, newest first within each; open ones by
/// default. `from`/`to` on when they opened.
#[utoipa::path(get, path = "/api/v1/alarms", params(PageQuery, AlarmQuery), responses((status = 200, body = List<AlarmRow>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_alarms(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(p): Query<PageQuery>,
    Query(q): Query<AlarmQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = p.checked()?;
    let state = match q.state.as_deref() {
        Some("all") => None,
        other => Some(
            enum_param::<AlarmState>(
                Some(other.unwrap_or("open")),
                "state",
                "open, acknowledged or all",
            )?
            .unwrap_or(AlarmState::Open),
        ),
    };
    let severity =
        enum_param::<Severity>(q.severity.as_deref(), "severity", "warning or critical")?;
    let filter = AlarmFilter {
        state: state.map(|s| match s {
            AlarmState::Open => "open",
            AlarmState::Acknowledged => "acknowledged",
        }),
        severity: severity.map(Severity::as_str),
        satellite_id: id_param(q.satellite_id.as_deref(), "satellite_id")?,
    };
    let rows: Vec<AlarmRow> = db::alarms::list(&s.pool, &filter, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |a: &AlarmRow| a.id))
}

/// One alarm.
#[utoipa::path(get, path = "/api/v1/alarms/{id}", params(("id" = i64, Path)), responses((status = 200, body = AlarmRow), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn get_alarm(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
) -> ApiResult<Json<AlarmRow>> {
    db::alarms::by_id(&s.pool, id)
        .await?
        .map(|a| Json(AlarmRow::from(a)))
        .ok_or_else(|| ApiError::not_found(&format!("alarm {id}")))
}

/// Acknowledges an open alarm (operator, audited `alarm.ack`): it leaves the open list, and
/// the field's next violation opens a new one. 409 when it was acknowledged already.
#[utoipa::path(post, path = "/api/v1/alarms/{id}/ack", params(("id" = i64, Path)), responses((status = 200, body = AlarmRow), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn ack_alarm(
    State(s): State<AppState>,
    user: Require<Operator>,
    Path(id): Path<i64>,
) -> ApiResult<Json<AlarmRow>> {
    crate::app::alarms::acknowledge(&s.pool, user.id, id).await?;
    db::alarms::by_id(&s.pool, id)
        .await?
        .map(|a| Json(AlarmRow::from(a)))
        .ok_or_else(|| ApiError::not_found(&format!("alarm {id}")))
}
