//! The audit log: who did what, when.
use super::{now, DbResult, Tx};
use serde::Serialize;
use sqlx::SqlitePool;

/// Appends to the audit log.
pub async fn insert(
    tx: &mut Tx<'_>,
    user_id: Option<i64>,
    action: &str,
    object: &str,
    detail: Option<&str>,
) -> DbResult<()> {
    sqlx::query("INSERT INTO audit (at, user_id, action, object, detail) VALUES (?, ?, ?, ?, ?)")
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
#[derive(Debug, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct AuditRow {
    pub id: i64,
    pub at: String,
    pub user: Option<String>,
    pub action: String,
    pub object: String,
    pub detail: Option<String>,
}

/// Entries after `after`, about `object` if given, oldest first, at most `limit`.
pub async fn list(
    pool: &SqlitePool,
    after: i64,
    object: Option<&str>,
    limit: i64,
) -> DbResult<Vec<AuditRow>> {
    sqlx::query_as("SELECT a.id, a.at, u.name AS user, a.action, a.object, a.detail FROM audit a LEFT JOIN users u ON u.id = a.user_id WHERE a.id > ?1 AND (?2 IS NULL OR a.object = ?2) ORDER BY a.id LIMIT ?3")
        .bind(after)
        .bind(object)
        .bind(limit)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
