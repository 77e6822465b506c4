//! Users, their tokens and their dashboard sessions (secrets are stored only as SHA-256).
use super::{audit, begin_write, hash_secret, new_secret, now, DbResult, Role};
use serde::Serialize;
use sqlx::SqlitePool;

/// The authenticated caller.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema, sqlx::FromRow)]
pub struct User {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

/// A user as listed.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema, sqlx::FromRow)]
pub struct UserRow {
    pub id: i64,
    pub name: String,
    pub role: Role,
    pub created_at: String,
}

/// Creates the user if missing (or sets its role) and issues a new token for it.
pub async fn create_token(
    pool: &SqlitePool,
    name: &str,
    role: Role,
) -> anyhow::Result<(User, String)> {
    let mut tx = begin_write(pool).await?;
    let id: i64 = sqlx::query_scalar("INSERT INTO users (name, role, created_at) VALUES (?, ?, ?) ON CONFLICT(name) DO UPDATE SET role = excluded.role RETURNING id")
        .bind(name)
        .bind(role)
        .bind(now())
        .fetch_one(&mut *tx)
        .await?;
    let token = new_secret("mgo_")?;
    sqlx::query("INSERT INTO tokens (user_id, hash, created_at) VALUES (?, ?, ?)")
        .bind(id)
        .bind(hash_secret(&token))
        .bind(now())
        .execute(&mut *tx)
        .await?;
    audit(
        &mut tx,
        Some(id),
        "token.create",
        &format!("user/{id}"),
        None,
    )
    .await?;
    tx.commit().await?;
    let user = User {
        id,
        name: name.into(),
        role,
    };
    Ok((user, token))
}

/// The user behind a bearer token, if it is valid.
pub async fn user_by_token(pool: &SqlitePool, token: &str) -> DbResult<Option<User>> {
    sqlx::query_as("SELECT u.id, u.name, u.role FROM tokens t JOIN users u ON u.id = t.user_id WHERE t.hash = ? AND t.revoked_at IS NULL")
        .bind(hash_secret(token))
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// The user behind a session cookie, if it is valid and not expired.
pub async fn user_by_session(pool: &SqlitePool, cookie: &str) -> DbResult<Option<User>> {
    sqlx::query_as("SELECT u.id, u.name, u.role FROM sessions s JOIN users u ON u.id = s.user_id WHERE s.hash = ? AND s.expires_at > ?")
        .bind(hash_secret(cookie))
        .bind(now())
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Opens a browser session for a user for `lifetime`; returns the cookie value.
pub async fn create_session(
    pool: &SqlitePool,
    user: &User,
    lifetime: chrono::Duration,
) -> anyhow::Result<String> {
    let secret = new_secret("mgs_")?;
    let expires = estimator::time::format_utc(&(chrono::Utc::now() + lifetime));
    sqlx::query("INSERT INTO sessions (hash, user_id, created_at, expires_at) VALUES (?, ?, ?, ?)")
        .bind(hash_secret(&secret))
        .bind(user.id)
        .bind(now())
        .bind(expires)
        .execute(pool)
        .await?;
    Ok(secret)
}

pub async fn delete_session(pool: &SqlitePool, cookie: &str) -> DbResult<()> {
    sqlx::query("DELETE FROM sessions WHERE hash = ?")
        .bind(hash_secret(cookie))
        .execute(pool)
        .await?;
    Ok(())
}

/// Every user, by id.
pub async fn list(pool: &SqlitePool) -> DbResult<Vec<UserRow>> {
    sqlx::query_as("SELECT id, name, role, created_at FROM users ORDER BY id")
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
