//! The one place errors become answers: each room's error ([`RuleError`], [`DbError`],
//! [`QueueError`], [`AppError`]) is mapped here to a status and the problem document (RFC 9457,
//! `application/problem+json`), a 503 with `Retry-After`.
use crate::app::runs::QueueError;
use crate::app::AppError;
use crate::db::DbError;
use crate::domain::{RuleError, RuleKind};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use super::problems::{self, Kind};

/// The problem document (RFC 9457): its kind (`type` and `title`), status and the detail that
/// names the culprit.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Problem {
    #[serde(skip)]
    pub status: StatusCode,
    /// The kind of problem: `/problems/{slug}`, relative to the service's address, which
    /// serves a page on it (docs/api.md lists every kind); `about:blank` for a bare status.
    #[serde(rename = "type")]
    #[schema(example = "/problems/unprocessable")]
    pub type_uri: String,
    /// The kind's title, in sentence case; constant for a `type`.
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
    /// A problem of `kind`, with `detail` naming what is wrong.
    pub fn of(kind: Kind, detail: impl Into<String>) -> Self {
        Self::build(
            kind.status,
            kind.type_uri(),
            kind.title.to_string(),
            detail.into(),
        )
    }

    /// A problem for a bare `status` (an answer no handler of ours wrote): its kind's, or
    /// `about:blank` with the status's phrase for a status no kind has (RFC 9457 §4.2.1).
    pub fn for_status(status: StatusCode, detail: impl Into<String>) -> Self {
        match problems::for_status(status) {
            Some(kind) => Self::of(kind, detail),
            None => Self::build(
                status,
                "about:blank".to_string(),
                problems::sentence_case(status.canonical_reason().unwrap_or("Error")),
                detail.into(),
            ),
        }
    }

    fn build(status: StatusCode, type_uri: String, title: String, detail: String) -> Self {
        Self(Box::new(Problem {
            status,
            type_uri,
            title,
            detail,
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
        let mut e = Self::of(problems::TOO_MANY, detail);
        e.0.retry_after_s = Some(retry_after_s.max(1));
        e
    }
    /// 503: the service cannot take this now; retry after `retry_after_s`.
    pub fn unavailable(detail: impl Into<String>, retry_after_s: u64) -> Self {
        let mut e = Self::of(problems::UNAVAILABLE, detail);
        e.0.retry_after_s = Some(retry_after_s.max(1));
        e
    }
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::of(problems::BAD_REQUEST, detail)
    }
    pub fn unprocessable(detail: impl Into<String>) -> Self {
        Self::of(problems::UNPROCESSABLE, detail)
    }
    pub fn not_found(what: &str) -> Self {
        Self::of(problems::NOT_FOUND, format!("{what} does not exist"))
    }
    pub fn conflict(detail: impl Into<String>) -> Self {
        Self::of(problems::CONFLICT, detail)
    }
    pub fn unauthorized(detail: impl Into<String>) -> Self {
        Self::of(problems::UNAUTHORIZED, detail)
    }
    pub fn forbidden(detail: impl Into<String>) -> Self {
        Self::of(problems::FORBIDDEN, detail)
    }
    pub fn unsupported(detail: impl Into<String>) -> Self {
        Self::of(problems::UNSUPPORTED, detail)
    }
    pub fn too_large(limit: usize) -> Self {
        Self::of(
            problems::TOO_LARGE,
            format!("the body exceeds the limit of {limit} bytes"),
        )
    }
    pub fn internal(detail: impl std::fmt::Display) -> Self {
        tracing::error!("internal error: {detail}");
        Self::failed()
    }
    /// 500 for a fault already logged.
    fn failed() -> Self {
        Self::of(problems::INTERNAL, crate::app::error::FAILED)
    }
    pub fn reasons(mut self, reasons: Vec<String>) -> Self {
        self.0.reasons = reasons;
        self
    }
    /// 503: SQLite's write lock could not be had within the busy timeout (or no connection was
    /// free in time). Nothing was applied; the client may retry after `Retry-After` seconds.
    pub fn busy(e: &dyn std::fmt::Display) -> Self {
        tracing::debug!("database busy: {e}");
        Self::of(
            problems::BUSY,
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
    // Rows, frames and bytes are located by the rules that read the input: they come with a
    // `RuleError` (`From<RuleError>` below), never set here.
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

impl From<RuleError> for ApiError {
    fn from(e: RuleError) -> Self {
        let r = *e.0;
        let mut api = match r.kind {
            RuleKind::Malformed => Self::bad_request(r.detail),
            RuleKind::Invalid => Self::unprocessable(r.detail),
            RuleKind::NotFound => Self::of(problems::NOT_FOUND, r.detail),
            RuleKind::Conflict => Self::conflict(r.detail),
            RuleKind::TooMany { retry_s } => Self::too_many(r.detail, retry_s),
            RuleKind::Unavailable { retry_s } => Self::unavailable(r.detail, retry_s),
            RuleKind::Unauthenticated => Self::unauthorized(r.detail),
            RuleKind::Forbidden => Self::forbidden(r.detail),
            RuleKind::Unsupported => Self::unsupported(r.detail),
            RuleKind::TooLarge { limit } => Self::too_large(limit),
            // Logged where it was made; the client learns only that we failed.
            RuleKind::Corrupt => Self::failed(),
        };
        let p = &mut api.0;
        p.field = r.field;
        p.row = r.row;
        p.frame = r.frame;
        p.byte = r.byte;
        p.reasons = r.reasons;
        p.existing_id = r.existing_id;
        api
    }
}

/// Busy → 503, not found → 404, a constraint → 409 or 422.
impl From<DbError> for ApiError {
    fn from(e: DbError) -> Self {
        match e {
            DbError::Busy(_) => Self::busy(&e),
            DbError::NotFound => Self::not_found("the row"),
            DbError::Duplicate(what) => Self::conflict(what),
            DbError::MissingReference(what) => Self::unprocessable(what),
            DbError::Other(e) => Self::internal(e),
        }
    }
}

/// sqlx errors in a handler (a transaction's commit) take the database's mapping.
impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        DbError::from(e).into()
    }
}

impl From<QueueError> for ApiError {
    fn from(e: QueueError) -> Self {
        let detail = e.to_string();
        match e {
            QueueError::NoPass(_) => Self::of(problems::NOT_FOUND, detail),
            QueueError::NoSamples(_) | QueueError::NoTle(_) => Self::conflict(detail),
            QueueError::ForeignTle { .. } => Self::unprocessable(detail).field("tle_id"),
            QueueError::Full { .. } => Self::too_many(detail, 30),
            QueueError::Options(_) => Self::unprocessable(detail).field("options.attitude_starts"),
            QueueError::Corrupt(_) => Self::internal(detail),
            QueueError::Db(e) => e.into(),
        }
    }
}

impl From<AppError> for ApiError {
    fn from(e: AppError) -> Self {
        match e {
            AppError::Rule(e) => e.into(),
            AppError::Db(e) => e.into(),
            AppError::Queue(e) => e.into(),
            // Logged where it was made.
            AppError::Internal(_) => Self::failed(),
        }
    }
}

impl From<estimator::Error> for ApiError {
    fn from(e: estimator::Error) -> Self {
        RuleError::from(e).into()
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        // No control character reaches a reader (a terminal, the dashboard) from any detail:
        // a path or value echoed back may carry them.
        let mut problem = *self.0;
        problem.detail = printable(&problem.detail);
        problem.title = printable(&problem.title);
        // Into the request's span, so that its log lines (`answered` among them) say why.
        tracing::Span::current().record("detail", problem.detail.as_str());
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut response = (
            problem.status,
            [(header::CONTENT_TYPE, "application/problem+json")],
            body,
        )
            .into_response();
        let retry = problem
            .retry_after_s
            .or((problem.status == StatusCode::SERVICE_UNAVAILABLE).then_some(RETRY_AFTER_S));
        if let Some(s) = retry {
            response.headers_mut().insert(header::RETRY_AFTER, s.into());
        }
        response
    }
}

/// `text` with each control character written out as an escape (`\u{1b}`), a line break or
/// tab as a space.
fn printable(text: &str) -> String {
    if !text.chars().any(char::is_control) {
        return text.to_string();
    }
    text.chars()
        .map(|c| match c {
            '\n' | '\r' | '\t' => " ".to_string(),
            c if c.is_control() => c.escape_unicode().to_string(),
            c => c.to_string(),
        })
        .collect()
}

/// A value from the request, as a detail quotes it: printable and at most 40 characters.
fn quoted(value: &str) -> String {
    let v = printable(value);
    match v.char_indices().nth(40) {
        Some((i, _)) => format!("`{}…`", &v[..i]),
        None => format!("`{v}`"),
    }
}

/// A path segment with its `%XX` escapes decoded (as axum decodes it before parsing).
fn percent_decoded(segment: &str) -> String {
    let b = segment.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
            Some(byte) if b[i] == b'%' => {
                out.push(byte);
                i += 3;
            }
            _ => {
                out.push(b[i]);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// What a Rust type is called in a detail.
fn kind_of(rust_type: &str) -> &str {
    match rust_type {
        "i8" | "i16" | "i32" | "i64" | "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number",
        "f32" | "f64" => "a number",
        "bool" => "true or false",
        other => other,
    }
}

/// axum's rejection of a path that did not parse (`Invalid URL: Cannot parse `abc` to a
/// `i64``) as a detail naming the path parameter (found by laying the route's template over
/// the path) and what it must be, or None for another text.
fn path_detail(text: &str, template: Option<&str>, path: &str) -> Option<(String, Option<String>)> {
    let rest = text.strip_prefix("Invalid URL: ")?;
    // `Cannot parse `VALUE` to a `TYPE`` or `Cannot parse `KEY` with value `VALUE` to a `TYPE``.
    let ticks: Vec<&str> = rest.split('`').collect();
    let (key, value, ty) = match ticks.as_slice() {
        [_, k, " with value ", v, _, t, ..] => (Some(k.to_string()), *v, *t),
        [_, v, _, t, ..] => (None, *v, *t),
        _ => return Some(("the path is not valid".into(), None)),
    };
    let key = key.or_else(|| {
        let template = template?;
        let params: Vec<(&str, &str)> = template
            .split('/')
            .zip(path.split('/'))
            .filter_map(|(t, p)| Some((t.strip_prefix('{')?.strip_suffix('}')?, p)))
            .collect();
        params
            .iter()
            .find(|(_, p)| percent_decoded(p) == value)
            .or(params.first())
            .map(|(name, _)| name.to_string())
    });
    let name = key.as_deref().unwrap_or("parameter");
    let detail = if value.is_empty() {
        format!("the path's `{name}` is empty: it must be {}", kind_of(ty))
    } else {
        format!(
            "the path's `{name}` must be {}, not {}",
            kind_of(ty),
            quoted(value)
        )
    };
    Some((detail, key))
}

/// axum's rejection of a query string (`Failed to deserialize query string: limit: invalid
/// digit found in string`) as a detail naming the parameter, or None for another text.
fn query_detail(text: &str) -> Option<(String, Option<String>)> {
    let rest = text.strip_prefix("Failed to deserialize query string: ")?;
    Some(match rest.split_once(": ") {
        Some((name, why)) if !name.contains(' ') => (
            format!(
                "the query parameter `{name}` is not valid: {}",
                printable(why)
            ),
            Some(name.to_string()),
        ),
        _ => (
            format!("the query string is not valid: {}", printable(rest)),
            None,
        ),
    })
}

/// Logs every 503 with its route (method and matched route template), so that a busy database
/// shows in the log with where it hurt. Installed on the whole router. The template, not the
/// path: a station's token may be a path segment (`/api/v1/sids/{station_token}/telemetry`).
pub async fn log_unavailable(
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let method = request.method().clone();
    let route = request
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map_or("(unmatched)", axum::extract::MatchedPath::as_str)
        .to_string();
    let response = next.run(request).await;
    if response.status() == StatusCode::SERVICE_UNAVAILABLE {
        tracing::warn!(%method, %route, "503: database busy beyond the busy timeout");
    }
    response
}

/// The request timeout's bare 408 as a problem document, like every other failure.
pub async fn timeout_problem(
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let response = next.run(request).await;
    if response.status() == StatusCode::REQUEST_TIMEOUT {
        tracing::warn!("408: the request took longer than the timeout");
        return ApiError::of(
            problems::REQUEST_TIMEOUT,
            "the request took longer than the service's request timeout; nothing was applied unless a later read shows it",
        )
        .into_response();
    }
    response
}

/// Every failure as `application/problem+json`, also those no handler of ours wrote: axum's
/// own rejections of a path or query that does not parse (400), a method the route lacks (405,
/// keeping `Allow`), a body the layer cut off (413). A 401 says how to authenticate
/// (`WWW-Authenticate`).
pub async fn every_error_a_problem(
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let method = request.method().clone();
    let template = request
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map(|m| m.as_str().to_string());
    let path = request.uri().path().to_string();
    let response = next.run(request).await;
    let status = response.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/problem+json"));
    let mut response = if is_problem {
        response
    } else {
        let (parts, body) = response.into_parts();
        // axum's rejections are short text; never read more than a little of anything.
        let text = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
        let text = String::from_utf8_lossy(&text).trim().to_string();
        let detail = match status {
            // An invented method is not echoed (it may be kilobytes, and the detail is logged).
            StatusCode::METHOD_NOT_ALLOWED => match crate::metrics::method_label(&method) {
                "other" => "this method is not allowed on this path".to_string(),
                known => format!("{known} is not allowed on this path"),
            },
            _ if text.is_empty() => status.canonical_reason().unwrap_or("error").to_string(),
            _ => text,
        };
        // A path or query that did not parse: in words naming the parameter, never the Rust
        // parser's text.
        let (detail, field) = match status {
            StatusCode::BAD_REQUEST => path_detail(&detail, template.as_deref(), &path)
                .or_else(|| query_detail(&detail))
                .unwrap_or((detail, None)),
            _ => (detail, None),
        };
        let mut problem = ApiError::for_status(status, detail);
        if let Some(field) = field {
            problem = problem.field(field);
        }
        let mut fresh = problem.into_response();
        for name in [header::ALLOW, header::RETRY_AFTER] {
            if let Some(v) = parts.headers.get(&name) {
                fresh.headers_mut().insert(name, v.clone());
            }
        }
        fresh
    };
    if status == StatusCode::UNAUTHORIZED {
        response.headers_mut().insert(
            header::WWW_AUTHENTICATE,
            axum::http::HeaderValue::from_static("Bearer realm=\"magops\""),
        );
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A busy database is answered 503 with Retry-After (a retry may succeed), never 500; a
    /// fault of ours 500 without its detail.
    #[test]
    fn busy_is_503_with_retry_after_and_a_fault_keeps_its_detail() {
        let busy = ApiError::from(DbError::Busy(sqlx::Error::PoolTimedOut)).into_response();
        assert_eq!(busy.status(), StatusCode::SERVICE_UNAVAILABLE);
        assert!(busy.headers().contains_key(header::RETRY_AFTER));
        let fault = ApiError::from(AppError::internal("secret path /var/x"));
        assert_eq!(fault.status, StatusCode::INTERNAL_SERVER_ERROR);
        assert!(!fault.detail.contains("secret"));
        let corrupt = ApiError::from(RuleError::corrupt("secret"));
        assert_eq!(corrupt.status, StatusCode::INTERNAL_SERVER_ERROR);
        assert!(!corrupt.detail.contains("secret"));
    }

    /// axum's path and query rejections in words naming the parameter, without its parser's
    /// text or any control character.
    #[test]
    fn path_and_query_rejections_name_the_parameter() {
        let (d, f) = path_detail(
            "Invalid URL: Cannot parse `` to a `i64`",
            Some("/api/v1/satellites/{id}/passes"),
            "/api/v1/satellites//passes",
        )
        .unwrap();
        assert_eq!(d, "the path's `id` is empty: it must be a whole number");
        assert_eq!(f.as_deref(), Some("id"));
        let (d, f) = path_detail(
            "Invalid URL: Cannot parse `a\u{1b}b` to a `i64`",
            Some("/api/v1/passes/{pass}/runs/{run}"),
            "/api/v1/passes/1/runs/a%1Bb",
        )
        .unwrap();
        assert_eq!(
            d,
            "the path's `run` must be a whole number, not `a\\u{1b}b`"
        );
        assert_eq!(f.as_deref(), Some("run"));
        let (d, f) = query_detail(
            "Failed to deserialize query string: limit: invalid digit found in string",
        )
        .unwrap();
        assert_eq!(
            d,
            "the query parameter `limit` is not valid: invalid digit found in string"
        );
        assert_eq!(f.as_deref(), Some("limit"));
        assert!(path_detail("something else", None, "/").is_none());
        assert_eq!(printable("a\u{7}b\nc"), "a\\u{7}b c");
    }

    /// Each rule's kind keeps the status and title the API always gave it, and its locators.
    #[test]
    fn rule_kinds_keep_their_statuses() {
        let cases = [
            (RuleError::malformed("x"), 400),
            (RuleError::invalid("x").field("f").row(3), 422),
            (RuleError::not_found("pass 1"), 404),
            (RuleError::conflict("x").existing_id(7), 409),
            (RuleError::too_many("x", 30), 429),
            (RuleError::unavailable("x", 5), 503),
            (RuleError::unauthenticated("x"), 401),
            (RuleError::forbidden("x"), 403),
            (RuleError::unsupported("x"), 415),
            (RuleError::too_large(10), 413),
        ];
        for (rule, status) in cases {
            let api = ApiError::from(rule.clone());
            assert_eq!(api.status_code, status, "{rule}");
            assert_eq!(api.field, rule.field);
            assert_eq!(api.row, rule.row);
            assert_eq!(api.existing_id, rule.existing_id);
        }
        let full = ApiError::from(QueueError::Full { pending: 3, max: 3 });
        assert_eq!((full.status_code, full.retry_after_s), (429, Some(30)));
        let foreign = ApiError::from(QueueError::ForeignTle {
            tle: 1,
            satellite: 2,
        });
        assert_eq!(foreign.field.as_deref(), Some("tle_id"));
    }
}
