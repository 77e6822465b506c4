//! The database (SQLite embedded, or PostgreSQL shared by several instances): opening (WAL, foreign keys, full sync so that an accepted upload
//! survives a crash), migrations, and the queries, one function per query on the pool or a
//! transaction, reading rows into `FromRow` structs by column name. No HTTP here: functions give
//! [`DbError`], which `http::error` maps.
pub mod alarms;
pub mod audit;
pub mod calibrations;
pub mod copy;
mod error;
pub mod live;
pub mod metrics;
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
pub use users::{create_session, create_token, delete_session, user_by_session, Bearer, User};

use sha2::{Digest, Sha256};
use sqlx::any::AnyPoolOptions;
use sqlx::Executor;

/// The pool: SQLite (the embedded default) or PostgreSQL (several instances sharing one
/// database), behind sqlx's `Any` driver so that both run the same SQL text (`$n` parameters,
/// which SQLite accepts too). Where SQL differs, a function asks [`is_postgres`].
pub type Pool = sqlx::AnyPool;
pub type Tx<'a> = sqlx::Transaction<'a, sqlx::Any>;

/// Connections in the pool.
const POOL_CONNECTIONS: u32 = 8;

/// The PostgreSQL advisory lock every write transaction takes (see [`begin_write`]), with the
/// schema's hash as its second half: one lock per mission, should several share a database.
const WRITE_LOCK: i32 = 0x4d61_674f; // "MagO"

/// Whether the pool is PostgreSQL's.
pub fn is_postgres(pool: &Pool) -> bool {
    is_postgres_url(pool.connect_options().database_url.as_str())
}

fn is_postgres_url(url: &str) -> bool {
    url.starts_with("postgres://") || url.starts_with("postgresql://")
}

/// The URL of `--db`: a `postgres://` or `sqlite://` URL as given, a bare path as SQLite's.
pub fn url_of(db: &str) -> String {
    if is_postgres_url(db) || db.starts_with("sqlite:") {
        db.to_string()
    } else {
        format!("sqlite://{db}")
    }
}

/// The SQLite file of `--db`, `None` for PostgreSQL.
pub fn sqlite_path(db: &str) -> Option<&str> {
    if is_postgres_url(db) {
        return None;
    }
    let path = db
        .strip_prefix("sqlite://")
        .or_else(|| db.strip_prefix("sqlite:"))
        .unwrap_or(db);
    Some(path.split('?').next().unwrap_or(path))
}

/// Begins a transaction that may write. Every write path uses this instead of `pool.begin()`.
///
/// Why `BEGIN IMMEDIATE` on SQLite: a plain (deferred) `BEGIN` starts as a reader and upgrades to
/// a writer at its first write. Under WAL, when another connection has committed since this
/// one's read snapshot was taken, that upgrade fails *at once* with `SQLITE_BUSY`
/// (`SQLITE_BUSY_SNAPSHOT`, 517): the busy handler is not called, because waiting could never
/// make the stale snapshot current, so `busy_timeout` is no help and the request answered 500.
/// `BEGIN IMMEDIATE` takes the write (RESERVED) lock up front, before anything is read; a writer
/// that finds the lock taken waits in the busy handler for up to [`BUSY_TIMEOUT`], in turn.
/// Readers are unaffected: under WAL they keep reading their snapshot while one writer writes.
///
/// On PostgreSQL the transaction takes one transaction-scoped advisory lock first: write
/// transactions of every instance then run one at a time, as on SQLite, so that the
/// read-then-write checks of the service (a user's pending runs, a package's state, the login
/// throttle) hold across instances without each being rewritten for READ COMMITTED. Reads and
/// the queue's claim (`FOR UPDATE SKIP LOCKED`, not a write transaction) stay concurrent.
pub async fn begin_write(pool: &Pool) -> DbResult<Tx<'static>> {
    if is_postgres(pool) {
        let mut tx = pool.begin().await?;
        // `SELECT 1 FROM`: the lock function gives `void`, which the `Any` driver cannot decode.
        sqlx::query("SELECT 1 FROM pg_advisory_xact_lock($1, hashtext(current_schema()))")
            .bind(WRITE_LOCK)
            .execute(&mut *tx)
            .await?;
        Ok(tx)
    } else {
        Ok(pool.begin_with("BEGIN IMMEDIATE").await?)
    }
}

/// Opens the database of `--db` (a SQLite file, created if needed, or a `postgres://` URL) and
/// applies its migrations.
pub async fn open(db: &str) -> anyhow::Result<Pool> {
    sqlx::any::install_default_drivers();
    let url = url_of(db);
    let pool = if is_postgres_url(&url) {
        AnyPoolOptions::new()
            .max_connections(POOL_CONNECTIONS)
            .acquire_timeout(BUSY_TIMEOUT)
            .connect(&url)
            .await?
    } else {
        // SQLite: WAL, foreign keys, full sync so that an accepted upload survives a crash.
        let url = if url.contains('?') {
            url
        } else {
            if let Some(path) = sqlite_path(db) {
                create_private(path)?;
            }
            format!("{url}?mode=rwc")
        };
        AnyPoolOptions::new()
            .max_connections(POOL_CONNECTIONS)
            .after_connect(|conn, _| {
                Box::pin(async move {
                    conn.execute(
                        format!(
                            "PRAGMA busy_timeout = {}; PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;",
                            BUSY_TIMEOUT.as_millis()
                        )
                        .as_str(),
                    )
                    .await?;
                    Ok(())
                })
            })
            .connect(&url)
            .await?
    };
    migrator(&pool).run(&pool).await?;
    Ok(pool)
}

/// Creates a missing database file readable by its owner only (0600, whatever the umask):
/// SQLite then creates the `-wal` and `-shm` files with the database file's permissions. It
/// holds token and session hashes and the audit. An existing file is left as it is, with a
/// warning when others may read it.
fn create_private(path: &str) -> anyhow::Result<()> {
    if path.is_empty() || path == ":memory:" || path.starts_with("file:") {
        return Ok(());
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
        let created = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path);
        match created {
            // `mode` is masked by the umask: set the bits outright.
            Ok(file) => file.set_permissions(std::fs::Permissions::from_mode(0o600))?,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let mode = std::fs::metadata(path)?.permissions().mode();
                if mode & 0o077 != 0 {
                    tracing::warn!(
                        "the database {path} is readable by others (mode {:o}): chmod 600 it",
                        mode & 0o777
                    );
                }
            }
            // A missing folder and the like: SQLite says so in its own words.
            Err(_) => {}
        }
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

/// The migrations of the pool's backend (one folder each, the same version numbers).
fn migrator(pool: &Pool) -> sqlx::migrate::Migrator {
    if is_postgres(pool) {
        sqlx::migrate!("../migrations/postgres")
    } else {
        sqlx::migrate!("../migrations/sqlite")
    }
}

/// The migrations applied to the database and those this binary knows.
pub async fn migrations_applied(pool: &Pool) -> DbResult<(usize, usize)> {
    let known = migrator(pool).migrations.len();
    let applied: i64 = sqlx::query_scalar("SELECT count(*) FROM _sqlx_migrations WHERE success")
        .fetch_one(pool)
        .await?;
    Ok((applied as usize, known))
}

/// Stores an enum as its lowercase text on both backends (sqlx's derive would make it a
/// PostgreSQL enum type): `text_column!(Type, Variant, …)`, the text being `Type::as_str`.
macro_rules! text_column {
    ($t:ty, $($v:ident),+) => {
        impl sqlx::Type<sqlx::Any> for $t {
            fn type_info() -> sqlx::any::AnyTypeInfo {
                <String as sqlx::Type<sqlx::Any>>::type_info()
            }
            fn compatible(ty: &sqlx::any::AnyTypeInfo) -> bool {
                <String as sqlx::Type<sqlx::Any>>::compatible(ty)
            }
        }
        impl<'q> sqlx::Encode<'q, sqlx::Any> for $t {
            fn encode_by_ref(
                &self,
                buf: &mut <sqlx::Any as sqlx::Database>::ArgumentBuffer<'q>,
            ) -> Result<sqlx::encode::IsNull, sqlx::error::BoxDynError> {
                <&str as sqlx::Encode<'q, sqlx::Any>>::encode(self.as_str(), buf)
            }
        }
        impl<'r> sqlx::Decode<'r, sqlx::Any> for $t {
            fn decode(value: sqlx::any::AnyValueRef<'r>) -> Result<Self, sqlx::error::BoxDynError> {
                let text = <&str as sqlx::Decode<'r, sqlx::Any>>::decode(value)?;
                $(if text == <$t>::$v.as_str() {
                    return Ok(<$t>::$v);
                })+
                Err(format!("not a {}: {text:?}", stringify!($t)).into())
            }
        }
    };
}
text_column!(Role, Viewer, Operator, Approver, Admin);
text_column!(
    crate::domain::runs::RunStatus,
    Queued,
    Running,
    Succeeded,
    Failed
);
text_column!(
    crate::domain::uplinks::UplinkState,
    Draft,
    Approved,
    Sent,
    Cancelled
);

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
    /// The first page of `limit` items, over all time.
    pub fn first(limit: i64) -> Self {
        Page {
            limit,
            after: None,
            from: None,
            to: None,
        }
    }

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
        // `http::error` answers a busy database 503 with Retry-After, not 500 (tested there).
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
