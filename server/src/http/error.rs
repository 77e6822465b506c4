//! The HTTP face of [`ApiError`]: every failure leaves as `application/problem+json` (RFC 9457),
//! a 503 with `Retry-After`.
use crate::error::RETRY_AFTER_S;
pub use crate::error::{ApiError, ApiResult, Problem};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        // Into the request's span, so that its log lines (`answered` among them) say why.
        tracing::Span::current().record("detail", self.detail.as_str());
        let body = serde_json::to_vec(&*self.0).unwrap_or_default();
        let mut response = (
            self.status,
            [(header::CONTENT_TYPE, "application/problem+json")],
            body,
        )
            .into_response();
        let retry = self
            .retry_after_s
            .or((self.status == StatusCode::SERVICE_UNAVAILABLE).then_some(RETRY_AFTER_S));
        if let Some(s) = retry {
            response.headers_mut().insert(header::RETRY_AFTER, s.into());
        }
        response
    }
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
        return ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "Request timeout",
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
        let title = status.canonical_reason().unwrap_or("Error");
        let mut fresh = ApiError::new(status, title, detail).into_response();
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
