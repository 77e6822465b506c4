//! The one error the database functions give, classified once from sqlx's, in the API's words
//! (`http::error` maps them to answers).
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
    /// A unique constraint: the thing already exists (said in the API's words, e.g. "a station
    /// with this name already exists", never the database's constraint or table names).
    #[error("{0}")]
    Duplicate(String),
    /// A foreign key: the row refers to something that does not exist, or is still referred
    /// to (in the API's words).
    #[error("{0}")]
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
                tracing::debug!("unique violation: {}", d.message());
                DbError::Duplicate(duplicate_words(d.as_ref()))
            }
            sqlx::Error::Database(d) if d.is_foreign_key_violation() => {
                tracing::debug!("foreign key violation: {}", d.message());
                DbError::MissingReference(reference_words(d.as_ref()))
            }
            _ => DbError::Other(e),
        }
    }
}

/// The table and columns of a unique violation: SQLite says `UNIQUE constraint failed:
/// stations.name` (or `t.a, t.b`), PostgreSQL names the table and, in its detail, `Key
/// (name)=(…) already exists.`
fn unique_columns(d: &(dyn DatabaseError + 'static)) -> (String, Vec<String>) {
    if let Some(pg) = d.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
        let columns = pg
            .detail()
            .and_then(|x| x.strip_prefix("Key ("))
            .and_then(|x| x.split_once(")="))
            .map(|(cols, _)| cols.split(',').map(|c| c.trim().to_string()).collect())
            .unwrap_or_default();
        return (pg.table().unwrap_or_default().to_string(), columns);
    }
    let list = d
        .message()
        .split_once("constraint failed:")
        .map_or("", |(_, l)| l);
    let mut table = String::new();
    let mut columns = Vec::new();
    for item in list.split(',') {
        if let Some((t, c)) = item.trim().split_once('.') {
            table = t.to_string();
            columns.push(c.to_string());
        }
    }
    (table, columns)
}

/// A table's rows as the API calls them (with their article).
fn thing(table: &str) -> &'static str {
    match table {
        "users" => "a user",
        "satellites" => "a satellite",
        "stations" => "a ground station",
        "tles" => "a TLE",
        "passes" => "a pass",
        "runs" => "a run",
        "uplinks" => "an uplink package",
        "tokens" => "a token",
        "enrolments" => "an enrolment code",
        "calibrations" => "a calibration",
        _ => "a record",
    }
}

/// "A ground station with this name already exists", from the violation.
fn duplicate_words(d: &(dyn DatabaseError + 'static)) -> String {
    let (table, columns) = unique_columns(d);
    let cols: Vec<&str> = columns.iter().map(String::as_str).collect();
    let thing = thing(&table);
    let what = match cols.as_slice() {
        ["satellite_id", "line1", "line2"] => return "the satellite already has this TLE".into(),
        ["satellite_id", "sequence"] => {
            return "another package took this sequence number for the satellite at the same \
                    time; try again"
                .into()
        }
        ["name"] => "this name".to_string(),
        ["norad_id"] => "this NORAD id".to_string(),
        ["callsign"] => "this callsign".to_string(),
        [] => "these values".to_string(),
        many => format!("this {}", many.join(" and ").replace('_', " ")),
    };
    format!("{thing} with {what} already exists")
}

/// A foreign key violation in words. SQLite says no more than `FOREIGN KEY constraint
/// failed`; PostgreSQL's detail tells a missing target (`is not present in table`) from a row
/// still referred to (`is still referenced from table "passes"`).
fn reference_words(d: &(dyn DatabaseError + 'static)) -> String {
    let quoted = |text: &str, after: &str| -> Option<String> {
        let (_, rest) = text.split_once(after)?;
        rest.split('"').next().map(str::to_string)
    };
    if let Some(pg) = d.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
        let detail = pg.detail().unwrap_or("");
        if let Some(by) = quoted(detail, "is still referenced from table \"") {
            let target = quoted(pg.message(), "on table \"").unwrap_or_default();
            let target = thing(&target);
            let by = thing(&by);
            return format!("{target} that {by} still refers to cannot be removed or changed");
        }
        if let Some(target) = quoted(detail, "is not present in table \"") {
            return format!("it refers to {} that does not exist", thing(&target));
        }
    }
    "it refers to something that does not exist, or something still refers to it".into()
}
