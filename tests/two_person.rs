//! Approval integrity end to end (issue 22: F1, F13, F17, F19): the two-person rule over every
//! account one person may hold, in the API, in the uplink's document (what the dashboard
//! offers) and in the database; the documented path of a new mission to its first approved
//! package with two people; expired packages; the freeze gaps of the database; token ids.
//! Each attack test says what the code before it let through.
mod common;

use common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// A service on a new database and a succeeded run of SiriusSat-1 (created by `admin`), from
/// which packages are drafted.
struct Mission {
    s: Server,
    sat: i64,
    run: i64,
}

/// `magops token create`: a root account, as a person with host access makes it.
fn root(db: &std::path::Path, name: &str, role: &str) -> String {
    token(db, name, role)
}

async fn mission(dir: &std::path::Path, admin: &str) -> Mission {
    let db = dir.join("two.db");
    let mut s = Server::in_process(&db, None);
    let c = client();
    let sat = preset(&c, &s, admin).await;
    let station = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(admin)
        .json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"}))
        .status_code()
        .await;
    assert_eq!(station, 201);
    let (_, sim) = simulated(900.0);
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().expect("a run queued");
    let done = wait_run(&c, &mut s, admin, run, 300).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    Mission { s, sat, run }
}

impl Mission {
    fn db(&self) -> &std::path::Path {
        &self.s.db
    }

    /// A draft by `author`, valid for `hours`; its id.
    async fn draft(&self, author: &str, hours: f64) -> i64 {
        let r = client()
            .post(
                self.s
                    .url(&format!("/api/v1/satellites/{}/uplinks", self.sat)),
            )
            .bearer_auth(author)
            .json(&json!({"run_id": self.run, "k_omega": 2e4, "k_a": 10.0, "valid_hours": hours}))
            .send()
            .await
            .unwrap();
        let status = r.status();
        let body: Value = r.json().await.unwrap();
        assert_eq!(status, 201, "{body}");
        body["id"].as_i64().unwrap()
    }

    /// `POST /uplinks/{id}/{action}` by `who`: status and body.
    async fn act(&self, id: i64, action: &str, who: &str) -> (u16, Value) {
        let r = client()
            .post(self.s.url(&format!("/api/v1/uplinks/{id}/{action}")))
            .bearer_auth(who)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// The uplink as `who` sees it.
    async fn get(&self, id: i64, who: &str) -> Value {
        get_json(&client(), &self.s, who, &format!("/api/v1/uplinks/{id}")).await
    }

    /// A user made by `by` through the API, enrolled with its code (as its creator could do
    /// with the code in hand); its token.
    async fn user(&self, by: &str, name: &str, role: &str) -> String {
        let c = client();
        let made = c
            .post(self.s.url("/api/v1/users"))
            .bearer_auth(by)
            .json(&json!({"name": name, "role": role}))
            .json_value()
            .await;
        let code = made["enrolment_code"].as_str().expect("a code").to_string();
        let enrolled = c
            .post(self.s.url("/api/v1/enrol"))
            .json(&json!({ "code": code }))
            .json_value()
            .await;
        enrolled["token"].as_str().expect("a token").to_string()
    }

    async fn user_id(&self, token: &str) -> i64 {
        get_json(&client(), &self.s, token, "/api/v1/me").await["id"]
            .as_i64()
            .unwrap()
    }
}

/// The database error of a statement, as text (a statement that succeeded fails the test).
async fn refused(p: &magops::db::Pool, sql: &str, binds: &[i64]) -> String {
    let mut q = sqlx::query(sql);
    for b in binds {
        q = q.bind(*b);
    }
    match q.execute(p).await {
        Ok(_) => panic!("the database let `{sql}` through"),
        Err(e) => e.to_string(),
    }
}

const TWO_PERSONS: &str = "two-person rule: the approver and the author may be one person";

/// F1: every shape in which one person holds both accounts is refused, by the API (403 saying
/// which account may hold both) and by the database; the uplink's document tells each caller
/// beforehand, so that the dashboard offers no button that would be refused. Before: the
/// reverse puppet (the admin approving its puppet's package) and the chained puppet (admin →
/// m1 → m2, m2 approving the admin's) were approved and downloadable, and the document had no
/// `may_approve`.
#[tokio::test(flavor = "multi_thread")]
async fn no_account_holder_gets_a_package_approved_alone() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    let admin = root(&db, "admin", "admin");
    let other = root(&db, "olga", "approver");
    let m = mission(dir.path(), &admin).await;
    let puppet = m.user(&admin, "puppet", "operator").await;
    let m1 = m.user(&admin, "m1", "admin").await;
    let m2 = m.user(&m1, "m2", "approver").await;
    let sib = m.user(&admin, "sib", "approver").await;

    // Reverse: the puppet drafts, its creator approves.
    let reverse = m.draft(&puppet, 24.0).await;
    // Chained: the admin drafts, the account its account created approves.
    let chained = m.draft(&admin, 24.0).await;
    for (id, approver, says) in [
        (
            reverse,
            &admin,
            "admin created, directly or through other accounts, the account puppet",
        ),
        (
            chained,
            &m2,
            "m2 was created, directly or through other accounts, by admin",
        ),
        (
            chained,
            &sib,
            "sib was created, directly or through other accounts, by admin",
        ),
        (reverse, &sib, "sib and puppet, who built uplink"),
        (reverse, &m2, "m2 and puppet, who built uplink"),
        (chained, &admin, "admin built uplink"),
    ] {
        let seen = m.get(id, approver).await;
        assert_eq!(seen["may_approve"], false, "{seen}");
        let why = seen["why_not"].as_str().unwrap_or_default().to_string();
        assert!(why.contains(says), "{why}");
        let (status, body) = m.act(id, "approve", approver).await;
        assert_eq!(status, 403, "{body}");
        assert_eq!(
            body["detail"].as_str(),
            Some(why.as_str()),
            "the document said why"
        );
        assert!(
            why.contains("another root account than admin"),
            "the way out: {why}"
        );
        let u = m.get(id, &admin).await;
        assert_eq!(u["state"], "draft");
        assert_eq!(u["downloadable"], false);
    }

    // The database refuses the same approvals, whatever writes them.
    let p = pool(m.db()).await;
    for approver in [&admin, &m2, &sib] {
        let approver_id = m.user_id(approver).await;
        for id in [reverse, chained] {
            if approver == &admin && id == chained {
                continue;
            }
            let e = refused(&p, "UPDATE uplinks SET state = 'approved', approved_by = $1, approved_at = '2026-12-17T00:00:00.000Z' WHERE id = $2", &[approver_id, id]).await;
            assert!(e.contains(TWO_PERSONS), "{e}");
        }
    }
    // Nor can anyone cut an account out of its chain: creators and the lineage are fixed.
    let puppet_id = m.user_id(&puppet).await;
    let e = refused(
        &p,
        "UPDATE users SET created_by = NULL WHERE id = $1",
        &[puppet_id],
    )
    .await;
    assert!(
        e.contains("a user keeps its id, name, creator and creation time"),
        "{e}"
    );
    let e = refused(
        &p,
        "DELETE FROM user_lineage WHERE user_id = $1",
        &[puppet_id],
    )
    .await;
    assert!(e.contains("the creation lineage is append-only"), "{e}");
    let e = refused(
        &p,
        "UPDATE user_lineage SET ancestor_id = user_id WHERE user_id = $1",
        &[puppet_id],
    )
    .await;
    assert!(e.contains("the creation lineage is append-only"), "{e}");
    p.close().await;

    // A viewer and an operator are told why not too; an approver under another root may.
    let vera = m.user(&admin, "vera", "viewer").await;
    let seen = m.get(reverse, &vera).await;
    assert_eq!(seen["may_approve"], false);
    assert!(
        seen["why_not"].as_str().unwrap().contains("approver role"),
        "{seen}"
    );
    for id in [reverse, chained] {
        let seen = m.get(id, &other).await;
        assert_eq!(seen["may_approve"], true, "{seen}");
        assert_eq!(seen["why_not"], Value::Null);
        let (status, body) = m.act(id, "approve", &other).await;
        assert_eq!(status, 200, "{body}");
        assert_eq!(body["approved_by"], "olga");
        assert_eq!(
            body["may_approve"], false,
            "approved: nothing more to approve"
        );
    }
    // The list carries the verdict of each package for its caller.
    let listed = get_json(
        &client(),
        &m.s,
        &sib,
        &format!("/api/v1/satellites/{}/uplinks", m.sat),
    )
    .await;
    let items = listed["items"].as_array().unwrap();
    assert_eq!(items.len(), 2);
    assert!(items
        .iter()
        .all(|u| u["may_approve"] == false && u["why_not"].is_string()));
}

/// The path docs/security.md ("Two-person rule", "A new mission's first approved package")
/// gives, step by step. Before: the uplink's document had no `may_approve`/`why_not`, and
/// nothing told the first admin that its own packages need a second root.
#[tokio::test(flavor = "multi_thread")]
async fn a_new_mission_reaches_its_first_approved_package_with_two_people() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    // 1. On the host, each of the two people makes their own root account.
    let alice = root(&db, "alice", "admin");
    let bob = root(&db, "bob", "admin");
    // 2. Alice sets up the satellite, the station and the first pass; the run succeeds.
    let m = mission(dir.path(), &alice).await;
    // 3. Alice drafts the first package. She is told she cannot approve it, and why.
    let first = m.draft(&alice, 24.0).await;
    let seen = m.get(first, &alice).await;
    assert_eq!(seen["may_approve"], false);
    assert!(
        seen["why_not"]
            .as_str()
            .unwrap()
            .contains("alice built uplink"),
        "{seen}"
    );
    // 4. Bob, under the other root, sees it approvable and approves it.
    let seen = m.get(first, &bob).await;
    assert_eq!(seen["may_approve"], true, "{seen}");
    let (status, body) = m.act(first, "approve", &bob).await;
    assert_eq!(status, 200, "{body}");
    // 5. Alice downloads the transmit-ready bytes and marks the package sent.
    let download = client()
        .get(m.s.url(&format!("/api/v1/uplinks/{first}/download?format=hex")))
        .bearer_auth(&alice)
        .send()
        .await
        .unwrap();
    assert_eq!(download.status(), 200);
    assert!(
        download.text().await.unwrap().starts_with("4D475550"),
        "the MGUP magic"
    );
    assert_eq!(m.act(first, "sent", &alice).await.0, 200);
    // 6. Each grows a team under their own root: Alice's operator drafts, Bob's approver
    //    approves; Alice, up the operator's chain, may not.
    let oleg = m.user(&alice, "oleg", "operator").await;
    let anna = m.user(&bob, "anna", "approver").await;
    let next = m.draft(&oleg, 24.0).await;
    let seen = m.get(next, &alice).await;
    assert_eq!(seen["may_approve"], false);
    assert_eq!(m.act(next, "approve", &alice).await.0, 403);
    let seen = m.get(next, &anna).await;
    assert_eq!(seen["may_approve"], true, "{seen}");
    let (status, body) = m.act(next, "approve", &anna).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["approved_by"], "anna");
    // The users list shows which root each account descends from.
    let users = get_json(&client(), &m.s, &alice, "/api/v1/users").await;
    let root_of = |name: &str| {
        users["items"]
            .as_array()
            .unwrap()
            .iter()
            .find(|u| u["name"] == name)
            .map(|u| u["root"].clone())
            .unwrap()
    };
    assert_eq!(root_of("oleg"), "alice");
    assert_eq!(root_of("anna"), "bob");
    assert_eq!(root_of("bob"), "bob");
}

/// F13: past `valid_until` a package is neither approved nor marked sent (409), in the API and
/// in the database, and the on-board record does not change. Before: both answered 200 and
/// the expired package became what the satellite "flies with".
#[tokio::test(flavor = "multi_thread")]
async fn an_expired_package_is_neither_approved_nor_marked_sent() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    let alice = root(&db, "alice", "admin");
    let bob = root(&db, "bob", "approver");
    let m = mission(dir.path(), &alice).await;
    // Valid for 3 s: one stays a draft, one is approved at once.
    let draft = m.draft(&alice, 3.0 / 3600.0).await;
    let approved = m.draft(&alice, 3.0 / 3600.0).await;
    let (status, body) = m.act(approved, "approve", &bob).await;
    assert_eq!(status, 200, "{body}");
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let d = m.get(draft, &bob).await;
        let a = m.get(approved, &bob).await;
        let expired = d["why_not"].as_str().is_some_and(|w| w.contains("expired"));
        if expired && a["downloadable"] == false {
            assert_eq!(d["may_approve"], false);
            break;
        }
        assert!(Instant::now() < deadline, "not expired yet: {d} {a}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let (status, body) = m.act(draft, "approve", &bob).await;
    assert_eq!(status, 409, "{body}");
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("cannot be approved"),
        "{body}"
    );
    let (status, body) = m.act(approved, "sent", &alice).await;
    assert_eq!(status, 409, "{body}");
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("cannot be marked sent"),
        "{body}"
    );
    let onboard = get_json(
        &client(),
        &m.s,
        &alice,
        &format!("/api/v1/satellites/{}/onboard", m.sat),
    )
    .await;
    assert!(
        !onboard
            .to_string()
            .contains(&format!("\"uplink_id\":{approved}")),
        "the expired package became the on-board record: {onboard}"
    );
    // The database refuses the same moves.
    let p = pool(m.db()).await;
    let bob_id = m.user_id(&bob).await;
    let e = refused(&p, "UPDATE uplinks SET state = 'approved', approved_by = $1, approved_at = '2026-12-17T00:00:00.000Z' WHERE id = $2", &[bob_id, draft]).await;
    assert!(
        e.contains("an expired package cannot be approved or marked sent"),
        "{e}"
    );
    let e = refused(&p, "UPDATE uplinks SET state = 'sent', sent_by = $1, sent_at = '2026-12-17T00:00:00.000Z' WHERE id = $2", &[bob_id, approved]).await;
    assert!(
        e.contains("an expired package cannot be approved or marked sent"),
        "{e}"
    );
    p.close().await;
    // Cancelling stays possible.
    for id in [draft, approved] {
        assert_eq!(m.act(id, "cancel", &alice).await.0, 200);
    }
}

/// F17: what the database let through before, each now refused with its own message: who sent
/// or cancelled an approved package, an approver on a draft, an approval without approver, a
/// package stored approved, a renamed or deleted user, a back-dated audit entry; and the
/// database files are the owner's alone (they were 0644 under the usual umask).
#[tokio::test(flavor = "multi_thread")]
async fn the_database_closes_the_freeze_gaps() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    let alice = root(&db, "alice", "admin");
    let bob = root(&db, "bob", "approver");
    let m = mission(dir.path(), &alice).await;
    let draft = m.draft(&alice, 24.0).await;
    let approved = m.draft(&alice, 24.0).await;
    assert_eq!(m.act(approved, "approve", &bob).await.0, 200);
    let (alice_id, bob_id) = (m.user_id(&alice).await, m.user_id(&bob).await);
    let p = pool(m.db()).await;
    let cases: &[(&str, &[i64], &str)] = &[
        (
            "UPDATE uplinks SET sent_by = $1, sent_at = '2000-01-01T00:00:00.000Z' WHERE id = $2",
            &[alice_id, approved],
            "sent_by and sent_at are set by marking the package sent, and only by it",
        ),
        (
            "UPDATE uplinks SET cancelled_by = $1, cancelled_at = '2000-01-01T00:00:00.000Z' WHERE id = $2",
            &[alice_id, approved],
            "cancelled_by and cancelled_at are set by the cancel, and only by it",
        ),
        (
            "UPDATE uplinks SET approved_by = $1 WHERE id = $2",
            &[bob_id, draft],
            "approved_by and approved_at are set by the approval, and only by it",
        ),
        (
            "UPDATE uplinks SET state = 'approved' WHERE id = $1 AND $2 > 0",
            &[draft, 1],
            "approved_by and approved_at are set by the approval, and only by it",
        ),
        (
            "UPDATE uplinks SET state = 'sent' WHERE id = $1 AND $2 > 0",
            &[approved, 1],
            "sent_by and sent_at are set by marking the package sent, and only by it",
        ),
        (
            "UPDATE uplinks SET approved_at = '2000-01-01T00:00:00.000Z' WHERE id = $1 AND $2 > 0",
            &[approved, 1],
            "approved_by and approved_at are set by the approval, and only by it",
        ),
        (
            "INSERT INTO uplinks (satellite_id, run_id, sequence, state, fields, package, station_call, satellite_call, created_by, created_at, approved_by, approved_at) SELECT satellite_id, run_id, sequence + 100, 'approved', fields, package, station_call, satellite_call, created_by, created_at, $1, created_at FROM uplinks WHERE id = $2",
            &[bob_id, draft],
            "a package is stored as a draft",
        ),
        (
            "UPDATE users SET name = 'mallory' WHERE id = $1 AND $2 > 0",
            &[alice_id, 1],
            "a user keeps its id, name, creator and creation time",
        ),
        (
            "UPDATE users SET created_by = $1 WHERE id = $2",
            &[alice_id, bob_id],
            "a user keeps its id, name, creator and creation time",
        ),
        (
            "DELETE FROM users WHERE id = $1 AND $2 > 0",
            &[bob_id, 1],
            "users are never deleted: disable them",
        ),
        (
            "INSERT INTO audit (at, user_id, action, object) VALUES ('2000-01-01T00:00:00.000Z', $1, 'uplink.approve', 'uplink/' || $2)",
            &[bob_id, draft],
            "an audit entry cannot be dated before the entries already logged",
        ),
        (
            "INSERT INTO audit (at, user_id, action, object) VALUES ('yesterday', $1, 'uplink.approve', 'uplink/' || $2)",
            &[bob_id, draft],
            "an audit time is RFC 3339 UTC with milliseconds",
        ),
    ];
    for (sql, binds, says) in cases {
        let e = refused(&p, sql, binds).await;
        assert!(e.contains(says), "`{sql}`: {e}");
    }
    // An entry dated now is logged (the rule refuses back-dating, not logging).
    let now = estimator::time::format_utc(&chrono::Utc::now());
    sqlx::query("INSERT INTO audit (at, action, object) VALUES ($1, 'test.now', 'test')")
        .bind(&now)
        .execute(&p)
        .await
        .expect("an entry dated now");
    p.close().await;
    // The API's own moves still pass every rule.
    assert_eq!(m.act(approved, "sent", &alice).await.0, 200);
    assert_eq!(m.act(draft, "cancel", &alice).await.0, 200);

    #[cfg(unix)]
    if !on_postgres() {
        use std::os::unix::fs::PermissionsExt;
        for suffix in ["", "-wal", "-shm"] {
            let file = format!("{}{suffix}", db.display());
            let mode = std::fs::metadata(&file).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{file} is {mode:o}");
        }
    }
}

/// F19 and names: another user's token id is a 404, exactly as a missing one (before: 403,
/// which told ids apart); token labels and user names refuse control characters (a station
/// token's label took them before).
#[tokio::test(flavor = "multi_thread")]
async fn token_ids_are_not_told_apart_and_names_are_printable() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("two.db");
    let alice = root(&db, "alice", "admin");
    let oleg = root(&db, "oleg", "operator");
    let vera = root(&db, "vera", "viewer");
    let s = Server::in_process(&db, None);
    let c = client();
    let oleg_id = get_json(&c, &s, &oleg, "/api/v1/me").await["id"]
        .as_i64()
        .unwrap();
    let tokens = get_json(&c, &s, &oleg, &format!("/api/v1/users/{oleg_id}/tokens")).await;
    let tid = tokens["items"][0]["id"].as_i64().unwrap();
    let revoke = |who: String, id: i64| {
        let (c, url) = (c.clone(), s.url(&format!("/api/v1/tokens/{id}")));
        async move {
            let r = c.delete(url).bearer_auth(who).send().await.unwrap();
            let status = r.status().as_u16();
            let mut body: Value = r.json().await.unwrap_or(Value::Null);
            // The id is named in the answer; the rest must be alike.
            if let Some(d) = body.get_mut("detail") {
                *d = Value::String(d.as_str().unwrap().replace(&id.to_string(), "N"));
            }
            (status, body)
        }
    };
    let theirs = revoke(vera.clone(), tid).await;
    let missing = revoke(vera.clone(), 999_999).await;
    assert_eq!(theirs.0, 404, "{:?}", theirs.1);
    assert_eq!(theirs, missing);
    // The owner and an admin still may.
    assert_eq!(revoke(alice.clone(), tid).await.0, 204);
    assert_eq!(
        c.get(s.url("/api/v1/me"))
            .bearer_auth(&oleg)
            .status_code()
            .await,
        401
    );

    // A station token's label with a control character: 422 naming `label`.
    let st = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(&alice)
        .json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "callsign": "R2ANF"}))
        .json_value()
        .await;
    let r = c
        .post(s.url(&format!("/api/v1/stations/{}/tokens", st["id"])))
        .bearer_auth(&alice)
        .json(&json!({"label": "rx\u{1b}[31m\nforged"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["field"], "label");
    // A user's name and an enrolment's label likewise, and the command line's name.
    let r = c
        .post(s.url("/api/v1/users"))
        .bearer_auth(&alice)
        .json(&json!({"name": "eve\u{7}", "role": "viewer"}))
        .json_value()
        .await;
    assert_eq!(r["field"], "name", "{r}");
    let out = std::process::Command::new(BIN)
        .args([
            "token",
            "create",
            "--db",
            &db_arg(&db),
            "--name",
            "root\nforged",
            "--role",
            "admin",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("printable"));
}
