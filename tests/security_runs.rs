//! The service as an attacker meets it, second part: work a request could make unbounded, runs
//! cancelled, killed or past their time, the database's own guards, hostile bytes. The first
//! part (identities, roles, sessions, origins, floods) is `security.rs`.
use crate::common::*;
#[allow(unused_imports)]
use crate::security::*;
use rand::{Rng, RngCore, SeedableRng};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread")]
async fn passes_no_run_can_bound_are_refused_and_run_options_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let before = counts(&w.s).await;
    let header = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT";
    let refused = |csv: String, needle: &'static str| {
        let (c, x) = (&c, &w);
        async move {
            let r = upload_csv(c, x, csv).await;
            let status = r.status().as_u16();
            let body: Value = r.json().await.unwrap();
            assert_eq!(status, 422, "{body}");
            assert!(body["detail"].as_str().unwrap().contains(needle), "{body}");
            body
        }
    };
    // Two rows ten years apart.
    let decade = format!("{header}\n2016-01-01T00:00:00Z,1,2,3\n2026-01-01T00:00:00Z,1,2,3\n");
    refused(decade, "one every").await;
    // 25 hours at one sample per minute: dense enough, but longer than a pass may be.
    let mut long = format!("{header}\n");
    let t0 = chrono::DateTime::parse_from_rfc3339("2026-01-01T00:00:00Z").unwrap();
    for i in 0..=(25 * 60) {
        let t = t0 + chrono::Duration::minutes(i);
        long.push_str(&format!(
            "{},20000,1000,-30000\n",
            t.format("%Y-%m-%dT%H:%M:%SZ")
        ));
    }
    let body = refused(long, "at most 86400 s").await;
    assert_eq!(body["field"], "time_utc");
    // Readings no sensor gives, named by row and column.
    let wild = format!("{header}\n2026-01-01T00:00:00Z,1,2,3\n2026-01-01T00:00:01Z,1e300,2,3\n");
    let body = refused(wild, "no sensor reads").await;
    assert_eq!(
        (body["row"].as_u64(), body["field"].as_str()),
        (Some(3), Some("mag_x_nT"))
    );
    let fast = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT,gyro_x_dps,gyro_y_dps,gyro_z_dps\n2026-01-01T00:00:00Z,1,2,3,0,0,400\n".to_string();
    let body = refused(fast, "no sensor reads").await;
    assert_eq!(body["field"], "gyro_z_dps");
    let json_wild = json!({"samples": [{"time_utc": "2026-01-01T00:00:00Z", "mag_nT": [1.0, 2.0, 3.0], "dipole_Am2": [0.0, 50.0, 0.0]}]});
    let r = c
        .post(w.s.url(&format!("/api/v1/satellites/{}/passes", w.sat())))
        .bearer_auth(&w.operator.token)
        .json(&json_wild)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert!(r
        .text()
        .await
        .unwrap()
        .contains("samples[0] (dipole_y_Am2)"));
    // A header of 10 000 columns: refused at once, by count (the duplicate check is linear).
    let wide = format!(
        "time_utc,mag_x_nT,mag_y_nT,mag_z_nT,{}\n",
        (0..10_000)
            .map(|i| format!("c{i}"))
            .collect::<Vec<_>>()
            .join(",")
    );
    refused(wide, "at most 64").await;
    assert_eq!(
        counts(&w.s).await,
        before,
        "nothing of a refused upload is stored"
    );
    // Run options are bounded.
    let up = short_pass(&c, &w).await;
    let pass = up["id"].as_i64().unwrap();
    for starts in [65.0, 1e9, 0.0] {
        let r = c
            .post(w.s.url(&format!("/api/v1/passes/{pass}/runs")))
            .bearer_auth(&w.operator.token)
            .json(&json!({"options": {"attitude_starts": starts}}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422, "attitude_starts {starts}");
        assert!(r.text().await.unwrap().contains("attitude_starts"));
    }
    // One user's queue is capped (the upload queued one run already).
    let mut last = 0;
    for _ in 0..40 {
        last = c
            .post(w.s.url(&format!("/api/v1/passes/{pass}/runs")))
            .bearer_auth(&w.operator.token)
            .status_code()
            .await;
        if last != 202 {
            break;
        }
    }
    assert_eq!(last, 429, "no cap on queued runs");
    let pending: i64 = sqlx::query_scalar("SELECT count(*) FROM runs WHERE status = 'queued'")
        .fetch_one(&crate::security::pool(&w.s).await)
        .await
        .unwrap();
    assert_eq!(pending, magops::config::DEFAULT_MAX_QUEUED_RUNS);
}

#[tokio::test(flavor = "multi_thread")]
async fn runs_are_cancelled_and_a_run_that_kills_the_process_is_given_up() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let up = short_pass(&c, &w).await;
    let run = up["run_id"].as_i64().unwrap();
    let cancel = |who: String, run: i64| {
        let (c, url) = (c.clone(), w.s.url(&format!("/api/v1/runs/{run}/cancel")));
        async move { c.post(url).bearer_auth(who).status_code().await }
    };
    assert_eq!(cancel(w.viewer.token.clone(), run).await, 403);
    assert_eq!(cancel(w.operator.token.clone(), run).await, 202);
    let r = get_json(&c, &w.s, &w.operator.token, &format!("/api/v1/runs/{run}")).await;
    assert_eq!(r["status"], "failed");
    assert_eq!(r["error"], "cancelled by oleg");
    assert_eq!(
        cancel(w.operator.token.clone(), run).await,
        409,
        "a finished run"
    );
    assert_eq!(cancel(w.operator.token.clone(), 9999).await, 404);
    // A run whose instance died in it three times (attempts 3, its lease expired) is failed
    // when a worker next looks at the queue, with the reason; one that died once is queued
    // again; one whose lease still runs (its instance is alive, elsewhere) is left alone.
    let p = crate::security::pool(&w.s).await;
    let mk = |attempts: i64, lease_until: &'static str| {
        let p = p.clone();
        async move {
            sqlx::query_scalar::<_, i64>("INSERT INTO runs (pass_id, tle_id, status, params, estimator_version, attempts, created_at, lease_owner, lease_until) SELECT pass_id, tle_id, 'running', params, estimator_version, $1, created_at, 'elsewhere', $3 FROM runs WHERE id = $2 RETURNING id")
                .bind(attempts)
                .bind(run)
                .bind(lease_until)
                .fetch_one(&p)
                .await
                .unwrap()
        }
    };
    let past = "2020-01-01T00:00:00.000Z";
    let (doomed, unlucky) = (mk(3, past).await, mk(1, past).await);
    let alive = mk(1, "2999-01-01T00:00:00.000Z").await;
    assert_eq!(magops::jobs::expire_leases(&p).await.unwrap(), (1, 1));
    let r = get_json(
        &c,
        &w.s,
        &w.operator.token,
        &format!("/api/v1/runs/{doomed}"),
    )
    .await;
    assert_eq!(r["status"], "failed");
    assert!(r["error"].as_str().unwrap().contains("3 times"), "{r}");
    let r = get_json(
        &c,
        &w.s,
        &w.operator.token,
        &format!("/api/v1/runs/{unlucky}"),
    )
    .await;
    assert_eq!(r["status"], "queued");
    let r = get_json(
        &c,
        &w.s,
        &w.operator.token,
        &format!("/api/v1/runs/{alive}"),
    )
    .await;
    assert_eq!(r["status"], "running", "a live lease is not taken");
}

/// A running run is stopped by its cancel within the worker's tick (0.5 s, docs/api.md; 3 s
/// allowed on a loaded machine) and failed "cancelled by" its canceller. Then SIGTERM while a
/// long run is in hand: the process exits within 10 s, and the run is back in the queue (not
/// lost, not stuck as running, its attempt not counted).
#[tokio::test(flavor = "multi_thread")]
async fn sigterm_with_a_long_run_in_hand_stops_within_ten_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("term.db");
    let admin = token(&db, "admin", "admin");
    // A short lease, renewed every second, so that a lost one is seen at once.
    let mut s = Server::start(&db, &["--no-demo", "--run-lease-s", "3"]);
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    // Six hours of telemetry and every attitude start: tens of seconds of work.
    let (_, sim) = simulated(6.0 * 3600.0);
    let up: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let pass = up["id"].as_i64().unwrap();
    let first = up["run_id"].as_i64().unwrap();
    run_reaches(&c, &s, &admin, first, "running", 120).await;
    let asked = Instant::now();
    let cancel = c
        .post(s.url(&format!("/api/v1/runs/{first}/cancel")))
        .bearer_auth(&admin)
        .status_code()
        .await;
    assert_eq!(cancel, 202);
    let r = run_reaches(&c, &s, &admin, first, "failed", 3).await;
    assert_eq!(r["error"], "cancelled by admin", "{r}");
    eprintln!(
        "a running run stopped {:?} after its cancel",
        asked.elapsed()
    );
    // A lost lease: while a rerun is in hand, its lease passes to another owner (as when it
    // expired and another instance took it). The worker drops the work at its next renewal,
    // or is refused when it stores: either way nothing of it is stored.
    let second: Value = c
        .post(s.url(&format!("/api/v1/passes/{pass}/runs")))
        .bearer_auth(&admin)
        .json(&json!({}))
        .json_value()
        .await;
    let second = second["id"].as_i64().unwrap_or_else(|| panic!("{second}"));
    run_reaches(&c, &s, &admin, second, "running", 120).await;
    let p = crate::common::pool(&db).await;
    sqlx::query("UPDATE runs SET lease_owner = 'thief', lease_until = '2999-01-01T00:00:00.000Z' WHERE id = $1")
        .bind(second)
        .execute(&p)
        .await
        .unwrap();
    let finished = |text: &str| -> f64 {
        text.lines()
            .filter(|l| l.starts_with("magops_runs_finished_total{"))
            .filter_map(|l| l.rsplit(' ').next()?.parse::<f64>().ok())
            .sum()
    };
    // The cancelled run is one finished; the stolen one makes two.
    let deadline = Instant::now() + Duration::from_secs(120);
    let text = loop {
        let text = c
            .get(s.url("/metrics"))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        if finished(&text) >= 2.0 {
            break text;
        }
        assert!(
            Instant::now() < deadline,
            "the stolen run never ended: {text}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let (st, owner, result): (String, String, Option<String>) =
        sqlx::query_as("SELECT status, lease_owner, result FROM runs WHERE id = $1")
            .bind(second)
            .fetch_one(&p)
            .await
            .unwrap();
    assert_eq!(
        (st.as_str(), owner.as_str(), result),
        ("running", "thief", None),
        "{text}"
    );
    let stored: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM audit WHERE object = $1 AND action IN ('run.succeeded', 'run.failed')",
    )
    .bind(format!("run/{second}"))
    .fetch_one(&p)
    .await
    .unwrap();
    assert_eq!(stored, 0, "an outcome of a lost run was audited");
    let long: Value = c
        .post(s.url(&format!("/api/v1/passes/{pass}/runs")))
        .bearer_auth(&admin)
        .json(&json!({"options": {"attitude_starts": 64}}))
        .json_value()
        .await;
    let long = long["id"].as_i64().unwrap();
    run_reaches(&c, &s, &admin, long, "running", 120).await;
    let pid = s.child.as_ref().unwrap().id().to_string();
    let asked = Instant::now();
    assert!(std::process::Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let status = loop {
        if let Some(st) = s.child.as_mut().unwrap().try_wait().unwrap() {
            break st;
        }
        assert!(
            asked.elapsed() < Duration::from_secs(10),
            "still running 10 s after SIGTERM"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "{status:?}");
    let (st, attempts): (String, i64) =
        sqlx::query_as("SELECT status, attempts FROM runs WHERE id = $1")
            .bind(long)
            .fetch_one(&p)
            .await
            .unwrap();
    assert_eq!((st.as_str(), attempts), ("queued", 0));
}

#[tokio::test(flavor = "multi_thread")]
async fn the_database_refuses_to_change_an_approved_package_or_the_audit() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::new(dir.path()).await;
    let c = client();
    let oleg = w.operator.token.clone();
    let id = draft(&c, &mut w, &oleg, 24.0).await;
    let approve = c
        .post(w.s.url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&w.approver.token)
        .status_code()
        .await;
    assert_eq!(approve, 200);
    let hex = || {
        let (c, url, who) = (
            c.clone(),
            w.s.url(&format!("/api/v1/uplinks/{id}/download?format=hex")),
            w.operator.token.clone(),
        );
        async move {
            let r = c.get(url).bearer_auth(who).send().await.unwrap();
            assert_eq!(r.status(), 200);
            r.text().await.unwrap()
        }
    };
    let approved = hex().await;
    assert_eq!(approved.trim().len(), 100, "a 50-byte package: {approved}");
    let p = crate::security::pool(&w.s).await;
    // Each statement with the one message the database gives for it (issue 26 gap 3: any error
    // passed before, so a mistyped column did too). `package` is what `/download` serves.
    let frozen = "an approved package is immutable";
    let author = "a package keeps its author, sequence and run";
    let who = "approved_by and approved_at are set by the approval, and only by it";
    let appended = "the audit log is append-only";
    for (what, sql, says) in [
        (
            "bytes",
            "UPDATE uplinks SET package = package || package WHERE id = $1",
            frozen,
        ),
        (
            "fields",
            "UPDATE uplinks SET fields = fields || ' ' WHERE id = $1",
            frozen,
        ),
        (
            "callsign",
            "UPDATE uplinks SET station_call = 'EVIL' WHERE id = $1",
            frozen,
        ),
        (
            "satellite callsign",
            "UPDATE uplinks SET satellite_call = 'EVIL' WHERE id = $1",
            frozen,
        ),
        (
            "author",
            "UPDATE uplinks SET created_by = approved_by WHERE id = $1",
            author,
        ),
        (
            "approver",
            "UPDATE uplinks SET approved_by = created_by WHERE id = $1",
            who,
        ),
        (
            "empty fields",
            "UPDATE uplinks SET fields = '{}' WHERE id = $1",
            frozen,
        ),
        (
            "back to draft",
            "UPDATE uplinks SET state = 'draft' WHERE id = $1",
            "an uplink state only moves forward",
        ),
        (
            "delete",
            "DELETE FROM uplinks WHERE id = $1",
            "uplink packages are never deleted",
        ),
        (
            "audit delete",
            "DELETE FROM audit WHERE id > 0 AND $1 > 0",
            appended,
        ),
        (
            "audit update",
            "UPDATE audit SET detail = 'nothing happened' WHERE $1 > 0",
            appended,
        ),
    ] {
        let e = sqlx::query(sql)
            .bind(id)
            .execute(&p)
            .await
            .expect_err(&format!("the database let `{what}` through"));
        assert!(e.to_string().contains(says), "`{what}`: {e}");
    }
    // The bytes a download serves are still the approved ones.
    assert_eq!(hex().await, approved);
    // Sent is final.
    let sent = c
        .post(w.s.url(&format!("/api/v1/uplinks/{id}/sent")))
        .bearer_auth(&w.operator.token)
        .status_code()
        .await;
    assert_eq!(sent, 200);
    let e = sqlx::query("UPDATE uplinks SET state = 'cancelled' WHERE id = $1")
        .bind(id)
        .execute(&p)
        .await
        .expect_err("a sent package was cancelled");
    assert!(
        e.to_string()
            .contains("a sent or cancelled package is final"),
        "{e}"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_callsigns_are_refused_wherever_they_enter() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    for bad in [
        "TOOLONG7",
        "R2ANF-16",
        "R2 ANF",
        "R2ANF-",
        "",
        "Ж2ANF",
        "R2ANF-1-2",
    ] {
        let r = c
            .post(w.s.url("/api/v1/stations"))
            .bearer_auth(&w.admin.token)
            .json(&json!({"name": format!("st {bad}"), "lat_deg": 43.4, "lon_deg": 39.9, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": bad}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422, "station callsign `{bad}`");
        let body: Value = r.json().await.unwrap();
        assert_eq!(body["field"], "callsign", "{body}");
        let sat = json!({"name": format!("sat {bad}"), "callsign": bad, "inertia_kgm2": [[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.002]], "dipole_max_Am2": 0.2});
        let r = c
            .post(w.s.url("/api/v1/satellites"))
            .bearer_auth(&w.admin.token)
            .json(&sat)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422, "satellite callsign `{bad}`");
        let body: Value = r.json().await.unwrap();
        assert_eq!(body["field"], "callsign", "{body}");
    }
    let ok = c
        .post(w.s.url("/api/v1/stations"))
        .bearer_auth(&w.admin.token)
        .json(&json!({"name": "good", "lat_deg": 43.4, "lon_deg": 39.9, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "r2anf-15"}))
        .json_value()
        .await;
    assert_eq!(ok["callsign"], "R2ANF-15");
}

/// Random bytes and mangled documents into every body: always a 4xx problem, never a 5xx, and
/// nothing stored.
#[tokio::test(flavor = "multi_thread")]
async fn random_bodies_get_a_4xx_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let before = counts(&w.s).await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let sat = w.sat();
    let targets: Vec<(String, &str)> = vec![
        (format!("/api/v1/satellites/{sat}/passes"), "text/csv"),
        (
            format!("/api/v1/satellites/{sat}/passes"),
            "application/json",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?format=ax25-hex"),
            "application/octet-stream",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?format=kiss"),
            "application/octet-stream",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?format=satnogs"),
            "application/octet-stream",
        ),
        (format!("/api/v1/satellites/{sat}/tles"), "text/plain"),
        ("/api/v1/satellites".into(), "application/json"),
        ("/api/v1/stations".into(), "application/json"),
        ("/api/v1/users".into(), "application/json"),
        (
            format!("/api/v1/satellites/{sat}/uplinks"),
            "application/json",
        ),
        ("/api/v1/uplinks/decode".into(), "application/octet-stream"),
        ("/api/v1/login".into(), "application/json"),
        ("/api/v1/enrol".into(), "application/json"),
    ];
    let seeds = [
        "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n2026-01-01T00:00:00Z,1,2,3\n",
        "{\"samples\": [{\"time_utc\": \"2026-01-01T00:00:00Z\", \"mag_nT\": [1, 2, 3]}]}",
        "{\"name\": \"x\", \"lat_deg\": 1, \"lon_deg\": 2, \"alt_m\": 0, \"min_elevation_deg\": 5}",
        "{\"run_id\": 1, \"k_omega\": 1e4, \"k_a\": 1}",
        "C0 00 86 A2 40 40 40 40 60 A4 64 82 9C 8C 40 E1 03 F0 C0",
    ];
    for i in 0..240 {
        let (path, ct) = &targets[i % targets.len()];
        let body: Vec<u8> = match rng.random_range(0..3) {
            0 => {
                let mut b = vec![0u8; rng.random_range(0..2048)];
                rng.fill_bytes(&mut b);
                b
            }
            1 => {
                // A valid-looking document with bytes flipped, cut or repeated.
                let mut b = seeds[rng.random_range(0..seeds.len())].as_bytes().to_vec();
                for _ in 0..rng.random_range(1..6) {
                    let k = rng.random_range(0..b.len());
                    b[k] = rng.random();
                }
                b.truncate(rng.random_range(1..=b.len()));
                b
            }
            _ => {
                let s = seeds[rng.random_range(0..seeds.len())];
                s.replace('1', &"9".repeat(rng.random_range(1..400)))
                    .into_bytes()
            }
        };
        let r = c
            .post(w.s.url(path))
            .bearer_auth(if path.contains("users") {
                &w.admin.token
            } else {
                &w.operator.token
            })
            .header("content-type", *ct)
            .body(body.clone())
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        if path.ends_with("/decode") && status == 200 {
            continue; // a random frame that happens to decode is fine
        }
        assert!(
            (400..500).contains(&status)
                && r.headers()["content-type"] == "application/problem+json",
            "{path} answered {status} to {:?}",
            String::from_utf8_lossy(&body[..body.len().min(200)])
        );
    }
    let after = counts(&w.s).await;
    // Failed logins write nothing; users may not have been created from random bodies.
    assert_eq!(after, before);
}

/// A run past its wall-clock limit ends `failed`, saying so, and the worker is free at once
/// (driven directly here with a limit of 50 ms against a run of a second or so).
#[tokio::test(flavor = "multi_thread")]
async fn a_run_past_its_time_limit_is_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let (_, sim) = simulated(3600.0);
    let up: Value = upload_csv(&c, &w, sim.telemetry.to_csv())
        .await
        .json()
        .await
        .unwrap();
    let run = up["run_id"].as_i64().unwrap();
    let p = crate::security::pool(&w.s).await;
    let mut limits = magops::jobs::WorkerSetup {
        run_timeout: Duration::from_millis(50),
        ..magops::jobs::WorkerSetup::standalone()
    };
    let started = Instant::now();
    assert!(magops::jobs::worker::run_next_within(&p, &mut limits)
        .await
        .unwrap());
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "{:?}",
        started.elapsed()
    );
    let r = get_json(&c, &w.s, &w.operator.token, &format!("/api/v1/runs/{run}")).await;
    assert_eq!(r["status"], "failed");
    assert!(
        r["error"].as_str().unwrap().contains("run time limit"),
        "{r}"
    );
}
