//! The audit log: who did what, when.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use serde::Serialize;

/// Appends to the audit log.
pub async fn insert(
    tx: &mut Tx<'_>,
    user_id: Option<i64>,
    action: &str,
    object: &str,
    detail: Option<&str>,
) -> DbResult<()> {
    sqlx::query(
        "INSERT INTO audit (at, user_id, action, object, detail) VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(now())
    .bind(user_id)
    .bind(action)
    .bind(object)
    .bind(detail)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// One entry, with the user's name.
#[derive(Debug, Serialize, sqlx::FromRow)]
pub struct AuditRow {
    pub id: i64,
    pub at: String,
    pub user: Option<String>,
    pub action: String,
    pub object: String,
    pub detail: Option<String>,
}

/// What the audit log is filtered by (exact matches).
#[derive(Debug, Default)]
pub struct AuditFilter<'a> {
    /// The acting user's name.
    pub actor: Option<&'a str>,
    pub action: Option<&'a str>,
    /// E.g. `uplink/3`.
    pub object: Option<&'a str>,
}

/// A page of the audit log, newest first, filtered, within the page's time range (one query).
pub async fn list(pool: &Pool, f: &AuditFilter<'_>, page: &Page) -> DbResult<Vec<AuditRow>> {
    sqlx::query_as("SELECT a.id, a.at, u.name AS \"user\", a.action, a.object, a.detail FROM audit a LEFT JOIN users u ON u.id = a.user_id WHERE ($1 IS NULL OR u.name = $1) AND ($2 IS NULL OR a.action = $2) AND ($3 IS NULL OR a.object = $3) AND ($4 IS NULL OR a.at >= $4) AND ($5 IS NULL OR a.at < $5) AND ($6 IS NULL OR a.id < $6) ORDER BY a.id DESC LIMIT $7")
        .bind(f.actor)
        .bind(f.action)
        .bind(f.object)
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
