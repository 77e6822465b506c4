//! Integrations in Chromium: the station URL, the TNC, the TLE feed, the webhook settings.
use super::*;

/// A local TLE feed on 127.0.0.1 (port 0) that answers every request, as CelesTrak GP does,
/// with `body` as OMM JSON; one request per connection.
async fn omm_feed(body: String) -> u16 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        while let Ok((mut conn, _)) = listener.accept().await {
            let body = body.clone();
            tokio::spawn(async move {
                let (mut buf, mut chunk) = (Vec::new(), [0u8; 1024]);
                while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
                    match conn.read(&mut chunk).await {
                        Ok(0) | Err(_) => return,
                        Ok(n) => buf.extend_from_slice(&chunk[..n]),
                    }
                }
                let reply = format!("HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}", body.len());
                let _ = conn.write_all(reply.as_bytes()).await;
                let _ = conn.shutdown().await;
            });
        }
    });
    port
}

/// Issue 25's integrations in the dashboard, in Chromium. Every step fails on the old
/// dashboard, which had none of them: (1) a new station token is shown as the stock client's
/// URL with the token in its path, marked secret, with a copy button, and the server takes
/// that URL; (2) "Transmit to TNC" on an approved package, confirmed in a dialog, shows the
/// server's 503 detail when no TNC is configured; (3) the Settings page's TLE feed form
/// round-trips a URL (shown again after a reload), names `url` when it is refused, fetches now
/// from a local feed showing what was stored, and removes the feed after a confirmation.
#[tokio::test(flavor = "multi_thread")]
async fn integrations_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("i.db");
    let token_file = format!("{}.admin-token", db.display());
    // The demo seed on a new database; a feed on 127.0.0.1 is allowed for the local feed, and
    // no periodic fetch, so that "Fetch now" is the one that stores the feed's epoch.
    let mut s = Server::start(
        &db,
        &[
            "--admin-token-file",
            &token_file,
            "--allow-private-targets",
            "--tle-fetch-hours",
            "0",
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let admin = loop {
        let t = std::fs::read_to_string(&token_file).unwrap_or_default();
        if !t.trim().is_empty() {
            break t.trim().to_string();
        }
        assert!(Instant::now() < deadline, "no admin token in {token_file}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let oleg = token(&db, "oleg", "operator");
    let boris = token(&db, "boris", "approver");
    let c = client();
    assert_eq!(c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Samara", "lat_deg": 53.21, "lon_deg": 50.18, "alt_m": 140.0, "min_elevation_deg": 10.0, "callsign": "R2TST"})).status_code().await, 201);
    // An approved package: the operator's draft from the demo's run, approved by another user.
    assert_eq!(
        wait_run(&c, &mut s, &admin, 1, 120).await["status"],
        "succeeded"
    );
    let draft: Value = c
        .post(s.url("/api/v1/satellites/1/uplinks"))
        .bearer_auth(&oleg)
        .json(&json!({"run_id": 1, "k_omega": 2e4, "k_a": 10.0}))
        .json_value()
        .await;
    let uplink = draft["id"].as_i64().expect("a draft");
    assert_eq!(
        c.post(s.url(&format!("/api/v1/uplinks/{uplink}/approve")))
            .bearer_auth(&boris)
            .status_code()
            .await,
        200
    );

    let (b, driver) = chromium(dir.path(), (1600, 1400)).await;
    let base = s.base.clone();

    // (1) The admin makes the station's receiver token: the page gives the whole URL.
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    click(&b, "#stations tr:has(input[value='Samara']) .st-token").await;
    let url = wait_for(&b, "#station-url", 20).await.text().await.unwrap();
    let secret = wait_for(&b, "#station-token", 5)
        .await
        .text()
        .await
        .unwrap();
    assert!(secret.starts_with("mgs_"), "{secret}");
    assert_eq!(url, format!("{base}/api/v1/sids/{secret}/telemetry"));
    wait_text(&b, "#station-url-secret", "This URL is a secret", 5).await;
    click(&b, "#copy-station-url").await;
    poll_js(
        &b,
        "return document.getElementById('copy-out').textContent",
        10,
        "the copy button said nothing",
    )
    .await;
    // The server takes the URL as shown: its token is a station's (a frame without fields is
    // 422, not 401), where a made-up token is 401.
    let post_form = |url: String| {
        let c = c.clone();
        async move {
            c.post(url)
                .header("content-type", "application/x-www-form-urlencoded")
                .body("")
                .send()
                .await
                .unwrap()
                .status()
                .as_u16()
        }
    };
    assert_eq!(post_form(url.clone()).await, 422, "the shown URL: {url}");
    assert_eq!(
        post_form(url.replace(&secret, "mgs_not-a-token")).await,
        401
    );

    // (2) The operator transmits the approved package: confirmed, then the 503 detail.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/#/uplinks/{uplink}")).await.unwrap();
    wait_text(&b, "#state", "approved", 30).await;
    click(&b, "#transmit").await;
    wait_text(&b, "#confirm-q", &format!("Transmit uplink {uplink}"), 10).await;
    // Cancelled: nothing is sent.
    click(&b, "#confirm-no").await;
    poll_js(
        &b,
        "return !document.getElementById('confirm') && document.getElementById('act-out').textContent === ''",
        10,
        "the cancelled dialog did something",
    )
    .await;
    click(&b, "#transmit").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#act-out .error", "no TNC is configured", 20).await;

    tle_feed_on_the_settings_page(&b, &base, &c, &s, &admin).await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    drop(driver);
}

/// (3) The admin sets the TLE feed on the Settings page: a refused URL names its field, a local
/// feed of OMM JSON is saved, shown again after a reload, fetched now with its report, and
/// removed after a confirmation.
async fn tle_feed_on_the_settings_page(
    b: &fantoccini::Client,
    base: &str,
    c: &reqwest::Client,
    s: &Server,
    admin: &str,
) {
    login(b, base, admin).await;
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(b, "#tle-src-current", "No feed is set", 20).await;
    fill_in(b, "#tle-src-url", "https://example.org/gp.php?CATNR=1").await;
    click(b, "#tle-src-form button[type='submit']").await;
    wait_text(b, "#tle-src-out .error", "[url]", 20).await;
    let sat = get_json(c, s, admin, "/api/v1/satellites/1").await;
    let norad = sat["norad_id"].as_u64().expect("the demo's NORAD id");
    let (_, preset) = magops::domain::satellites::preset("siriussat-1").unwrap();
    let mut elements = estimator::orbit::Tle::parse(preset)
        .unwrap()
        .elements
        .clone();
    elements.norad_id = norad;
    let mut omm = serde_json::to_value(&elements).unwrap();
    omm["EPOCH"] = json!("2019-10-26T06:00:00.000000");
    let port = omm_feed(json!([omm]).to_string()).await;
    let feed = format!("http://127.0.0.1:{port}/gp.php?CATNR={{norad}}&FORMAT=json");
    fill_in(b, "#tle-src-url", &feed).await;
    click(b, "#tle-src-form button[type='submit']").await;
    wait_text(b, "#tle-src-out", "Feed saved", 20).await;
    // Round-trip: shown again from GET /tle-source after a reload, and stored as typed.
    b.goto(&format!("{base}/#/")).await.unwrap();
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(b, "#tle-src-current", &feed, 20).await;
    let stored = get_json(c, s, admin, "/api/v1/tle-source").await;
    assert_eq!(stored["url"], json!(feed), "{stored}");
    // Fetch now: the report names what was stored.
    click(b, "#tle-fetch").await;
    wait_text(
        b,
        "#tle-fetch-summary",
        "1 element set stored, 0 satellites failed",
        30,
    )
    .await;
    wait_text(b, "#tle-fetch-table", "2019-10-26", 5).await;
    let tles = get_json(c, s, admin, "/api/v1/satellites/1/tles").await;
    assert!(tles.to_string().contains("2019-10-26"), "{tles}");
    // Removed after a confirmation.
    click(b, "#tle-src-remove").await;
    click(b, "#confirm-ok").await;
    wait_text(b, "#tle-src-current", "No feed is set", 20).await;
    assert_eq!(
        get_json(c, s, admin, "/api/v1/tle-source").await,
        Value::Null
    );
}

/// What a webhook receiver got: each request's headers and body.
type Received = std::sync::Arc<std::sync::Mutex<Vec<(axum::http::HeaderMap, Vec<u8>)>>>;

/// A webhook receiver on 127.0.0.1 (port 0) that answers 204 to everything; what it got.
async fn hook_receiver() -> (u16, Received) {
    let seen = Received::default();
    let log = seen.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let app = axum::Router::new().fallback(
        move |headers: axum::http::HeaderMap, body: axum::body::Bytes| {
            let log = log.clone();
            async move {
                log.lock().unwrap().push((headers, body.to_vec()));
                axum::http::StatusCode::NO_CONTENT
            }
        },
    );
    tokio::spawn(async move { axum::serve(listener, app).await });
    (port, seen)
}

/// The Settings page's webhook section (issue 25 item 4, issue 24 item 5), in Chromium. Fails
/// on the old dashboard, which had no webhook section (no `#wh-*` element): "Send test event"
/// without a webhook shows the 409 detail; a refused URL shows the detail naming `url` and
/// marks that input; a local receiver is set, its generated secret shown once (with a copy
/// button and the warning) and gone after a reload, while the URL is shown again; the test
/// event is "queued" and reaches the receiver signed with exactly the secret shown; the
/// webhook is removed after a confirmation; an operator is told it is an admin's.
#[tokio::test(flavor = "multi_thread")]
async fn webhook_settings_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("w.db");
    // The receiver is on 127.0.0.1, which only `--allow-private-targets` lets a webhook reach.
    let admin = token(&db, "ada", "admin");
    let oleg = token(&db, "oleg", "operator");
    let s = Server::start(&db, &["--no-demo", "--allow-private-targets"]);
    let c = client();
    let (port, seen) = hook_receiver().await;
    let (b, driver) = chromium(dir.path(), (1600, 1400)).await;
    let base = s.base.clone();

    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#wh-current", "No webhook is set", 20).await;
    click(&b, "#wh-test").await;
    wait_text(&b, "#wh-test-out .error", "no webhook is set", 20).await;
    // Refused by the server (not an http URL): its detail, the field, the input marked.
    fill_in(&b, "#wh-url", "ftp://127.0.0.1/hook").await;
    click(&b, "#wh-form button[type='submit']").await;
    wait_text(&b, "#wh-out .error", "[url]", 20).await;
    wait_text(&b, "#wh-out .error", "is not an http:// or https:// URL", 5).await;
    assert_eq!(
        b.execute(
            "return document.getElementById('wh-url').getAttribute('aria-invalid')",
            vec![]
        )
        .await
        .unwrap(),
        json!("true")
    );
    assert_eq!(
        get_json(&c, &s, &admin, "/api/v1/webhook").await,
        Value::Null
    );

    let hook = format!("http://127.0.0.1:{port}/hooks/magops");
    fill_in(&b, "#wh-url", &hook).await;
    click(&b, "#wh-form button[type='submit']").await;
    wait_text(&b, "#wh-secret-once", "will not be shown again", 20).await;
    let secret = wait_for(&b, "#wh-secret-value", 5)
        .await
        .text()
        .await
        .unwrap();
    assert!(secret.starts_with("mgw_"), "{secret}");
    wait_for(&b, "#wh-copy", 5).await;
    wait_text(&b, "#wh-current-url", &hook, 5).await;
    // Once: after a reload the URL is shown again from GET, the secret nowhere.
    b.goto(&format!("{base}/#/")).await.unwrap();
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#wh-current-url", &hook, 20).await;
    let page = b.source().await.unwrap();
    assert!(!page.contains(&secret), "the secret is shown again");
    let stored = get_json(&c, &s, &admin, "/api/v1/webhook").await;
    assert_eq!(stored["url"], json!(hook), "{stored}");

    click(&b, "#wh-test").await;
    wait_text(&b, "#wh-test-queued", "queued", 20).await;
    // The receiver gets the test event, signed with the secret the page showed.
    let deadline = Instant::now() + Duration::from_secs(30);
    let (headers, body) = loop {
        let got = seen
            .lock()
            .unwrap()
            .iter()
            .find(|(h, _)| h.get("x-magops-event").is_some_and(|v| v == "test"))
            .cloned();
        if let Some(got) = got {
            break got;
        }
        assert!(
            Instant::now() < deadline,
            "the test event never reached the receiver"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let signature = headers["x-magops-signature"].to_str().unwrap().to_string();
    let (t, v1) = signature
        .split_once(',')
        .and_then(|(t, v)| Some((t.strip_prefix("t=")?, v.strip_prefix("v1=")?)))
        .unwrap_or_else(|| panic!("{signature}"));
    use hmac::{Hmac, Mac};
    let mut mac = Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes()).unwrap();
    mac.update(format!("{t}.").as_bytes());
    mac.update(&body);
    assert!(
        mac.verify_slice(&hex::decode(v1).unwrap()).is_ok(),
        "not signed with the shown secret: {signature}"
    );

    // Removed only after the confirmation.
    click(&b, "#wh-remove").await;
    click(&b, "#confirm-no").await;
    wait_text(&b, "#wh-current-url", &hook, 5).await;
    click(&b, "#wh-remove").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#wh-current", "No webhook is set", 20).await;
    assert_eq!(
        get_json(&c, &s, &admin, "/api/v1/webhook").await,
        Value::Null
    );
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");

    // An operator sees the Settings page, and that the webhook is an admin's.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#wh-current", "Only an admin", 20).await;
    b.close().await.unwrap();
    drop(driver);
}
