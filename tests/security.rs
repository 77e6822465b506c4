//! The service as an attacker and a careless user meet it: one test per attack, each of which
//! succeeded before the security work (issue 12), plus random bytes into every body. The
//! stored-script attack in a real browser is in `dashboard.rs`.
use crate::common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Logs in with a token; the session cookie as `name=value`.
pub(crate) async fn session(c: &reqwest::Client, s: &Server, token: &str) -> String {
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

pub(crate) async fn pool(s: &Server) -> magops::db::Pool {
    crate::common::pool(&s.db).await
}

/// Row counts of every table a request could write.
pub(crate) async fn counts(s: &Server) -> Vec<i64> {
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

/// A simulated 120 s pass uploaded as the operator: the upload's answer (its `id`, `run_id`).
pub(crate) async fn short_pass(c: &reqwest::Client, w: &World) -> Value {
    let (_, sim) = simulated(120.0);
    let r = upload_csv(c, w, sim.telemetry.to_csv()).await;
    assert!(r.status().is_success(), "{}", r.status());
    r.json().await.unwrap()
}

pub(crate) async fn upload_csv(c: &reqwest::Client, w: &World, csv: String) -> reqwest::Response {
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
pub(crate) async fn draft(
    c: &reqwest::Client,
    w: &mut World,
    author: &str,
    valid_hours: f64,
) -> i64 {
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
    let up = short_pass(&c, &w).await;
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
