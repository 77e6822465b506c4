//! The one application error: a problem (RFC 9457) with a status and a message that says what
//! is wrong and where (field, row and column, frame). Domain rules, ingestion and the HTTP layer
//! all speak it; `crate::http::error` turns it into the `application/problem+json` response.
use axum::http::StatusCode;
use serde::Serialize;

/// The problem document (RFC 9457): status, a short title and the detail that names the culprit.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Problem {
    #[serde(skip)]
    pub status: StatusCode,
    /// Short, constant description of the kind of problem.
    pub title: String,
    /// What exactly is wrong, naming the field, row and column, or frame.
    pub detail: String,
    /// The HTTP status, repeated in the body.
    #[serde(rename = "status")]
    pub status_code: u16,
    /// The field, column or parameter at fault, when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// The row (1-based, header = 1) or line at fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub row: Option<usize>,
    /// The frame (0-based) at fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<usize>,
    /// The byte offset at fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub byte: Option<usize>,
    /// Every reason, when a gate refuses for several.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub reasons: Vec<String>,
    /// Seconds after which a retry may succeed (sent as `Retry-After` too).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retry_after_s: Option<u64>,
    /// The existing object a 409 is about (the pass that already has an upload's bytes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub existing_id: Option<i64>,
}

/// An API error: a boxed [`Problem`], so that results stay small.
#[derive(Debug, Clone)]
pub struct ApiError(pub Box<Problem>);

impl std::ops::Deref for ApiError {
    type Target = Problem;
    fn deref(&self) -> &Problem {
        &self.0
    }
}

impl ApiError {
    pub fn new(status: StatusCode, title: &str, detail: impl Into<String>) -> Self {
        Self(Box::new(Problem {
            status,
            title: title.into(),
            detail: detail.into(),
            status_code: status.as_u16(),
            field: None,
            row: None,
            frame: None,
            byte: None,
            reasons: Vec::new(),
            retry_after_s: None,
            existing_id: None,
        }))
    }
    /// 429: too many attempts from this client; retry after `retry_after_s`.
    pub fn too_many(detail: impl Into<String>, retry_after_s: u64) -> Self {
        let mut e = Self::new(StatusCode::TOO_MANY_REQUESTS, "Too many requests", detail);
        e.0.retry_after_s = Some(retry_after_s.max(1));
        e
    }
    /// 503: the service cannot take this now; retry after `retry_after_s`.
    pub fn unavailable(detail: impl Into<String>, retry_after_s: u64) -> Self {
        let mut e = Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "Service unavailable",
            detail,
        );
        e.0.retry_after_s = Some(retry_after_s.max(1));
        e
    }
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "Bad request", detail)
    }
    pub fn unprocessable(detail: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "Unprocessable content",
            detail,
        )
    }
    pub fn not_found(what: &str) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            "Not found",
            format!("{what} does not exist"),
        )
    }
    pub fn conflict(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, "Conflict", detail)
    }
    pub fn unauthorized(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::UNAUTHORIZED, "Unauthorized", detail)
    }
    pub fn forbidden(detail: impl Into<String>) -> Self {
        Self::new(StatusCode::FORBIDDEN, "Forbidden", detail)
    }
    pub fn unsupported(detail: impl Into<String>) -> Self {
        Self::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "Unsupported media type",
            detail,
        )
    }
    pub fn too_large(limit: usize) -> Self {
        Self::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "Payload too large",
            format!("the body exceeds the limit of {limit} bytes"),
        )
    }
    pub fn internal(detail: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {detail}");
        Self::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "Internal error",
            "the server failed; the request was not applied",
        )
    }
    pub fn reasons(mut self, reasons: Vec<String>) -> Self {
        self.0.reasons = reasons;
        self
    }
    /// 503: SQLite's write lock could not be had within the busy timeout (or no connection was
    /// free in time). Nothing was applied; the client may retry after `Retry-After` seconds.
    pub fn busy(e: &dyn std::fmt::Display) -> Self {
        tracing::debug!("database busy: {e}");
        Self::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "Service busy",
            format!(
                "the database is busy: the write lock could not be had in time (busy timeout {} s); nothing was applied, retry in {RETRY_AFTER_S} s",
                crate::config::BUSY_TIMEOUT.as_secs()
            ),
        )
    }
    pub fn existing_id(mut self, id: i64) -> Self {
        self.0.existing_id = Some(id);
        self
    }
    pub fn field(mut self, field: impl Into<String>) -> Self {
        self.0.field = Some(field.into());
        self
    }
    pub fn row(mut self, row: usize) -> Self {
        self.0.row = Some(row);
        self
    }
    pub fn frame(mut self, frame: usize) -> Self {
        self.0.frame = Some(frame);
        self
    }
    pub fn byte(mut self, byte: usize) -> Self {
        self.0.byte = Some(byte);
        self
    }

    /// A JSON body that serde refused, with its line and column.
    pub fn json(e: &serde_json::Error) -> Self {
        Self::bad_request(format!(
            "invalid JSON at line {}, column {}: {e}",
            e.line(),
            e.column()
        ))
        .row(e.line())
    }
}

/// Deserialises JSON naming where it fails: 400 with line and column for a syntax error, 422
/// with the path (`samples[3].mag_nT`) for a value of the wrong shape.
pub fn from_json<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> ApiResult<T> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if inner.is_syntax() || inner.is_eof() {
            ApiError::json(&inner)
        } else {
            ApiError::unprocessable(format!("`{path}`: {inner}")).field(path)
        }
    })?;
    de.end().map_err(|e| ApiError::json(&e))?;
    Ok(value)
}

impl From<estimator::Error> for ApiError {
    fn from(e: estimator::Error) -> Self {
        use estimator::Error as E;
        let base = Self::unprocessable(e.to_string());
        match e {
            E::BadTelemetry { row, column, .. } => base.row(row).field(column),
            E::BadTle { line, .. } => base.row(line as usize).field("tle"),
            E::BadScenario { key, .. } => base.field(key),
            _ => base,
        }
    }
}

/// Seconds a client is asked to wait before retrying a 503.
pub const RETRY_AFTER_S: u64 = 2;

pub type ApiResult<T> = Result<T, ApiError>;

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.status_code, self.detail)
    }
}

impl std::error::Error for ApiError {}
