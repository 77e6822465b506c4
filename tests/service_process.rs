//! The service end to end, second part: malformed and concurrent uploads that change nothing, the
//! process's life (SIGKILL and restart, SIGTERM, the demo seed, a panicking estimator, two
//! workers). The first part (uploads reconstructed, frames, roles) is `service.rs`.
use crate::common::*;
#[allow(unused_imports)]
use crate::service::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread")]
async fn a_run_killed_mid_way_completes_after_restart() {
    let dir = tempfile::tempdir().unwrap();
    let (mut s, admin, sat) = setup_on(dir.path(), true).await;
    let c = client();
    let (_, sim) = simulated(3600.0);
    let csv = sim.telemetry.to_csv();
    let up: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(csv.clone())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    // Wait until the worker has claimed it, then SIGKILL the process.
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let r: Value = c
            .get(s.url(&format!("/api/v1/runs/{run}")))
            .bearer_auth(&admin)
            .json_value()
            .await;
        if r["status"] == "running" {
            break;
        }
        assert_ne!(
            r["status"], "succeeded",
            "the run finished before it could be killed"
        );
        assert!(Instant::now() < deadline);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    s.kill();
    let db = s.db.clone();
    drop(s);
    let mut s = Server::start(&db, &["--no-demo"]);
    let done = wait_run(&c, &mut s, &admin, run, 180).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 2);
    assert!(attitude_rms_deg(&c, &s, &admin, &done, &sim.truth).await < 0.3);
    // Nothing of the upload was lost.
    let back = c
        .get(s.url(&format!("/api/v1/passes/{}/telemetry", up["id"])))
        .bearer_auth(&admin)
        .header("accept", "text/csv")
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(back, csv);
}

async fn counts(db: &std::path::Path) -> Vec<i64> {
    let pool = crate::common::pool(db).await;
    let mut out = Vec::new();
    for t in [
        "passes",
        "uploads",
        "samples",
        "frames",
        "runs",
        "tles",
        "satellites",
        "audit",
    ] {
        out.push(
            sqlx::query_scalar::<_, i64>(&format!("SELECT count(*) FROM {t}"))
                .fetch_one(&pool)
                .await
                .unwrap(),
        );
    }
    pool.close().await;
    out
}

/// An upload that must be refused: content type (none if empty), query, body, and what the
/// problem must mention.
type Case = (&'static str, String, Vec<u8>, String);

/// 200 malformed requests of varied kinds: each answered 4xx as problem+json naming the
/// culprit, and the database is exactly as before.
#[tokio::test(flavor = "multi_thread")]
async fn two_hundred_malformed_uploads_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::with(dir.path(), |c| c.max_body_bytes = 1024 * 1024).await;
    let (_, sim) = simulated(60.0);
    let good_csv = sim.telemetry.to_csv();
    let good_frame = magops::beacons::encode_extended_beacon(
        "RS13S-1",
        "R2ANF",
        [1.0, 2.0, 3.0],
        [0.1, 0.2, 0.3],
        1_571_941_800,
    );
    let before = counts(&w.s.db).await;
    let mut cases = bad_csv_cases(&good_csv);
    cases.extend(bad_json_cases());
    cases.extend(bad_frame_cases(&good_frame));
    cases.extend(bad_content_type_cases(&good_csv));
    let n_uploads = cases.len();
    let mut answered = refused_uploads(&w, &cases).await;
    answered += refused_tles_and_satellites(&w, &good_csv).await;
    assert!(
        answered >= 200,
        "only {answered} malformed cases ({n_uploads} uploads)"
    );
    assert_eq!(counts(&w.s.db).await, before, "the database changed");
}

/// CSV passes with bad cells, times out of order, bad headers, bad times, bad bytes, none.
fn bad_csv_cases(good_csv: &str) -> Vec<Case> {
    let lines: Vec<&str> = good_csv.lines().collect();
    let mut cases: Vec<Case> = Vec::new();
    let csv = |s: String| ("text/csv", String::new(), s.into_bytes());
    for k in 0..60 {
        let row = 2 + (k * 7) % 60;
        let mut l: Vec<String> = lines.iter().map(|x| x.to_string()).collect();
        let cols: Vec<String> = l[row - 1].split(',').map(String::from).collect();
        let col = 1 + k % 6;
        let mut bad = cols.clone();
        let value = ["NaN", "12,5", "abc", "inf", "1e999"][k % 5].to_string();
        bad[col] = value;
        l[row - 1] = bad.join(",");
        let (ct, q, b) = csv(l.join("\n"));
        cases.push((ct, q, b, format!("row {row}")));
    }
    for k in 0..15 {
        let row = 3 + k * 3;
        let mut l: Vec<String> = lines.iter().map(|x| x.to_string()).collect();
        let prev = l[row - 2].split(',').next().unwrap().to_string();
        let rest: Vec<&str> = l[row - 1].split(',').skip(1).collect();
        l[row - 1] = format!("{prev},{}", rest.join(","));
        let (ct, q, b) = csv(l.join("\n"));
        cases.push((ct, q, b, format!("row {row}")));
    }
    for (k, header) in [
        "time_utc,mag_x_uT,mag_y_uT,mag_z_uT",
        "time,mag_x_nT,mag_y_nT,mag_z_nT",
        "time_utc,mag_x_nT,mag_y_nT",
        "time_utc,mag_x_nT,mag_x_nT,mag_y_nT,mag_z_nT",
        "time_utc,mag_x_nT,mag_y_nT,mag_z_nT,gyro_x_dps",
    ]
    .iter()
    .enumerate()
    {
        for j in 0..3 {
            let body = format!("{header}\n{}\n", lines[1 + j + k]);
            let (ct, q, b) = csv(body);
            cases.push((ct, q, b, "row 1".into()));
        }
    }
    for bad_time in [
        "2019-13-24T18:30:00Z",
        "yesterday",
        "2019-10-24 18:30:00",
        "",
        "2019-10-24T25:00:00Z",
    ] {
        let mut l: Vec<String> = lines.iter().map(|x| x.to_string()).collect();
        let rest: Vec<&str> = l[5].split(',').skip(1).collect();
        l[5] = format!("{bad_time},{}", rest.join(","));
        let (ct, q, b) = csv(l.join("\n"));
        cases.push((ct, q, b, "row 6".into()));
    }
    let mut non_utf8 = good_csv.to_string().into_bytes();
    non_utf8[200] = 0xff;
    cases.push(("text/csv", String::new(), non_utf8, "byte 200".into()));
    cases.push(("text/csv", String::new(), Vec::new(), "empty".into()));
    cases.push((
        "text/csv",
        String::new(),
        format!("{}\n", lines[0]).into_bytes(),
        "no data rows".into(),
    ));
    cases
}

/// JSON passes cut short, of the wrong shape, with bad values.
fn bad_json_cases() -> Vec<Case> {
    let mut cases: Vec<Case> = Vec::new();
    let good_json = json!({"samples": [{"time_utc": "2019-10-24T18:30:00Z", "mag_nT": [1.0, 2.0, 3.0]}, {"time_utc": "2019-10-24T18:30:01Z", "mag_nT": [1.0, 2.0, 3.0]}]}).to_string();
    for cut in (5..good_json.len() - 1).step_by(6) {
        cases.push((
            "application/json",
            String::new(),
            good_json.as_bytes()[..cut].to_vec(),
            "line 1".into(),
        ));
    }
    for (body, note) in [
        (json!({"samples": []}), "samples"),
        (
            json!({"samples": [{"time_utc": "2019-10-24T18:30:00Z", "mag_nT": [1.0, 2.0]}]}),
            "samples[0].mag_nT",
        ),
        (
            json!({"samples": [{"time_utc": "2019-10-24T18:30:00Z", "mag_nT": ["a", 2.0, 3.0]}]}),
            "samples[0].mag_nT",
        ),
        (
            json!({"samples": [{"time_utc": "2019-10-24T18:30:00Z", "mag_nT": [1.0, 2.0, 3.0], "temp": 1}]}),
            "temp",
        ),
        (
            json!({"samples": [{"time_utc": "soon", "mag_nT": [1.0, 2.0, 3.0]}]}),
            "samples[0].time_utc",
        ),
        (
            json!({"samples": [{"time_utc": "2019-10-24T18:30:01Z", "mag_nT": [1.0, 2.0, 3.0]}, {"time_utc": "2019-10-24T18:30:00Z", "mag_nT": [1.0, 2.0, 3.0]}]}),
            "samples[1].time_utc",
        ),
        (json!({"data": []}), "data"),
        (json!([1, 2, 3]), "samples"),
    ] {
        cases.push((
            "application/json",
            String::new(),
            body.to_string().into_bytes(),
            note.into(),
        ));
    }
    cases.push((
        "application/json",
        String::new(),
        b"{\"samples\": [{\"time_utc\": \"2019-10-24T18:30:00Z\", \"mag_nT\": [NaN, 1, 2]}]}"
            .to_vec(),
        "line 1".into(),
    ));
    cases
}

/// Raw frames: truncated, bad hex, bad KISS, bad SatNOGS JSON, unknown formats.
fn bad_frame_cases(good_frame: &[u8]) -> Vec<Case> {
    let mut cases: Vec<Case> = Vec::new();
    for cut in (0..good_frame.len()).step_by(5) {
        cases.push((
            "application/octet-stream",
            "?format=ax25-hex".into(),
            format!("{}\n", hex::encode(&good_frame[..cut])).into_bytes(),
            "frame".into(),
        ));
    }
    for cut in (1..good_frame.len()).step_by(9) {
        cases.push((
            "application/octet-stream",
            "?format=satnogs".into(),
            good_frame[..cut].to_vec(),
            "frame".into(),
        ));
    }
    cases.push((
        "application/octet-stream",
        "?format=ax25-hex".into(),
        b"zz00ff\n".to_vec(),
        "line 1".into(),
    ));
    cases.push((
        "application/octet-stream",
        "?format=ax25-hex".into(),
        format!("{}0\n", hex::encode(good_frame)).into_bytes(),
        "line 1".into(),
    ));
    let mut kiss = magops::radio::kiss::wrap(good_frame);
    kiss.pop();
    cases.push((
        "application/octet-stream",
        "?format=kiss".into(),
        kiss,
        "truncated".into(),
    ));
    cases.push((
        "application/octet-stream",
        "?format=kiss".into(),
        vec![0xC0, 0x00, 0xDB, 0x41, 0xC0],
        "byte 2".into(),
    ));
    cases.push((
        "application/octet-stream",
        "?format=satnogs".into(),
        b"[{\"frame\": \"zz\"}]".to_vec(),
        "0".into(),
    ));
    cases.push((
        "application/octet-stream",
        "?format=satnogs".into(),
        b"[{\"timestamp\": \"2019\"".to_vec(),
        "".into(),
    ));
    cases.push((
        "application/octet-stream",
        "?format=morse".into(),
        good_frame.to_vec(),
        "format".into(),
    ));
    cases.push((
        "application/octet-stream",
        String::new(),
        good_frame.to_vec(),
        "format".into(),
    ));
    let mut garbage = 12345u64;
    for _ in 0..10 {
        let bytes: Vec<u8> = (0..64)
            .map(|_| {
                garbage = garbage
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (garbage >> 33) as u8
            })
            .collect();
        cases.push((
            "application/octet-stream",
            "?format=satnogs".into(),
            bytes,
            "frame".into(),
        ));
    }
    cases
}

/// Wrong or missing content types, and a body over the 1 MiB limit.
fn bad_content_type_cases(good_csv: &str) -> Vec<Case> {
    let mut cases: Vec<Case> = Vec::new();
    cases.push((
        "text/plain",
        String::new(),
        good_csv.as_bytes().to_vec(),
        "Content-Type".into(),
    ));
    cases.push((
        "",
        String::new(),
        good_csv.as_bytes().to_vec(),
        "Content-Type".into(),
    ));
    cases.push((
        "image/png",
        String::new(),
        vec![0x89, 0x50],
        "Content-Type".into(),
    ));
    let mut huge = good_csv.to_string();
    while huge.len() < 1_200_000 {
        huge.push_str(good_csv);
    }
    cases.push(("text/csv", String::new(), huge.into_bytes(), "limit".into()));
    cases
}

/// Each case uploaded as the admin: a 4xx problem locating the culprit. How many.
async fn refused_uploads(w: &World, cases: &[Case]) -> usize {
    let (c, s, admin, sat) = (&w.c, &w.s, &w.admin.token, w.sat());
    let mut answered = 0;
    for (ct, q, body, note) in cases {
        let mut req = c
            .post(s.url(&format!("/api/v1/satellites/{sat}/passes{q}")))
            .bearer_auth(admin)
            .body(body.clone());
        if !ct.is_empty() {
            req = req.header("content-type", *ct);
        }
        let r = req.send().await.unwrap();
        let status = r.status().as_u16();
        assert_eq!(
            r.headers().get("content-type").map(|v| v.to_str().unwrap()),
            Some("application/problem+json"),
            "case {ct} {q} ({note})"
        );
        let p: Value = r.json().await.unwrap();
        assert!(
            (400..500).contains(&status),
            "status {status} for {ct} {q}: {p}"
        );
        let detail = p["detail"].as_str().unwrap();
        let located = format!("{detail} {} {} {}", p["field"], p["row"], p["frame"]);
        assert!(
            located.contains(note.as_str())
                || (note.starts_with("row") && p["row"].as_u64() == note[4..].parse().ok()),
            "{ct} {q}: `{note}` not in {p}"
        );
        answered += 1;
    }
    answered
}

/// TLEs with bad checksums or fields, and bad satellites: refused too. How many.
async fn refused_tles_and_satellites(w: &World, good_csv: &str) -> usize {
    let (c, s, admin, sat) = (&w.c, &w.s, &w.admin.token, w.sat());
    let mut answered = 0;
    let tle = "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869";
    let mut more: Vec<(String, String, String)> = Vec::new();
    for i in 0..10 {
        more.push((
            format!("/api/v1/satellites/{sat}/tles"),
            "text/plain".into(),
            tle.replace("0  9999", &format!("0  999{}", i % 9)),
        ));
    }
    for i in 0..10 {
        let mut t = tle.to_string();
        t.replace_range(20 + i..21 + i, "x");
        more.push((
            format!("/api/v1/satellites/{sat}/tles"),
            "text/plain".into(),
            t,
        ));
    }
    for body in [
        r#"{"name": ""}"#,
        r#"{"name": "X", "inertia_kgm2": [[1,0,0],[0,-1,0],[0,0,1]], "dipole_max_Am2": 0.1}"#,
        r#"{"name": "X", "inertia_kgm2": [[1,0,0],[0,1,0],[0,0,1]], "dipole_max_Am2": -1}"#,
        r#"{"name": "SIRIUSSAT-1", "inertia_kgm2": [[1,0,0],[0,1,0],[0,0,1]], "dipole_max_Am2": 1}"#,
        "{oops",
    ] {
        more.push((
            "/api/v1/satellites".into(),
            "application/json".into(),
            body.into(),
        ));
    }
    more.push((
        "/api/v1/satellites/9999/passes".into(),
        "text/csv".into(),
        good_csv.to_string(),
    ));
    for (path, ct, body) in &more {
        let r = c
            .post(s.url(path))
            .bearer_auth(admin)
            .header("content-type", ct)
            .body(body.clone())
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        assert!((400..500).contains(&status), "{path}: {status}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
        answered += 1;
    }
    answered
}

/// 200 uploads at once: all accepted, all stored.
#[tokio::test(flavor = "multi_thread")]
async fn two_hundred_concurrent_uploads() {
    let dir = tempfile::tempdir().unwrap();
    let (s, admin, sat) = setup(dir.path()).await;
    let c = client();
    let (_, sim) = simulated(120.0);
    let csv = sim.telemetry.to_csv();
    // The same bytes 200 times: duplicates allowed, this is about concurrency.
    let url = s.url(&format!("/api/v1/satellites/{sat}/passes?duplicate=allow"));
    let tasks: Vec<_> = (0..200)
        .map(|_| {
            let (c, url, admin, csv) = (c.clone(), url.clone(), admin.clone(), csv.clone());
            tokio::spawn(async move {
                c.post(url)
                    .bearer_auth(admin)
                    .header("content-type", "text/csv")
                    .body(csv)
                    .send()
                    .await
                    .map(|r| r.status().as_u16())
            })
        })
        .collect();
    let mut ok = 0;
    for t in tasks {
        assert_eq!(t.await.unwrap().unwrap(), 201);
        ok += 1;
    }
    assert_eq!(ok, 200);
    let passes: Value = c
        .get(s.url(&format!("/api/v1/satellites/{sat}/passes?limit=500")))
        .bearer_auth(&admin)
        .json_value()
        .await;
    assert_eq!(passes["items"].as_array().unwrap().len(), 200);
}

/// A first start on an empty database seeds SiriusSat-1, a station and a simulated pass whose
/// run finishes, and prints an admin token.
#[tokio::test(flavor = "multi_thread")]
async fn first_start_seeds_the_demo() {
    let dir = tempfile::tempdir().unwrap();
    let (mut s, token) = Server::start_demo(&dir.path().join("demo.db"));
    let c = client();
    let sats: Value = c
        .get(s.url("/api/v1/satellites"))
        .bearer_auth(&token)
        .json_value()
        .await;
    assert_eq!(sats["items"][0]["name"], "SIRIUSSAT-1");
    let stations: Value = c
        .get(s.url("/api/v1/stations"))
        .bearer_auth(&token)
        .json_value()
        .await;
    assert_eq!(stations["items"].as_array().unwrap().len(), 1);
    let passes: Value = c
        .get(s.url("/api/v1/satellites/1/passes"))
        .bearer_auth(&token)
        .json_value()
        .await;
    let run = passes["items"][0]["latest_run"]["id"].as_i64().unwrap();
    let done = wait_run(&c, &mut s, &token, run, 120).await;
    assert_eq!(done["status"], "succeeded");
    assert!(done["result"]["batch"]["residual_rms_nT"].as_f64().unwrap() < 330.0);
}

/// SIGTERM with a run in hand, as docs/security.md says: the service stops taking requests,
/// puts the run back in the queue with its attempt not counted (it does not finish it) and
/// exits 0; the next start does it (one attempt). The Swagger UI is served from the binary.
#[tokio::test(flavor = "multi_thread")]
async fn sigterm_shuts_down_gracefully() {
    let dir = tempfile::tempdir().unwrap();
    let (mut s, admin, sat) = setup_on(dir.path(), true).await;
    let c = client();
    let ui = c.get(s.url("/api/v1/docs/")).send().await.unwrap();
    assert_eq!(ui.status(), 200);
    assert!(ui.text().await.unwrap().contains("swagger"));
    // An hour at 1 Hz: seconds of work, so SIGTERM finds it running.
    let (_, sim) = simulated(3600.0);
    let up: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    run_reaches(&c, &s, &admin, run, "running", 60).await;
    let pid = s.child.as_ref().unwrap().id().to_string();
    assert!(std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(st) = s.child.as_mut().unwrap().try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < deadline, "no exit 20 s after SIGTERM");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "{status:?}");
    assert!(
        c.get(s.url("/healthz")).send().await.is_err(),
        "still answering after the exit"
    );
    let db = s.db.clone();
    let pool = crate::common::pool(&db).await;
    let (st, attempts): (String, i64) =
        sqlx::query_as("SELECT status, attempts FROM runs WHERE id = $1")
            .bind(run)
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(
        (st.as_str(), attempts),
        ("queued", 0),
        "back in the queue, uncounted"
    );
    pool.close().await;
    // The next start does it, in one attempt.
    let mut s = Server::start(&db, &["--no-demo"]);
    let done = wait_run(&c, &mut s, &admin, run, 120).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 1, "{done}");
}

/// A panic inside the estimator (injected in debug builds for the satellite named by
/// `MAGOPS_TEST_PANIC_SATELLITE`) fails that run with the panic's message, and the same worker
/// goes on with the next run.
#[tokio::test(flavor = "multi_thread")]
async fn an_estimator_panic_fails_its_run_and_the_worker_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("panic.db");
    let admin = token(&db, "admin", "admin");
    let mut s = Server::start_with_env(
        &db,
        &["--no-demo", "--workers", "1"],
        &[("MAGOPS_TEST_PANIC_SATELLITE", "SIRIUSSAT-1")],
    );
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let other: Value = c.post(s.url("/api/v1/satellites")).bearer_auth(&admin).json(&json!({"name": "SIRIUSSAT-2", "norad_id": 43596, "callsign": "RS14S", "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1})).json_value().await;
    let other = other["id"].as_i64().unwrap_or_else(|| panic!("{other}"));
    let tle = "1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876\n";
    assert_eq!(
        c.post(s.url(&format!("/api/v1/satellites/{other}/tles")))
            .bearer_auth(&admin)
            .body(tle)
            .status_code()
            .await,
        201
    );
    let upload = |sat: i64, csv: String| {
        let (c, url, admin) = (
            c.clone(),
            s.url(&format!("/api/v1/satellites/{sat}/passes")),
            admin.clone(),
        );
        async move {
            let up: Value = c
                .post(url)
                .bearer_auth(admin)
                .header("content-type", "text/csv")
                .body(csv)
                .json_value()
                .await;
            up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"))
        }
    };
    let (_, sim) = simulated(300.0);
    let crashing = upload(sat, sim.telemetry.to_csv()).await;
    let (mut sc, _) = simulated(1.0);
    sc.tle = tle.lines().map(String::from).collect();
    sc.duration_s = 300.0;
    let next = upload(
        other,
        estimator::sim::simulate(&sc).unwrap().telemetry.to_csv(),
    )
    .await;
    let r = wait_run(&c, &mut s, &admin, crashing, 120).await;
    assert_eq!(r["status"], "failed", "{r}");
    let error = r["error"].as_str().unwrap_or_default();
    assert!(
        error.contains("the estimator crashed") && error.contains("injected estimator panic"),
        "{r}"
    );
    let r = wait_run(&c, &mut s, &admin, next, 120).await;
    assert_eq!(r["status"], "succeeded", "the worker went on: {r}");
    let ready = c.get(s.url("/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), 200);
}

/// `--workers 2`: two runs are done at once, each run by one worker only (one attempt each),
/// and never more than two at a time.
#[tokio::test(flavor = "multi_thread")]
async fn two_workers_take_two_runs_at_once_and_never_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    let admin = token(&db, "admin", "admin");
    // Queued by an instance without workers, so that all four wait when the two start.
    let mut s = Server::start(&db, &["--no-demo", "--workers", "0"]);
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let (_, sim) = simulated(1800.0);
    let csv = sim.telemetry.to_csv();
    let mut runs = Vec::new();
    for _ in 0..4 {
        let up: Value = c
            .post(s.url(&format!("/api/v1/satellites/{sat}/passes?duplicate=allow")))
            .bearer_auth(&admin)
            .header("content-type", "text/csv")
            .body(csv.clone())
            .json_value()
            .await;
        runs.push(up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}")));
    }
    s.kill();
    let mut s = Server::start(&db, &["--no-demo", "--workers", "2"]);
    for &run in &runs {
        let r = wait_run(&c, &mut s, &admin, run, 300).await;
        assert_eq!(r["status"], "succeeded", "{r}");
    }
    let pool = crate::common::pool(&db).await;
    let rows: Vec<(i64, i64, String, String)> = sqlx::query_as(
        "SELECT id, attempts, started_at, finished_at FROM runs ORDER BY started_at",
    )
    .fetch_all(&pool)
    .await
    .unwrap();
    assert_eq!(rows.len(), 4);
    for r in &rows {
        assert_eq!(r.1, 1, "run {} was started {} times", r.0, r.1);
    }
    // Sweep the [started, finished] intervals: at most two at once, and two at some moment.
    let mut events: Vec<(&str, i32)> = rows
        .iter()
        .flat_map(|r| [(r.2.as_str(), 1), (r.3.as_str(), -1)])
        .collect();
    events.sort_by(|a, b| a.0.cmp(b.0).then(a.1.cmp(&b.1)));
    let (mut now, mut most) = (0, 0);
    for e in &events {
        now += e.1;
        most = most.max(now);
    }
    assert_eq!(most, 2, "runs at once: {rows:?}");
}
