//! The service's edge against anonymous and careless clients (issue 22, findings F2, F5, F7,
//! F14, F18, F19 of the third security review): invented methods, slow and idle connections and
//! the connection cap, the design permit held by the computation, one render per plot at a time,
//! the login throttle under concurrency, the `Secure` cookie, and no constraint names in
//! answers. Each test says how it failed on the code before (main at 735583b).
mod common;

use common::*;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The address (`host:port`) of a server's base URL.
fn addr(s: &Server) -> String {
    s.base.trim_start_matches("http://").to_string()
}

/// A value of the `/metrics` text (`name` with its labels, as written), 0 when absent.
async fn metric(c: &reqwest::Client, s: &Server, name: &str) -> f64 {
    let text = c
        .get(s.url("/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
        .unwrap_or(0.0)
}

/// A client that opens a new connection for every request (so that none of its own is held
/// open and counted).
fn fresh_client() -> reqwest::Client {
    reqwest::Client::builder()
        .pool_max_idle_per_host(0)
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap()
}

/// Sends raw bytes on a new connection and reads the answer until the server closes it
/// (or `within` passes: `None`).
async fn raw(addr: &str, bytes: &[u8], within: Duration) -> Option<String> {
    let mut s = TcpStream::connect(addr).await.unwrap();
    if s.write_all(bytes).await.is_err() {
        return Some(String::new());
    }
    let mut out = Vec::new();
    match tokio::time::timeout(within, s.read_to_end(&mut out)).await {
        Ok(_) => Some(String::from_utf8_lossy(&out).into_owned()),
        Err(_) => None,
    }
}

/// How long until the server closes `s` (EOF or an error), reading whatever it sends; panics
/// past `limit`.
async fn closed_after(s: &mut TcpStream, since: Instant, limit: Duration) -> Duration {
    let mut buf = [0u8; 4096];
    loop {
        let left = limit.saturating_sub(since.elapsed());
        match tokio::time::timeout(left, s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return since.elapsed(),
            Ok(Ok(_)) => continue,
            Err(_) => panic!("the connection is still open after {limit:?}"),
        }
    }
}

/// F2: methods outside the standard set are counted and logged as `other`. 300 requests with
/// invented 2 kB methods add no series to `/metrics` (before: one series each, 2 kB apiece)
/// and none of them reaches the log (before: each was logged as sent).
#[tokio::test(flavor = "multi_thread")]
async fn invented_methods_add_no_series_and_are_logged_as_other() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("m.db");
    let ready = ready_file(&db);
    let mut child = Killed(
        Command::new(BIN)
            .args(["serve", "--addr", "127.0.0.1:0", "--no-demo", "--db"])
            .arg(db_arg(&db))
            .arg("--ready-file")
            .arg(&ready)
            .env("MAGOPS_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let lines = BufReader::new(child.0.stdout.take().unwrap()).lines();
    let base = wait_ready(&mut child.0, &ready);
    let log = Arc::new(Mutex::new(Vec::<String>::new()));
    let sink = log.clone();
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            sink.lock().unwrap().push(plain(&line));
        }
    });
    let address = base.trim_start_matches("http://").to_string();
    let invented = |i: usize| format!("M{i:05}{}", "A".repeat(2000));
    let send = |i: usize| {
        let address = address.clone();
        let request = format!(
            "{} /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
            invented(i)
        );
        async move { raw(&address, request.as_bytes(), Duration::from_secs(10)).await }
    };
    let c = client();
    let metrics_len = || async {
        c.get(format!("{base}/metrics"))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap()
    };
    for i in 0..5 {
        assert!(send(i).await.unwrap().starts_with("HTTP/1.1 405"));
    }
    // The first scrape adds /metrics' own series; the second is the baseline.
    metrics_len().await;
    let before = metrics_len().await;
    for i in 5..305 {
        assert!(send(i).await.unwrap().starts_with("HTTP/1.1 405"));
    }
    let after = metrics_len().await;
    assert!(
        // Counts and latency sums grow by a few digits; one series per method was 2 kB each.
        after.len() <= before.len() + 256,
        "/metrics grew from {} to {} bytes",
        before.len(),
        after.len()
    );
    assert!(!after.contains("M00001"), "an invented method in /metrics");
    assert!(
        after.contains(r#"route="/healthz",method="other",status="405"} 305"#),
        "{after}"
    );
    // The last request's log line is written by now (it was answered before /metrics was
    // asked); poll for it with a deadline all the same.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let lines = log.lock().unwrap().clone();
        assert!(
            !lines.iter().any(|l| l.contains("M0000")),
            "an invented method in the log"
        );
        let others = lines
            .iter()
            .filter(|l| l.contains("method=\"other\"") && l.contains("answered"))
            .count();
        if others >= 305 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "{others} log lines say `other`: {:?}",
            lines.last()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// F5: a head trickled one header line every 200 ms and a connection that sends nothing are
/// closed within the header timeout (1 s here), while another client is answered at once
/// throughout; a kept-alive connection still serves several requests. Before: no timeout at
/// all (a 135 s trickle was answered 200).
#[tokio::test(flavor = "multi_thread")]
async fn a_trickled_head_and_a_silent_connection_are_closed_while_others_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::in_process_with(&dir.path().join("t.db"), |c| {
        c.header_timeout = Duration::from_secs(1);
        c.idle_timeout = Duration::from_secs(30);
    });
    let a = addr(&s);
    // Keep-alive: three requests on one connection.
    let mut keep = TcpStream::connect(&a).await.unwrap();
    for _ in 0..3 {
        keep.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            .await
            .unwrap();
        let mut buf = [0u8; 4096];
        let n = tokio::time::timeout(Duration::from_secs(5), keep.read(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert!(buf[..n].starts_with(b"HTTP/1.1 200"));
    }
    let trickle = {
        let a = a.clone();
        tokio::spawn(async move {
            let mut t = TcpStream::connect(&a).await.unwrap();
            let opened = Instant::now();
            t.write_all(b"GET /healthz HTTP/1.1\r\n").await.unwrap();
            let mut buf = [0u8; 1024];
            for i in 0.. {
                tokio::select! {
                    r = t.read(&mut buf) => {
                        let r = r.unwrap_or(0);
                        assert!(!buf[..r].starts_with(b"HTTP/1.1 200"), "a trickle was answered");
                        if r == 0 {
                            return opened.elapsed();
                        }
                    }
                    // The trickle itself: a header line every 200 ms (by design, not a wait).
                    () = tokio::time::sleep(Duration::from_millis(200)) => {
                        let line = format!("X-Trickle-{i}: 1\r\n");
                        if t.write_all(line.as_bytes()).await.is_err() {
                            return opened.elapsed();
                        }
                    }
                }
                assert!(
                    opened.elapsed() < Duration::from_secs(10),
                    "the trickle is still open"
                );
            }
            unreachable!()
        })
    };
    let silent = {
        let a = a.clone();
        tokio::spawn(async move {
            let mut t = TcpStream::connect(&a).await.unwrap();
            closed_after(&mut t, Instant::now(), Duration::from_secs(10)).await
        })
    };
    // Another client meanwhile: answered, and quickly.
    let c = fresh_client();
    let mut served = 0;
    while !(trickle.is_finished() && silent.is_finished()) {
        let asked = Instant::now();
        assert_eq!(c.get(s.url("/healthz")).status_code().await, 200);
        assert!(asked.elapsed() < Duration::from_secs(1));
        served += 1;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (trickle, silent) = (trickle.await.unwrap(), silent.await.unwrap());
    assert!(
        served >= 5,
        "{served} answers while the slow clients were held"
    );
    for (what, took) in [("trickle", trickle), ("silent", silent)] {
        assert!(
            took >= Duration::from_millis(900) && took < Duration::from_secs(3),
            "{what} closed after {took:?}"
        );
    }
}

/// F5: with the header timeout long (30 s), the idle timeout (1 s) closes a connection that
/// sends nothing, and one whose body stops coming after its head; a handler at work is not
/// cut by it. Before: both stayed open (a stalled body until the 120 s request timeout).
#[tokio::test(flavor = "multi_thread")]
async fn idle_connections_and_stalled_bodies_are_closed_after_the_idle_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::in_process_with(&dir.path().join("i.db"), |c| {
        c.header_timeout = Duration::from_secs(30);
        c.idle_timeout = Duration::from_secs(1);
    });
    let a = addr(&s);
    let mut silent = TcpStream::connect(&a).await.unwrap();
    let mut stalled = TcpStream::connect(&a).await.unwrap();
    let opened = Instant::now();
    stalled
        .write_all(b"POST /api/v1/login HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"tok")
        .await
        .unwrap();
    let (a1, a2) = tokio::join!(
        closed_after(&mut silent, opened, Duration::from_secs(10)),
        closed_after(&mut stalled, opened, Duration::from_secs(10))
    );
    for (what, took) in [("silent", a1), ("stalled body", a2)] {
        assert!(
            took >= Duration::from_millis(900) && took < Duration::from_secs(4),
            "{what} closed after {took:?}"
        );
    }
    let c = fresh_client();
    assert_eq!(c.get(s.url("/healthz")).status_code().await, 200);
    assert!(metric(&c, &s, "magops_http_connections_idle_closed_total").await >= 2.0);
}

/// F5: at most `max_connections` (3 here) are served at once: a fourth is answered 503 and
/// closed at once, not served; once one of the three closes, new ones are served again.
/// Before: no cap (the fourth was answered 200).
#[tokio::test(flavor = "multi_thread")]
async fn connections_past_the_cap_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::in_process_with(&dir.path().join("c.db"), |c| {
        c.max_connections = 3;
        c.header_timeout = Duration::from_secs(30);
        c.idle_timeout = Duration::from_secs(30);
    });
    let a = addr(&s);
    let request = b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    // Three connections held open, each shown to be served (so that each holds its place).
    let mut held = Vec::new();
    for _ in 0..3 {
        let mut t = TcpStream::connect(&a).await.unwrap();
        t.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            .await
            .unwrap();
        let mut buf = [0u8; 4096];
        let n = tokio::time::timeout(Duration::from_secs(5), t.read(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert!(buf[..n].starts_with(b"HTTP/1.1 200"));
        held.push(t);
    }
    let asked = Instant::now();
    let fourth = raw(&a, request, Duration::from_secs(5))
        .await
        .expect("the fourth connection is closed at once");
    assert!(asked.elapsed() < Duration::from_secs(2));
    assert!(
        fourth.is_empty() || fourth.starts_with("HTTP/1.1 503"),
        "past the cap: {fourth}"
    );
    drop(held.pop());
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let answer = raw(&a, request, Duration::from_secs(5)).await.unwrap();
        if answer.starts_with("HTTP/1.1 200") {
            break;
        }
        assert!(Instant::now() < deadline, "never served again: {answer}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    drop(held);
    let c = fresh_client();
    let deadline = Instant::now() + Duration::from_secs(10);
    while metric(&c, &s, "magops_http_connections_refused_total").await < 1.0 {
        assert!(Instant::now() < deadline);
    }
}

/// A service with SiriusSat-1, an operator, a viewer and a succeeded run of a 15-minute pass.
struct Mission {
    s: Server,
    oleg: String,
    vera: String,
    sat: i64,
    run: i64,
}

async fn mission(dir: &std::path::Path, tune: impl FnOnce(&mut magops::Config)) -> Mission {
    let db = dir.join("mission.db");
    let admin = token(&db, "admin", "admin");
    let oleg = token(&db, "oleg", "operator");
    let vera = token(&db, "vera", "viewer");
    let mut s = Server::in_process_with(&db, tune);
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let (_, sim) = simulated(900.0);
    let up: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    assert_eq!(
        wait_run(&c, &mut s, &admin, run, 120).await["status"],
        "succeeded"
    );
    Mission {
        s,
        oleg,
        vera,
        sat,
        run,
    }
}

/// F7: with one design permit, a design whose client went away still holds it: a request
/// right after the server saw the disconnect gets 503, until the computation is done; then the
/// permit is back. Before: the dropped request freed the permit at once, and the next request
/// started a second design beside the orphan.
#[tokio::test(flavor = "multi_thread")]
async fn a_design_abandoned_by_its_client_keeps_its_permit() {
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), |c| c.design_permits = 1).await;
    let url = m.s.url(&format!(
        "/api/v1/satellites/{}/gains/proposal?run_id={}",
        m.sat, m.run
    ));
    let c = fresh_client();
    let open = || metric(&c, &m.s, "magops_http_connections_open");
    let mut tries = 0;
    let orphan = loop {
        tries += 1;
        // Which of the two requests takes the one permit is a race; losing it costs a whole
        // design, and under a loaded CI machine 5 tries were lost in a row (seen at 5ceef98).
        assert!(tries <= 20, "never caught the design at work");
        let (u, t) = (url.clone(), m.oleg.clone());
        let first =
            tokio::spawn(async move { fresh_client().get(u).bearer_auth(t).status_code().await });
        // The design at work: a second request is refused.
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut caught = false;
        while !first.is_finished() && Instant::now() < deadline {
            if c.get(&url).bearer_auth(&m.oleg).status_code().await == 503 {
                caught = true;
                break;
            }
        }
        if caught {
            break first;
        }
        // This request took the permit itself (and so did a whole design): try again.
        first.abort();
    };
    // The client goes away; wait until the server has closed its connection (the gauge back
    // to the /metrics request's own connection).
    orphan.abort();
    let deadline = Instant::now() + Duration::from_secs(10);
    while open().await > 1.0 {
        assert!(Instant::now() < deadline, "the orphan's connection is open");
    }
    let r = c.get(&url).bearer_auth(&m.oleg).send().await.unwrap();
    assert_eq!(r.status(), 503, "the orphaned design freed its permit");
    assert!(r.headers().contains_key("retry-after"));
    // Once it is done the permit is back.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let st = c.get(&url).bearer_auth(&m.oleg).status_code().await;
        if st == 200 {
            break;
        }
        assert_eq!(st, 503);
        assert!(Instant::now() < deadline, "the permit never came back");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// F14: twelve viewers at once on a plot not yet drawn get one render between them, and the
/// same SVG; asked again, it is served from the cache (no render). Before: each request drew
/// its own (and there was no render counter).
#[tokio::test(flavor = "multi_thread")]
async fn concurrent_requests_for_one_plot_cause_one_render() {
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), |c| c.render_permits = 2).await;
    let c = fresh_client();
    let before = metric(&c, &m.s, "magops_plot_renders_total").await;
    let url = m.s.url(&format!(
        "/api/v1/runs/{}/plots/residuals.svg?width=1234&height=777",
        m.run
    ));
    let mut all = Vec::new();
    for _ in 0..12 {
        let (u, t) = (url.clone(), m.vera.clone());
        all.push(tokio::spawn(async move {
            let r = fresh_client().get(u).bearer_auth(t).send().await.unwrap();
            assert_eq!(r.status(), 200);
            r.text().await.unwrap()
        }));
    }
    let mut bodies = Vec::new();
    for h in all {
        bodies.push(h.await.unwrap());
    }
    assert!(bodies[0].contains("<svg"));
    assert!(bodies.iter().all(|b| *b == bodies[0]));
    let after = metric(&c, &m.s, "magops_plot_renders_total").await;
    assert_eq!(after - before, 1.0, "renders for twelve requests");
    let again = c.get(&url).bearer_auth(&m.vera).send().await.unwrap();
    assert_eq!(again.text().await.unwrap(), bodies[0]);
    assert_eq!(metric(&c, &m.s, "magops_plot_renders_total").await, after);
}

/// F18: 200 wrong tokens at once from one client: at most 5 are looked at (401), the rest are
/// 429 with `Retry-After`; a right token is then refused too, until the window ends. Before:
/// checked apart from counted, 9 got 401. Also holds on PostgreSQL (MAGOPS_TEST_PG).
#[tokio::test(flavor = "multi_thread")]
async fn two_hundred_concurrent_bad_logins_give_at_most_five_401() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let vera = w.viewer.token.clone();
    let s = &w.s;
    // A right login first: given back, it leaves all five attempts.
    let c = fresh_client();
    assert_eq!(
        c.post(s.url("/api/v1/login"))
            .json(&json!({ "token": vera }))
            .status_code()
            .await,
        200
    );
    let mut all = Vec::new();
    for i in 0..200 {
        let url = s.url("/api/v1/login");
        all.push(tokio::spawn(async move {
            let r = fresh_client()
                .post(url)
                .json(&json!({ "token": format!("mgo_guess{i}") }))
                .send()
                .await
                .unwrap();
            let st = r.status().as_u16();
            if st == 429 {
                assert!(r.headers().contains_key("retry-after"));
            }
            st
        }));
    }
    let (mut unauthorized, mut throttled) = (0, 0);
    for h in all {
        match h.await.unwrap() {
            401 => unauthorized += 1,
            429 => throttled += 1,
            other => panic!("a bad login answered {other}"),
        }
    }
    assert_eq!(
        (unauthorized, throttled),
        (5, 195),
        "401s and 429s of 200 at once"
    );
    assert_eq!(
        c.post(s.url("/api/v1/login"))
            .json(&json!({ "token": vera }))
            .status_code()
            .await,
        429
    );
}

/// F18: the session cookie is `Secure` when `--public-url` is https; not otherwise, and an
/// `X-Forwarded-Proto: https` (which any client can send) does not make it so. Before: never
/// `Secure`.
#[tokio::test(flavor = "multi_thread")]
async fn the_session_cookie_is_secure_behind_an_https_public_url() {
    let dir = tempfile::tempdir().unwrap();
    let cookie = |s: &Server, vera: String, forwarded: bool| {
        let url = s.url("/api/v1/login");
        async move {
            let mut r = fresh_client().post(url).json(&json!({ "token": vera }));
            if forwarded {
                r = r.header("x-forwarded-proto", "https");
            }
            let r = r.send().await.unwrap();
            assert_eq!(r.status(), 200);
            r.headers()["set-cookie"].to_str().unwrap().to_string()
        }
    };
    let plain_db = dir.path().join("plain.db");
    let vera = token(&plain_db, "vera", "viewer");
    let plain = Server::in_process(&plain_db, None);
    let set = cookie(&plain, vera.clone(), true).await;
    assert!(set.contains("HttpOnly") && !set.contains("Secure"), "{set}");
    let tls_db = dir.path().join("tls.db");
    let vera = token(&tls_db, "vera", "viewer");
    let tls = Server::in_process_with(&tls_db, |c| {
        c.public_url = Some("https://ops.example".into());
    });
    let set = cookie(&tls, vera, false).await;
    assert!(set.contains("; Secure"), "{set}");
    let name_value = set.split(';').next().unwrap().to_string();
    let out = fresh_client()
        .post(tls.url("/api/v1/logout"))
        .header("cookie", name_value)
        .header("sec-fetch-site", "same-origin")
        .send()
        .await
        .unwrap();
    assert_eq!(out.status(), 204);
    assert!(out.headers()["set-cookie"]
        .to_str()
        .unwrap()
        .contains("; Secure"));
}

/// F19: a duplicate station name and a pass naming a station that does not exist are answered
/// in the API's words, without the database's constraint or table names. Before: "already
/// exists: UNIQUE constraint failed: stations.name" and "refers to something that does not
/// exist: FOREIGN KEY constraint failed".
#[tokio::test(flavor = "multi_thread")]
async fn no_constraint_names_in_answers() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let station = json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"});
    let post = || {
        c.post(s.url("/api/v1/stations"))
            .bearer_auth(&admin)
            .json(&station)
    };
    assert_eq!(post().status_code().await, 201);
    let r = post().send().await.unwrap();
    assert_eq!(r.status(), 409);
    let body: Value = r.json().await.unwrap();
    let detail = body["detail"].as_str().unwrap();
    assert_eq!(detail, "a ground station with this name already exists");
    let sat = preset(&c, s, &admin).await;
    let (_, sim) = simulated(300.0);
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes?station_id=999")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let body: Value = r.json().await.unwrap();
    assert!(matches!(status, 404 | 409 | 422), "{status}: {body}");
    let detail = body["detail"].as_str().unwrap().to_lowercase();
    for word in [
        "constraint",
        "foreign key",
        "unique",
        "stations.",
        "passes.",
    ] {
        assert!(!detail.contains(word), "{word} in {detail}");
    }
}
