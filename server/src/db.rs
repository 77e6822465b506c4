//! The SQLite database: opening (WAL, foreign keys, full sync so that an accepted upload
//! survives a crash), migrations, and the queries. Functions take the pool or a transaction.
use crate::error::{ApiError, ApiResult};
use sha2::{Digest, Sha256};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};
use std::str::FromStr;
use std::time::Duration;

pub type Tx<'a> = sqlx::Transaction<'a, sqlx::Sqlite>;

/// Opens (creating if needed) the database file and applies the migrations.
pub async fn open(path: &str) -> anyhow::Result<SqlitePool> {
    let options = SqliteConnectOptions::from_str(&format!("sqlite://{path}"))?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .foreign_keys(true)
        .busy_timeout(Duration::from_secs(10));
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .connect_with(options)
        .await?;
    sqlx::migrate!("../migrations").run(&pool).await?;
    Ok(pool)
}

/// Now as RFC 3339 UTC with milliseconds.
pub fn now() -> String {
    estimator::time::format_utc(&chrono::Utc::now())
}

/// SHA-256 hex of a secret (tokens and session cookies are stored only so).
pub fn hash_secret(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// A new random secret with a recognisable prefix.
pub fn new_secret(prefix: &str) -> anyhow::Result<String> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes).map_err(|e| anyhow::anyhow!("no randomness: {e}"))?;
    Ok(format!("{prefix}{}", hex::encode(bytes)))
}

/// Roles, each with the rights of those before it.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    serde::Serialize,
    serde::Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    Viewer,
    Operator,
    Approver,
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Operator => "operator",
            Role::Approver => "approver",
            Role::Admin => "admin",
        }
    }
}

impl FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "viewer" => Ok(Role::Viewer),
            "operator" => Ok(Role::Operator),
            "approver" => Ok(Role::Approver),
            "admin" => Ok(Role::Admin),
            other => Err(format!(
                "unknown role `{other}` (viewer, operator, approver, admin)"
            )),
        }
    }
}

/// The authenticated caller.
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct User {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

/// Creates the user if missing (or sets its role) and issues a new token for it.
pub async fn create_token(
    pool: &SqlitePool,
    name: &str,
    role: Role,
) -> anyhow::Result<(User, String)> {
    let mut tx = pool.begin().await?;
    let id: i64 = sqlx::query_scalar("INSERT INTO users (name, role, created_at) VALUES (?, ?, ?) ON CONFLICT(name) DO UPDATE SET role = excluded.role RETURNING id")
        .bind(name)
        .bind(role.as_str())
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
    Ok((
        User {
            id,
            name: name.into(),
            role,
        },
        token,
    ))
}

fn user_of(row: &sqlx::sqlite::SqliteRow) -> ApiResult<User> {
    let role: String = row.try_get("role")?;
    Ok(User {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        role: role.parse().map_err(ApiError::internal)?,
    })
}

/// The user behind a bearer token, if it is valid.
pub async fn user_by_token(pool: &SqlitePool, token: &str) -> ApiResult<Option<User>> {
    let row = sqlx::query("SELECT u.id, u.name, u.role FROM tokens t JOIN users u ON u.id = t.user_id WHERE t.hash = ? AND t.revoked_at IS NULL")
        .bind(hash_secret(token))
        .fetch_optional(pool)
        .await?;
    row.as_ref().map(user_of).transpose()
}

/// The user behind a session cookie, if it is valid and not expired.
pub async fn user_by_session(pool: &SqlitePool, cookie: &str) -> ApiResult<Option<User>> {
    let row = sqlx::query("SELECT u.id, u.name, u.role FROM sessions s JOIN users u ON u.id = s.user_id WHERE s.hash = ? AND s.expires_at > ?")
        .bind(hash_secret(cookie))
        .bind(now())
        .fetch_optional(pool)
        .await?;
    row.as_ref().map(user_of).transpose()
}

/// Opens a browser session for a user; returns the cookie value.
pub async fn create_session(pool: &SqlitePool, user: &User, hours: i64) -> ApiResult<String> {
    let secret = new_secret("mgs_").map_err(ApiError::internal)?;
    let expires =
        estimator::time::format_utc(&(chrono::Utc::now() + chrono::Duration::hours(hours)));
    sqlx::query("INSERT INTO sessions (hash, user_id, created_at, expires_at) VALUES (?, ?, ?, ?)")
        .bind(hash_secret(&secret))
        .bind(user.id)
        .bind(now())
        .bind(expires)
        .execute(pool)
        .await?;
    Ok(secret)
}

pub async fn delete_session(pool: &SqlitePool, cookie: &str) -> ApiResult<()> {
    sqlx::query("DELETE FROM sessions WHERE hash = ?")
        .bind(hash_secret(cookie))
        .execute(pool)
        .await?;
    Ok(())
}

/// Appends to the audit log.
pub async fn audit(
    tx: &mut Tx<'_>,
    user_id: Option<i64>,
    action: &str,
    object: &str,
    detail: Option<&str>,
) -> Result<(), sqlx::Error> {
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
