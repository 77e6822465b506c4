//! The audit log as listed.
use crate::db;
use serde::Serialize;
use utoipa::ToSchema;

/// One entry, with the user's name.
#[derive(Debug, Serialize, ToSchema)]
pub struct AuditRow {
    pub id: i64,
    pub at: String,
    pub user: Option<String>,
    pub action: String,
    pub object: String,
    pub detail: Option<String>,
}

impl From<db::audit::AuditRow> for AuditRow {
    fn from(r: db::audit::AuditRow) -> Self {
        let db::audit::AuditRow {
            id,
            at,
            user,
            action,
            object,
            detail,
        } = r;
        Self {
            id,
            at,
            user,
            action,
            object,
            detail,
        }
    }
}
