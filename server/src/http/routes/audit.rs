//! The audit log.
use crate::db::{self, audit::AuditRow};
use crate::error::ApiResult;
use crate::http::extract::{Require, Viewer};
use crate::http::AppState;
use axum::extract::{Query, State};
use axum::Json;
use serde::Deserialize;
use utoipa::IntoParams;

/// Entries a page gives by default, and at most.
const DEFAULT_PAGE: i64 = 200;
const MAX_PAGE: i64 = 1000;

#[derive(Deserialize, IntoParams)]
pub struct AuditQuery {
    /// Only entries after this id (for paging).
    pub after: Option<i64>,
    pub limit: Option<i64>,
    /// Only entries about this object, e.g. `uplink/3`.
    pub object: Option<String>,
}

/// The audit log: who did what, when.
#[utoipa::path(get, path = "/api/v1/audit", params(AuditQuery), responses((status = 200, body = [AuditRow], description = "entries, oldest first")))]
pub async fn list_audit(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(q): Query<AuditQuery>,
) -> ApiResult<Json<Vec<AuditRow>>> {
    let limit = q.limit.unwrap_or(DEFAULT_PAGE).clamp(1, MAX_PAGE);
    let rows = db::audit::list(&s.pool, q.after.unwrap_or(0), q.object.as_deref(), limit).await?;
    Ok(Json(rows))
}
