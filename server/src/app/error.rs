//! What a use case fails with: a rule refused, the database failed, the queue refused, or
//! something of ours broke. `http::error` alone maps each to its answer.
use crate::app::runs::QueueError;
use crate::db::DbError;
use crate::domain::RuleError;

/// What is said of a fault of ours.
pub const FAILED: &str = "the server failed; the request was not applied";

/// A use case's failure, by the room it came from.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error(transparent)]
    Rule(#[from] RuleError),
    #[error(transparent)]
    Db(#[from] DbError),
    #[error(transparent)]
    Queue(#[from] QueueError),
    /// A fault of ours (a document that does not serialise, a task that died); logged where it
    /// is made, its detail never shown to the client.
    #[error("{0}")]
    Internal(String),
}

/// The result of a use case.
pub type AppResult<T> = Result<T, AppError>;

impl AppError {
    /// What may be said about it outside (a station's answer, a warning, a job's log line):
    /// a rule's or the queue's own words; of the database or a fault of ours, no more than
    /// its kind.
    pub fn public_detail(&self) -> String {
        match self {
            Self::Rule(e) if e.kind == crate::domain::RuleKind::Corrupt => FAILED.to_string(),
            Self::Rule(e) => e.detail.clone(),
            Self::Queue(QueueError::Db(e)) | Self::Db(e) => match e {
                DbError::Busy(_) => {
                    "the database is busy: nothing was applied, retry in a few seconds".into()
                }
                DbError::NotFound => "the row does not exist".into(),
                DbError::Duplicate(w) | DbError::MissingReference(w) => w.clone(),
                DbError::Other(_) => FAILED.to_string(),
            },
            Self::Queue(QueueError::Corrupt(_)) | Self::Internal(_) => FAILED.to_string(),
            Self::Queue(e) => e.to_string(),
        }
    }

    /// A fault of ours, logged now.
    pub fn internal(detail: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {detail}");
        Self::Internal(detail.to_string())
    }
}

/// A transaction's own calls (begin, commit) fail as the database does.
impl From<sqlx::Error> for AppError {
    fn from(e: sqlx::Error) -> Self {
        Self::Db(e.into())
    }
}

impl From<estimator::Error> for AppError {
    fn from(e: estimator::Error) -> Self {
        Self::Rule(e.into())
    }
}
