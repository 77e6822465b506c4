//! The service as an attacker and a careless user meet it: one test per attack, each of which
//! succeeded before the security work (issue 12), plus random bytes into every body. The
//! stored-script attack in a real browser is in `dashboard.rs`.
use crate::common::*;
use rand::{Rng, RngCore, SeedableRng};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Logs in with a token; the session cookie as `name=value`.
async fn session(c: &reqwest::Client, s: &Server, token: &str) -> String {
    let login = c
        .post(s.url("/api/v1/login"))
        .json(&json!({ "token": token }))
        .send()
        .await
        .unwrap();
    assert_eq!(login.status(), 200);
    let set = login.headers()["set-cookie"].to_str().unwrap();
    set.split(';').next().unwrap().to_string()
}

async fn pool(s: &Server) -> magops::db::Pool {
    crate::common::pool(&s.db).await
}

/// Row counts of every table a request could write.
async fn counts(s: &Server) -> Vec<i64> {
    let p = pool(s).await;
    let mut out = Vec::new();
    for t in [
        "users",
        "tokens",
        "sessions",
        "satellites",
        "tles",
        "stations",
        "passes",
        "uploads",
        "samples",
        "frames",
        "runs",
        "uplinks",
        "audit",
    ] {
        out.push(
            sqlx::query_scalar(&format!("SELECT count(*) FROM {t}"))
                .fetch_one(&p)
                .await
                .unwrap(),
        );
    }
    p.close().await;
    out
}

async fn upload_csv(c: &reqwest::Client, w: &World, csv: String) -> reqwest::Response {
    // The same simulated pass more than once: duplicates are meant.
    c.post(w.s.url(&format!(
        "/api/v1/satellites/{}/passes?duplicate=allow",
        w.sat()
    )))
    .bearer_auth(&w.operator.token)
    .header("content-type", "text/csv")
    .body(csv)
    .send()
    .await
    .unwrap()
}

/// A draft uplink by `author` from a reconstructed 15-minute pass.
async fn draft(c: &reqwest::Client, w: &mut World, author: &str, valid_hours: f64) -> i64 {
    let (_, sim) = simulated(900.0);
    let up: Value = upload_csv(c, w, sim.telemetry.to_csv())
        .await
        .json()
        .await
        .unwrap();
    let run = up["run_id"].as_i64().unwrap();
    let admin = w.admin.token.clone();
    assert_eq!(
        wait_run(c, &mut w.s, &admin, run, 120).await["status"],
        "succeeded"
    );
    let r = c
        .post(w.s.url(&format!("/api/v1/satellites/{}/uplinks", w.sat())))
        .bearer_auth(author)
        .json(&json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0, "valid_hours": valid_hours}))
        .send()
        .await
        .unwrap();
    let status = r.status();
    let body: Value = r.json().await.unwrap();
    assert_eq!(status, 201, "{body}");
    body["id"].as_i64().unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn a_viewer_never_gets_transmit_ready_bytes_and_drafts_or_expired_packages_give_none() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::new(dir.path()).await;
    let c = client();
    let oleg = w.operator.token.clone();
    let id = draft(&c, &mut w, &oleg, 24.0).await;
    for who in [&w.viewer.token, &w.operator.token, &w.admin.token] {
        let u = get_json(&c, &w.s, who, &format!("/api/v1/uplinks/{id}")).await;
        for key in ["hex", "ax25_hex", "kiss_hex", "package"] {
            assert!(u.get(key).is_none(), "a draft shows `{key}`");
        }
        assert_eq!(u["downloadable"], false);
    }
    let download = |who: String| {
        let (c, url) = (
            c.clone(),
            w.s.url(&format!("/api/v1/uplinks/{id}/download")),
        );
        async move { c.get(url).bearer_auth(who).status_code().await }
    };
    assert_eq!(
        download(w.operator.token.clone()).await,
        409,
        "a draft's bytes"
    );
    let approve = c
        .post(w.s.url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&w.approver.token)
        .status_code()
        .await;
    assert_eq!(approve, 200);
    assert_eq!(
        download(w.viewer.token.clone()).await,
        403,
        "a viewer's download"
    );
    assert_eq!(download(w.operator.token.clone()).await, 200);
    let audit = get_json(
        &c,
        &w.s,
        &w.admin.token,
        &format!("/api/v1/audit?object=uplink/{id}"),
    )
    .await;
    let downloads: Vec<&Value> = audit["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a["action"] == "uplink.download")
        .collect();
    assert_eq!(downloads.len(), 1, "{audit}");
    assert_eq!(downloads[0]["user"], "oleg");

    // A package valid for two seconds: once past valid_until it is not downloadable.
    let short = draft(&c, &mut w, &oleg, 2.0 / 3600.0).await;
    let ok = c
        .post(w.s.url(&format!("/api/v1/uplinks/{short}/approve")))
        .bearer_auth(&w.approver.token)
        .status_code()
        .await;
    assert_eq!(ok, 200);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let st = c
            .get(w.s.url(&format!("/api/v1/uplinks/{short}/download")))
            .bearer_auth(&w.operator.token)
            .status_code()
            .await;
        if st == 409 {
            break;
        }
        assert_eq!(st, 200);
        assert!(
            Instant::now() < deadline,
            "an expired package is still downloadable"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    let u = get_json(
        &c,
        &w.s,
        &w.operator.token,
        &format!("/api/v1/uplinks/{short}"),
    )
    .await;
    assert_eq!(u["downloadable"], false);
}

#[tokio::test(flavor = "multi_thread")]
async fn an_admin_cannot_act_as_anyone_and_a_sock_puppet_cannot_approve() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::new(dir.path()).await;
    let c = client();
    let users = w.s.url("/api/v1/users");
    // An existing name gets no token, and no enrolment either.
    let r = c
        .post(&users)
        .bearer_auth(&w.admin.token)
        .json(&json!({"name": "anna", "role": "approver"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409);
    let body: Value = r.json().await.unwrap();
    assert!(body.get("token").is_none() && body.get("enrolment_code").is_none());
    // A new user gets an enrolment code, not a token; only spending it gives the token, once.
    let r: Value = c
        .post(&users)
        .bearer_auth(&w.admin.token)
        .json(&json!({"name": "sock", "role": "approver"}))
        .json_value()
        .await;
    assert!(r.get("token").is_none());
    let code = r["enrolment_code"].as_str().unwrap().to_string();
    assert_eq!(
        c.get(w.s.url("/api/v1/me"))
            .bearer_auth(&code)
            .status_code()
            .await,
        401,
        "the code is not a token"
    );
    let enrolled = c
        .post(w.s.url("/api/v1/enrol"))
        .json(&json!({"code": code, "label": "laptop"}))
        .send()
        .await
        .unwrap();
    assert_eq!(enrolled.status(), 201);
    let sock = enrolled.json::<Value>().await.unwrap()["token"]
        .as_str()
        .unwrap()
        .to_string();
    let again = c
        .post(w.s.url("/api/v1/enrol"))
        .json(&json!({"code": code}))
        .status_code()
        .await;
    assert_eq!(again, 401, "an enrolment code is spent once");
    // The audit names the admin as the one who created the user, and the user for its token.
    let audit = get_json(&c, &w.s, &w.admin.token, "/api/v1/audit").await;
    let entry = |action: &str| {
        audit["items"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["action"] == action)
            .cloned()
            .unwrap_or(Value::Null)
    };
    assert_eq!(entry("user.create")["user"], "admin");
    assert_eq!(entry("token.enrol")["user"], "sock");
    // The admin builds a package; the approver it created cannot approve it (API and database).
    let admin = w.admin.token.clone();
    let id = draft(&c, &mut w, &admin, 24.0).await;
    let r = c
        .post(w.s.url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&sock)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    assert!(r
        .text()
        .await
        .unwrap()
        .contains("sock was created, directly or through other accounts, by admin"));
    let p = pool(&w.s).await;
    let sock_id: i64 = sqlx::query_scalar("SELECT id FROM users WHERE name = 'sock'")
        .fetch_one(&p)
        .await
        .unwrap();
    let refused =
        sqlx::query("UPDATE uplinks SET state = 'approved', approved_by = $1, approved_at = created_at WHERE id = $2")
            .bind(sock_id)
            .bind(id)
            .execute(&p)
            .await;
    assert!(refused
        .unwrap_err()
        .to_string()
        .contains("two-person rule: the approver and the author may be one person"));
    // Someone else may.
    let ok = c
        .post(w.s.url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&w.approver.token)
        .status_code()
        .await;
    assert_eq!(ok, 200);
    // The command line makes new users only.
    let out = std::process::Command::new(BIN)
        .args([
            "token",
            "create",
            "--db",
            &crate::common::db_arg(&w.s.db),
            "--name",
            "anna",
            "--role",
            "admin",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("exists"));
}

#[tokio::test(flavor = "multi_thread")]
async fn tokens_expire_and_are_revoked_users_are_disabled_and_sessions_end_with_them() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let me = |t: String| {
        let (c, url) = (c.clone(), w.s.url("/api/v1/me"));
        async move { c.get(url).bearer_auth(t).status_code().await }
    };
    // A session stands for its token.
    let cookie = session(&c, &w.s, &w.operator.token).await;
    let by_cookie = |cookie: String| {
        let (c, url) = (c.clone(), w.s.url("/api/v1/me"));
        async move { c.get(url).header("cookie", cookie).status_code().await }
    };
    assert_eq!(by_cookie(cookie.clone()).await, 200);
    // Oleg lists his tokens (not anna's) and revokes his own.
    let oleg_id = get_json(&c, &w.s, &w.operator.token, "/api/v1/me").await["id"]
        .as_i64()
        .unwrap();
    let anna_id = get_json(&c, &w.s, &w.approver.token, "/api/v1/me").await["id"]
        .as_i64()
        .unwrap();
    let tokens = get_json(
        &c,
        &w.s,
        &w.operator.token,
        &format!("/api/v1/users/{oleg_id}/tokens"),
    )
    .await;
    let tokens = tokens["items"].as_array().unwrap();
    assert_eq!(tokens.len(), 1);
    assert!(tokens[0]["expires_at"].as_str().unwrap() > "2026");
    assert!(
        !tokens[0].to_string().contains("mgo_"),
        "a listing shows a secret"
    );
    let anna_tokens = c
        .get(w.s.url(&format!("/api/v1/users/{anna_id}/tokens")))
        .bearer_auth(&w.operator.token)
        .status_code()
        .await;
    assert_eq!(anna_tokens, 403);
    let tid = tokens[0]["id"].as_i64().unwrap();
    let anna_revokes = c
        .delete(w.s.url(&format!("/api/v1/tokens/{tid}")))
        .bearer_auth(&w.approver.token)
        .status_code()
        .await;
    assert_eq!(anna_revokes, 404, "someone else's token is as if missing");
    let revoked = c
        .delete(w.s.url(&format!("/api/v1/tokens/{tid}")))
        .bearer_auth(&w.operator.token)
        .status_code()
        .await;
    assert_eq!(revoked, 204);
    assert_eq!(me(w.operator.token.clone()).await, 401, "a revoked token");
    assert_eq!(
        by_cookie(cookie).await,
        401,
        "the session of a revoked token"
    );
    // An expired token gives 401 (its expiry moved into the past, as time would).
    let p = pool(&w.s).await;
    sqlx::query("UPDATE tokens SET expires_at = '2020-01-01T00:00:00Z' WHERE user_id = $1")
        .bind(anna_id)
        .execute(&p)
        .await
        .unwrap();
    assert_eq!(me(w.approver.token.clone()).await, 401, "an expired token");
    // A disabled user's tokens and sessions give 401; enabled again, they work.
    let vera_id = get_json(&c, &w.s, &w.viewer.token, "/api/v1/me").await["id"]
        .as_i64()
        .unwrap();
    let patch = |disabled: bool| {
        let (c, url, admin) = (
            c.clone(),
            w.s.url(&format!("/api/v1/users/{vera_id}")),
            w.admin.token.clone(),
        );
        async move {
            c.patch(url)
                .bearer_auth(admin)
                .json(&json!({ "disabled": disabled }))
                .status_code()
                .await
        }
    };
    assert_eq!(patch(true).await, 204);
    assert_eq!(me(w.viewer.token.clone()).await, 401, "a disabled user");
    assert_eq!(patch(false).await, 204);
    assert_eq!(me(w.viewer.token.clone()).await, 200);
    // Only an admin disables, and not itself.
    let by_viewer = c
        .patch(w.s.url(&format!("/api/v1/users/{vera_id}")))
        .bearer_auth(&w.viewer.token)
        .json(&json!({"disabled": true}))
        .status_code()
        .await;
    assert_eq!(by_viewer, 403);
    let admin_id = get_json(&c, &w.s, &w.admin.token, "/api/v1/me").await["id"]
        .as_i64()
        .unwrap();
    let itself = c
        .patch(w.s.url(&format!("/api/v1/users/{admin_id}")))
        .bearer_auth(&w.admin.token)
        .json(&json!({"disabled": true}))
        .status_code()
        .await;
    assert_eq!(itself, 409);
    // Logout ends the session.
    let cookie = session(&c, &w.s, &w.viewer.token).await;
    let origin = w.s.base.clone();
    let out = c
        .post(w.s.url("/api/v1/logout"))
        .header("cookie", &cookie)
        .header("origin", &origin)
        .status_code()
        .await;
    assert_eq!(out, 204);
    assert_eq!(
        c.get(w.s.url("/api/v1/me"))
            .header("cookie", &cookie)
            .status_code()
            .await,
        401
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_cookie_write_from_another_origin_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let (_, sim) = simulated(120.0);
    let up: Value = upload_csv(&c, &w, sim.telemetry.to_csv())
        .await
        .json()
        .await
        .unwrap();
    let pass = up["id"].as_i64().unwrap();
    let cookie = session(&c, &w.s, &w.operator.token).await;
    let rerun = |origin: Option<&str>, fetch_site: Option<&str>| {
        let mut r = c
            .post(w.s.url(&format!("/api/v1/passes/{pass}/runs")))
            .header("cookie", &cookie);
        if let Some(o) = origin {
            r = r.header("origin", o);
        }
        if let Some(f) = fetch_site {
            r = r.header("sec-fetch-site", f);
        }
        r.status_code()
    };
    assert_eq!(rerun(Some("http://127.0.0.1:3000"), None).await, 403);
    assert_eq!(
        rerun(Some("http://127.0.0.1:3000"), Some("cross-site")).await,
        403
    );
    assert_eq!(rerun(Some("null"), None).await, 403);
    assert_eq!(rerun(None, None).await, 403, "no Origin at all");
    assert_eq!(rerun(Some(&w.s.base), None).await, 202, "our own page");
    assert_eq!(rerun(None, Some("same-origin")).await, 202);
    // Reads by cookie are unaffected, and so are bearer writes from anywhere.
    let read = c
        .get(w.s.url(&format!("/api/v1/passes/{pass}")))
        .header("cookie", &cookie)
        .header("origin", "http://evil.example")
        .status_code()
        .await;
    assert_eq!(read, 200);
    let bearer = c
        .post(w.s.url(&format!("/api/v1/passes/{pass}/runs")))
        .bearer_auth(&w.operator.token)
        .header("origin", "http://evil.example")
        .status_code()
        .await;
    assert_eq!(bearer, 202);
}

#[tokio::test(flavor = "multi_thread")]
async fn oversize_bodies_and_login_floods_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let before = counts(&w.s).await;
    // Past the small-body limit (64 KiB) on /login and every small document: 413.
    let big = format!("{{\"token\": \"{}\"}}", "a".repeat(80 << 10));
    for path in [
        "/api/v1/login",
        "/api/v1/stations",
        "/api/v1/users",
        "/api/v1/satellites",
        "/api/v1/enrol",
    ] {
        let r = c
            .post(w.s.url(path))
            .bearer_auth(&w.admin.token)
            .header("content-type", "application/json")
            .body(big.clone())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 413, "{path}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
    }
    // 64 MiB to /login: the service answers 413 (or closes the connection) after reading at
    // most the limit, and stays healthy.
    let huge = vec![b' '; 64 << 20];
    let started = Instant::now();
    let r = c
        .post(w.s.url("/api/v1/login"))
        .header("content-type", "application/json")
        .body(huge)
        .send()
        .await;
    if let Ok(r) = r {
        assert_eq!(r.status(), 413);
    }
    assert!(started.elapsed() < Duration::from_secs(20));
    assert_eq!(c.get(w.s.url("/healthz")).status_code().await, 200);
    // Five wrong tokens from one client, then 429 with Retry-After, even for a right one.
    for _ in 0..5 {
        let st = c
            .post(w.s.url("/api/v1/login"))
            .json(&json!({"token": "mgo_guess"}))
            .status_code()
            .await;
        assert_eq!(st, 401);
    }
    let r = c
        .post(w.s.url("/api/v1/login"))
        .json(&json!({"token": w.operator.token}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 429);
    let wait: u64 = r.headers()["retry-after"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..=61).contains(&wait));
    let enrol = c
        .post(w.s.url("/api/v1/enrol"))
        .json(&json!({"code": "mge_guess"}))
        .status_code()
        .await;
    assert_eq!(enrol, 429, "enrolment shares the throttle");
    assert_eq!(counts(&w.s).await, before);
}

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
    let (_, sim) = simulated(120.0);
    let up: Value = upload_csv(&c, &w, sim.telemetry.to_csv())
        .await
        .json()
        .await
        .unwrap();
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
        .fetch_one(&pool(&w.s).await)
        .await
        .unwrap();
    assert_eq!(pending, magops::config::DEFAULT_MAX_QUEUED_RUNS);
}

#[tokio::test(flavor = "multi_thread")]
async fn runs_are_cancelled_and_a_run_that_kills_the_process_is_given_up() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let c = client();
    let (_, sim) = simulated(120.0);
    let up: Value = upload_csv(&c, &w, sim.telemetry.to_csv())
        .await
        .json()
        .await
        .unwrap();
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
    let p = pool(&w.s).await;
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

/// SIGTERM while a long run is in hand: the process exits within 10 s, and the run is back in
/// the queue (not lost, not stuck as running, its attempt not counted).
#[tokio::test(flavor = "multi_thread")]
async fn sigterm_with_a_long_run_in_hand_stops_within_ten_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("term.db");
    let admin = token(&db, "admin", "admin");
    let mut s = Server::start(&db, &["--no-demo"]);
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
    let long: Value = c
        .post(s.url(&format!("/api/v1/passes/{pass}/runs")))
        .bearer_auth(&admin)
        .json(&json!({"options": {"attitude_starts": 64}}))
        .json_value()
        .await;
    let long = long["id"].as_i64().unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let r = get_json(&c, &s, &admin, &format!("/api/v1/runs/{long}")).await;
        if r["status"] == "running" {
            break;
        }
        assert!(Instant::now() < deadline, "the long run never started: {r}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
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
    let p = crate::common::pool(&db).await;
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
    let p = pool(&w.s).await;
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
    let p = pool(&w.s).await;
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
