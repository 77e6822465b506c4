//! Strong entity tags for what never changes once written: a finished run's documents and
//! plots (RFC 9110 §8.8.3; `If-None-Match` §13.1.2, answered 304 §15.4.5).
//!
//! A finished run (succeeded or failed) is immutable in the database (no statement changes
//! its result after `finished_at` is set; a rerun is a new run), so its representation is a
//! function of the run id, its `finished_at`, the variant asked for (summary, series as JSON or
//! CSV, a plot with its window and size) and the code that renders it (this crate's version).
//! The tag is SHA-256 of those, so it can be checked before anything is loaded or rendered.
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};

/// The strong tag (quoted) of a finished run's `variant`.
pub fn finished_run(run_id: i64, finished_at: &str, variant: &str) -> String {
    let mut h = Sha256::new();
    for part in [
        env!("CARGO_PKG_VERSION"),
        &run_id.to_string(),
        finished_at,
        variant,
    ] {
        h.update(part.as_bytes());
        h.update([0u8]);
    }
    format!("\"{}\"", hex::encode(&h.finalize()[..16]))
}

/// Whether `If-None-Match` names `tag` (or is `*`). Weak tags (`W/"…"`) match too: the
/// comparison for `If-None-Match` is the weak one (RFC 9110 §13.1.2).
pub fn matches(headers: &HeaderMap, tag: &str) -> bool {
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(|t| t.trim())
        .any(|t| t == "*" || t.strip_prefix("W/").unwrap_or(t) == tag)
}

/// 304 Not Modified with the tag.
pub fn not_modified(tag: &str) -> Response {
    (StatusCode::NOT_MODIFIED, [(header::ETAG, tag.to_string())]).into_response()
}

/// Adds `ETag` to a response.
pub fn with_tag(mut res: Response, tag: &str) -> Response {
    if let Ok(v) = HeaderValue::from_str(tag) {
        res.headers_mut().insert(header::ETAG, v);
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_list_a_weak_form_and_a_star() {
        let tag = finished_run(1, "2024-01-01T00:00:00Z", "summary");
        assert_ne!(tag, finished_run(1, "2024-01-01T00:00:00Z", "series"));
        let mut h = HeaderMap::new();
        assert!(!matches(&h, &tag));
        h.insert(
            header::IF_NONE_MATCH,
            HeaderValue::from_str(&format!("\"x\", W/{tag}")).unwrap(),
        );
        assert!(matches(&h, &tag));
        h.insert(header::IF_NONE_MATCH, HeaderValue::from_static("*"));
        assert!(matches(&h, &tag));
    }
}
