//! The TLE feed (issue 25, item 2) against a local feed on 127.0.0.1 (port 0) that answers
//! like CelesTrak GP (`gp.php?CATNR={norad}&FORMAT=json`): OMM JSON for a six-digit NORAD id,
//! an epoch the satellite already has, a 500 and garbage. Each new epoch is stored once and
//! audited; failures are audited, queued as `tle.fetch_failed` webhook events and counted in
//! `/metrics`; the URL is validated under the outbound rule; the periodic job fetches too.
mod common;
use common::*;
use serde_json::{json, Value};
use std::sync::{Arc, Mutex};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

async fn send(r: reqwest::RequestBuilder) -> (u16, Value) {
    let r = r.send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// What the feed answers for a CATNR: (status, body).
type Answers = Arc<Mutex<std::collections::HashMap<String, (u16, String)>>>;

/// A minimal HTTP/1.1 server: one request per connection, answered from `answers` by the
/// `CATNR` of its query (404 for others); the request lines seen are kept.
async fn feed(answers: Answers, seen: Arc<Mutex<Vec<String>>>) -> u16 {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        loop {
            let Ok((mut conn, _)) = listener.accept().await else {
                return;
            };
            let (answers, seen) = (answers.clone(), seen.clone());
            tokio::spawn(async move {
                let mut buf = Vec::new();
                let mut chunk = [0u8; 1024];
                while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
                    match conn.read(&mut chunk).await {
                        Ok(0) | Err(_) => return,
                        Ok(n) => buf.extend_from_slice(&chunk[..n]),
                    }
                }
                let head = String::from_utf8_lossy(&buf).to_string();
                let line = head.lines().next().unwrap_or("").to_string();
                seen.lock().unwrap().push(line.clone());
                let catnr = line
                    .split("CATNR=")
                    .nth(1)
                    .map(|r| r.split(['&', ' ']).next().unwrap_or("").to_string())
                    .unwrap_or_default();
                let (status, body) = answers
                    .lock()
                    .unwrap()
                    .get(&catnr)
                    .cloned()
                    .unwrap_or((404, "not here".into()));
                let reply = format!(
                    "HTTP/1.1 {status} X\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
                    body.len()
                );
                let _ = conn.write_all(reply.as_bytes()).await;
                let _ = conn.shutdown().await;
            });
        }
    });
    port
}

/// SiriusSat-1's preset elements as OMM, under `norad`, at `epoch` (CelesTrak's EPOCH layout).
fn omm(norad: u64, epoch: Option<&str>) -> Value {
    let (_, text) = magops::domain::satellites::preset("siriussat-1").unwrap();
    let t = estimator::orbit::Tle::parse(text).unwrap();
    let mut e = t.elements.clone();
    e.norad_id = norad;
    let mut v = serde_json::to_value(&e).unwrap();
    if let Some(epoch) = epoch {
        v["EPOCH"] = json!(epoch);
    }
    v
}

async fn create(c: &reqwest::Client, s: &Server, token: &str, name: &str, norad: u64) -> i64 {
    let (st, sat) = send(
        c.post(s.url("/api/v1/satellites"))
            .bearer_auth(token)
            .json(&json!({
                "name": name, "norad_id": norad,
                "inertia_kgm2": [[6.9e-3, 0.3e-3, 0.0], [0.3e-3, 6.9e-3, 0.0], [0.0, 0.0, 2.9e-3]],
                "dipole_max_Am2": 0.1
            })),
    )
    .await;
    assert_eq!(st, 201, "{sat}");
    sat["id"].as_i64().unwrap()
}

async fn audit(c: &reqwest::Client, s: &Server, token: &str, action: &str) -> Vec<Value> {
    get_json(
        c,
        s,
        token,
        &format!("/api/v1/audit?action={action}&limit=100"),
    )
    .await["items"]
        .as_array()
        .cloned()
        .unwrap_or_default()
}

const E1: &str = "2019-10-25T18:18:33.680512";
const E2: &str = "2019-10-26T06:00:00.000000";

/// The satellites of the feed test: SiriusSat-1 from its preset and three created.
struct Sats {
    preset: i64,
    big: i64,
    broken: i64,
    garbled: i64,
}

/// `PUT /tle-source` with `body` as `token`.
fn put(w: &World, token: &str, body: Value) -> reqwest::RequestBuilder {
    w.c.put(w.url("/api/v1/tle-source"))
        .bearer_auth(token.to_string())
        .json(&body)
}

/// Fetch on request: a six-digit NORAD id's OMM stored (then only its new epoch), the preset's
/// epoch not stored again, a 500 and garbage reported by audit, webhook event and metric. On
/// the old code there was no feed at all (404 on these routes).
#[tokio::test(flavor = "multi_thread")]
async fn the_feed_stores_each_new_epoch_once_and_reports_failures() {
    let dir = tempfile::tempdir().unwrap();
    // The periodic fetch off: this test fetches by request only.
    let tune = |c: &mut magops::Config| {
        c.allow_private_targets = true;
        c.tle_fetch_hours = 0.0;
    };
    let w = World::users(dir.path(), Start::InProcess(Box::new(tune)));
    let (c, s, admin, oleg) = (&w.c, &w.s, &w.admin.token, &w.operator.token);
    let answers: Answers = Default::default();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let port = feed(answers.clone(), seen.clone()).await;
    the_feed_answers(&answers);
    let sats = Sats {
        preset: preset(c, s, oleg).await,
        big: create(c, s, oleg, "Next", 123456).await,
        broken: create(c, s, oleg, "Broken", 200000).await,
        garbled: create(c, s, oleg, "Garbled", 300000).await,
    };
    // No feed yet.
    let (st, p) = send(c.post(s.url("/api/v1/tle-source/fetch")).bearer_auth(oleg)).await;
    assert_eq!(st, 409, "{p}");
    the_url_is_an_admins(&w, port).await;
    the_first_fetch_by_an_operator(&w, &sats, &seen).await;
    the_second_fetch_stores_the_new_epoch(&w, &sats, &answers).await;
    each_epoch_and_failure_is_audited(&w, &sats).await;
    failures_are_webhook_events_and_counted(&w, &sats).await;
    // The source is removed by an admin; fetching is then 409 again.
    assert_eq!(send(put(&w, admin, json!({"url": null}))).await.0, 200);
    assert_eq!(
        c.post(s.url("/api/v1/tle-source/fetch"))
            .bearer_auth(oleg)
            .status_code()
            .await,
        409
    );
}

/// What the feed answers: a new NORAD id's OMM, the preset's own epoch, a 500 and garbage.
fn the_feed_answers(answers: &Answers) {
    let (_, preset_text) = magops::domain::satellites::preset("siriussat-1").unwrap();
    let preset_epoch = estimator::orbit::Tle::parse(preset_text)
        .unwrap()
        .elements
        .datetime;
    {
        let mut a = answers.lock().unwrap();
        a.insert(
            "123456".into(),
            (200, json!([omm(123456, Some(E1))]).to_string()),
        );
        // The epoch the preset's TLE already has, from the feed (CelesTrak writes its own text).
        a.insert(
            "43595".into(),
            (
                200,
                json!([omm(
                    43595,
                    Some(&preset_epoch.format("%Y-%m-%dT%H:%M:%S%.6f").to_string())
                )])
                .to_string(),
            ),
        );
        a.insert("200000".into(), (500, "Internal Server Error".into()));
        a.insert("300000".into(), (200, "No GP data found".into()));
    }
}

/// The URL: an admin's, with {norad}, http(s); set, shown and audited.
async fn the_url_is_an_admins(w: &World, port: u16) {
    let (c, s, admin, oleg) = (&w.c, &w.s, &w.admin.token, &w.operator.token);
    let vera = &w.viewer.token;
    let url = format!("http://127.0.0.1:{port}/NORAD/elements/gp.php?CATNR={{norad}}&FORMAT=json");
    assert_eq!(send(put(w, oleg, json!({"url": url}))).await.0, 403);
    for bad in [
        json!({"url": format!("http://127.0.0.1:{port}/gp.php?CATNR=25544")}),
        json!({"url": "ftp://example.org/{norad}"}),
        json!({"url": "http://exa mple.org/{norad}"}),
    ] {
        let (st, p) = send(put(w, admin, bad.clone())).await;
        assert_eq!((st, p["field"].as_str()), (422, Some("url")), "{bad}: {p}");
    }
    let (st, row) = send(put(w, admin, json!({"url": url}))).await;
    assert_eq!(st, 200, "{row}");
    assert_eq!(row["url"], url.as_str());
    assert_eq!(
        get_json(c, s, oleg, "/api/v1/tle-source").await["url"],
        url.as_str()
    );
    let set = audit(c, s, admin, "tle_source.set").await;
    assert_eq!(set[0]["detail"], "http://127.0.0.1", "{set:?}");
    assert_eq!(
        c.post(s.url("/api/v1/tle-source/fetch"))
            .bearer_auth(vera)
            .status_code()
            .await,
        403
    );
}

/// First fetch, by an operator: one stored, two failures, the preset's epoch already there.
async fn the_first_fetch_by_an_operator(w: &World, sats: &Sats, seen: &Mutex<Vec<String>>) {
    let (c, s, oleg) = (&w.c, &w.s, &w.operator.token);
    let (big, preset_sat, broken, garbled) = (sats.big, sats.preset, sats.broken, sats.garbled);
    let (st, report) = send(c.post(s.url("/api/v1/tle-source/fetch")).bearer_auth(oleg)).await;
    assert_eq!(st, 200, "{report}");
    assert_eq!(
        (report["stored"].as_u64(), report["failures"].as_u64()),
        (Some(1), Some(2)),
        "{report}"
    );
    let of = |id: i64| {
        report["satellites"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["satellite_id"] == id)
            .cloned()
            .unwrap()
    };
    assert_eq!(
        of(big)["stored"],
        json!(["2019-10-25T18:18:33.680Z"]),
        "{report}"
    );
    assert_eq!(of(preset_sat)["already_stored"], 1, "{report}");
    assert_eq!(of(preset_sat)["stored"], json!([]), "{report}");
    assert_eq!(
        of(broken)["error"],
        "the feed answered HTTP 500",
        "{report}"
    );
    assert!(
        of(garbled)["error"]
            .as_str()
            .unwrap()
            .contains("not OMM JSON"),
        "{report}"
    );
    let requested: Vec<String> = seen.lock().unwrap().clone();
    assert!(
        requested
            .iter()
            .any(|l| l.starts_with("GET /NORAD/elements/gp.php?CATNR=123456&FORMAT=json ")),
        "{requested:?}"
    );
    let tles = get_json(c, s, oleg, &format!("/api/v1/satellites/{big}/tles")).await;
    assert_eq!(tles["items"].as_array().unwrap().len(), 1, "{tles}");
    assert_eq!(tles["items"][0]["omm"]["NORAD_CAT_ID"], 123456);
    let preset_tles = get_json(c, s, oleg, &format!("/api/v1/satellites/{preset_sat}/tles")).await;
    assert_eq!(
        preset_tles["items"].as_array().unwrap().len(),
        1,
        "{preset_tles}"
    );
}

/// Second fetch: the feed now has the same epoch again and a newer one; only the newer is
/// stored.
async fn the_second_fetch_stores_the_new_epoch(w: &World, sats: &Sats, answers: &Answers) {
    let (c, s, admin, oleg) = (&w.c, &w.s, &w.admin.token, &w.operator.token);
    let big = sats.big;
    answers.lock().unwrap().insert(
        "123456".into(),
        (
            200,
            json!([omm(123456, Some(E1)), omm(123456, Some(E2))]).to_string(),
        ),
    );
    let (st, report) = send(c.post(s.url("/api/v1/tle-source/fetch")).bearer_auth(admin)).await;
    assert_eq!(st, 200, "{report}");
    assert_eq!(report["stored"], 1, "{report}");
    let tles = get_json(c, s, oleg, &format!("/api/v1/satellites/{big}/tles")).await;
    let epochs: Vec<&str> = tles["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["epoch_utc"].as_str().unwrap())
        .collect();
    assert_eq!(
        epochs,
        ["2019-10-26T06:00:00.000Z", "2019-10-25T18:18:33.680Z"]
    );
}

/// Each new epoch audited once; each failure audited.
async fn each_epoch_and_failure_is_audited(w: &World, sats: &Sats) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let big = sats.big;
    let fetched = audit(c, s, admin, "tle.fetch").await;
    assert_eq!(fetched.len(), 2, "{fetched:?}");
    assert!(
        fetched
            .iter()
            .all(|a| a["object"] == format!("satellite/{big}")),
        "{fetched:?}"
    );
    let failed = audit(c, s, admin, "tle.fetch_failed").await;
    assert_eq!(failed.len(), 4, "two failures a fetch: {failed:?}");
    assert!(
        failed.iter().any(|a| a["detail"]
            .as_str()
            .unwrap()
            .contains("NORAD 200000 from http://127.0.0.1: the feed answered HTTP 500")),
        "{failed:?}"
    );
}

/// The webhook events (once per satellite and minute) and the metric (every failure).
async fn failures_are_webhook_events_and_counted(w: &World, sats: &Sats) {
    let (c, s) = (&w.c, &w.s);
    let (broken, garbled) = (sats.broken, sats.garbled);
    let pool = w.pool().await;
    let events: Vec<(String, String)> = sqlx::query_as(
        "SELECT object, payload FROM webhook_events WHERE kind = 'tle.fetch_failed' ORDER BY id",
    )
    .fetch_all(&pool)
    .await
    .unwrap();
    let objects: Vec<&str> = events.iter().map(|e| e.0.as_str()).collect();
    assert!(
        objects.len() >= 2
            && objects.contains(&format!("satellite/{broken}").as_str())
            && objects.contains(&format!("satellite/{garbled}").as_str()),
        "{events:?}"
    );
    let payload: Value = serde_json::from_str(&events[0].1).unwrap();
    assert_eq!(payload["source"], "http://127.0.0.1", "{payload}");
    let metrics = c
        .get(s.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics
            .lines()
            .any(|l| l == "magops_tle_fetch_failures_total 4"),
        "{metrics}"
    );
}

/// Without `--allow-private-targets` a feed on a loopback or link-local address is refused
/// (422 naming `url`), as a webhook is.
#[tokio::test(flavor = "multi_thread")]
async fn a_feed_on_an_internal_address_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.tle_fetch_hours = 0.0)),
    );
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    for url in [
        "http://127.0.0.1:9/gp.php?CATNR={norad}",
        "http://169.254.169.254/latest/{norad}",
        "http://[::1]/{norad}",
        "http://localhost/{norad}",
    ] {
        let (st, p) = send(
            c.put(s.url("/api/v1/tle-source"))
                .bearer_auth(&admin)
                .json(&json!({"url": url})),
        )
        .await;
        assert_eq!((st, p["field"].as_str()), (422, Some("url")), "{url}: {p}");
    }
}

/// The periodic job fetches by itself (here every 1.8 s: `--tle-fetch-hours 0.0005`), as no
/// user (the audit's user is empty). Polled with a deadline.
#[tokio::test(flavor = "multi_thread")]
async fn the_job_fetches_every_period() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| {
            c.allow_private_targets = true;
            c.tle_fetch_hours = 0.0005;
        })),
    );
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let answers: Answers = Default::default();
    answers
        .lock()
        .unwrap()
        .insert("654321".into(), (200, omm(654321, Some(E1)).to_string()));
    let port = feed(answers, Default::default()).await;
    let sat = create(&c, s, &admin, "Job", 654321).await;
    let url = format!("http://127.0.0.1:{port}/gp.php?CATNR={{norad}}&FORMAT=json");
    let (st, _) = send(
        c.put(s.url("/api/v1/tle-source"))
            .bearer_auth(&admin)
            .json(&json!({"url": url})),
    )
    .await;
    assert_eq!(st, 200);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        let tles = get_json(&c, s, &admin, &format!("/api/v1/satellites/{sat}/tles")).await;
        if tles["items"].as_array().is_some_and(|i| !i.is_empty()) {
            assert_eq!(tles["items"][0]["omm"]["NORAD_CAT_ID"], 654321);
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the job did not fetch: {tles}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
    let fetched = audit(&c, s, &admin, "tle.fetch").await;
    assert_eq!(fetched.len(), 1, "{fetched:?}");
    assert_eq!(fetched[0]["user"], Value::Null, "{fetched:?}");
    let source = get_json(&c, s, &admin, "/api/v1/tle-source").await;
    assert!(
        source["last_fetch_at"].is_string() && source["next_fetch_at"].is_string(),
        "{source}"
    );
}
