//! What the people on shift rely on: metrics, readiness, every error as a problem document, and
//! a health check that fails with status 1.
use crate::common::*;
use serde_json::Value;

#[tokio::test(flavor = "multi_thread")]
async fn metrics_readiness_and_every_error_a_problem() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("ops.db");
    let admin = token(&db, "admin", "admin");
    let mut s = Server::in_process(&db, None);
    let c = client();
    let sat = c
        .post(s.url("/api/v1/satellites/presets/siriussat-1"))
        .bearer_auth(&admin)
        .json_value()
        .await["id"]
        .as_i64()
        .unwrap();
    let (_, sim) = simulated(120.0);
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .send()
        .await
        .unwrap();
    assert_eq!(up.status(), 201);
    for _ in 0..3 {
        assert_eq!(
            c.get(s.url(&format!("/api/v1/satellites/{sat}")))
                .bearer_auth(&admin)
                .status_code()
                .await,
            200
        );
    }
    let metrics = |c: reqwest::Client, url: String| async move {
        let r = c.get(url).send().await.unwrap();
        assert_eq!(r.status(), 200);
        assert!(r.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("application/openmetrics-text"));
        r.text().await.unwrap()
    };
    let text = metrics(c.clone(), s.url("/metrics")).await;
    assert!(text.contains(r#"magops_http_requests_total{route="/api/v1/satellites/{id}",method="GET",status="200"} 3"#), "{text}");
    assert!(text.contains("magops_run_queue_depth 1"), "{text}");
    s.drive().await;
    let text = metrics(c.clone(), s.url("/metrics")).await;
    assert!(text.contains("magops_run_queue_depth 0"), "{text}");
    // Ready: an API-only instance needs no worker.
    let ready: Value = c.get(s.url("/readyz")).json_value().await;
    assert_eq!(ready["status"], "ready", "{ready}");
    // Errors nobody's handler wrote are problems too.
    for (method, path, status) in [
        (reqwest::Method::DELETE, "/api/v1/audit", 405),
        (reqwest::Method::GET, "/api/v1/runs/abc", 400),
        (reqwest::Method::GET, "/api/v1/audit?after=abc", 400),
        (reqwest::Method::PUT, "/api/v1/satellites/1", 405),
    ] {
        let r = c
            .request(method.clone(), s.url(path))
            .bearer_auth(&admin)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), status, "{method} {path}");
        assert_eq!(
            r.headers()["content-type"],
            "application/problem+json",
            "{method} {path}"
        );
        if status == 405 {
            assert!(r.headers().contains_key("allow"), "{method} {path}");
        }
        let body: Value = r.json().await.unwrap();
        assert_eq!(body["status"], status);
        assert!(!body["detail"].as_str().unwrap().is_empty());
    }
    let r = c.get(s.url("/api/v1/satellites")).send().await.unwrap();
    assert_eq!(r.status(), 401);
    assert_eq!(r.headers()["www-authenticate"], "Bearer realm=\"magops\"");
    // The health check: 0 while serving (a process here), 1 when nothing answers.
    let served = Server::start(&dir.path().join("hc.db"), &["--no-demo"]);
    let addr = served.base.trim_start_matches("http://").to_string();
    // Ready once its worker showed life (it starts with the service).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    loop {
        let r = c.get(served.url("/readyz")).send().await.unwrap();
        if r.status() == 200 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "never ready: {}",
            r.text().await.unwrap()
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    let ok = std::process::Command::new(BIN)
        .args(["healthcheck", "--addr", &addr])
        .output()
        .unwrap();
    assert_eq!(ok.status.code(), Some(0));
    drop(served);
    let down = std::process::Command::new(BIN)
        .args(["healthcheck", "--addr", &addr])
        .output()
        .unwrap();
    assert_eq!(
        down.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&down.stderr)
    );
}
