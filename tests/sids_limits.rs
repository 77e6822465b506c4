//! What a station's token can cost the mission (security review F8, F10), through the real
//! SiDS route: reception times far from now, a burst past the station's rate, passes past its
//! cap of open ones, absurd readings, and the runs of its passes, which never spend its
//! issuer's quota. Each of these got through on 735583b (the review's reproductions).
use crate::common::*;
use chrono::{DateTime, Duration, Utc};
use serde_json::{json, Value};

const SPAN: f64 = magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0;

/// A SiriusSat-1 extended beacon taken at `onboard` (Unix s) with the given readings.
fn beacon(onboard: i64, mag: [f32; 3], gyro: [f32; 3]) -> Vec<u8> {
    magops::beacons::encode_extended_beacon("RS13S", "ALL", mag, gyro, onboard as i32)
}

fn good(onboard: i64) -> Vec<u8> {
    beacon(onboard, [20000.0, 1000.0, -30000.0], [2.0, -3.0, 4.0])
}

fn form(source: &str, t: DateTime<Utc>, frame: &[u8]) -> Vec<(&'static str, String)> {
    vec![
        ("noradID", "43595".into()),
        ("source", source.into()),
        ("timestamp", t.format("%Y-%m-%dT%H:%M:%S%.3fZ").to_string()),
        ("frame", hex::encode_upper(frame)),
    ]
}

/// A station with a callsign and its own token (issued by `admin`): (station id, token).
async fn station(
    c: &reqwest::Client,
    s: &Server,
    admin: &str,
    name: &str,
    call: &str,
) -> (i64, String) {
    let st: Value = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(admin)
        .json(&json!({"name": name, "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": call}))
        .json_value()
        .await;
    let id = st["id"].as_i64().unwrap_or_else(|| panic!("{st}"));
    let issued: Value = c
        .post(s.url(&format!("/api/v1/stations/{id}/tokens")))
        .bearer_auth(admin)
        .json(&json!({"label": format!("the {name} receiver")}))
        .json_value()
        .await;
    (id, issued["token"].as_str().unwrap().to_string())
}

/// Posts one frame: (status, Retry-After, body).
async fn post(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    f: &[(&'static str, String)],
) -> (u16, Option<u64>, Value) {
    let r = c
        .post(s.url("/api/v1/sids/telemetry"))
        .bearer_auth(token)
        .form(f)
        .send()
        .await
        .unwrap();
    let status = r.status().as_u16();
    let retry = r
        .headers()
        .get("retry-after")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse().ok());
    (status, retry, r.json().await.unwrap_or(Value::Null))
}

async fn count(pool: &magops::db::Pool, sql: &str) -> i64 {
    sqlx::query_scalar(sql).fetch_one(pool).await.unwrap()
}

/// F8: the review's 300 frames 11 minutes apart dated 2030 made 300 passes; frames dated 9999
/// or 0000 opened passes that never close. Now each is refused naming `timestamp`, and
/// nothing is stored; a frame of now is taken.
#[tokio::test(flavor = "multi_thread")]
async fn frames_dated_far_from_now_are_refused_and_store_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let (_, st) = station(&c, s, &admin, "Sirius", "R2ANF").await;
    let t2030 = DateTime::parse_from_rfc3339("2030-01-01T00:00:00Z")
        .unwrap()
        .to_utc();
    let mut refused = 0;
    for k in 0..300 {
        let t = t2030 + Duration::minutes(11 * k);
        let (status, _, body) = post(&c, s, &st, &form("R2ANF", t, &good(t.timestamp()))).await;
        assert_eq!(
            (status, body["field"].as_str()),
            (422, Some("timestamp")),
            "{body}"
        );
        refused += 1;
    }
    for far in [
        "9999-12-31T23:59:59Z",
        "9999-12-31T23:59:59-23:59",
        "0000-01-01T00:00:00Z",
    ] {
        let mut f = form("R2ANF", Utc::now(), &good(Utc::now().timestamp()));
        f[2].1 = far.to_string();
        let (status, _, body) = post(&c, s, &st, &f).await;
        assert_eq!(
            (status, body["field"].as_str()),
            (422, Some("timestamp")),
            "{far}: {body}"
        );
    }
    let pool = pool(&db).await;
    assert_eq!(refused, 300);
    assert_eq!(count(&pool, "SELECT count(*) FROM passes").await, 0);
    assert_eq!(
        count(
            &pool,
            "SELECT count(*) FROM audit WHERE action = 'pass.live'"
        )
        .await,
        0
    );
    // Within a day of now, earlier or later: taken.
    for hours in [-23, 0, 23] {
        let t = Utc::now() + Duration::hours(hours);
        let (status, _, body) = post(&c, s, &st, &form("R2ANF", t, &good(t.timestamp()))).await;
        assert_eq!(status, 201, "{hours} h: {body}");
    }
}

/// F8: a station's burst past its rate gets 429 with `Retry-After`, and what was refused is
/// not stored; another station, and an operator, keep posting.
#[tokio::test(flavor = "multi_thread")]
async fn a_burst_past_the_station_rate_gets_429_with_retry_after() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_frames_per_minute = 5)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let (_, sirius) = station(&c, s, &admin, "Sirius", "R2ANF").await;
    let (_, krasnodar) = station(&c, s, &admin, "Krasnodar", "UB6ADC").await;
    let t0 = Utc::now() - Duration::minutes(30);
    let at = |k: i64| t0 + Duration::seconds(10 * k);
    let mut statuses = Vec::new();
    let mut retry = None;
    for k in 0..8 {
        let (status, r, body) = post(
            &c,
            s,
            &sirius,
            &form("R2ANF", at(k), &good(at(k).timestamp())),
        )
        .await;
        if status == 429 {
            assert!(
                body["detail"]
                    .as_str()
                    .unwrap()
                    .contains("frames in the last minute"),
                "{body}"
            );
            retry = retry.or(r);
        }
        statuses.push(status);
    }
    assert_eq!(statuses, [201, 201, 201, 201, 201, 429, 429, 429]);
    let retry = retry.expect("a Retry-After");
    assert!((1..=60).contains(&retry), "Retry-After {retry}");
    // The other station has its own rate, and an operator posting is not a station.
    let (status, _, body) = post(
        &c,
        s,
        &krasnodar,
        &form("UB6ADC", at(2), &good(at(2).timestamp())),
    )
    .await;
    assert_eq!(status, 201, "{body}");
    for k in 8..12 {
        let (status, _, body) = post(
            &c,
            s,
            &oleg,
            &form("R2ANF", at(k), &good(at(k).timestamp())),
        )
        .await;
        assert_eq!(status, 201, "{body}");
    }
    let pool = pool(&db).await;
    assert_eq!(
        count(
            &pool,
            "SELECT count(*) FROM sids_receptions WHERE source = 'R2ANF'"
        )
        .await,
        5 + 4,
        "the refused frames are not stored"
    );
}

/// F8: a station holds at most its cap of open live passes per satellite: a frame that would
/// open another gets 429 with `Retry-After`; frames that join an open pass still go in,
/// another station is not held by this one's passes, and once they close it may open more.
#[tokio::test(flavor = "multi_thread")]
async fn a_station_holds_at_most_its_cap_of_open_passes() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_open_passes = 2)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let (_, sirius) = station(&c, s, &admin, "Sirius", "R2ANF").await;
    let (_, krasnodar) = station(&c, s, &admin, "Krasnodar", "UB6ADC").await;
    let t0 = Utc::now() - Duration::hours(3);
    let at = |k: i64| t0 + Duration::minutes(11 * k);
    let mut passes = Vec::new();
    for k in 0..2 {
        let (status, _, body) = post(
            &c,
            s,
            &sirius,
            &form("R2ANF", at(k), &good(at(k).timestamp())),
        )
        .await;
        assert_eq!(status, 201, "{body}");
        passes.push(body["pass_id"].as_i64().unwrap());
    }
    assert_ne!(passes[0], passes[1]);
    let (status, retry, body) = post(
        &c,
        s,
        &sirius,
        &form("R2ANF", at(2), &good(at(2).timestamp())),
    )
    .await;
    assert_eq!(status, 429, "{body}");
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("open live passes"),
        "{body}"
    );
    assert!(retry.is_some_and(|r| r >= 1), "Retry-After {retry:?}");
    // A frame 30 s after the first pass's joins it.
    let t = at(0) + Duration::seconds(30);
    let (status, _, body) = post(&c, s, &sirius, &form("R2ANF", t, &good(t.timestamp()))).await;
    assert_eq!(
        (status, body["pass_id"].as_i64()),
        (201, Some(passes[0])),
        "{body}"
    );
    // The other station opens its own.
    let (status, _, body) = post(
        &c,
        s,
        &krasnodar,
        &form("UB6ADC", at(5), &good(at(5).timestamp())),
    )
    .await;
    assert_eq!(status, 201, "{body}");
    // Once the closer has closed them (10 minutes after their frames arrived), it opens more.
    let pool = pool(&db).await;
    let closed = magops::app::live::close_due(&pool, after_the_gap(), 32, SPAN)
        .await
        .unwrap();
    assert_eq!(closed.len(), 3, "{closed:?}");
    let (status, _, body) = post(
        &c,
        s,
        &sirius,
        &form("R2ANF", at(2), &good(at(2).timestamp())),
    )
    .await;
    assert_eq!(status, 201, "{body}");
    assert_eq!(count(&pool, "SELECT count(*) FROM passes").await, 4);
}

/// F8: the runs of the passes a station opens are under the station's own quota. On 735583b
/// they were queued as the issuing admin's, so that two closed passes filled a quota of two
/// and the admin's own run was refused 429.
#[tokio::test(flavor = "multi_thread")]
async fn station_runs_do_not_spend_the_issuers_quota() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.max_queued_runs = 2)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &admin).await;
    let (station_id, st) = station(&c, s, &admin, "Sirius", "R2ANF").await;
    // Three passes of 20 beacons 10 s apart, an hour apart, the on-board clock 0.5 s behind.
    let mut passes = Vec::new();
    for p in 0..3 {
        let start = Utc::now() - Duration::hours(5 - p);
        let mut id = 0;
        for k in 0..20 {
            let t = start + Duration::seconds(10 * k);
            let (status, _, body) = post(
                &c,
                s,
                &st,
                &form(
                    "R2ANF",
                    t + Duration::milliseconds(500),
                    &good(t.timestamp()),
                ),
            )
            .await;
            assert_eq!(status, 201, "{body}");
            id = body["pass_id"].as_i64().unwrap();
        }
        passes.push(id);
    }
    let pool = pool(&db).await;
    let mut closed = magops::app::live::close_due(&pool, after_the_gap(), 2, SPAN)
        .await
        .unwrap();
    closed.sort();
    assert_eq!(closed, passes);
    // Two runs under the station's quota of two, none requested by the admin; the third pass
    // says why it has none.
    assert_eq!(
        count(
            &pool,
            "SELECT count(*) FROM runs WHERE requested_by IS NULL"
        )
        .await,
        2
    );
    assert_eq!(
        count(
            &pool,
            "SELECT count(*) FROM runs WHERE requested_by IS NOT NULL"
        )
        .await,
        0
    );
    let audit = get_json(&c, s, &admin, "/api/v1/audit?action=pass.closed&limit=10").await;
    let details: Vec<String> = audit["items"]
        .as_array()
        .or(audit.as_array())
        .unwrap()
        .iter()
        .map(|e| e["detail"].as_str().unwrap_or("").to_string())
        .collect();
    assert_eq!(
        details
            .iter()
            .filter(|d| d.contains(&format!("station {station_id} has 2 runs queued")))
            .count(),
        1,
        "{details:?}"
    );
    // The admin's own quota is untouched: two runs of the admin's are queued.
    for pass in &passes[..2] {
        let r = c
            .post(s.url(&format!("/api/v1/passes/{pass}/runs")))
            .bearer_auth(&admin)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
    }
    let _ = sat;
}

/// F10: an extended beacon reading 1e30 nT or −1e9 deg/s is refused at intake (422 naming
/// `frame`), as an upload with such readings is; on 735583b it was stored and became samples.
/// A pass that holds such a frame all the same (stored before this check) closes without
/// samples and without a run, the reason in the audit.
#[tokio::test(flavor = "multi_thread")]
async fn absurd_readings_are_refused_at_intake_and_never_become_samples() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let (_, st) = station(&c, s, &admin, "Sirius", "R2ANF").await;
    let t0 = Utc::now() - Duration::hours(2);
    for (mag, gyro) in [
        ([1e30, -1e30, 3e38], [2.0, -3.0, 4.0]),
        ([20000.0, 1000.0, -30000.0], [2.0, -1e9, 4.0]),
        ([2.5e5, 1000.0, -30000.0], [2.0, -3.0, 4.0]),
    ] {
        let (status, _, body) = post(
            &c,
            s,
            &st,
            &form("R2ANF", t0, &beacon(t0.timestamp(), mag, gyro)),
        )
        .await;
        assert_eq!(
            (status, body["field"].as_str()),
            (422, Some("frame")),
            "{mag:?} {gyro:?}: {body}"
        );
        assert!(
            body["detail"]
                .as_str()
                .unwrap()
                .contains("which no sensor reads"),
            "{body}"
        );
    }
    let pool = pool(&db).await;
    assert_eq!(count(&pool, "SELECT count(*) FROM frames").await, 0);
    // Good frames open a pass; one absurd frame is written into it directly, as a frame
    // stored before this check would be.
    let mut pass = 0;
    for k in 0..10 {
        let t = t0 + Duration::seconds(10 * k);
        let (status, _, body) = post(&c, s, &st, &form("R2ANF", t, &good(t.timestamp()))).await;
        assert_eq!(status, 201, "{body}");
        pass = body["pass_id"].as_i64().unwrap();
    }
    let absurd = beacon(t0.timestamp() + 100, [1e30, -1e30, 3e38], [2.0, -1e9, 4.0]);
    let mut tx = magops::db::begin_write(&pool).await.unwrap();
    magops::db::passes::insert_frame(
        &mut tx,
        pass,
        &magops::db::passes::FrameRow {
            idx: 10,
            received_utc: Some(estimator::time::format_utc(&(t0 + Duration::seconds(100)))),
            kind: "extended_beacon".into(),
            error: None,
            decoded: None,
            raw: absurd,
            time_utc: None,
        },
    )
    .await
    .unwrap();
    tx.commit().await.unwrap();
    let closed = magops::app::live::close_due(&pool, after_the_gap(), 32, SPAN)
        .await
        .unwrap();
    assert_eq!(closed, vec![pass]);
    let p = get_json(&c, s, &admin, &format!("/api/v1/passes/{pass}")).await;
    assert_eq!(p["samples"], 0, "{p}");
    assert_eq!(count(&pool, "SELECT count(*) FROM samples").await, 0);
    assert_eq!(count(&pool, "SELECT count(*) FROM runs").await, 0);
    let audit = get_json(&c, s, &admin, "/api/v1/audit?action=pass.closed").await;
    let detail = audit["items"].as_array().or(audit.as_array()).unwrap()[0]["detail"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        detail.contains("no samples and no run") && detail.contains("which no sensor reads"),
        "{detail}"
    );
}
