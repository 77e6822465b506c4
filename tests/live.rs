//! Frames live over SiDS: grouped into passes by time, de-duplicated across stations, closed
//! and reconstructed; bad forms refused naming the field.
use crate::common::*;

// What a station's token can cost the mission: its own file, run with these on both backends.
#[path = "sids_limits.rs"]
mod sids_limits;
use serde_json::Value;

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

#[tokio::test(flavor = "multi_thread")]
async fn sids_frames_become_passes_that_close_into_runs() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("live.db");
    let oleg = token(&db, "oleg", "operator");
    let vera = token(&db, "vera", "viewer");
    // The frames are of 2019: no window of reception times around now.
    let s = Server::in_process_with(&db, |c| c.sids_time_window = None);
    let c = client();
    let sat = preset(&c, &s, &oleg).await;
    let url = s.url("/api/v1/sids/telemetry");
    let t0 = chrono::DateTime::parse_from_rfc3339("2019-10-24T18:30:00Z")
        .unwrap()
        .to_utc();
    let onboard0 = t0.timestamp() as i32;
    let frame = |k: i32| {
        magops::beacons::encode_extended_beacon(
            "RS13S",
            "ALL",
            [20000.0 + k as f32, 1000.0, -30000.0],
            [2.0, -3.0, 4.0],
            onboard0 + 10 * k,
        )
    };
    let post = |f: Vec<(String, String)>, who: &str| {
        let (c, url, who) = (c.clone(), url.clone(), who.to_string());
        async move {
            let r = c.post(url).bearer_auth(who).form(&f).send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.json::<Value>().await.unwrap_or(Value::Null))
        }
    };
    let mut first_pass = None;
    for k in 0..30 {
        let (st, body) = post(
            form(
                "43595",
                "R2ANF",
                t0 + chrono::Duration::seconds(10 * i64::from(k)),
                &frame(k),
            ),
            &oleg,
        )
        .await;
        assert_eq!(st, 201, "{body}");
        assert_eq!(body["duplicate"], false);
        assert_eq!(body["kind"], "extended_beacon");
        assert_eq!(
            *first_pass.get_or_insert(body["pass_id"].as_i64().unwrap()),
            body["pass_id"].as_i64().unwrap(),
            "one pass while frames keep coming"
        );
    }
    let pass = first_pass.unwrap();
    // Another station heard some of the same frames: stored once, each reception kept.
    for k in 0..10 {
        let (st, body) = post(
            form(
                "43595",
                "UA2ABC-3",
                t0 + chrono::Duration::seconds(10 * i64::from(k))
                    + chrono::Duration::milliseconds(300),
                &frame(k),
            ),
            &oleg,
        )
        .await;
        assert_eq!(st, 201, "{body}");
        assert_eq!(
            (body["duplicate"].as_bool(), body["pass_id"].as_i64()),
            (Some(true), Some(pass))
        );
    }
    let frames = get_json(&c, &s, &oleg, &format!("/api/v1/passes/{pass}/frames")).await;
    let frames = frames["items"].as_array().cloned().unwrap();
    assert_eq!(frames.len(), 30);
    // Paged in their order: 12 + 12 + 6, the cursor following `next`.
    let mut path = format!("/api/v1/passes/{pass}/frames?limit=12");
    let mut seen = Vec::new();
    loop {
        let page = get_json(&c, &s, &oleg, &path).await;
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
    // Eleven minutes without frames: the next opens another pass.
    let later = t0 + chrono::Duration::seconds(290) + chrono::Duration::minutes(11);
    let (_, body) = post(form("43595", "R2ANF", later, &frame(1000)), &oleg).await;
    let second = body["pass_id"].as_i64().unwrap();
    assert_ne!(second, pass);
    // Bad forms, each refused naming its field; roles hold.
    for (field, value) in [
        ("noradID", "abc"),
        ("noradID", "25544"),
        ("source", "TOOLONG7"),
        ("frame", "zz"),
        ("timestamp", "yesterday"),
        ("latitude", "95N"),
        ("longitude", "12.3X"),
    ] {
        let mut f = form("43595", "R2ANF", t0, &frame(0));
        f.iter_mut().find(|(k, _)| k == field).unwrap().1 = value.to_string();
        let (st, body) = post(f, &oleg).await;
        assert_eq!(
            (st, body["field"].as_str()),
            (422, Some(field)),
            "{field}={value}: {body}"
        );
    }
    assert_eq!(
        post(form("43595", "R2ANF", t0, &frame(0)), &vera).await.0,
        403
    );
    assert_eq!(
        c.post(&url)
            .form(&form("43595", "R2ANF", t0, &frame(0)))
            .send()
            .await
            .unwrap()
            .status(),
        401
    );
    let open = get_json(&c, &s, &oleg, &format!("/api/v1/passes/{pass}")).await;
    assert!(
        open["live_until"].is_string(),
        "an open pass says until when: {open}"
    );
    // Closing: the first pass (quiet for more than 10 minutes) gets its 30 samples and a run;
    // the second is still open.
    let pool = crate::common::pool(&db).await;
    let closed = magops::app::live::close_due(
        &pool,
        later + chrono::Duration::minutes(1),
        32,
        magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0,
    )
    .await
    .unwrap();
    assert_eq!(closed, vec![pass]);
    let p = get_json(&c, &s, &oleg, &format!("/api/v1/passes/{pass}")).await;
    assert_eq!(p["samples"], 30, "{p}");
    assert!(p["live_until"].is_null(), "closed: {p}");
    let runs = get_json(&c, &s, &oleg, &format!("/api/v1/passes/{pass}/runs")).await;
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
    let _ = sat;
}

/// Frames that never stop (one every 9 minutes for 25 hours) still make passes of at most the
/// 24-hour limit: no pass, and so no run, grows without bound.
#[tokio::test(flavor = "multi_thread")]
async fn frames_that_never_stop_do_not_make_an_endless_pass() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("endless.db");
    let oleg = token(&db, "oleg", "operator");
    // The frames are of 2019: no window of reception times around now.
    let s = Server::in_process_with(&db, |c| c.sids_time_window = None);
    let c = client();
    preset(&c, &s, &oleg).await;
    let t0 = chrono::DateTime::parse_from_rfc3339("2019-10-24T18:30:00Z")
        .unwrap()
        .to_utc();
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
            .bearer_auth(&oleg)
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
        let pass = get_json(&c, &s, &oleg, &format!("/api/v1/passes/{p}")).await;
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
    let db = dir.path().join("station-token.db");
    let admin = token(&db, "admin", "admin");
    let oleg = token(&db, "oleg", "operator");
    // The frames are of 2019: no window of reception times around now.
    let s = Server::in_process_with(&db, |c| c.sids_time_window = None);
    let c = client();
    preset(&c, &s, &admin).await;
    let st: Value = c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&serde_json::json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"})).json_value().await;
    let station = st["id"].as_i64().unwrap();
    let tokens = s.url(&format!("/api/v1/stations/{station}/tokens"));
    // Only an admin issues one, for a station that exists.
    let r = c.post(&tokens).bearer_auth(&oleg).send().await.unwrap();
    assert_eq!(r.status(), 403);
    let r = c
        .post(s.url("/api/v1/stations/999/tokens"))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    let issued: Value = c
        .post(&tokens)
        .bearer_auth(&admin)
        .json(&serde_json::json!({"label": "the Sirius receiver"}))
        .json_value()
        .await;
    let secret = issued["token"].as_str().unwrap().to_string();
    assert_eq!(issued["station_id"], station, "{issued}");
    let t0 = chrono::DateTime::parse_from_rfc3339("2019-10-24T18:30:00Z")
        .unwrap()
        .to_utc();
    let frame = magops::beacons::encode_extended_beacon(
        "RS13S",
        "ALL",
        [20000.0, 1000.0, -30000.0],
        [2.0, -3.0, 4.0],
        t0.timestamp() as i32,
    );
    let post = |source: &str, who: &str| {
        let f = form("43595", source, t0, &frame);
        let (c, url, who) = (c.clone(), s.url("/api/v1/sids/telemetry"), who.to_string());
        async move {
            let r = c.post(url).bearer_auth(who).form(&f).send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.json::<Value>().await.unwrap_or(Value::Null))
        }
    };
    let (status, body) = post("R2ANF", &secret).await;
    assert_eq!(status, 201, "{body}");
    let (status, body) = post("UA3XYZ", &secret).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (403, Some("source")),
        "{body}"
    );
    for path in ["/api/v1/satellites", "/api/v1/me", "/api/v1/stations"] {
        let r = c
            .get(s.url(path))
            .bearer_auth(&secret)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 403, "{path}");
    }
    let r = c
        .post(s.url("/api/v1/login"))
        .json(&serde_json::json!({"token": secret}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401, "a station token opens no browser session");
    // A station without a callsign gets no token (its frames could claim any `source`), and
    // one whose callsign is removed later posts nothing with it.
    let bare: Value = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(&admin)
        .json(&serde_json::json!({"name": "Bare", "lat_deg": 55.0, "lon_deg": 37.0}))
        .json_value()
        .await;
    let r = c
        .post(s.url(&format!("/api/v1/stations/{}/tokens", bare["id"])))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap();
    let body: Value = r.json().await.unwrap();
    assert_eq!(body["status"], 422, "{body}");
    assert_eq!(body["field"], "callsign", "{body}");
    let uncalled: Value = c.post(&tokens).bearer_auth(&admin).json_value().await;
    let uncalled = uncalled["token"].as_str().unwrap().to_string();
    let admin_patch = |path: String, body: Value, want: u16| {
        let (c, url, admin) = (c.clone(), s.url(&path), admin.clone());
        async move {
            let r = c
                .patch(url)
                .bearer_auth(admin)
                .json(&body)
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), want, "PATCH {path} {body}");
        }
    };
    let set_callsign = |call: Value| {
        admin_patch(
            format!("/api/v1/stations/{station}"),
            serde_json::json!({ "callsign": call }),
            200,
        )
    };
    set_callsign(Value::Null).await;
    let (status, body) = post("R2ANF", &uncalled).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (403, Some("source")),
        "{body}"
    );
    set_callsign("R2ANF".into()).await;
    let (status, body) = post("R2ANF", &uncalled).await;
    assert_eq!(status, 201, "the callsign is back: {body}");
    // A token never does more than its issuer may do now: an issuing admin demoted below
    // operator takes their station tokens along (and gets them back with the role).
    let boris = token(&db, "boris", "admin");
    let borises: Value = c.post(&tokens).bearer_auth(&boris).json_value().await;
    let borises = borises["token"].as_str().unwrap().to_string();
    let boris_id = get_json(&c, &s, &boris, "/api/v1/me").await["id"].clone();
    let demote = |role: &str| {
        admin_patch(
            format!("/api/v1/users/{boris_id}"),
            serde_json::json!({ "role": role }),
            204,
        )
    };
    demote("viewer").await;
    let (status, body) = post("R2ANF", &borises).await;
    assert_eq!(status, 403, "issuer is a viewer now: {body}");
    demote("operator").await;
    let (status, body) = post("R2ANF", &borises).await;
    assert_ne!(status, 403, "issuer is an operator again: {body}");
    // It is the issuing admin's: listed with its station, and revoked like any token.
    let me = get_json(&c, &s, &admin, "/api/v1/me").await;
    let listed = get_json(
        &c,
        &s,
        &admin,
        &format!("/api/v1/users/{}/tokens", me["id"]),
    )
    .await;
    let row = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["station_id"] == station && t["label"] == "the Sirius receiver")
        .cloned()
        .unwrap_or_else(|| panic!("{listed}"));
    let r = c
        .delete(s.url(&format!("/api/v1/tokens/{}", row["id"])))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 204);
    let (status, _) = post("R2ANF", &secret).await;
    assert_eq!(status, 401, "revoked");
    // The station it names stays while a token names it.
    let r = c
        .delete(s.url(&format!("/api/v1/stations/{station}")))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 409);
}
