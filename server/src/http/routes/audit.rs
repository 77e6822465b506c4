//! The audit log.
use crate::db::{self, audit::AuditFilter};
use crate::http::dto::AuditRow;
use crate::http::error::{ApiResult, Problem};
use crate::http::extract::{Require, Viewer};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use axum::extract::{Query, State};
use axum::http::Uri;
use axum::response::Response;
use serde::Deserialize;
use utoipa::IntoParams;

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct AuditQuery {
    /// Only entries by this user (its name).
    pub actor: Option<String>,
    /// Only entries of this action, e.g. `uplink.approve`.
    pub action: Option<String>,
    /// Only entries about this object, e.g. `uplink/3`.
    pub object: Option<String>,
}

/// A page of the audit log, newest first: who did what, when; `from`/`to` on the entry's time
/// (one query).
#[utoipa::path(get, path = "/api/v1/audit", params(PageQuery, AuditQuery), responses((status = 200, body = List<AuditRow>, description = "entries, newest first"), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_audit(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(p): Query<PageQuery>,
    Query(q): Query<AuditQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = p.checked()?;
    let filter = AuditFilter {
        actor: q.actor.as_deref(),
        action: q.action.as_deref(),
        object: q.object.as_deref(),
    };
    let rows: Vec<AuditRow> = db::audit::list(&s.pool, &filter, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |r: &AuditRow| r.id))
}
