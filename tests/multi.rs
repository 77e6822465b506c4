//! Several `magops serve` processes on one PostgreSQL database (only when `MAGOPS_TEST_PG` is
//! set; on SQLite the test says so and passes): one queue, leases, shared state.
use crate::common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Polls `sql` (one integer) on the database until `done` holds, within `secs`.
async fn poll_until(
    pool: &magops::db::Pool,
    sql: &str,
    secs: u64,
    done: impl Fn(i64) -> bool,
) -> i64 {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let n: i64 = sqlx::query_scalar(sql).fetch_one(pool).await.unwrap();
        if done(n) {
            return n;
        }
        assert!(Instant::now() < deadline, "`{sql}` still {n}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// 200 uploads, round robin over the instances, all at once: each run succeeds at its first
/// attempt, exactly once, and the runs are spread over the instances.
async fn two_hundred_uploads_are_each_reconstructed_once(
    s: &[Server],
    p: &magops::db::Pool,
    sat: i64,
    oleg: &str,
) {
    let c = client();
    let (_, sim) = simulated(60.0);
    let csv = sim.telemetry.to_csv();
    let tasks: Vec<_> = (0..200)
        .map(|i| {
            let url = s[i % 3].url(&format!("/api/v1/satellites/{sat}/passes?duplicate=allow"));
            let (c, tok, csv) = (c.clone(), oleg.to_string(), csv.clone());
            tokio::spawn(async move {
                c.post(url)
                    .bearer_auth(tok)
                    .header("content-type", "text/csv")
                    .body(csv)
                    .json_value()
                    .await
            })
        })
        .collect();
    let mut runs = Vec::new();
    for t in tasks {
        let up = t.await.unwrap();
        runs.push(up["run_id"].as_i64().expect("a run for every upload"));
    }
    runs.sort_unstable();
    runs.dedup();
    assert_eq!(runs.len(), 200, "a run id handed out twice");
    poll_until(
        p,
        "SELECT count(*) FROM runs WHERE status IN ('queued', 'running')",
        600,
        |n| n == 0,
    )
    .await;
    let succeeded: i64 =
        sqlx::query_scalar("SELECT count(*) FROM runs WHERE status = 'succeeded' AND attempts = 1")
            .fetch_one(p)
            .await
            .unwrap();
    assert_eq!(succeeded, 200, "every run succeeded at its first attempt");
    // Exactly once: one success in the audit per run, no run twice.
    let (entries, distinct): (i64, i64) = sqlx::query_as(
        "SELECT count(*), count(DISTINCT object) FROM audit WHERE action = 'run.succeeded'",
    )
    .fetch_one(p)
    .await
    .unwrap();
    assert_eq!((entries, distinct), (200, 200));
    let owners: i64 = sqlx::query_scalar(
        "SELECT count(DISTINCT lease_owner) FROM runs WHERE status = 'succeeded'",
    )
    .fetch_one(p)
    .await
    .unwrap();
    assert!(
        owners >= 2,
        "the runs were spread over the instances ({owners} did them)"
    );
}

/// Three instances: 200 uploads spread over them each reconstructed exactly once; an instance
/// killed (SIGKILL) mid-run has its run finished by another once the lease expires; 50
/// concurrent package requests across the instances get 50 distinct increasing sequence
/// numbers; an approval on one instance is seen on the others at once.
#[tokio::test(flavor = "multi_thread")]
async fn three_instances_share_one_queue() {
    if !on_postgres() {
        eprintln!("three_instances_share_one_queue: needs MAGOPS_TEST_PG (PostgreSQL); skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("multi.db");
    let admin = token(&db, "admin", "admin");
    let anna = token(&db, "anna", "approver");
    let oleg = token(&db, "oleg", "operator");
    let flags = ["--no-demo", "--max-queued-runs", "1000"];
    let mut s: Vec<Server> = (0..3).map(|_| Server::start(&db, &flags)).collect();
    let p = pool(&db).await;
    let c = client();
    let sat = preset(&c, &s[0], &admin).await;
    let r = c.post(s[1].url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"})).send().await.unwrap();
    assert_eq!(r.status(), 201);

    two_hundred_uploads_are_each_reconstructed_once(&s, &p, sat, &oleg).await;

    // SIGKILL the instance holding a long run: another takes it when its lease expires.
    let (_, long) = simulated(3600.0);
    let up = c
        .post(s[0].url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv")
        .body(long.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    let holder = format!("SELECT count(*) FROM runs WHERE id = {run} AND status = 'running'");
    poll_until(&p, &holder, 120, |n| n == 1).await;
    let owner: String = sqlx::query_scalar("SELECT lease_owner FROM runs WHERE id = $1")
        .bind(run)
        .fetch_one(&p)
        .await
        .unwrap();
    let pid: u32 = owner.split('-').next().unwrap().parse().unwrap();
    let victim = s
        .iter()
        .position(|x| x.child.as_ref().map(|c| c.id()) == Some(pid))
        .expect("the run is held by one of the instances");
    s[victim].kill();
    let done = format!("SELECT count(*) FROM runs WHERE id = {run} AND status = 'succeeded'");
    poll_until(&p, &done, 300, |n| n == 1).await;
    let (attempts, last_owner): (i64, String) =
        sqlx::query_as("SELECT attempts, lease_owner FROM runs WHERE id = $1")
            .bind(run)
            .fetch_one(&p)
            .await
            .unwrap();
    assert_eq!(attempts, 2, "claimed again after the lease expired");
    assert_ne!(last_owner, owner, "finished by another instance");
    let successes: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM audit WHERE action = 'run.succeeded' AND object = $1",
    )
    .bind(format!("run/{run}"))
    .fetch_one(&p)
    .await
    .unwrap();
    assert_eq!(successes, 1);
    s[victim] = Server::start(&db, &flags);

    // 50 package requests at once, spread over the three instances.
    let tasks: Vec<_> = (0..50)
        .map(|i| {
            let url = s[i % 3].url(&format!("/api/v1/satellites/{sat}/uplinks"));
            // The hour-long pass's run: a package needs a run its gate accepts.
            let (c, tok) = (c.clone(), oleg.clone());
            tokio::spawn(async move {
                c.post(url)
                    .bearer_auth(tok)
                    .json(&json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0}))
                    .json_value()
                    .await
            })
        })
        .collect();
    let mut got: Vec<(i64, i64)> = Vec::new();
    for t in tasks {
        let u: Value = t.await.unwrap();
        let id = u["id"].as_i64().unwrap_or_else(|| panic!("created: {u}"));
        got.push((id, u["sequence"].as_i64().unwrap()));
    }
    got.sort();
    let seqs: Vec<i64> = got.iter().map(|g| g.1).collect();
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{seqs:?}");
    assert_eq!(seqs.len(), 50);

    // Approved on one instance, seen so on the others at once.
    let id = got[0].0;
    let approve = c
        .post(s[0].url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&anna)
        .status_code()
        .await;
    assert_eq!(approve, 200);
    for other in &s[1..] {
        let u = get_json(&c, other, &admin, &format!("/api/v1/uplinks/{id}")).await;
        assert_eq!(u["state"], "approved", "{u}");
    }
}

/// `magops db copy` of a database into the suite's backend and back into a new SQLite file,
/// verified at each step (counts and hashes of every table): the demo mission, then 2 000
/// passes with their samples, uploads, runs and audit.
#[tokio::test(flavor = "multi_thread")]
async fn db_copy_round_trips_the_demo_and_two_thousand_passes() {
    let dir = tempfile::tempdir().unwrap();
    let copy = |from: String, to: String| {
        let out = std::process::Command::new(BIN)
            .args(["db", "copy", "--from", &from, "--to", &to])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(text.contains("verified"), "{text}");
        text
    };

    // The demo mission, its run done.
    let demo = dir.path().join("demo.db");
    let p = magops::db::open(demo.to_str().unwrap()).await.unwrap();
    magops::demo::seed(&p, 90).await.unwrap();
    while magops::jobs::run_next(&p).await.unwrap() {}
    p.close().await;
    let middle = db_arg(&dir.path().join("demo-copy.db"));
    let text = copy(demo.to_str().unwrap().into(), middle.clone());
    assert!(text.contains("audit"), "{text}");
    copy(
        middle,
        dir.path().join("demo-back.db").to_str().unwrap().into(),
    );

    // 2 000 passes of 10 samples with their uploads, a run each, and the audit.
    let big = dir.path().join("big.db");
    let p = magops::db::open(big.to_str().unwrap()).await.unwrap();
    for sql in [
        "INSERT INTO users (id, name, role, created_at) VALUES (1, 'admin', 'admin', '2026-01-01T00:00:00.000Z')",
        "INSERT INTO satellites (id, name, params, created_at) VALUES (1, 'SAT', '{}', '2026-01-01T00:00:00.000Z')",
        "INSERT INTO tles (id, satellite_id, line1, line2, epoch_utc, created_at) VALUES (1, 1, 'l1', 'l2', '2026-01-01T00:00:00.000Z', '2026-01-01T00:00:00.000Z')",
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 2000) INSERT INTO passes (id, satellite_id, format, start_utc, samples, has_gyro, has_dipole, extra_columns, created_by, created_at) SELECT i, 1, 'csv', printf('2026-01-01T00:%02d:%02d.000Z', i / 60 % 60, i % 60), 50, i % 2, 0, '[]', 1, '2026-01-01T00:00:00.000Z' FROM n",
        "INSERT INTO uploads (pass_id, content_type, sha256, body) SELECT id, 'text/csv', printf('%064d', id), randomblob(200) FROM passes",
        "WITH RECURSIVE k(j) AS (SELECT 0 UNION ALL SELECT j + 1 FROM k WHERE j < 9) INSERT INTO samples (pass_id, idx, time_utc, mag_x_nt, mag_y_nt, mag_z_nt, gyro_x_dps, extra) SELECT id, j, '2026-01-01T00:00:00.000Z', id * 0.1 + j, -j * 1.5, 1e-9 * id, CASE WHEN j % 3 = 0 THEN NULL ELSE j / 7.0 END, NULL FROM passes, k",
        "INSERT INTO runs (id, pass_id, tle_id, status, params, estimator_version, result, created_at, lease_owner) SELECT id, id, 1, 'succeeded', '{}', 'test', '{\"ok\": true}', '2026-01-01T00:00:00.000Z', 'w1' FROM passes",
        "INSERT INTO audit (at, user_id, action, object) SELECT '2026-01-01T00:00:00.000Z', 1, 'pass.upload', 'pass/' || id FROM passes",
    ] {
        sqlx::query(sql).execute(&p).await.unwrap();
    }
    p.close().await;
    let middle = db_arg(&dir.path().join("big-copy.db"));
    let text = copy(big.to_str().unwrap().into(), middle.clone());
    assert!(text.contains("20000"), "{text}");
    copy(
        middle.clone(),
        dir.path().join("big-back.db").to_str().unwrap().into(),
    );
    // The copy's ids continue after the copied ones (PostgreSQL's identities were moved on).
    let q = pool(&dir.path().join("big-copy.db")).await;
    let next: i64 = sqlx::query_scalar("INSERT INTO audit (at, action, object) VALUES ('2026-01-02T00:00:00.000Z', 'test', 'test') RETURNING id")
        .fetch_one(&q)
        .await
        .unwrap();
    assert_eq!(next, 2001);
}

/// The documented split deployment (docs/deployment.md): `serve --workers 0` answers the API
/// and leaves the queue alone, a separate `magops worker` process reconstructs. The run an
/// upload queues on the API instance is finished by the worker (its lease owner is the
/// worker's process), on SQLite (two processes on one file) and on PostgreSQL alike.
#[tokio::test(flavor = "multi_thread")]
async fn an_api_only_instance_and_a_worker_process_share_the_queue() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("split.db");
    let admin = token(&db, "admin", "admin");
    let oleg = token(&db, "oleg", "operator");
    let mut api_only = Server::start(&db, &["--no-demo", "--workers", "0"]);
    let c = client();
    let sat = preset(&c, &api_only, &admin).await;
    let (_, sim) = simulated(120.0);
    let up = c
        .post(api_only.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"));
    // The API instance says it has no worker of its own, and is ready without one.
    let ready = get_json(&c, &api_only, &admin, "/readyz").await;
    assert_eq!(ready["workers"], 0, "{ready}");
    let mut worker = std::process::Command::new(BIN)
        .args([
            "worker",
            "--addr",
            "127.0.0.1:0",
            "--db",
            &db_arg(&db),
            "--workers",
            "1",
        ])
        .env("MAGOPS_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let done = wait_run(&c, &mut api_only, &admin, run, 180).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let p = pool(&db).await;
    let owner: String = sqlx::query_scalar("SELECT lease_owner FROM runs WHERE id = $1")
        .bind(run)
        .fetch_one(&p)
        .await
        .unwrap();
    let _ = worker.kill();
    let _ = worker.wait();
    let pid: u32 = owner.split('-').next().unwrap().parse().unwrap();
    assert_eq!(pid, worker.id(), "the worker process ran it, not {owner}");
}

/// Two `serve` instances on one database share what a user meets (issue 26 item 4): a session
/// made on one is valid on the other and ends on both when logged out on either; failed logins
/// on both count against one throttle per client; and one webhook outbox, which both deliver
/// from, sends each event exactly once. On SQLite (two processes on one file) and PostgreSQL.
#[tokio::test(flavor = "multi_thread")]
async fn two_instances_share_sessions_the_login_throttle_and_the_outbox() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    let admin = token(&db, "admin", "admin");
    let flags = ["--no-demo", "--allow-private-targets"];
    let (a, b) = (Server::start(&db, &flags), Server::start(&db, &flags));
    let c = client();

    // A session from A, used on B, ended on B, refused on A.
    let cookie = crate::security::session(&c, &a, &admin).await;
    let me = |s: &Server| {
        let (c, url, cookie) = (c.clone(), s.url("/api/v1/me"), cookie.clone());
        async move { c.get(url).header("cookie", cookie).status_code().await }
    };
    assert_eq!(me(&b).await, 200, "a session of A on B");
    let out = c
        .post(b.url("/api/v1/logout"))
        .header("cookie", &cookie)
        .header("origin", b.base.trim_end_matches('/'))
        .status_code()
        .await;
    assert!(out == 200 || out == 204, "logout on B: {out}");
    assert_eq!(me(&a).await, 401, "ended on B, still alive on A");

    // Failed logins, alternating A and B: one throttle, so the 429 comes within the allowance
    // plus the successful login above (two throttles would allow twice as many).
    let allowed = magops::http::limits::LOGIN_FAILURES_PER_WINDOW as usize;
    let mut first_429 = None;
    for attempt in 1..=2 * allowed + 2 {
        let s = if attempt % 2 == 1 { &a } else { &b };
        let st = c
            .post(s.url("/api/v1/login"))
            .json(&json!({"token": "mgo_not-a-token"}))
            .status_code()
            .await;
        if st == 429 {
            first_429 = Some(attempt);
            break;
        }
        assert_eq!(st, 401, "attempt {attempt}");
    }
    let first = first_429.expect("never throttled");
    assert!(first <= allowed + 1, "throttled only at attempt {first}");
    for s in [&a, &b] {
        let st = c
            .post(s.url("/api/v1/login"))
            .json(&json!({"token": admin}))
            .status_code()
            .await;
        assert_eq!(st, 429, "the throttle holds on both, even for a good token");
    }

    // One outbox: ten test events queued through both, each delivered once.
    let seen: std::sync::Arc<std::sync::Mutex<Vec<Value>>> = Default::default();
    let log = seen.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let hook = format!("http://{}/hook", listener.local_addr().unwrap());
    let app = axum::Router::new().fallback(move |body: axum::body::Bytes| {
        let log = log.clone();
        async move {
            if let Ok(v) = serde_json::from_slice::<Value>(&body) {
                log.lock().unwrap().push(v);
            }
            axum::http::StatusCode::NO_CONTENT
        }
    });
    tokio::spawn(async move { axum::serve(listener, app).await });
    let put = c
        .put(a.url("/api/v1/webhook"))
        .bearer_auth(&admin)
        .json(&json!({"url": hook}))
        .status_code()
        .await;
    assert_eq!(put, 200);
    for i in 0..10 {
        let s = if i % 2 == 0 { &a } else { &b };
        let r = c
            .post(s.url("/api/v1/webhook/test"))
            .bearer_auth(&admin)
            .status_code()
            .await;
        assert!(r == 200 || r == 202, "test event {i}: {r}");
    }
    let p = pool(&db).await;
    poll_until(
        &p,
        "SELECT count(*) FROM webhook_events WHERE kind = 'test' AND delivered_at IS NOT NULL",
        60,
        |n| n == 10,
    )
    .await;
    let attempts: i64 = sqlx::query_scalar(
        "SELECT CAST(coalesce(sum(attempts), 0) AS BIGINT) FROM webhook_events WHERE kind = 'test'",
    )
    .fetch_one(&p)
    .await
    .unwrap();
    assert_eq!(attempts, 10, "one attempt per event");
    let got = seen.lock().unwrap().clone();
    let mut ids: Vec<i64> = got.iter().filter_map(|v| v["id"].as_i64()).collect();
    assert_eq!(ids.len(), 10, "{got:?}");
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), 10, "an event delivered twice: {got:?}");
}

/// SiDS frames of one pass posted to two instances in turn become one pass (issue 26 item 4):
/// the live pass is found in the database, not in an instance's memory. The six real frames
/// of SatNOGS observation 219992, alternately to A and B, by one station.
#[tokio::test(flavor = "multi_thread")]
async fn sids_frames_posted_to_two_instances_make_one_pass() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("sids.db");
    let admin = token(&db, "admin", "admin");
    // Heard now (their 2018 spacing kept): a live pass stays open until its last frame's
    // reception time plus the gap, so frames heard in 2018 would make a pass already due to
    // close, which either instance's scheduler may close between two posts.
    let flags = ["--no-demo"];
    let (a, b) = (Server::start(&db, &flags), Server::start(&db, &flags));
    let c = client();
    preset(&c, &a, &admin).await;
    let st: Value = c
        .post(a.url("/api/v1/stations"))
        .bearer_auth(&admin)
        .json(&json!({"name": "Samara SSAU", "lat_deg": 53.2123, "lon_deg": 50.1785, "alt_m": 140.0, "min_elevation_deg": 10.0, "callsign": "R2TST"}))
        .json_value()
        .await;
    let issued: Value = c
        .post(a.url(&format!("/api/v1/stations/{}/tokens", st["id"])))
        .bearer_auth(&admin)
        .json(&json!({"label": "receiver"}))
        .json_value()
        .await;
    let station = issued["token"].as_str().unwrap().to_string();
    let folder = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/satnogs-219992");
    let mut files: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    // `data_219992_2018-08-22T13-46-52`: its reception time.
    let heard = |f: &std::path::PathBuf| {
        let stamp = f.file_name().unwrap().to_str().unwrap().rsplit('_').next();
        chrono::NaiveDateTime::parse_from_str(stamp.unwrap(), "%Y-%m-%dT%H-%M-%S")
            .unwrap()
            .and_utc()
    };
    let shift = chrono::Utc::now() - chrono::Duration::minutes(5) - heard(&files[0]);
    let mut passes = Vec::new();
    for (k, f) in files.iter().enumerate() {
        let s = if k % 2 == 0 { &a } else { &b };
        let at = (heard(f) + shift).format("%Y-%m-%dT%H:%M:%S%.3fZ");
        let form = [
            ("noradID", "43595".to_string()),
            ("source", "R2TST".to_string()),
            ("timestamp", at.to_string()),
            ("frame", hex::encode_upper(std::fs::read(f).unwrap())),
        ];
        let r = c
            .post(s.url(&format!("/api/v1/sids/{station}/telemetry")))
            .form(&form)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201, "frame {k}");
        let taken: Value = r.json().await.unwrap();
        assert_eq!(taken["frame_index"], k as i64, "{taken}");
        passes.push(taken["pass_id"].as_i64().unwrap());
    }
    assert!(
        passes.iter().all(|p| *p == passes[0]),
        "the frames split into passes {passes:?}"
    );
    let frames = get_json(
        &c,
        &b,
        &admin,
        &format!("/api/v1/passes/{}/frames", passes[0]),
    )
    .await;
    assert_eq!(frames["items"].as_array().unwrap().len(), 6, "{frames}");
}
