//! Outbound connections and the webhook (security review F4, F9; issue 25, point 4), through
//! the real HTTP server and local receivers: internal targets refused without
//! `--allow-private-targets`, literal or by name, at `PUT` and at delivery; redirects never
//! followed; every delivery signed, with a secret shown once; an audit that keeps neither the
//! secret nor the URL's user, path or query, and that says the same of a closed port and an
//! open one.
mod common;
use common::*;
use serde_json::{json, Value};
use std::sync::{Arc, Mutex};

/// What a local receiver saw of one request.
#[derive(Clone, Debug)]
struct Seen {
    path: String,
    headers: axum::http::HeaderMap,
    body: Vec<u8>,
}

/// A receiver on 127.0.0.1: `/hook` answers 204, `/missing` 404, `/redir` 307 to `/inner`
/// (which would answer 204); its address and what it saw.
async fn receiver() -> (String, Arc<Mutex<Vec<Seen>>>) {
    let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
    let log = seen.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let inner = format!("{base}/inner");
    let app = axum::Router::new().fallback(
        move |uri: axum::http::Uri, headers: axum::http::HeaderMap, body: axum::body::Bytes| {
            let (log, inner) = (log.clone(), inner.clone());
            async move {
                let path = uri.path().to_string();
                log.lock().unwrap().push(Seen {
                    path: path.clone(),
                    headers,
                    body: body.to_vec(),
                });
                use axum::http::{header, StatusCode};
                use axum::response::IntoResponse;
                match path.as_str() {
                    "/missing" => StatusCode::NOT_FOUND.into_response(),
                    "/redir" => (StatusCode::TEMPORARY_REDIRECT, [(header::LOCATION, inner)])
                        .into_response(),
                    _ => StatusCode::NO_CONTENT.into_response(),
                }
            }
        },
    );
    tokio::spawn(async move { axum::serve(listener, app).await });
    (base, seen)
}

/// A port nothing listens on.
async fn closed_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

async fn put_hook(c: &reqwest::Client, s: &Server, admin: &str, body: Value) -> (u16, Value) {
    let r = c
        .put(s.url("/api/v1/webhook"))
        .bearer_auth(admin)
        .json(&body)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

async fn test_event(c: &reqwest::Client, s: &Server, admin: &str) -> i64 {
    let r: Value = c
        .post(s.url("/api/v1/webhook/test"))
        .bearer_auth(admin)
        .json_value()
        .await;
    r["event_id"].as_i64().unwrap_or_else(|| panic!("{r}"))
}

async fn audit(c: &reqwest::Client, s: &Server, who: &str) -> Vec<Value> {
    let a = get_json(c, s, who, "/api/v1/audit?limit=500").await;
    a.as_array()
        .cloned()
        .or_else(|| a["items"].as_array().cloned())
        .unwrap()
}

/// The receiver's check of a delivery, written from the documented rule (docs/webhooks.md),
/// not from the service's code: HMAC-SHA256 keyed by the secret over `t.body`.
fn verify(secret: &str, seen: &Seen) -> bool {
    use hmac::{Hmac, Mac};
    let Some(header) = seen
        .headers
        .get("x-magops-signature")
        .and_then(|v| v.to_str().ok())
    else {
        return false;
    };
    let mut t = None;
    let mut v1 = None;
    for part in header.split(',') {
        match part.split_once('=') {
            Some(("t", x)) => t = x.parse::<i64>().ok(),
            Some(("v1", x)) => v1 = hex::decode(x).ok(),
            _ => {}
        }
    }
    let (Some(t), Some(v1)) = (t, v1) else {
        return false;
    };
    if (chrono::Utc::now().timestamp() - t).abs() > 300 {
        return false;
    }
    let mut mac = Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes()).unwrap();
    mac.update(format!("{t}.").as_bytes());
    mac.update(&seen.body);
    mac.verify_slice(&v1).is_ok()
}

/// F9: loopback, private, link-local (cloud metadata), CGNAT, unspecified and IPv6 ULA and
/// link-local targets are refused without the flag, as literal addresses in any spelling and
/// as a name resolving to 127.0.0.1 (`localhost`), naming `url`; on 735583b each was taken.
/// A webhook that reaches one anyway (set while the name resolved elsewhere, or stored before
/// this rule) is never connected to: its deliveries fail.
#[tokio::test(flavor = "multi_thread")]
async fn internal_targets_are_refused_without_the_flag() {
    let (base, seen) = receiver().await;
    let port = base.rsplit(':').next().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    for url in [
        format!("{base}/hook"),
        format!("http://localhost:{port}/hook"),
        "http://169.254.169.254/latest/meta-data/".to_string(),
        "http://10.0.0.5/hook".to_string(),
        "http://172.20.1.1/hook".to_string(),
        "http://192.168.1.10/hook".to_string(),
        "http://100.64.0.1/hook".to_string(),
        "http://0.0.0.0:22/".to_string(),
        "http://2130706433/hook".to_string(),
        format!("http://[::1]:{port}/hook"),
        format!("http://[::ffff:127.0.0.1]:{port}/hook"),
        "http://[fd00::1]/hook".to_string(),
        "http://[fe80::1]/hook".to_string(),
    ] {
        let (status, body) = put_hook(&c, s, &admin, json!({ "url": url })).await;
        assert_eq!(
            (status, body["field"].as_str()),
            (422, Some("url")),
            "{url}: {body}"
        );
    }
    assert_eq!(
        get_json(&c, s, &admin, "/api/v1/webhook").await,
        Value::Null
    );
    // Stored anyway: by name and by literal address, each delivery fails without a request.
    let pool = pool(&db).await;
    let strict = magops::jobs::webhooks::Deliverer::new(false, None);
    for url in [
        format!("http://localhost:{port}/hook"),
        format!("{base}/hook"),
    ] {
        let mut tx = magops::db::begin_write(&pool).await.unwrap();
        let target = magops::db::webhooks::Target {
            url: url.clone(),
            secret: Some("a-secret-of-sixteen+".into()),
            events: None,
        };
        magops::db::webhooks::set(&mut tx, Some(&target), 1)
            .await
            .unwrap();
        tx.commit().await.unwrap();
        test_event(&c, s, &admin).await;
        let n = magops::jobs::webhooks::deliver_due(&pool, &strict, chrono::Utc::now())
            .await
            .unwrap();
        assert_eq!(n, 0, "{url} delivered");
    }
    assert!(
        seen.lock().unwrap().is_empty(),
        "the receiver was reached: {:?}",
        seen.lock().unwrap()
    );
    let failed = audit(&c, s, &admin)
        .await
        .into_iter()
        .filter(|e| e["action"] == "webhook.failed")
        .count();
    assert_eq!(failed, 2);
}

/// F9: a receiver's redirect is not followed (on 735583b the body was posted again to the
/// redirect's target, with a `Referer` carrying the original URL): the delivery fails and the
/// target is never reached, even with private targets allowed.
#[tokio::test(flavor = "multi_thread")]
async fn a_redirecting_receiver_is_not_followed() {
    let (base, seen) = receiver().await;
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.allow_private_targets = true)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let (status, body) = put_hook(&c, s, &admin, json!({ "url": format!("{base}/redir") })).await;
    assert_eq!(status, 200, "{body}");
    test_event(&c, s, &admin).await;
    let pool = pool(&db).await;
    let via = magops::jobs::webhooks::Deliverer::new(true, None);
    let n = magops::jobs::webhooks::deliver_due(&pool, &via, chrono::Utc::now())
        .await
        .unwrap();
    assert_eq!(n, 0);
    let paths: Vec<String> = seen
        .lock()
        .unwrap()
        .iter()
        .map(|s| s.path.clone())
        .collect();
    assert_eq!(paths, ["/redir"], "the redirect was followed");
}

/// F9 and issue 25 point 4: `PUT` without a secret returns a generated one, once (`GET` never
/// shows it); every delivery is signed with it, and a local receiver verifies the signature
/// from the documented rule; the body carries `severity`, a one-line `summary` and the
/// dashboard `url`, with a `User-Agent`. A given secret is kept and not echoed. An event
/// filter delivers only its kinds (a test event always goes).
#[tokio::test(flavor = "multi_thread")]
async fn deliveries_are_signed_with_a_secret_shown_once() {
    let (base, seen) = receiver().await;
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.allow_private_targets = true)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let url = format!("{base}/hook");
    let (status, set) = put_hook(&c, s, &admin, json!({ "url": url })).await;
    assert_eq!(status, 200, "{set}");
    let secret = set["secret"]
        .as_str()
        .expect("a generated secret")
        .to_string();
    assert!(
        secret.starts_with("mgw_") && secret.len() == 4 + 64,
        "{secret}"
    );
    let got = get_json(&c, s, &admin, "/api/v1/webhook").await;
    assert_eq!(got["url"], url.as_str());
    assert!(got.get("secret").is_none(), "GET shows the secret: {got}");
    assert!(!got.to_string().contains(&secret));

    let pool = pool(&db).await;
    let via =
        magops::jobs::webhooks::Deliverer::new(true, Some("https://ops.example/magops/".into()));
    let event = test_event(&c, s, &admin).await;
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &via, chrono::Utc::now())
            .await
            .unwrap(),
        1
    );
    let first = seen.lock().unwrap()[0].clone();
    assert!(verify(&secret, &first), "the signature does not verify");
    assert!(!verify("mgw_another", &first));
    let mut tampered = first.clone();
    tampered.body.push(b' ');
    assert!(!verify(&secret, &tampered), "a changed body still verifies");
    let ua = first.headers["user-agent"].to_str().unwrap();
    assert!(ua.starts_with("magops/"), "{ua}");
    let doc: Value = serde_json::from_slice(&first.body).unwrap();
    assert_eq!(doc["id"], event);
    assert_eq!(doc["kind"], "test");
    assert_eq!(doc["severity"], "info");
    let summary = doc["summary"].as_str().unwrap();
    assert!(!summary.is_empty() && !summary.contains('\n'), "{summary}");
    assert_eq!(doc["url"], "https://ops.example/magops/#/");

    // A given secret is kept (not echoed); a filter takes only its kinds.
    let given = "receiver-chose-this-0123456789";
    let (status, set) = put_hook(
        &c,
        s,
        &admin,
        json!({ "url": url, "secret": given, "events": ["uplink.*"] }),
    )
    .await;
    assert_eq!(status, 200, "{set}");
    assert!(set.get("secret").is_none(), "{set}");
    assert_eq!(set["events"], json!(["uplink.*"]));
    let mut tx = magops::db::begin_write(&pool).await.unwrap();
    magops::db::webhooks::enqueue(
        &mut tx,
        "run.failed",
        "run/1",
        None,
        &json!({"run_id": 1, "error": "x"}),
    )
    .await
    .unwrap();
    magops::db::webhooks::enqueue(
        &mut tx,
        "uplink.awaiting_approval",
        "uplink/7",
        None,
        &json!({"uplink_id": 7, "satellite_id": 1, "sequence": 3}),
    )
    .await
    .unwrap();
    tx.commit().await.unwrap();
    test_event(&c, s, &admin).await;
    assert_eq!(
        magops::jobs::webhooks::deliver_due(&pool, &via, chrono::Utc::now())
            .await
            .unwrap(),
        2
    );
    let later: Vec<Seen> = seen.lock().unwrap()[1..].to_vec();
    let kinds: Vec<String> = later
        .iter()
        .map(|s| {
            serde_json::from_slice::<Value>(&s.body).unwrap()["kind"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(kinds, ["uplink.awaiting_approval", "test"]);
    assert!(later.iter().all(|s| verify(given, s)));
    let doc: Value = serde_json::from_slice(&later[0].body).unwrap();
    assert_eq!(doc["url"], "https://ops.example/magops/#/uplinks/7");
    assert_eq!(
        doc["summary"],
        "Package 7 (sequence 3) for satellite 1 awaits approval"
    );
    // Bad secrets and filters are refused naming the field.
    for (body, field) in [
        (json!({ "url": url, "secret": "short" }), "secret"),
        (
            json!({ "url": url, "secret": "has spaces in it, sixteen+" }),
            "secret",
        ),
        (json!({ "url": url, "events": ["nope"] }), "events[0]"),
        (json!({ "url": url, "events": [] }), "events"),
        (json!({ "url": null, "secret": given }), "url"),
    ] {
        let (status, got) = put_hook(&c, s, &admin, body.clone()).await;
        assert_eq!(
            (status, got["field"].as_str()),
            (422, Some(field)),
            "{body}: {got}"
        );
    }
    // Only an admin sends a test.
    let oleg = w.operator.token.clone();
    let r = c
        .post(s.url("/api/v1/webhook/test"))
        .bearer_auth(&oleg)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
}

/// F4 and F9: a viewer reading the audit finds neither the secret nor the URL's user,
/// password, path or query (on 735583b the whole URL was there), and the same words for a
/// closed port as for a receiver answering 404 (on 735583b "error sending request" against
/// "the receiver answered 404", a port scanner).
#[tokio::test(flavor = "multi_thread")]
async fn the_audit_keeps_no_secret_and_tells_no_port_state() {
    let (base, _seen) = receiver().await;
    let port = base.rsplit(':').next().unwrap().to_string();
    let closed = closed_port().await;
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.allow_private_targets = true)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let vera = w.viewer.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let pool = pool(&db).await;
    let via = magops::jobs::webhooks::Deliverer::new(true, None);
    let secret = "SIGNINGSECRET-0123456789";
    for url in [
        format!("http://user:s3cr3t@127.0.0.1:{port}/missing?key=SECRETKEY123"),
        format!("http://user:s3cr3t@127.0.0.1:{closed}/missing?key=SECRETKEY123"),
    ] {
        let (status, body) = put_hook(&c, s, &admin, json!({ "url": url, "secret": secret })).await;
        assert_eq!(status, 200, "{body}");
        test_event(&c, s, &admin).await;
        assert_eq!(
            magops::jobs::webhooks::deliver_due(&pool, &via, chrono::Utc::now())
                .await
                .unwrap(),
            0
        );
    }
    let (_, set) = put_hook(&c, s, &admin, json!({ "url": format!("{base}/hook") })).await;
    let generated = set["secret"].as_str().unwrap().to_string();
    let entries = audit(&c, s, &vera).await;
    let text = serde_json::to_string(&entries).unwrap();
    for leak in [
        "s3cr3t",
        "SECRETKEY123",
        "/missing",
        "/hook",
        "user:",
        secret,
        &generated,
    ] {
        assert!(!text.contains(leak), "the audit shows {leak}: {text}");
    }
    let sets: Vec<&str> = entries
        .iter()
        .filter(|e| e["action"] == "webhook.set")
        .map(|e| e["detail"].as_str().unwrap())
        .collect();
    assert_eq!(sets.len(), 3);
    assert!(
        sets.iter()
            .all(|d| d.starts_with("http://127.0.0.1 (secret ")),
        "{sets:?}"
    );
    let failures: Vec<String> = entries
        .iter()
        .filter(|e| e["action"] == "webhook.failed")
        .map(|e| e["detail"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        failures,
        [
            "test (attempt 1): delivery failed",
            "test (attempt 1): delivery failed"
        ],
        "{failures:?}"
    );
    let errors: Vec<Option<String>> =
        sqlx::query_scalar("SELECT last_error FROM webhook_events ORDER BY id")
            .fetch_all(&pool)
            .await
            .unwrap();
    assert_eq!(
        errors,
        [
            Some("delivery failed".to_string()),
            Some("delivery failed".to_string())
        ]
    );
}
