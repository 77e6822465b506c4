//! Problem details at the edge (issue 24 item 4): a path or query that does not parse answers a
//! problem naming the parameter, in words (never axum's `Invalid URL: Cannot parse `` to a
//! `i64`` nor the Rust parser's text), and no detail carries a control character, also when
//! the request's own bytes are echoed back.
use crate::common::*;
use serde_json::Value;

/// Fails on the old edge, which passed axum's rejection text through as the detail.
#[tokio::test(flavor = "multi_thread")]
async fn path_and_query_rejections_name_the_parameter_in_words() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    for (path, field, says) in [
        (
            "/api/v1/satellites//passes",
            "id",
            "the path's `id` is empty: it must be a whole number",
        ),
        (
            "/api/v1/satellites/abc",
            "id",
            "the path's `id` must be a whole number, not `abc`",
        ),
        (
            "/api/v1/passes/%1B%5B31mred",
            "id",
            "the path's `id` must be a whole number, not `\\u{1b}[31mred`",
        ),
        (
            "/api/v1/runs/1/plots/residuals.svg?from_s=abc",
            "from_s",
            "the query parameter `from_s` is not valid",
        ),
    ] {
        let (st, body) = w.get(path, &w.admin).await;
        assert_eq!(st, 400, "{path}: {body}");
        let detail = body["detail"].as_str().unwrap_or_default();
        assert!(detail.starts_with(says), "{path}: {body}");
        assert_eq!(body["field"], Value::from(field), "{path}: {body}");
        for bad in ["Invalid URL", "Cannot parse", "Failed to deserialize"] {
            assert!(!detail.contains(bad), "{path}: {body}");
        }
        assert!(
            !detail.chars().any(char::is_control),
            "{path}: a control character in {detail:?}"
        );
    }
}
