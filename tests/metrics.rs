//! Metrics and logs for the people on shift (issue 25 item 5), through the real HTTP server:
//! `/metrics` in the format the scraper asks for, the mission's state in it (TLE ages, uplinks
//! and outbox by state, frames by station, live passes, last success), `X-Request-Id` on every
//! answer and log line, JSON logs with the user and a problem's detail, no colour in a pipe.
//! On the old code each of these failed: `/metrics` was OpenMetrics whatever the Accept, none
//! of the mission's metrics existed, no answer had an `X-Request-Id`, the log lines had no
//! request id, user or detail, and the text log wrote ANSI escapes into a pipe.
mod common;

use common::*;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// The value of the sample `name{labels}` (`labels` as written, `""` for none).
fn sample(text: &str, name: &str, labels: &str) -> Option<f64> {
    let key = if labels.is_empty() {
        format!("{name} ")
    } else {
        format!("{name}{{{labels}}} ")
    };
    text.lines()
        .find_map(|l| l.strip_prefix(&key))
        .map(|v| v.trim().parse().unwrap())
}

/// What Prometheus' classic text parser requires of what we send: HELP and TYPE name the
/// family its samples carry (a counter's samples exactly its name; a histogram's its name with
/// `_bucket`, `_sum`, `_count`; a gauge's exactly its name), each family typed once, no
/// OpenMetrics-only lines.
fn assert_classic(text: &str) {
    let mut family: Option<(String, String)> = None;
    let mut seen = std::collections::HashSet::new();
    for line in text.lines() {
        assert!(!line.is_empty(), "an empty line");
        if let Some(rest) = line.strip_prefix("# TYPE ") {
            let (name, kind) = rest.split_once(' ').unwrap();
            assert!(
                matches!(
                    kind,
                    "counter" | "gauge" | "histogram" | "summary" | "untyped"
                ),
                "{line}"
            );
            assert!(seen.insert(name.to_string()), "typed twice: {line}");
            family = Some((name.to_string(), kind.to_string()));
            continue;
        }
        if let Some(rest) = line.strip_prefix("# HELP ") {
            let name = rest.split(' ').next().unwrap();
            assert!(!seen.contains(name), "HELP after TYPE: {line}");
            continue;
        }
        assert!(!line.starts_with('#'), "not classic: {line}");
        let name = line.split(['{', ' ']).next().unwrap();
        let (fam, kind) = family.as_ref().unwrap_or_else(|| panic!("untyped: {line}"));
        let ok = match kind.as_str() {
            "histogram" => [
                format!("{fam}_bucket"),
                format!("{fam}_sum"),
                format!("{fam}_count"),
            ]
            .contains(&name.to_string()),
            _ => name == fam,
        };
        assert!(ok, "sample {name} under the family {fam} ({kind})");
        let value = line.rsplit(' ').next().unwrap();
        assert!(
            value.parse::<f64>().is_ok() || ["+Inf", "-Inf", "NaN"].contains(&value),
            "{line}"
        );
    }
}

async fn scrape(c: &reqwest::Client, s: &Server, accept: Option<&str>) -> (String, String) {
    let mut r = c.get(s.url("/metrics"));
    if let Some(a) = accept {
        r = r.header("accept", a);
    }
    let r = r.send().await.unwrap();
    assert_eq!(r.status(), 200);
    let ct = r.headers()["content-type"].to_str().unwrap().to_string();
    (ct, r.text().await.unwrap())
}

/// The Accept header picks the format: OpenMetrics for Prometheus' own header, which ranks it
/// first; the classic text otherwise (no header, `text/plain`, `*/*`, OpenMetrics refused with
/// `q=0`), valid for the classic parser and without `# EOF`.
#[tokio::test(flavor = "multi_thread")]
async fn the_format_follows_accept() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("m.db");
    let s = Server::in_process(&db, None);
    let c = client();
    // Some traffic, so that counters and histograms have samples.
    assert_eq!(c.get(s.url("/healthz")).status_code().await, 200);
    const PROMETHEUS: &str = "application/openmetrics-text;version=1.0.0,application/openmetrics-text;version=0.0.1;q=0.75,text/plain;version=0.0.4;q=0.5,*/*;q=0.1";
    let (ct, om) = scrape(&c, &s, Some(PROMETHEUS)).await;
    assert_eq!(
        ct,
        "application/openmetrics-text; version=1.0.0; charset=utf-8"
    );
    assert!(om.ends_with("# EOF\n"), "{om}");
    assert!(om.contains("# TYPE magops_http_requests counter"), "{om}");
    for accept in [
        None,
        Some("text/plain"),
        Some("*/*"),
        Some("text/plain;version=0.0.4;q=1,application/openmetrics-text;q=0"),
    ] {
        let (ct, text) = scrape(&c, &s, accept).await;
        assert_eq!(ct, "text/plain; version=0.0.4; charset=utf-8", "{accept:?}");
        assert!(!text.contains("# EOF"), "{accept:?}: {text}");
        assert!(
            text.contains("# TYPE magops_http_requests_total counter"),
            "{text}"
        );
        assert!(
            sample(
                &text,
                "magops_http_requests_total",
                r#"route="/healthz",method="GET",status="200""#
            )
            .is_some_and(|v| v >= 1.0),
            "{text}"
        );
        assert_classic(&text);
    }
}

/// Each of the mission's metrics, after a satellite with its TLE, a station's SiDS frame, a
/// finished run, a draft uplink and a webhook event are made through the API.
#[tokio::test(flavor = "multi_thread")]
async fn the_missions_state_is_in_the_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let tune = |c: &mut magops::Config| {
        c.sids_time_window = None;
        c.allow_private_targets = true;
    };
    let mut w = World::users(dir.path(), Start::InProcess(Box::new(tune)));
    let (c, s) = (&w.c, &w.s);
    // Before anything: the states are there at 0, no satellite has a series.
    let (_, text) = scrape(c, s, None).await;
    assert_eq!(
        sample(&text, "magops_uplinks", r#"state="draft""#),
        Some(0.0)
    );
    assert_eq!(
        sample(&text, "magops_webhook_outbox", r#"state="pending""#),
        Some(0.0)
    );
    assert_eq!(sample(&text, "magops_live_passes", ""), Some(0.0));
    assert!(!text.contains("magops_tle_age_seconds{"), "{text}");

    let (sat, name, epoch) = a_satellite_and_its_newest_tle(&w).await;
    a_frame_from_a_station(&w).await;
    // A pass upload and its run, done.
    let (_, sim) = simulated(900.0);
    let (_, up) = w.upload_to(sat, sim.telemetry.to_csv(), &w.operator).await;
    let run = up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"));
    let done = w.run_of(run).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    a_webhook_and_its_test_event(&w).await;
    // A draft uplink from the run (it queues `uplink.awaiting_approval` too).
    let gains = json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0});
    let (status, body) = w.draft_as(sat, &gains, &w.approver).await;
    assert_eq!(status, 201, "{body}");

    let (_, text) = scrape(&w.c, &w.s, None).await;
    assert_classic(&text);
    the_states_are_counted(&text, &name, epoch);
    every_dashboard_metric_is_served_and_documented(&text);
    let (c, s) = (&w.c, &w.s);
    // OpenMetrics carries the same values.
    let (_, om) = scrape(c, s, Some("application/openmetrics-text")).await;
    assert_eq!(sample(&om, "magops_live_passes", ""), Some(1.0));
    assert_eq!(
        sample(
            &om,
            "magops_frames_total",
            r#"station="Samara SSAU",kind="extended_beacon""#
        ),
        Some(1.0)
    );
}

/// SiriusSat-1 by the admin: its id, its name and its newest TLE's epoch.
async fn a_satellite_and_its_newest_tle(
    w: &World,
) -> (i64, String, chrono::DateTime<chrono::FixedOffset>) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let sat = preset(c, s, admin).await;
    let name = get_json(c, s, admin, &format!("/api/v1/satellites/{sat}")).await["name"]
        .as_str()
        .unwrap()
        .to_string();
    let tles = get_json(c, s, admin, &format!("/api/v1/satellites/{sat}/tles")).await;
    let epoch = tles["items"]
        .as_array()
        .or(tles.as_array())
        .and_then(|t| t.iter().filter_map(|t| t["epoch_utc"].as_str()).max())
        .map(|e| chrono::DateTime::parse_from_rfc3339(e).unwrap())
        .unwrap_or_else(|| panic!("{tles}"));

    (sat, name, epoch)
}

/// A station and one SiDS frame from it (by its token in the path): a live pass.
async fn a_frame_from_a_station(w: &World) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let st: Value = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(admin)
        .json(&json!({"name": "Samara SSAU", "lat_deg": 53.2123, "lon_deg": 50.1785, "alt_m": 140.0, "min_elevation_deg": 10.0, "callsign": "R2TST"}))
        .json_value()
        .await;
    let station = st["id"].as_i64().unwrap_or_else(|| panic!("{st}"));
    let issued: Value = c
        .post(s.url(&format!("/api/v1/stations/{station}/tokens")))
        .bearer_auth(admin)
        .json(&json!({"label": "gr-satellites"}))
        .json_value()
        .await;
    let station_token = issued["token"].as_str().unwrap();
    let frame = hex::encode_upper(magops::beacons::encode_extended_beacon(
        "RS13S",
        "ALL",
        [20000.0, 1000.0, -30000.0],
        [2.0, -3.0, 4.0],
        1_534_945_702,
    ));
    let r = c
        .post(s.url(&format!("/api/v1/sids/{station_token}/telemetry")))
        .form(&[
            ("noradID", "43595"),
            ("source", "R2TST"),
            ("timestamp", "2018-08-22T13:48:22Z"),
            ("frame", frame.as_str()),
        ])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
}

/// A webhook (never delivered: this service has no webhook worker) and its test event.
async fn a_webhook_and_its_test_event(w: &World) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let r = c
        .put(s.url("/api/v1/webhook"))
        .bearer_auth(admin)
        .json(&json!({"url": "http://127.0.0.1:9/hook"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "{}", r.text().await.unwrap());
    let r = c
        .post(s.url("/api/v1/webhook/test"))
        .bearer_auth(admin)
        .send()
        .await
        .unwrap();
    assert!(r.status().is_success(), "{}", r.text().await.unwrap());
}

/// The TLE's age, uplinks and outbox by state, frames by station, live passes, last success.
fn the_states_are_counted(text: &str, name: &str, epoch: chrono::DateTime<chrono::FixedOffset>) {
    let sat_label = format!("satellite=\"{name}\"");
    let age = sample(text, "magops_tle_age_seconds", &sat_label)
        .unwrap_or_else(|| panic!("no TLE age: {text}"));
    let expected = (chrono::Utc::now() - epoch.with_timezone(&chrono::Utc)).num_seconds() as f64;
    assert!(
        (age - expected).abs() < 120.0,
        "TLE age {age} s, expected about {expected} s"
    );
    assert_eq!(
        sample(text, "magops_uplinks", r#"state="draft""#),
        Some(1.0)
    );
    assert_eq!(
        sample(text, "magops_uplinks", r#"state="approved""#),
        Some(0.0)
    );
    let pending = sample(text, "magops_webhook_outbox", r#"state="pending""#).unwrap();
    assert!(pending >= 1.0, "{text}");
    assert_eq!(
        sample(text, "magops_webhook_outbox", r#"state="delivered""#),
        Some(0.0)
    );
    assert!(
        text.contains("# TYPE magops_frames_total counter"),
        "{text}"
    );
    assert_eq!(
        sample(
            text,
            "magops_frames_total",
            r#"station="Samara SSAU",kind="extended_beacon""#
        ),
        Some(1.0),
        "{text}"
    );
    assert_eq!(sample(text, "magops_live_passes", ""), Some(1.0));
    let last = sample(text, "magops_last_success_timestamp_seconds", &sat_label)
        .unwrap_or_else(|| panic!("no last success: {text}"));
    let now = chrono::Utc::now().timestamp() as f64;
    assert!(last <= now + 1.0 && last > now - 600.0, "{last} vs {now}");
}

/// Every metric the dashboard queries is served and documented.
fn every_dashboard_metric_is_served_and_documented(text: &str) {
    let dashboard = include_str!("../docs/grafana-magops.json");
    let doc = include_str!("../docs/metrics.md");
    let mut used = 0;
    for (at, _) in dashboard.match_indices("magops_") {
        let name: String = dashboard[at..]
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        let family = name.strip_suffix("_bucket").unwrap_or(&name);
        if family == "magops_" {
            continue;
        }
        used += 1;
        assert!(
            text.contains(&format!("# TYPE {family} ")),
            "the dashboard's {family} is not served"
        );
        assert!(
            doc.contains(&format!("`{family}`")),
            "{family} is not in docs/metrics.md"
        );
    }
    assert!(used >= 9, "{used}");
}

/// Sends raw request bytes on a connection of their own: the answer's head.
async fn raw_head(base: &str, request: &[u8]) -> String {
    let mut s = tokio::net::TcpStream::connect(base.trim_start_matches("http://"))
        .await
        .unwrap();
    s.write_all(request).await.unwrap();
    let mut answer = Vec::new();
    tokio::time::timeout(Duration::from_secs(30), s.read_to_end(&mut answer))
        .await
        .expect("an answer within 30 s")
        .unwrap();
    let text = String::from_utf8_lossy(&answer).to_string();
    text.split_once("\r\n\r\n")
        .map_or(text.clone(), |(h, _)| h.to_string())
}

fn is_generated(id: &str) -> bool {
    id.len() == 32 && id.bytes().all(|b| b.is_ascii_hexdigit())
}

/// A good client id comes back; none gets a fresh one (each request its own); a hostile one
/// (too long, a quote and a space, a percent-encoded CRLF, non-ASCII, a bare CR) is replaced,
/// never echoed. Errors carry it too.
#[tokio::test(flavor = "multi_thread")]
async fn every_answer_has_a_request_id() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("m.db");
    let s = Server::in_process(&db, None);
    let c = client();
    let id_of = |r: &reqwest::Response| {
        r.headers()
            .get("x-request-id")
            .map(|v| v.to_str().unwrap().to_string())
    };
    let good = "9f1c2e4a-1b2c.trace_01";
    let r = c
        .get(s.url("/healthz"))
        .header("x-request-id", good)
        .send()
        .await
        .unwrap();
    assert_eq!(id_of(&r).as_deref(), Some(good));
    let longest = "a".repeat(64);
    let r = c
        .get(s.url("/healthz"))
        .header("x-request-id", &longest)
        .send()
        .await
        .unwrap();
    assert_eq!(id_of(&r).as_deref(), Some(longest.as_str()));
    let a = id_of(&c.get(s.url("/healthz")).send().await.unwrap()).unwrap();
    let b = id_of(&c.get(s.url("/api/v1/meta")).send().await.unwrap()).unwrap();
    assert!(is_generated(&a) && is_generated(&b) && a != b, "{a} {b}");
    for hostile in [
        "a".repeat(65),
        "x\" injected=\"1".to_string(),
        "evil%0d%0aSet-Cookie:%20a=b".to_string(),
        String::new(),
    ] {
        let r = c
            .get(s.url("/no/such/path"))
            .header("x-request-id", &hostile)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 404);
        let id = id_of(&r).unwrap();
        assert!(is_generated(&id), "{hostile:?} gave {id:?}");
    }
    let r = c
        .get(s.url("/healthz"))
        .header(
            "x-request-id",
            reqwest::header::HeaderValue::from_bytes("спутник".as_bytes()).unwrap(),
        )
        .send()
        .await
        .unwrap();
    assert!(is_generated(&id_of(&r).unwrap()));
    // A bare CR inside the value (hyper may refuse the request itself; either way nothing of
    // it comes back).
    let head = raw_head(
        &s.base,
        b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Request-Id: evil\rSet-Cookie: a=b\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert!(!head.to_ascii_lowercase().contains("set-cookie"), "{head}");
    assert!(!head.contains("evil"), "{head}");
}

/// Starts `magops serve` with the log on a pipe in `format`; the lines come on the channel.
fn serve_logging(
    db: &std::path::Path,
    format: &str,
) -> (
    std::process::Child,
    String,
    std::sync::mpsc::Receiver<String>,
) {
    let ready = ready_file(db);
    let mut child = Command::new(BIN)
        .args(["serve", "--addr", "127.0.0.1:0", "--db", &db_arg(db)])
        .arg("--ready-file")
        .arg(&ready)
        .args(["--workers", "0", "--no-demo"])
        .env("MAGOPS_LOG", "info")
        .env("MAGOPS_LOG_FORMAT", format)
        .env_remove("NO_COLOR")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start magops serve");
    let lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let base = wait_ready(&mut child, &ready);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, base, rx)
}

/// The first line that contains `needle`, waiting up to 30 s; every line read is checked to
/// have no ANSI escape.
fn line_with(rx: &std::sync::mpsc::Receiver<String>, needle: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx
            .recv_timeout(left)
            .unwrap_or_else(|_| panic!("no log line with {needle:?}"));
        assert!(
            !line.contains('\u{1b}'),
            "an ANSI escape in a pipe: {line:?}"
        );
        if line.contains(needle) {
            return line;
        }
    }
}

/// JSON logs: the `answered` line of a refused request carries its request id, the user and
/// the problem's detail; the text log in a pipe has no colour and the request id too.
#[tokio::test(flavor = "multi_thread")]
async fn log_lines_carry_the_request_id_user_and_detail_without_colour() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("log.db");
    let vera = token(&db, "vera", "viewer");
    let c = client();

    let (mut child, base, rx) = serve_logging(&db, "json");
    let r = c
        .post(format!("{base}/api/v1/stations"))
        .bearer_auth(&vera)
        .header("x-request-id", "shift-json-1")
        .json(&json!({"name": "X", "lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0, "min_elevation_deg": 5.0}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    let detail = r.json::<Value>().await.unwrap()["detail"]
        .as_str()
        .unwrap()
        .to_string();
    let line = line_with(&rx, "\"answered\"");
    let v: Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
    let span = &v["span"];
    assert_eq!(span["request_id"], "shift-json-1", "{line}");
    assert_eq!(span["user"], "vera", "{line}");
    assert_eq!(span["detail"], detail.as_str(), "{line}");
    assert_eq!(v["fields"]["status"], 403, "{line}");
    let _ = child.kill();
    let _ = child.wait();

    let (mut child, base, rx) = serve_logging(&db, "text");
    let r = c
        .get(format!("{base}/api/v1/satellites/4242"))
        .bearer_auth(&vera)
        .header("x-request-id", "shift-text-1")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    let line = line_with(&rx, "shift-text-1");
    assert!(line.contains(r#"user="vera""#), "{line}");
    assert!(line.contains("detail="), "{line}");
    let _ = child.kill();
    let _ = child.wait();
}
