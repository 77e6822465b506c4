//! Frames live over SiDS: grouped into passes by time, de-duplicated across stations, closed
//! and reconstructed; bad forms refused naming the field.
use crate::common::*;

// What a station's token can cost the mission: its own file, run with these on both backends.
#[path = "sids_limits.rs"]
mod sids_limits;
use serde_json::{json, Value};

fn form(
    norad: &str,
    source: &str,
    t: chrono::DateTime<chrono::Utc>,
    frame: &[u8],
) -> Vec<(String, String)> {
    [
        ("noradID", norad.to_string()),
        ("source", source.to_string()),
        ("timestamp", t.format("%Y-%m-%dT%H:%M:%S%.3fZ").to_string()),
        ("frame", hex::encode_upper(frame)),
        ("locator", "longLat".to_string()),
        ("longitude", "39.950E".to_string()),
        ("latitude", "43.410N".to_string()),
        ("version", "1.5.0".to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// The frames are of 2019: the users and SiriusSat-1 (by the operator, no station) without a
/// window of reception times around now.
async fn live_world(dir: &std::path::Path) -> World {
    let w = World::users(
        dir,
        Start::InProcess(Box::new(|c| c.sids_time_window = None)),
    );
    preset(&w.c, &w.s, &w.operator.token).await;
    w
}

fn t0() -> chrono::DateTime<chrono::Utc> {
    chrono::DateTime::parse_from_rfc3339("2019-10-24T18:30:00Z")
        .unwrap()
        .to_utc()
}

/// The `k`th beacon of the pass from [`t0`], 10 s apart, its field changing with `k`.
fn beacon(k: i32) -> Vec<u8> {
    magops::beacons::encode_extended_beacon(
        "RS13S",
        "ALL",
        [20000.0 + k as f32, 1000.0, -30000.0],
        [2.0, -3.0, 4.0],
        t0().timestamp() as i32 + 10 * k,
    )
}

/// A SiDS form posted as `token`: the status and the body.
async fn post_form(w: &World, f: &[(String, String)], token: &str) -> (u16, Value) {
    let r =
        w.c.post(w.url("/api/v1/sids/telemetry"))
            .bearer_auth(token)
            .form(f)
            .send()
            .await
            .unwrap();
    let status = r.status().as_u16();
    (status, r.json::<Value>().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread")]
async fn sids_frames_become_passes_that_close_into_runs() {
    let dir = tempfile::tempdir().unwrap();
    let w = live_world(dir.path()).await;
    let t0 = t0();
    let pass = thirty_frames_make_one_pass(&w).await;
    another_station_heard_some_of_them(&w, pass).await;
    receptions_name_each_station_that_heard_a_frame(&w, pass).await;
    let (_, frames) = w
        .get(&format!("/api/v1/passes/{pass}/frames"), &w.operator)
        .await;
    let frames = frames["items"].as_array().cloned().unwrap();
    assert_eq!(frames.len(), 30);
    frames_page_in_their_order(&w, pass).await;
    // Eleven minutes without frames: the next opens another pass.
    let later = t0 + chrono::Duration::seconds(290) + chrono::Duration::minutes(11);
    let f = form("43595", "R2ANF", later, &beacon(1000));
    let (_, body) = post_form(&w, &f, &w.operator.token).await;
    let second = body["pass_id"].as_i64().unwrap();
    assert_ne!(second, pass);
    bad_forms_and_roles_are_refused(&w).await;
    let (_, open) = w.get(&format!("/api/v1/passes/{pass}"), &w.operator).await;
    assert!(
        open["live_until"].is_string(),
        "an open pass says until when: {open}"
    );
    the_quiet_pass_closes_into_a_run(&w, pass, second, later).await;
}

/// Thirty frames 10 s apart from one station: one pass, while frames keep coming; its id.
async fn thirty_frames_make_one_pass(w: &World) -> i64 {
    let mut first_pass = None;
    for k in 0..30 {
        let t = t0() + chrono::Duration::seconds(10 * i64::from(k));
        let f = form("43595", "R2ANF", t, &beacon(k));
        let (st, body) = post_form(w, &f, &w.operator.token).await;
        assert_eq!(st, 201, "{body}");
        assert_eq!(body["duplicate"], false);
        assert_eq!(body["kind"], "extended_beacon");
        assert_eq!(
            *first_pass.get_or_insert(body["pass_id"].as_i64().unwrap()),
            body["pass_id"].as_i64().unwrap(),
            "one pass while frames keep coming"
        );
    }
    first_pass.unwrap()
}

/// Another station heard some of the same frames: stored once, each reception kept.
async fn another_station_heard_some_of_them(w: &World, pass: i64) {
    for k in 0..10 {
        let t = t0()
            + chrono::Duration::seconds(10 * i64::from(k))
            + chrono::Duration::milliseconds(300);
        let f = form("43595", "UA2ABC-3", t, &beacon(k));
        let (st, body) = post_form(w, &f, &w.operator.token).await;
        assert_eq!(st, 201, "{body}");
        assert_eq!(
            (body["duplicate"].as_bool(), body["pass_id"].as_i64()),
            (Some(true), Some(pass))
        );
    }
}

/// 30 frames heard by the first station and 10 of them by a second: 40 receptions, each with
/// its source, time and position; frame 3 twice, 300 ms apart.
async fn receptions_name_each_station_that_heard_a_frame(w: &World, pass: i64) {
    let mut path = format!("/api/v1/passes/{pass}/receptions?limit=16");
    let mut all = Vec::new();
    loop {
        let (status, page) = w.get(&path, &w.viewer).await;
        assert_eq!(status, 200, "{page}");
        all.extend(page["items"].as_array().unwrap().clone());
        match page["next"].as_str() {
            Some(next) => path = next.to_string(),
            None => break,
        }
    }
    assert_eq!(all.len(), 40);
    let of_3: Vec<&Value> = all.iter().filter(|r| r["frame"] == 3).collect();
    assert_eq!(of_3.len(), 2, "{of_3:?}");
    assert_eq!(of_3[1]["source"], "UA2ABC-3");
    assert_eq!(of_3[1]["latitude"].as_f64(), Some(43.41));
    let t = |r: &Value| estimator::time::parse_utc(r["received_utc"].as_str().unwrap()).unwrap();
    assert_eq!((t(of_3[1]) - t(of_3[0])).num_milliseconds(), 300);
    assert!(all.iter().all(|r| r["reported_at"].is_string()));
    let (status, _) = w.get("/api/v1/passes/999999/receptions", &w.viewer).await;
    assert_eq!(status, 404);
}

/// Paged in their order: 12 + 12 + 6, the cursor following `next`.
async fn frames_page_in_their_order(w: &World, pass: i64) {
    let mut path = format!("/api/v1/passes/{pass}/frames?limit=12");
    let mut seen = Vec::new();
    loop {
        let (_, page) = w.get(&path, &w.operator).await;
        seen.extend(
            page["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["index"].as_i64().unwrap()),
        );
        match page["next"].as_str() {
            Some(next) => path = next.to_string(),
            None => break,
        }
    }
    assert_eq!(seen, (0..30).collect::<Vec<i64>>());
}

/// Bad forms, each refused naming its field; roles hold.
async fn bad_forms_and_roles_are_refused(w: &World) {
    let t0 = t0();
    for (field, value) in [
        ("noradID", "abc"),
        ("noradID", "25544"),
        ("source", "TOOLONG7"),
        ("frame", "zz"),
        ("timestamp", "yesterday"),
        ("latitude", "95N"),
        ("longitude", "12.3X"),
    ] {
        let mut f = form("43595", "R2ANF", t0, &beacon(0));
        f.iter_mut().find(|(k, _)| k == field).unwrap().1 = value.to_string();
        let (st, body) = post_form(w, &f, &w.operator.token).await;
        assert_eq!(
            (st, body["field"].as_str()),
            (422, Some(field)),
            "{field}={value}: {body}"
        );
    }
    let f = form("43595", "R2ANF", t0, &beacon(0));
    assert_eq!(post_form(w, &f, &w.viewer.token).await.0, 403);
    assert_eq!(
        w.c.post(w.url("/api/v1/sids/telemetry"))
            .form(&f)
            .send()
            .await
            .unwrap()
            .status(),
        401
    );
}

/// Closing: the first pass (quiet for more than 10 minutes) gets its 30 samples and a run;
/// the second is still open. Its frames were heard in 2019 but posted just now: 10 minutes after
/// the last one's reception it stays open (it closes 10 minutes after the later of reception
/// and arrival, so that frames posted late are not split into passes), and it closes once
/// its `live_until`, 10 minutes after its last arrival, is past.
async fn the_quiet_pass_closes_into_a_run(
    w: &World,
    pass: i64,
    second: i64,
    later: chrono::DateTime<chrono::Utc>,
) {
    let pool = w.pool().await;
    let span = magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0;
    let closed =
        magops::app::live::close_due(&pool, later + chrono::Duration::minutes(1), 32, span)
            .await
            .unwrap();
    assert_eq!(closed, Vec::<i64>::new(), "closed by reception time alone");
    let until = |p: &Value| estimator::time::parse_utc(p["live_until"].as_str().unwrap()).unwrap();
    let (_, first) = w.get(&format!("/api/v1/passes/{pass}"), &w.operator).await;
    let (_, next) = w
        .get(&format!("/api/v1/passes/{second}"), &w.operator)
        .await;
    let (first, next) = (until(&first), until(&next));
    let posted = chrono::Utc::now();
    assert!(
        first > posted + chrono::Duration::minutes(9)
            && next > first + chrono::Duration::milliseconds(1),
        "open 10 minutes after their last arrival: {first} and {next}, now {posted}"
    );
    let closed =
        magops::app::live::close_due(&pool, first + chrono::Duration::milliseconds(1), 32, span)
            .await
            .unwrap();
    assert_eq!(closed, vec![pass]);
    let (_, p) = w.get(&format!("/api/v1/passes/{pass}"), &w.operator).await;
    assert_eq!(p["samples"], 30, "{p}");
    assert!(p["live_until"].is_null(), "closed: {p}");
    let (_, runs) = w
        .get(&format!("/api/v1/passes/{pass}/runs"), &w.operator)
        .await;
    let runs = runs
        .as_array()
        .cloned()
        .or_else(|| runs["items"].as_array().cloned())
        .unwrap();
    assert_eq!(runs.len(), 1, "a run for the closed pass");
    let receptions: i64 =
        sqlx::query_scalar("SELECT count(*) FROM sids_receptions WHERE pass_id = $1")
            .bind(pass)
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(receptions, 40);
}

/// A backfill: frames heard in 2019, posted one by one now while the closer keeps running (as
/// every instance's scheduler does each minute). They stay one pass; closing by reception time
/// alone (as before) closed the pass after its first frame and split the rest, one pass each.
#[tokio::test(flavor = "multi_thread")]
async fn frames_posted_late_stay_one_pass_while_the_closer_runs() {
    let dir = tempfile::tempdir().unwrap();
    let w = live_world(dir.path()).await;
    let pool = w.pool().await;
    let span = magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0;
    let mut passes = Vec::new();
    for k in 0..5 {
        let t = t0() + chrono::Duration::seconds(10 * i64::from(k));
        let (st, body) = post_form(
            &w,
            &form("43595", "R2ANF", t, &beacon(k)),
            &w.operator.token,
        )
        .await;
        assert_eq!(st, 201, "{body}");
        passes.push(body["pass_id"].as_i64().unwrap());
        let closed = magops::app::live::close_due(&pool, chrono::Utc::now(), 32, span)
            .await
            .unwrap();
        assert_eq!(closed, Vec::<i64>::new(), "after frame {k}");
    }
    passes.sort_unstable();
    passes.dedup();
    assert_eq!(passes.len(), 1, "one pass: {passes:?}");
    let closed = magops::app::live::close_due(&pool, after_the_gap(), 32, span)
        .await
        .unwrap();
    assert_eq!(closed, passes);
    let (_, p) = w
        .get(&format!("/api/v1/passes/{}", passes[0]), &w.operator)
        .await;
    assert_eq!(p["samples"], 5, "{p}");
}

/// With no reception-time window (as here), a station could re-date frames into an open pass's
/// span and post one every 9 minutes: arrivals extend a pass only within the longest span
/// (`max_span_s`) of its opening, so that it cannot be held open, and its run held back, forever.
#[tokio::test(flavor = "multi_thread")]
async fn late_frames_extend_a_live_pass_only_within_its_span_of_its_opening() {
    let dir = tempfile::tempdir().unwrap();
    let w = live_world(dir.path()).await;
    let pool = w.pool().await;
    let span = magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0;
    let post = |k: i32| {
        let f = form("43595", "R2ANF", t0(), &beacon(k));
        let w = &w;
        async move {
            let (st, body) = post_form(w, &f, &w.operator.token).await;
            assert_eq!(st, 201, "{body}");
            body["pass_id"].as_i64().unwrap()
        }
    };
    let pass = post(0).await;
    // As if it had been opened longer ago than the longest span, its last extension 5 minutes
    // from now.
    let fmt = |t: chrono::DateTime<chrono::Utc>| estimator::time::format_utc(&t);
    let now = chrono::Utc::now();
    let opened = now - chrono::Duration::seconds(span as i64) - chrono::Duration::hours(1);
    let until = now + chrono::Duration::minutes(5);
    sqlx::query("UPDATE passes SET created_at = $1, live_until = $2 WHERE id = $3")
        .bind(fmt(opened))
        .bind(fmt(until))
        .bind(pass)
        .execute(&pool)
        .await
        .unwrap();
    assert_eq!(post(1).await, pass, "the same pass by reception time");
    let (_, p) = w.get(&format!("/api/v1/passes/{pass}"), &w.operator).await;
    let stored = estimator::time::parse_utc(p["live_until"].as_str().unwrap()).unwrap();
    assert_eq!(
        stored,
        estimator::time::parse_utc(&fmt(until)).unwrap(),
        "not extended: {p}"
    );
    let closed =
        magops::app::live::close_due(&pool, until + chrono::Duration::milliseconds(1), 32, span)
            .await
            .unwrap();
    assert_eq!(closed, vec![pass]);
}

/// Frames that never stop (one every 9 minutes for 25 hours) still make passes of at most the
/// 24-hour limit: no pass, and so no run, grows without bound.
#[tokio::test(flavor = "multi_thread")]
async fn frames_that_never_stop_do_not_make_an_endless_pass() {
    let dir = tempfile::tempdir().unwrap();
    let w = live_world(dir.path()).await;
    let (c, s, oleg) = (&w.c, &w.s, &w.operator.token);
    let t0 = t0();
    let mut passes = std::collections::BTreeSet::new();
    for k in 0..(25 * 60 / 9) {
        let t = t0 + chrono::Duration::minutes(9 * i64::from(k));
        let frame = magops::beacons::encode_extended_beacon(
            "RS13S",
            "ALL",
            [20000.0, 1000.0, -30000.0],
            [2.0, -3.0, 4.0],
            t.timestamp() as i32,
        );
        let r = c
            .post(s.url("/api/v1/sids/telemetry"))
            .bearer_auth(oleg)
            .form(&form("43595", "R2ANF", t, &frame))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
        passes.insert(
            r.json::<Value>().await.unwrap()["pass_id"]
                .as_i64()
                .unwrap(),
        );
    }
    assert_eq!(passes.len(), 2, "{passes:?}");
    for p in passes {
        let pass = get_json(c, s, oleg, &format!("/api/v1/passes/{p}")).await;
        let (a, b) = (
            pass["start_utc"].as_str().unwrap(),
            pass["end_utc"].as_str().unwrap(),
        );
        let span = estimator::time::parse_utc(b).unwrap() - estimator::time::parse_utc(a).unwrap();
        assert!(span <= chrono::Duration::hours(24), "pass {p} spans {span}");
    }
}

/// A station's own token posts SiDS frames as that station and does nothing else: another
/// callsign as `source`, any other route, a browser login, a station without a callsign, an
/// issuer demoted below operator and a revoked token are refused.
#[tokio::test(flavor = "multi_thread")]
async fn a_station_token_may_only_post_frames_as_its_station() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::with(dir.path(), |c| c.sids_time_window = None).await;
    let station = w.station();
    let tokens = format!("/api/v1/stations/{station}/tokens");
    // Only an admin issues one, for a station that exists.
    assert_eq!(w.post(&tokens, &w.operator).await.0, 403);
    assert_eq!(w.post("/api/v1/stations/999/tokens", &w.admin).await.0, 404);
    let label = json!({"label": "the Sirius receiver"});
    let (_, issued) = w.post_json(&tokens, &label, &w.admin).await;
    let secret = issued["token"].as_str().unwrap().to_string();
    assert_eq!(issued["station_id"], station, "{issued}");
    let (status, body) = post_as(&w, "R2ANF", &secret).await;
    assert_eq!(status, 201, "{body}");
    it_does_nothing_else(&w, &secret).await;
    a_station_without_a_callsign_posts_nothing(&w, station).await;
    its_issuer_demoted_takes_it_along(&w, station).await;
    revoked_and_its_station_stays(&w, station, &secret).await;
}

/// One beacon at [`t0`] from `source`, posted with `token`.
async fn post_as(w: &World, source: &str, token: &str) -> (u16, Value) {
    let frame = magops::beacons::encode_extended_beacon(
        "RS13S",
        "ALL",
        [20000.0, 1000.0, -30000.0],
        [2.0, -3.0, 4.0],
        t0().timestamp() as i32,
    );
    post_form(w, &form("43595", source, t0(), &frame), token).await
}

/// Another callsign as `source`, any other route and a browser login are refused.
async fn it_does_nothing_else(w: &World, secret: &str) {
    let (status, body) = post_as(w, "UA3XYZ", secret).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (403, Some("source")),
        "{body}"
    );
    for path in ["/api/v1/satellites", "/api/v1/me", "/api/v1/stations"] {
        let r =
            w.c.get(w.url(path))
                .bearer_auth(secret)
                .send()
                .await
                .unwrap();
        assert_eq!(r.status(), 403, "{path}");
    }
    let r =
        w.c.post(w.url("/api/v1/login"))
            .json(&json!({ "token": secret }))
            .send()
            .await
            .unwrap();
    assert_eq!(r.status(), 401, "a station token opens no browser session");
}

/// PATCHes `path` as the admin, answered `want`.
async fn admin_patch(w: &World, path: &str, body: Value, want: u16) {
    let (status, _) = w.patch_json(path, &body, &w.admin).await;
    assert_eq!(status, want, "PATCH {path} {body}");
}

/// A station without a callsign gets no token (its frames could claim any `source`), and one
/// whose callsign is removed later posts nothing with it.
async fn a_station_without_a_callsign_posts_nothing(w: &World, station: i64) {
    let bare = json!({"name": "Bare", "lat_deg": 55.0, "lon_deg": 37.0});
    let (_, bare) = w.post_json("/api/v1/stations", &bare, &w.admin).await;
    let (_, body) = w
        .post(&format!("/api/v1/stations/{}/tokens", bare["id"]), &w.admin)
        .await;
    assert_eq!(body["status"], 422, "{body}");
    assert_eq!(body["field"], "callsign", "{body}");
    let tokens = format!("/api/v1/stations/{station}/tokens");
    let (_, uncalled) = w.post(&tokens, &w.admin).await;
    let uncalled = uncalled["token"].as_str().unwrap().to_string();
    let one = format!("/api/v1/stations/{station}");
    admin_patch(w, &one, json!({ "callsign": null }), 200).await;
    let (status, body) = post_as(w, "R2ANF", &uncalled).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (403, Some("source")),
        "{body}"
    );
    admin_patch(w, &one, json!({ "callsign": "R2ANF" }), 200).await;
    let (status, body) = post_as(w, "R2ANF", &uncalled).await;
    assert_eq!(status, 201, "the callsign is back: {body}");
}

/// A token never does more than its issuer may do now: an issuing admin demoted below operator
/// takes their station tokens along (and gets them back with the role).
async fn its_issuer_demoted_takes_it_along(w: &World, station: i64) {
    let bruno = User::create(&w.s.db, "bruno", Role::Admin);
    let tokens = format!("/api/v1/stations/{station}/tokens");
    let (_, issued) = w.post(&tokens, &bruno).await;
    let issued = issued["token"].as_str().unwrap().to_string();
    let bruno_id = w.get("/api/v1/me", &bruno).await.1["id"].clone();
    let user = format!("/api/v1/users/{bruno_id}");
    admin_patch(w, &user, json!({ "role": "viewer" }), 204).await;
    let (status, body) = post_as(w, "R2ANF", &issued).await;
    assert_eq!(status, 403, "issuer is a viewer now: {body}");
    admin_patch(w, &user, json!({ "role": "operator" }), 204).await;
    let (status, body) = post_as(w, "R2ANF", &issued).await;
    assert_ne!(status, 403, "issuer is an operator again: {body}");
}

/// It is the issuing admin's: listed with its station, and revoked like any token. The station
/// it names stays while a token names it.
async fn revoked_and_its_station_stays(w: &World, station: i64, secret: &str) {
    let (_, me) = w.get("/api/v1/me", &w.admin).await;
    let (_, listed) = w
        .get(&format!("/api/v1/users/{}/tokens", me["id"]), &w.admin)
        .await;
    let row = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["station_id"] == station && t["label"] == "the Sirius receiver")
        .cloned()
        .unwrap_or_else(|| panic!("{listed}"));
    let (status, _) = w
        .delete(&format!("/api/v1/tokens/{}", row["id"]), &w.admin)
        .await;
    assert_eq!(status, 204);
    let (status, _) = post_as(w, "R2ANF", secret).await;
    assert_eq!(status, 401, "revoked");
    let (status, _) = w
        .delete(&format!("/api/v1/stations/{station}"), &w.admin)
        .await;
    assert_eq!(status, 409);
}
