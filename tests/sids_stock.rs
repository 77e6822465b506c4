//! SiDS from stock clients (issue 25 item 1), through the real HTTP server: gr-satellites'
//! recorded request byte for byte, with the station's token in the path and the fields in both
//! the query string and the body; the SatNOGS network's style (the station's name as `source`,
//! a time without a zone); the callsign with an SSID; what is refused and how; and the token
//! kept out of the log and the metrics. Before this, each of these got 404 (no such route) on
//! the path, and on the header route 403 (`R2TST-1`), 422 (a name, a time without `Z`) or 415
//! (fields in the query string only).
mod common;

use common::*;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const RECORDED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/data/gr-satellites-submit/request.http"
);

/// The station of the recording (Samara, R2TST) with its own token: (station id, token).
async fn samara(c: &reqwest::Client, base: &str, admin: &str) -> (i64, String) {
    let st: Value = c
        .post(format!("{base}/api/v1/stations"))
        .bearer_auth(admin)
        .json(&json!({"name": "Samara SSAU", "lat_deg": 53.2123, "lon_deg": 50.1785, "alt_m": 140.0, "min_elevation_deg": 10.0, "callsign": "R2TST"}))
        .json_value()
        .await;
    let id = st["id"].as_i64().unwrap_or_else(|| panic!("{st}"));
    let issued: Value = c
        .post(format!("{base}/api/v1/stations/{id}/tokens"))
        .bearer_auth(admin)
        .json(&json!({"label": "gr-satellites"}))
        .json_value()
        .await;
    (id, issued["token"].as_str().unwrap().to_string())
}

/// Sends raw request bytes on a connection of their own and reads the answer to its end
/// (the recording says `Connection: close`): (status, body).
async fn raw(base: &str, request: &[u8]) -> (u16, Value) {
    let address = base.trim_start_matches("http://");
    let mut s = tokio::net::TcpStream::connect(address).await.unwrap();
    s.write_all(request).await.unwrap();
    let mut answer = Vec::new();
    tokio::time::timeout(Duration::from_secs(30), s.read_to_end(&mut answer))
        .await
        .expect("an answer within 30 s")
        .unwrap();
    let text = String::from_utf8_lossy(&answer);
    let status = text[9..12].parse().unwrap();
    let body = text.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    (status, serde_json::from_str(body).unwrap_or(Value::Null))
}

/// The gr-satellites recording, with the station's token in its request line.
fn recorded(token: &str) -> Vec<u8> {
    let bytes = std::fs::read(RECORDED).unwrap();
    let text = String::from_utf8(bytes).unwrap();
    assert!(
        text.contains("\r\n\r\n"),
        "the recording keeps its CRLF line ends"
    );
    text.replacen("STATION_TOKEN", token, 1).into_bytes()
}

async fn reception(db: &std::path::Path) -> Vec<(String, String, Option<f64>, Option<f64>)> {
    let pool = pool(db).await;
    let rows = sqlx::query_as(
        "SELECT source, timestamp, latitude, longitude FROM sids_receptions ORDER BY id",
    )
    .fetch_all(&pool)
    .await
    .unwrap();
    pool.close().await;
    rows
}

#[tokio::test(flavor = "multi_thread")]
async fn gr_satellites_recorded_request_is_taken_as_sent() {
    let dir = tempfile::tempdir().unwrap();
    // The recorded frame is of 2018: no window of reception times around now.
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_time_window = None)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let (_, token) = samara(&c, &s.base, &admin).await;
    let (status, body) = raw(&s.base, &recorded(&token)).await;
    assert_eq!(status, 201, "{body}");
    assert_eq!(body["duplicate"], false);
    assert_eq!(body["kind"], "beacon", "{body}");
    let pass = body["pass_id"].as_i64().unwrap();
    let p = get_json(&c, s, &admin, &format!("/api/v1/passes/{pass}")).await;
    assert_eq!(p["start_utc"], "2018-08-22T13:48:22.417Z", "{p}");
    // As gr-satellites sent it: the callsign with its SSID, the coordinates with E and N.
    assert_eq!(
        reception(&db).await,
        vec![(
            "R2TST-1".to_string(),
            "2018-08-22T13:48:22.417Z".to_string(),
            Some(53.2123),
            Some(50.1785)
        )]
    );
    // The frame is the one SatNOGS received (the recording's origin).
    let frames = get_json(&c, s, &admin, &format!("/api/v1/passes/{pass}/frames")).await;
    let want = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/satnogs-219992/data_219992_2018-08-22T13-48-22"
    ))
    .unwrap();
    assert_eq!(
        frames["items"][0]["hex"].as_str().map(str::to_uppercase),
        Some(hex::encode_upper(&want)),
        "{frames}"
    );
    // A repeat of the same request is another reception of the same frame, not a new frame.
    let (status, again) = raw(&s.base, &recorded(&token)).await;
    assert_eq!(status, 201, "{again}");
    assert_eq!(
        (again["duplicate"].as_bool(), again["frame_index"].as_i64()),
        (Some(true), Some(0))
    );
}

/// Posts the form to the path route: (status, content type, body).
async fn post_path(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    query: &[(&str, String)],
    body: Option<&[(&str, String)]>,
) -> (u16, String, Value) {
    let mut r = c
        .post(s.url(&format!("/api/v1/sids/{token}/telemetry")))
        .query(query);
    if let Some(b) = body {
        r = r.form(b);
    }
    let r = r.send().await.unwrap();
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    (status, ct, r.json().await.unwrap_or(Value::Null))
}

fn form(source: &str, timestamp: &str, frame: &str) -> Vec<(&'static str, String)> {
    vec![
        ("noradID", "43595".into()),
        ("source", source.into()),
        ("timestamp", timestamp.into()),
        ("frame", frame.into()),
    ]
}

#[tokio::test(flavor = "multi_thread")]
async fn satnogs_style_names_times_without_zone_and_what_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_time_window = None)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let (_, token) = samara(&c, &s.base, &admin).await;
    let beacon = |k: i64| {
        hex::encode_upper(magops::beacons::encode_extended_beacon(
            "RS13S",
            "ALL",
            [20000.0 + k as f32, 1000.0, -30000.0],
            [2.0, -3.0, 4.0],
            1_534_945_702 + k as i32,
        ))
    };
    // The SatNOGS network's style: the station's name as `source` (any letter case), a time
    // without a zone (UTC), the fields in the body only.
    let f = form("samara ssau", "2018-08-22T13:48:22.000", &beacon(0));
    let (status, _, body) = post_path(&c, s, &token, &[], Some(&f)).await;
    assert_eq!(status, 201, "{body}");
    // The fields in the query string only (no body, no content type).
    let f = form("R2TST", "2018-08-22 13:48:32", &beacon(10));
    let (status, _, body) = post_path(&c, s, &token, &f, None).await;
    assert_eq!(status, 201, "{body}");
    // Callsigns with any SSID; gr-satellites' whole-second time (`…T13:49Z`, no seconds).
    let f = form("r2tst-15", "2018-08-22T13:49Z", &beacon(38));
    let (status, _, body) = post_path(&c, s, &token, &f, Some(&f)).await;
    assert_eq!(status, 201, "{body}");
    let got = reception(&db).await;
    let got: Vec<(&str, &str)> = got.iter().map(|r| (r.0.as_str(), r.1.as_str())).collect();
    assert_eq!(
        got,
        vec![
            ("samara ssau", "2018-08-22T13:48:22.000Z"),
            ("R2TST", "2018-08-22T13:48:32.000Z"),
            ("R2TST-15", "2018-08-22T13:49:00.000Z"),
        ]
    );

    // Query string and body that disagree: 422 naming the field, nothing stored.
    let q = form("R2TST", "2018-08-22T13:50:00Z", &beacon(98));
    let b = form("R2TST", "2018-08-22T13:50:00Z", &beacon(99));
    let (status, ct, body) = post_path(&c, s, &token, &q, Some(&b)).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("frame")),
        "{body}"
    );
    assert!(ct.starts_with("application/problem+json"), "{ct}");
    // Another station's callsign or name, through this station's token: 403 naming source.
    for other in ["UA3ABC", "R2TSTX-1", "Sochi", "R2TS"] {
        let f = form(other, "2018-08-22T13:50:00Z", &beacon(100));
        let (status, _, body) = post_path(&c, s, &token, &[], Some(&f)).await;
        assert_eq!(
            (status, body["field"].as_str()),
            (403, Some("source")),
            "{other}: {body}"
        );
    }
    // A body of another type: 415.
    let r = c
        .post(s.url(&format!("/api/v1/sids/{token}/telemetry")))
        .header("content-type", "application/json")
        .body(r#"{"noradID": "43595"}"#)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 415);
    // A missing field is named.
    let mut f = form("R2TST", "2018-08-22T13:50:00Z", &beacon(100));
    f.retain(|(k, _)| *k != "frame");
    let (status, _, body) = post_path(&c, s, &token, &[], Some(&f)).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("frame")),
        "{body}"
    );
    assert_eq!(reception(&db).await.len(), 3, "nothing refused was stored");

    // Wrong tokens: 401 problem+json, whatever the form; a user's token in the path: 403.
    for bad in ["mgs_nope", "%20", &format!("{token}x")] {
        let f = form("R2TST", "2018-08-22T13:50:00Z", &beacon(100));
        let (status, ct, body) = post_path(&c, s, bad, &[], Some(&f)).await;
        assert_eq!(status, 401, "{bad}: {body}");
        assert!(ct.starts_with("application/problem+json"), "{ct}");
        assert!(!body.to_string().contains(&token), "{body}");
    }
    let f = form("R2TST", "2018-08-22T13:50:00Z", &beacon(100));
    let (status, _, body) = post_path(&c, s, &oleg, &[], Some(&f)).await;
    assert_eq!(status, 403, "{body}");
    assert!(body["detail"]
        .as_str()
        .unwrap()
        .contains("never taken from the path"));
    // The header route takes the same: an operator relays a station by its name, not a
    // name no station has.
    let f = form("Samara SSAU", "2018-08-22T13:50:10", &beacon(108));
    let r = c
        .post(s.url("/api/v1/sids/telemetry"))
        .bearer_auth(&oleg)
        .form(&f)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let f = form("Nowhere Station", "2018-08-22T13:50:20", &beacon(118));
    let r = c
        .post(s.url("/api/v1/sids/telemetry"))
        .bearer_auth(&oleg)
        .form(&f)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["field"], "source", "{body}");
    // A revoked station token: 401.
    let me = get_json(&c, s, &admin, "/api/v1/me").await;
    let tokens = get_json(&c, s, &admin, &format!("/api/v1/users/{}/tokens", me["id"])).await;
    let station_token_id = tokens["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["station_id"].is_i64())
        .unwrap_or_else(|| panic!("{tokens}"))["id"]
        .as_i64()
        .unwrap();
    let r = c
        .delete(s.url(&format!("/api/v1/tokens/{station_token_id}")))
        .bearer_auth(&admin)
        .status_code()
        .await;
    assert_eq!(r, 204);
    let f = form("R2TST", "2018-08-22T13:50:30Z", &beacon(128));
    let (status, _, _) = post_path(&c, s, &token, &[], Some(&f)).await;
    assert_eq!(status, 401);
}

/// The token in the path reaches neither the log (at debug level) nor `/metrics`: both name
/// the route template. A real `magops serve`, whose log is read.
#[tokio::test(flavor = "multi_thread")]
async fn the_path_token_stays_out_of_the_log_and_the_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("log.db");
    let admin = token(&db, "admin", "admin");
    let ready = ready_file(&db);
    let mut child = Killed(
        Command::new(BIN)
            .args(["serve", "--addr", "127.0.0.1:0", "--no-demo", "--db"])
            .arg(db_arg(&db))
            .arg("--ready-file")
            .arg(&ready)
            .args(["--sids-time-window-h", "0"])
            .env("MAGOPS_LOG", "debug")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let log = Arc::new(Mutex::new(Vec::<String>::new()));
    let lines = BufReader::new(child.0.stdout.take().unwrap()).lines();
    let base = wait_ready(&mut child.0, &ready);
    for stream in [
        Box::new(lines.map_while(Result::ok)) as Box<dyn Iterator<Item = String> + Send>,
        Box::new(
            BufReader::new(child.0.stderr.take().unwrap())
                .lines()
                .map_while(Result::ok),
        ),
    ] {
        let sink = log.clone();
        std::thread::spawn(move || {
            for line in stream {
                sink.lock().unwrap().push(plain(&line));
            }
        });
    }
    let c = client();
    let r = c
        .post(format!("{base}/api/v1/satellites/presets/siriussat-1"))
        .bearer_auth(&admin)
        .status_code()
        .await;
    assert_eq!(r, 201);
    let (_, token) = samara(&c, &base, &admin).await;
    let (status, body) = raw(&base, &recorded(&token)).await;
    assert_eq!(status, 201, "{body}");
    let wrong = "mgs_0123456789abcdef0123456789abcdef_not_a_token";
    let (status, _) = raw(&base, &recorded(wrong)).await;
    assert_eq!(status, 401);
    let metrics = c
        .get(format!("{base}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let template = "/api/v1/sids/{station_token}/telemetry";
    assert!(
        metrics.contains(&format!(
            r#"route="{template}",method="POST",status="201"}} 1"#
        )),
        "{metrics}"
    );
    assert!(metrics.contains(&format!(
        r#"route="{template}",method="POST",status="401"}} 1"#
    )));
    for secret in [token.as_str(), wrong, &token[4..20]] {
        assert!(!metrics.contains(secret), "a token in /metrics");
    }
    // Both answers are logged by now (before /metrics was asked); poll with a deadline all
    // the same, then look for the token anywhere in the log.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let lines = log.lock().unwrap().clone();
        let answered = lines
            .iter()
            .filter(|l| l.contains(template) && l.contains("answered"))
            .count();
        if answered >= 2 {
            for secret in [token.as_str(), wrong, &token[4..20]] {
                let leak = lines.iter().find(|l| l.contains(secret));
                assert!(leak.is_none(), "a token in the log: {leak:?}");
            }
            break;
        }
        assert!(
            Instant::now() < deadline,
            "{answered} log lines of the route: {:?}",
            &lines[lines.len().saturating_sub(5)..]
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
