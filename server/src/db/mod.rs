//! The SQLite database: opening (WAL, foreign keys, full sync so that an accepted upload
//! survives a crash), migrations, and the queries, one function per query on the pool or a
//! transaction, reading rows into `FromRow` structs by column name. No HTTP here: functions give
//! [`DbError`], which `crate::error` maps.
pub mod audit;
mod error;
pub mod passes;
pub mod runs;
pub mod satellites;
pub mod stations;
pub mod tles;
pub mod uplinks;
pub mod users;
pub mod webhooks;

pub use crate::config::BUSY_TIMEOUT;
pub use crate::domain::roles::Role;
pub use audit::insert as audit;
pub use error::{DbError, DbResult};
pub use users::{
    create_session, create_token, delete_session, user_by_session, user_by_token, Authenticated,
    User,
};

use sha2::{Digest, Sha256};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::SqlitePool;
use std::str::FromStr;

pub type Tx<'a> = sqlx::Transaction<'a, sqlx::Sqlite>;

/// Connections in the pool.
const POOL_CONNECTIONS: u32 = 8;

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
pub async fn begin_write(pool: &SqlitePool) -> DbResult<Tx<'static>> {
    Ok(pool.begin_with("BEGIN IMMEDIATE").await?)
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
        .max_connections(POOL_CONNECTIONS)
        .connect_with(options)
        .await?;
    sqlx::migrate!("../migrations").run(&pool).await?;
    Ok(pool)
}

/// The migrations applied to the database and those this binary knows.
pub async fn migrations_applied(pool: &SqlitePool) -> DbResult<(usize, usize)> {
    let known = sqlx::migrate!("../migrations").migrations.len();
    let applied: i64 = sqlx::query_scalar("SELECT count(*) FROM _sqlx_migrations WHERE success")
        .fetch_one(pool)
        .await?;
    Ok((applied as usize, known))
}

/// A page of a list (checked by `crate::http::page`): every list function takes one and gives
/// up to `limit + 1` rows, newest first, so that the caller knows whether there is more.
#[derive(Debug, Clone)]
pub struct Page<K = i64> {
    pub limit: i64,
    /// Rows strictly after (older than) this sort key.
    pub after: Option<K>,
    /// RFC 3339 text as stored, inclusive, on the list's time column.
    pub from: Option<String>,
    /// The same, exclusive.
    pub to: Option<String>,
}

impl<K> Page<K> {
    /// Rows to fetch: one more than the page.
    pub fn fetch(&self) -> i64 {
        self.limit + 1
    }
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
pub fn new_secret(prefix: &str) -> DbResult<String> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes).map_err(|e| {
        DbError::Other(sqlx::Error::Io(std::io::Error::other(format!(
            "no randomness: {e}"
        ))))
    })?;
    Ok(format!("{prefix}{}", hex::encode(bytes)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ApiError;
    use std::time::Duration;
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
            DbError::Busy(sqlx::Error::Database(d)) => d.code().unwrap().parse::<i32>().unwrap(),
            other => panic!("not a busy database error: {other}"),
        };
        assert_eq!(code & 0xff, 5, "SQLITE_BUSY (extended code {code})");
        assert!(e.is_busy());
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
            Ok::<_, DbError>((t.elapsed(), seen))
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
