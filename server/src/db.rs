//! The SQLite database: opening (WAL, foreign keys, full sync so that an accepted upload
//! survives a crash), migrations, and the queries. Functions take the pool or a transaction.
use crate::error::{ApiError, ApiResult};
use sha2::{Digest, Sha256};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};
use std::str::FromStr;
use std::time::Duration;

pub type Tx<'a> = sqlx::Transaction<'a, sqlx::Sqlite>;

/// How long a connection waits for SQLite's write lock before the request gives up with 503.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(10);

/// Begins a transaction that may write. Every write path uses this instead of `pool.begin()`.
///
/// Why `BEGIN IMMEDIATE`: a plain (deferred) `BEGIN` starts as a reader and upgrades to a writer
/// at its first write. Under WAL, when another connection has committed since this one's read
/// snapshot was taken, that upgrade fails *at once* with `SQLITE_BUSY` (`SQLITE_BUSY_SNAPSHOT`,
/// 517): the busy handler is not called, because waiting could never make the stale snapshot
/// current, so `busy_timeout` is no help and the request answered 500. `BEGIN IMMEDIATE` takes
/// the write (RESERVED) lock up front, before anything is read; a writer that finds the lock
/// taken waits in the busy handler for up to [`BUSY_TIMEOUT`], in turn. Readers are unaffected:
/// under WAL they keep reading their snapshot while one writer writes. Single autocommit
/// statements need no helper: SQLite takes the write lock when such a statement starts.
pub async fn begin_write(pool: &SqlitePool) -> Result<Tx<'static>, sqlx::Error> {
    pool.begin_with("BEGIN IMMEDIATE").await
}

/// Whether an error is SQLite's "database is busy / locked" (`SQLITE_BUSY` = 5 or
/// `SQLITE_LOCKED` = 6, with any extended code such as 517 `SQLITE_BUSY_SNAPSHOT` or 261
/// `SQLITE_BUSY_RECOVERY`), or the pool had no connection free in time: the request may succeed
/// if retried.
pub fn is_busy(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(d) => d
            .code()
            .and_then(|c| c.parse::<i32>().ok())
            .is_some_and(|c| matches!(c & 0xff, 5 | 6)),
        sqlx::Error::PoolTimedOut => true,
        _ => false,
    }
}

/// Opens (creating if needed) the database file and applies the migrations.
pub async fn open(path: &str) -> anyhow::Result<SqlitePool> {
    let options = SqliteConnectOptions::from_str(&format!("sqlite://{path}"))?
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .foreign_keys(true)
        .busy_timeout(BUSY_TIMEOUT);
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
    let mut tx = begin_write(pool).await?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    async fn count(tx: &mut Tx<'_>) -> i64 {
        sqlx::query_scalar("SELECT count(*) FROM audit")
            .fetch_one(&mut **tx)
            .await
            .unwrap()
    }

    /// The cause of issue 10, at the database layer: a deferred transaction that read and then
    /// writes after another connection committed is refused at once with SQLITE_BUSY (the busy
    /// timeout never runs), which the API answered with 500. With `begin_write` the second
    /// writer waits its turn and succeeds, seeing the first one's write.
    #[tokio::test]
    async fn deferred_upgrade_is_refused_at_once_but_begin_write_waits() {
        let dir = tempfile::tempdir().unwrap();
        let pool = open(dir.path().join("t.db").to_str().unwrap())
            .await
            .unwrap();

        // Today's pattern (`pool.begin()`, read, then write) racing another writer.
        let mut deferred = pool.begin().await.unwrap();
        let before = count(&mut deferred).await;
        let mut other = begin_write(&pool).await.unwrap();
        audit(&mut other, None, "test.other", "t/1", None)
            .await
            .unwrap();
        other.commit().await.unwrap();
        let t = Instant::now();
        let e = audit(&mut deferred, None, "test.deferred", "t/1", None)
            .await
            .expect_err("the stale reader cannot become a writer");
        assert!(
            t.elapsed() < BUSY_TIMEOUT / 2,
            "refused at once, without the busy handler"
        );
        let code = match &e {
            sqlx::Error::Database(d) => d.code().unwrap().parse::<i32>().unwrap(),
            other => panic!("not a database error: {other}"),
        };
        assert_eq!(code & 0xff, 5, "SQLITE_BUSY (extended code {code})");
        assert!(is_busy(&e));
        // The API answers it 503 with Retry-After, not 500.
        let response = axum::response::IntoResponse::into_response(ApiError::from(e));
        assert_eq!(response.status(), 503);
        assert!(response.headers().contains_key("retry-after"));
        drop(deferred);

        // The fix: both start as writers; the second waits for the first and then succeeds.
        let mut first = begin_write(&pool).await.unwrap();
        let seen_by_first = count(&mut first).await;
        assert_eq!(seen_by_first, before + 1);
        let pool2 = pool.clone();
        let second = tokio::spawn(async move {
            let t = Instant::now();
            let mut tx = begin_write(&pool2).await?;
            let seen = count(&mut tx).await;
            audit(&mut tx, None, "test.second", "t/2", None).await?;
            tx.commit().await?;
            Ok::<_, sqlx::Error>((t.elapsed(), seen))
        });
        // Hold the write lock for a while, as a slow request or the worker would.
        tokio::time::sleep(Duration::from_millis(300)).await;
        audit(&mut first, None, "test.first", "t/2", None)
            .await
            .unwrap();
        first.commit().await.unwrap();
        let (waited, seen) = second.await.unwrap().expect("the second writer succeeds");
        assert!(
            waited >= Duration::from_millis(250),
            "it waited its turn ({waited:?})"
        );
        assert_eq!(seen, before + 2, "and read after the first writer's commit");
        let total: i64 = sqlx::query_scalar("SELECT count(*) FROM audit")
            .fetch_one(&pool)
            .await
            .unwrap();
        assert_eq!(total, before + 3);
    }
}
