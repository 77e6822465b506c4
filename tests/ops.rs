//! What the people on shift rely on: metrics, readiness, every error as a problem document, and
//! a health check that fails with status 1.
use crate::common::*;
use serde_json::Value;

#[tokio::test(flavor = "multi_thread")]
async fn metrics_readiness_and_every_error_a_problem() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &mut w.s;
    let sat = preset(&c, s, &admin).await;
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
        // Prometheus asks for OpenMetrics (without it the classic text format comes back).
        let r = c
            .get(url)
            .header("accept", "application/openmetrics-text; version=1.0.0")
            .send()
            .await
            .unwrap();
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
        (
            reqwest::Method::GET,
            "/api/v1/satellites/1/predicted-passes?station=abc",
            400,
        ),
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

/// The webhook: an event written with its cause (a run that failed), retried with back-off
/// after the receiver fails, delivered once, audited; checks queue a stale TLE once.
#[tokio::test(flavor = "multi_thread")]
async fn webhook_events_are_delivered_with_retries_and_audited() {
    use std::sync::{Arc, Mutex};
    let received: Arc<Mutex<Vec<Value>>> = Arc::default();
    let calls = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let (r, n) = (received.clone(), calls.clone());
    let receiver = axum::Router::new().route(
        "/hook",
        axum::routing::post(move |axum::Json(body): axum::Json<Value>| {
            let (r, n) = (r.clone(), n.clone());
            async move {
                // The first delivery fails: the event must come again.
                if n.fetch_add(1, std::sync::atomic::Ordering::SeqCst) == 0 {
                    return axum::http::StatusCode::INTERNAL_SERVER_ERROR;
                }
                r.lock().unwrap().push(body);
                axum::http::StatusCode::NO_CONTENT
            }
        }),
    );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let hook = format!("http://{}/hook", listener.local_addr().unwrap());
    tokio::spawn(async move { axum::serve(listener, receiver).await });

    let dir = tempfile::tempdir().unwrap();
    // The receiver is on this machine: private targets allowed.
    let mut w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.allow_private_targets = true)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &mut w.s;
    let put = |url: Value, who: String| {
        let (c, u) = (c.clone(), s.url("/api/v1/webhook"));
        async move {
            c.put(u)
                .bearer_auth(who)
                .json(&serde_json::json!({ "url": url }))
                .status_code()
                .await
        }
    };
    assert_eq!(put(Value::from("ftp://x"), admin.clone()).await, 422);
    assert_eq!(put(Value::from(hook.clone()), oleg.clone()).await, 403);
    assert_eq!(put(Value::from(hook.clone()), admin.clone()).await, 200);
    let sat = preset(&c, s, &admin).await;
    // Twenty samples of a constant field: the run fails.
    let mut csv = String::from("time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n");
    for i in 0..20 {
        csv.push_str(&format!("2019-10-24T18:30:{i:02}Z,20000,1000,-30000\n"));
    }
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv")
        .body(csv)
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    assert_eq!(wait_run(&c, s, &oleg, run, 60).await["status"], "failed");
    let pool = crate::common::pool(&db).await;
    let http = magops::jobs::webhooks::Deliverer::new(true, None);
    let now = chrono::Utc::now();
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &http, now)
            .await
            .unwrap(),
        0,
        "the receiver failed"
    );
    // Not due again until the back-off has passed; then delivered, once.
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &http, now + chrono::Duration::seconds(1))
            .await
            .unwrap(),
        0
    );
    let later = now + chrono::Duration::seconds(6);
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &http, later)
            .await
            .unwrap(),
        1
    );
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &http, later + chrono::Duration::hours(2))
            .await
            .unwrap(),
        0
    );
    let got = received.lock().unwrap().clone();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0]["kind"], "run.failed");
    assert_eq!(got[0]["data"]["run_id"], run);
    // The 2019 TLE is stale: queued once however often the checks run.
    assert_eq!(magops::jobs::webhooks::check(&pool, now).await.unwrap(), 1);
    assert_eq!(magops::jobs::webhooks::check(&pool, now).await.unwrap(), 0);
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &http, later)
            .await
            .unwrap(),
        1
    );
    assert_eq!(received.lock().unwrap()[1]["kind"], "tle.stale");
    let audit = get_json(&c, s, &admin, "/api/v1/audit?limit=500").await;
    let list = audit
        .as_array()
        .cloned()
        .or_else(|| audit["items"].as_array().cloned())
        .unwrap();
    let count = |a: &str| list.iter().filter(|e| e["action"] == a).count();
    assert_eq!(
        (
            count("webhook.failed"),
            count("webhook.delivered"),
            count("webhook.set")
        ),
        (1, 2, 1)
    );
}
