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

/// Every problem names its kind by a `type` that the service serves as a page, with the kind's
/// one title: a rule's 422, a missing object's 404, axum's own 405 and 400, and a 401. Fails on
/// a kind without a page, on a title cased another way, and on an answer without `type`.
#[tokio::test(flavor = "multi_thread")]
async fn every_problem_has_a_type_that_resolves() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let anonymous = w.c.get(w.url("/api/v1/satellites")).send().await.unwrap();
    assert_eq!(anonymous.status(), 401);
    let anonymous: Value = anonymous.json().await.unwrap();
    let (s404, missing) = w.get("/api/v1/satellites/999", &w.admin).await;
    let (s400, unparsed) = w.get("/api/v1/satellites/abc", &w.admin).await;
    let (s422, invalid) = w
        .post_json(
            "/api/v1/satellites",
            &serde_json::json!({"name": "", "norad_id": 1}),
            &w.admin,
        )
        .await;
    let s405 =
        w.c.patch(w.url("/api/v1/satellites"))
            .bearer_auth(&w.admin.token)
            .send()
            .await
            .unwrap();
    assert_eq!(s405.status(), 405);
    let wrong_method: Value = s405.json().await.unwrap();
    for (status, body, kind, title) in [
        (401, &anonymous, "unauthorized", "Unauthorized"),
        (s404, &missing, "not-found", "Not found"),
        (s400, &unparsed, "bad-request", "Bad request"),
        (s422, &invalid, "unprocessable", "Unprocessable content"),
        (
            405,
            &wrong_method,
            "method-not-allowed",
            "Method not allowed",
        ),
    ] {
        let uri = format!("/problems/{kind}");
        assert_eq!(body["status"], Value::from(status), "{body}");
        assert_eq!(body["type"], Value::from(uri.as_str()), "{body}");
        assert_eq!(body["title"], Value::from(title), "{body}");
        let page = w.c.get(w.url(&uri)).send().await.unwrap();
        assert_eq!(page.status(), 200, "{uri}");
        assert!(page.headers()[reqwest::header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/html"));
        let html = page.text().await.unwrap();
        assert!(html.contains(&format!("<h1>{title}</h1>")), "{uri}: {html}");
        assert!(html.contains(&format!("HTTP {status}")), "{uri}: {html}");
    }
    let unknown =
        w.c.get(w.url("/problems/%3Cscript%3E"))
            .send()
            .await
            .unwrap();
    assert_eq!(unknown.status(), 404);
    let unknown: Value = unknown.json().await.unwrap();
    assert_eq!(unknown["type"], "/problems/not-found", "{unknown}");
    assert!(!unknown.to_string().contains("<script>"), "{unknown}");
}
