//! The one error the database functions give, classified once from sqlx's, and its one mapping
//! to the API's answer (busy → 503, not found → 404, a constraint → 409 or 422).
use crate::error::ApiError;
use sqlx::error::DatabaseError;

/// What went wrong in the database.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// SQLite's write lock could not be had within the busy timeout (`SQLITE_BUSY`/`SQLITE_LOCKED`
    /// with any extended code), or no pool connection was free in time: a retry may succeed.
    #[error("the database is busy: {0}")]
    Busy(#[source] sqlx::Error),
    /// A query that must find a row found none.
    #[error("no such row")]
    NotFound,
    /// A unique constraint: the thing already exists.
    #[error("already exists: {0}")]
    Duplicate(String),
    /// A foreign key: the row refers to something that does not exist.
    #[error("refers to something that does not exist: {0}")]
    MissingReference(String),
    /// Anything else (I/O, a column that does not decode, a broken migration).
    #[error(transparent)]
    Other(sqlx::Error),
}

/// The result of a database function.
pub type DbResult<T> = Result<T, DbError>;

impl DbError {
    /// Whether the request may succeed if retried.
    pub fn is_busy(&self) -> bool {
        matches!(self, DbError::Busy(_))
    }
}

/// Whether a database error says "busy, try again": on SQLite `SQLITE_BUSY`/`SQLITE_LOCKED`
/// (the primary result code, the low byte of the extended code); on PostgreSQL a serialization
/// failure, a deadlock or a lock not available (SQLSTATE 40001, 40P01, 55P03).
fn is_busy(d: &(dyn DatabaseError + 'static)) -> bool {
    if let Some(pg) = d.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
        return matches!(pg.code(), "40001" | "40P01" | "55P03");
    }
    let primary = d
        .code()
        .and_then(|c| c.parse::<i32>().ok())
        .map(|c| c & 0xff);
    matches!(primary, Some(5 | 6))
}

impl From<sqlx::Error> for DbError {
    fn from(e: sqlx::Error) -> Self {
        match &e {
            sqlx::Error::PoolTimedOut => DbError::Busy(e),
            sqlx::Error::RowNotFound => DbError::NotFound,
            sqlx::Error::Database(d) if is_busy(d.as_ref()) => DbError::Busy(e),
            sqlx::Error::Database(d) if d.is_unique_violation() => {
                DbError::Duplicate(d.message().to_string())
            }
            sqlx::Error::Database(d) if d.is_foreign_key_violation() => {
                DbError::MissingReference(d.message().to_string())
            }
            _ => DbError::Other(e),
        }
    }
}

/// The one mapping of database errors to the API's answer.
impl From<DbError> for ApiError {
    fn from(e: DbError) -> Self {
        match e {
            DbError::Busy(_) => Self::busy(&e),
            DbError::NotFound => Self::not_found("the row"),
            DbError::Duplicate(what) => Self::conflict(format!("already exists: {what}")),
            DbError::MissingReference(what) => {
                Self::unprocessable(format!("refers to something that does not exist: {what}"))
            }
            DbError::Other(e) => Self::internal(e),
        }
    }
}

/// sqlx errors outside `db` (a transaction's commit) take the same mapping.
impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        DbError::from(e).into()
    }
}
