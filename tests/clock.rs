//! The on-board clock against the reception times: its offset corrects the samples (the real
//! 2018 frames read a clock 76 days slow), a clock that drifts within a pass is warned of and
//! its pass not reconstructed, live SiDS passes the same; and a pass far from its TLE's epoch
//! is warned of.
use crate::common::*;
use chrono::{DateTime, Duration, Utc};
use serde_json::{json, Value};

const REAL: [&str; 6] = [
    "data_219992_2018-08-22T13-46-52",
    "data_219992_2018-08-22T13-47-22",
    "data_219992_2018-08-22T13-48-22",
    "data_219992_2018-08-22T13-48-52",
    "data_219992_2018-08-22T13-49-22",
    "data_219992_2018-08-22T13-50-22",
];

fn real_frame(file: &str) -> Vec<u8> {
    let path = format!(
        "{}/../tests/data/satnogs-219992/{file}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn utc(s: &str) -> DateTime<Utc> {
    estimator::time::parse_utc(s).unwrap()
}

/// The reception time a SatNOGS data file is named by: `data_<obs>_<YYYY-MM-DD>T<HH-MM-SS>`,
/// UTC.
fn named_time(file: &str) -> DateTime<Utc> {
    let stamp = file.rsplit('_').next().unwrap();
    let (date, time) = stamp.split_once('T').unwrap();
    utc(&format!("{date}T{}Z", time.replace('-', ":")))
}

/// The housekeeping beacons as the SatNOGS project's own decoder read them
/// (`tests/data/satnogs-decoders-219992.json`): (file, on-board `uhf_time` [Unix s]).
fn decoded_beacons() -> Vec<(String, i64)> {
    let d: Value = serde_json::from_str(include_str!("data/satnogs-decoders-219992.json")).unwrap();
    d["frames"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["body_type"] == "Beacon")
        .map(|f| {
            (
                f["file"].as_str().unwrap().to_string(),
                f["body"]["uhf_time"].as_i64().unwrap(),
            )
        })
        .collect()
}

/// The offset those give: (named reception time − on-board time), the same for the three.
fn expected_offset_s() -> f64 {
    let d: Vec<i64> = decoded_beacons()
        .iter()
        .map(|(file, onboard)| named_time(file).timestamp() - onboard)
        .collect();
    assert_eq!(d.len(), 3);
    assert!(d.iter().all(|x| *x == d[0]), "a steady clock: {d:?}");
    d[0] as f64
}

async fn upload(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    sat: i64,
    query: &str,
    content_type: &str,
    body: Vec<u8>,
) -> Value {
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes{query}")))
        .bearer_auth(token)
        .header("content-type", content_type)
        .body(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    r.json().await.unwrap()
}

fn warned(v: &Value, what: &str) -> bool {
    v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|w| w.as_str().unwrap().contains(what))
}

/// The six real frames of SatNOGS observation 219992, each received when its file is named:
/// the on-board clock is 76.13 days slow, exactly the offset SatNOGS's own decoder gives; the
/// samples of extended beacons in the same pass are moved by it to the time they were taken.
#[tokio::test(flavor = "multi_thread")]
async fn the_real_frames_show_the_onboard_clock_76_days_slow_and_samples_are_corrected() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &admin).await;
    let expected = expected_offset_s();
    let export = |extra: Vec<Value>| {
        let mut items: Vec<Value> = REAL
            .iter()
            .map(|f| json!({"timestamp": estimator::time::format_utc(&named_time(f)), "frame": hex::encode(real_frame(f))}))
            .collect();
        items.extend(extra);
        Value::Array(items).to_string().into_bytes()
    };
    let up = upload(
        &c,
        s,
        &admin,
        sat,
        "?format=satnogs",
        "application/octet-stream",
        export(Vec::new()),
    )
    .await;
    let clock = &up["clock"];
    assert_eq!(clock["offset_s"].as_f64(), Some(expected), "{up}");
    assert!((expected / 86_400.0 - 76.13).abs() < 0.01, "{expected}");
    assert_eq!(clock["spread_s"], 0.0);
    assert_eq!(clock["frames"], 3, "the three housekeeping beacons");
    assert_eq!(clock["max_spread_s"], 5.0);
    assert_eq!(up["samples"], 0);
    let onboard: Vec<&Value> = up["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| &f["onboard_utc"])
        .collect();
    assert_eq!(onboard[2], "2018-06-07T10:34:36.000Z");
    assert!(
        onboard[0].is_null(),
        "an all-zero extended beacon has no time"
    );
    assert!(warned(&up, "no magnetometer samples"), "{up}");
    let pass = get_json(&c, s, &admin, &format!("/api/v1/passes/{}", up["id"])).await;
    assert_eq!(pass["clock"], up["clock"], "{pass}");
    assert!(
        pass["tle_age_days"].is_null(),
        "no samples, no start: {pass}"
    );
    assert_eq!(pass["warnings"], json!([]), "{pass}");

    // The same pass with twenty extended beacons that carry only their on-board time (no
    // reception time of their own), taken every 10 s from 10 s after beacon A's: each sample
    // is stored at on-board time + the offset of the beacons.
    let a = decoded_beacons()[0].1;
    let samples: Vec<Value> = (0..20)
        .map(|k| {
            let f = magops::beacons::encode_extended_beacon(
                "RS13S-1",
                "R2ANF",
                [20000.0 + k as f32, 1000.0, -30000.0],
                [2.0, -3.0, 4.0],
                (a + 10 + 10 * i64::from(k)) as i32,
            );
            json!({"frame": hex::encode(f), "timestamp": null})
        })
        .collect();
    let up = upload(
        &c,
        s,
        &admin,
        sat,
        "?format=satnogs",
        "application/octet-stream",
        export(samples),
    )
    .await;
    assert_eq!(up["samples"], 20, "{up}");
    assert_eq!(up["clock"]["offset_s"].as_f64(), Some(expected));
    let t = get_json(
        &c,
        s,
        &admin,
        &format!("/api/v1/passes/{}/telemetry", up["id"]),
    )
    .await;
    let times: Vec<&str> = t["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["time_utc"].as_str().unwrap())
        .collect();
    for (k, time) in times.iter().enumerate() {
        let onboard = a + 10 + 10 * k as i64;
        let want = DateTime::from_timestamp(onboard + expected as i64, 0).unwrap();
        assert_eq!(*time, estimator::time::format_utc(&want), "sample {k}");
    }
    // Beacon A was received at 13:48:22: its first sample, 10 s later on board, at 13:48:32.
    assert_eq!(times[0], "2018-08-22T13:48:32.000Z");
    let pass = get_json(&c, s, &admin, &format!("/api/v1/passes/{}", up["id"])).await;
    assert_eq!(pass["start_utc"], "2018-08-22T13:48:32.000Z", "{pass}");
    assert_eq!(pass["end_utc"], "2018-08-22T13:51:42.000Z", "{pass}");
    assert_eq!(pass["clock"], up["clock"], "{pass}");
    // SiriusSat-1's only TLE is of October 2019, 428 days after this pass.
    assert!(warned(&up, "days after the pass start"), "{up}");
    assert!(pass["tle_age_days"].as_f64().unwrap() < -400.0, "{pass}");
    assert!(warned(&pass, "TLE"), "{pass}");
    assert!(!warned(&pass, "clock"), "{pass}");
}

/// ax25-hex lines of extended beacons: (on-board time [Unix s], reception time) each.
fn hex_lines(frames: &[(i64, DateTime<Utc>)]) -> Vec<u8> {
    frames
        .iter()
        .enumerate()
        .map(|(k, (onboard, rx))| {
            let f = magops::beacons::encode_extended_beacon(
                "RS13S-1",
                "R2ANF",
                [20000.0 + k as f32, 1000.0, -30000.0],
                [2.0, -3.0, 4.0],
                *onboard as i32,
            );
            format!("{} {}\n", estimator::time::format_utc(rx), hex::encode(f))
        })
        .collect::<String>()
        .into_bytes()
}

/// A clock 2 % slow over a 10-minute pass drifts 12 s: the offset spreads 6 s about its
/// median, over the 5 s a constant offset keeps within. The pass is stored with a warning,
/// no run is queued, and asking for one is refused naming the clock; a steady clock with
/// 0–2 s of reception latency is reconstructed as before.
#[tokio::test(flavor = "multi_thread")]
async fn a_drifting_clock_is_warned_of_and_its_pass_not_reconstructed() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &admin).await;
    let t0 = utc("2019-10-24T18:30:00Z");
    let behind = 1_000_000;
    let drifting: Vec<(i64, DateTime<Utc>)> = (0..=60)
        .map(|k| {
            let onboard = t0.timestamp() - behind + (9.8 * k as f64).round() as i64;
            (onboard, t0 + Duration::seconds(10 * k))
        })
        .collect();
    let up = upload(
        &c,
        s,
        &admin,
        sat,
        "?format=ax25-hex",
        "application/octet-stream",
        hex_lines(&drifting),
    )
    .await;
    assert_eq!(up["samples"], 61);
    assert!(up["run_id"].is_null(), "no run for an unsteady clock: {up}");
    let spread = up["clock"]["spread_s"].as_f64().unwrap();
    assert!((spread - 6.0).abs() < 0.51, "{up}");
    assert!(warned(&up, "on-board clock is not steady"), "{up}");
    assert!(!warned(&up, "TLE"), "the TLE is of the same day: {up}");
    let id = up["id"].as_i64().unwrap();
    let pass = get_json(&c, s, &admin, &format!("/api/v1/passes/{id}")).await;
    assert!(warned(&pass, "on-board clock"), "{pass}");
    assert!(pass["latest_run"].is_null());
    let r = c
        .post(s.url(&format!("/api/v1/passes/{id}/runs")))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let problem: Value = r.json().await.unwrap();
    assert_eq!(problem["field"], "clock", "{problem}");
    assert!(
        problem["detail"]
            .as_str()
            .unwrap()
            .contains("on-board clock"),
        "{problem}"
    );

    // Steady, received 0–2 s after each on-board second: a run, no warning.
    let steady: Vec<(i64, DateTime<Utc>)> = (0..=60)
        .map(|k| {
            let onboard = t0.timestamp() - behind + 10 * k;
            let rx = t0 + Duration::seconds(10 * k) + Duration::milliseconds(500 * (k % 5));
            (onboard, rx)
        })
        .collect();
    let up = upload(
        &c,
        s,
        &admin,
        sat,
        "?format=ax25-hex&duplicate=allow",
        "application/octet-stream",
        hex_lines(&steady),
    )
    .await;
    assert!(up["run_id"].is_i64(), "{up}");
    assert_eq!(up["warnings"], json!([]), "{up}");
    assert_eq!(up["clock"]["offset_s"].as_f64(), Some(behind as f64 + 1.0));
    assert_eq!(up["clock"]["spread_s"].as_f64(), Some(1.0));
    let r = c
        .post(s.url(&format!("/api/v1/passes/{}/runs", up["id"])))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202, "a rerun of a steady pass");
}

fn sids_form(t: DateTime<Utc>, source: &str, frame: &[u8]) -> Vec<(&'static str, String)> {
    vec![
        ("noradID", "43595".to_string()),
        ("source", source.to_string()),
        ("timestamp", estimator::time::format_utc(&t)),
        ("frame", hex::encode_upper(frame)),
    ]
}

/// Live over SiDS: the pass that closes gets the offset from each frame's earliest reception
/// (a second station heard some frames later) and its samples are corrected; a live pass whose
/// clock drifts closes with the warning and without a run.
#[tokio::test(flavor = "multi_thread")]
async fn live_passes_get_the_clock_offset_when_they_close() {
    let dir = tempfile::tempdir().unwrap();
    // The frames are of 2019: no window of reception times around now.
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_time_window = None)),
    );
    let db = w.s.db.clone();
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &oleg).await;
    let t0 = utc("2019-10-24T18:30:00Z");
    let slow = 76 * 86_400;
    let post = |t: DateTime<Utc>, source: &str, onboard: i64| {
        let frame = magops::beacons::encode_extended_beacon(
            "RS13S",
            "ALL",
            [20000.0, 1000.0, -30000.0],
            [2.0, -3.0, 4.0],
            onboard as i32,
        );
        let f = sids_form(t, source, &frame);
        let (c, url, who) = (c.clone(), s.url("/api/v1/sids/telemetry"), oleg.clone());
        async move {
            let r = c.post(url).bearer_auth(who).form(&f).send().await.unwrap();
            assert_eq!(r.status(), 201);
            r.json::<Value>().await.unwrap()["pass_id"]
                .as_i64()
                .unwrap()
        }
    };
    // Steady: received 0.5 s after each on-board second, a second station 0.3 s later still.
    let mut steady = 0;
    for k in 0..30 {
        let onboard = t0.timestamp() - slow + 10 * k;
        let rx = t0 + Duration::seconds(10 * k) + Duration::milliseconds(500);
        steady = post(rx, "R2ANF", onboard).await;
        if k < 10 {
            post(rx + Duration::milliseconds(300), "UA2ABC", onboard).await;
        }
    }
    // An hour later a pass whose clock runs 3 % slow: 17 s adrift over 10 minutes.
    let t1 = t0 + Duration::hours(1);
    let mut drifting = 0;
    for k in 0..60 {
        let onboard = t1.timestamp() - slow + (9.7 * k as f64).round() as i64;
        drifting = post(t1 + Duration::seconds(10 * k), "R2ANF", onboard).await;
    }
    assert_ne!(steady, drifting);
    let open = get_json(&c, s, &oleg, &format!("/api/v1/passes/{steady}")).await;
    assert!(
        open["clock"].is_null(),
        "an open pass has no offset yet: {open}"
    );
    let pool = crate::common::pool(&db).await;
    // Heard in 2019, posted now: both close 10 minutes after their last arrival.
    let mut closed = magops::app::live::close_due(
        &pool,
        after_the_gap(),
        32,
        magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0,
    )
    .await
    .unwrap();
    closed.sort();
    assert_eq!(closed, vec![steady, drifting]);

    let p = get_json(&c, s, &oleg, &format!("/api/v1/passes/{steady}")).await;
    assert_eq!(
        p["clock"],
        json!({"offset_s": slow as f64 + 0.5, "spread_s": 0.0, "frames": 30, "max_spread_s": 5.0}),
        "{p}"
    );
    assert_eq!(p["warnings"], json!([]), "{p}");
    assert_eq!(p["start_utc"], "2019-10-24T18:30:00.500Z", "{p}");
    assert!(p["latest_run"].is_object(), "{p}");
    let t = get_json(&c, s, &oleg, &format!("/api/v1/passes/{steady}/telemetry")).await;
    assert_eq!(t["samples"][29]["time_utc"], "2019-10-24T18:34:50.500Z");

    let p = get_json(&c, s, &oleg, &format!("/api/v1/passes/{drifting}")).await;
    assert!(p["clock"]["spread_s"].as_f64().unwrap() > 5.0, "{p}");
    assert!(warned(&p, "on-board clock"), "{p}");
    assert!(p["latest_run"].is_null(), "no run: {p}");
    let r = c
        .post(s.url(&format!("/api/v1/passes/{drifting}/runs")))
        .bearer_auth(&oleg)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["field"], "clock");
}

/// A pass 8.5 days after its satellite's TLE epoch: the upload answer and the pass say so, with
/// the TLE and its age; a pass a day from it has no warning.
#[tokio::test(flavor = "multi_thread")]
async fn a_pass_eight_days_from_its_tle_is_warned_of() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &admin).await;
    let tles = get_json(&c, s, &admin, &format!("/api/v1/satellites/{sat}/tles")).await;
    let tle = &tles["items"][0];
    let epoch = utc(tle["epoch_utc"].as_str().unwrap());
    let pass_at = |start: DateTime<Utc>| {
        let samples: Vec<Value> = (0..120)
            .map(|k| json!({"time_utc": estimator::time::format_utc(&(start + Duration::seconds(k))), "mag_nT": [20000.0, 1000.0, -30000.0]}))
            .collect();
        json!({ "samples": samples }).to_string().into_bytes()
    };
    let late = epoch + Duration::hours(8 * 24 + 12);
    let up = upload(&c, s, &admin, sat, "", "application/json", pass_at(late)).await;
    assert!(up["run_id"].is_i64(), "warned, still run: {up}");
    assert!(up["clock"].is_null(), "no frames, no clock: {up}");
    assert!(warned(&up, "8.5 days before the pass start"), "{up}");
    let pass = get_json(&c, s, &admin, &format!("/api/v1/passes/{}", up["id"])).await;
    assert_eq!(pass["tle_id"], tle["id"]);
    assert!(
        (pass["tle_age_days"].as_f64().unwrap() - 8.5).abs() < 1e-6,
        "{pass}"
    );
    assert!(warned(&pass, "more than 7 days"), "{pass}");
    let listed = get_json(&c, s, &admin, &format!("/api/v1/satellites/{sat}/passes")).await;
    assert_eq!(listed["items"][0]["warnings"], pass["warnings"]);

    let near = upload(
        &c,
        s,
        &admin,
        sat,
        "",
        "application/json",
        pass_at(epoch + Duration::days(1)),
    )
    .await;
    assert_eq!(near["warnings"], json!([]), "{near}");
    let pass = get_json(&c, s, &admin, &format!("/api/v1/passes/{}", near["id"])).await;
    assert_eq!(pass["warnings"], json!([]), "{pass}");
}
