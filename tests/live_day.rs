//! The live path end to end (issue 21, point 8): a simulated SiriusSat-1 beacons every 30 s over
//! a day; two stations, each with its own station token, post what they hear through SiDS as
//! stations do. The on-board clock is 76 days slow (6 578 026 s, as in the real 2018 frames),
//! the reception times are right. Each pass closes into a calibration-only run that reports the
//! clock offset, none fails, and the day's multi-pass calibration finds the simulated bias.
//!
//! The in-process service runs no closer on the wall clock (webhooks off), so the test closes
//! each pass with `live::close_due` at the instant the closer would, 11 minutes after the later
//! of the pass's last reception (simulated, in 2019) and its last frame's arrival (now), before
//! the next pass is heard.
use crate::common::*;
use chrono::{DateTime, Duration, Utc};
use estimator::passes::{look_angles, predict_passes, Station};
use serde_json::{json, Value};

/// How far the on-board clock is behind [s]: the real frames' 76.13 days.
const SLOW_S: i64 = 6_578_026;
const DAY: &str = "2019-10-24T00:00:00Z";

/// A receiving station: its callsign, its site, and the token it posts with.
struct Receiver {
    callsign: &'static str,
    site: Station,
    token: String,
}

/// One pass as the satellite beaconed it: its scenario and simulated samples.
struct Beaconed {
    sc: estimator::sim::Scenario,
    samples: Vec<estimator::telemetry::Sample>,
}

/// splitmix64: a fixed pseudo-random stream, so that who hears what is the same every run.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The reception latency [ms] at `rx` of the beacon sent at `t` (`key` names the pass, beacon
/// and station), or `None` when the station did not hear it: below its elevation mask, or lost
/// to a fade (1 in 6).
fn reception(
    tle: &estimator::orbit::Tle,
    rx: &Receiver,
    t: &DateTime<Utc>,
    key: u64,
) -> Option<i64> {
    let el = look_angles(tle, &rx.site, t, 0.0).unwrap().elevation_deg;
    let h = mix(key);
    (el > rx.site.min_elevation_deg && h % 6 != 0).then_some(200 + (h >> 8) as i64 % 1000)
}

/// The three longest passes of the day over the first station, horizon to horizon (each at
/// least 8 minutes; at SiriusSat-1's ~370 km no pass is above 5° for more than 8), in time
/// order: (start, duration) in whole seconds and whole beacon periods.
fn windows(tle: &estimator::orbit::Tle, site: &Station) -> Vec<(DateTime<Utc>, f64)> {
    let from = estimator::time::parse_utc(DAY).unwrap();
    let mut passes: Vec<_> = predict_passes(tle, site, &from, 24.0)
        .unwrap()
        .into_iter()
        .filter(|p| !p.partial && p.duration_s >= 480.0)
        .collect();
    passes.sort_by(|a, b| b.duration_s.total_cmp(&a.duration_s));
    assert!(passes.len() >= 3, "{passes:?}");
    let mut w: Vec<(DateTime<Utc>, f64)> = passes[..3]
        .iter()
        .map(|p| {
            let aos = estimator::time::parse_utc(&p.aos_utc).unwrap();
            let start = DateTime::from_timestamp(aos.timestamp() + 1, 0).unwrap();
            (start, ((p.duration_s - 1.0) / 30.0).floor() * 30.0)
        })
        .collect();
    w.sort_by_key(|(t, _)| *t);
    w
}

/// The example scenario's satellite (its biases throughout) over one pass, with its own
/// tumble and noise, beaconing every 30 s.
fn beaconed(tle: [&str; 2], (start, duration_s): (DateTime<Utc>, f64), k: u64) -> Beaconed {
    let mut sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../examples/tumble.json")).unwrap();
    sc.tle = vec![tle[0].into(), tle[1].into()];
    sc.start = estimator::time::format_utc(&start);
    sc.duration_s = duration_s;
    sc.sample_s = 30.0;
    sc.seed = 300 + k;
    let f = 1.0 + 0.2 * k as f64;
    sc.omega_rel0_dps = [2.0 * f, -3.0 + 0.5 * k as f64, 4.0 / f];
    let samples = estimator::sim::simulate(&sc).unwrap().telemetry.samples;
    Beaconed { sc, samples }
}

/// The extended beacon of a sample: its readings and the on-board (slow) time it was taken.
fn frame(s: &estimator::telemetry::Sample) -> Vec<u8> {
    let f = |v: [Option<f64>; 3]| v.map(|x| x.unwrap() as f32);
    let onboard = s.time.timestamp() - SLOW_S;
    magops::beacons::encode_extended_beacon(
        "RS13S",
        "ALL",
        f(s.mag_nt),
        f(s.gyro_dps),
        i32::try_from(onboard).unwrap(),
    )
}

/// A SiDS post as a station's software sends it.
fn form(rx: &Receiver, at: DateTime<Utc>, frame: &[u8]) -> Vec<(&'static str, String)> {
    vec![
        ("noradID", "43595".into()),
        ("source", rx.callsign.into()),
        ("timestamp", at.format("%Y-%m-%dT%H:%M:%S%.3fZ").to_string()),
        ("frame", hex::encode_upper(frame)),
        ("locator", "longLat".into()),
        ("longitude", format!("{:.3}E", rx.site.lon_deg)),
        ("latitude", format!("{:.3}N", rx.site.lat_deg)),
        ("version", "1.5.0".into()),
    ]
}

/// Two stations with their own tokens (issued by the admin), both listening down to the
/// horizon: Sirius in Sochi and one in Krasnodar, 200 km north, which sees each pass at other
/// elevations.
async fn receivers(c: &reqwest::Client, s: &Server, admin: &str) -> Vec<Receiver> {
    let mut out = Vec::new();
    for (name, callsign, lat, lon, mask) in [
        ("Sirius", "R2ANF", 43.41, 39.95, 0.0),
        ("Krasnodar", "UB6ADC", 45.04, 38.98, 0.0),
    ] {
        let st: Value = c
            .post(s.url("/api/v1/stations"))
            .bearer_auth(admin)
            .json(&json!({"name": name, "lat_deg": lat, "lon_deg": lon, "alt_m": 30.0, "min_elevation_deg": mask, "callsign": callsign}))
            .json_value()
            .await;
        let issued: Value = c
            .post(s.url(&format!("/api/v1/stations/{}/tokens", st["id"])))
            .bearer_auth(admin)
            .json(&json!({"label": format!("the {name} receiver")}))
            .json_value()
            .await;
        out.push(Receiver {
            callsign,
            site: Station {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: 30.0,
                min_elevation_deg: mask,
            },
            token: issued["token"].as_str().unwrap().to_string(),
        });
    }
    out
}

/// Posts pass `p` as the stations heard it, in reception order; returns its live pass id, the
/// last reception and how many beacons anyone heard. Each station misses some beacons and
/// both hear some of the same.
async fn post_pass(
    c: &reqwest::Client,
    s: &Server,
    rxs: &[Receiver],
    tle: &estimator::orbit::Tle,
    p: u64,
    b: &Beaconed,
) -> (i64, DateTime<Utc>, usize) {
    let mut posts = Vec::new();
    let (mut heard, mut anyone) = (vec![0; rxs.len()], 0);
    for (k, sample) in b.samples.iter().enumerate() {
        let before = posts.len();
        for (r, rx) in rxs.iter().enumerate() {
            if let Some(ms) = reception(
                tle,
                rx,
                &sample.time,
                (p << 20) | ((k as u64) << 4) | r as u64,
            ) {
                posts.push((sample.time + Duration::milliseconds(ms), r, frame(sample)));
                heard[r] += 1;
            }
        }
        anyone += usize::from(posts.len() > before);
    }
    let n = b.samples.len();
    assert!(
        heard.iter().all(|h| *h * 2 > n && *h < n),
        "pass {p}: heard {heard:?} of {n}"
    );
    posts.sort_by_key(|(at, _, _)| *at);
    let (mut pass, mut dup) = (None, 0);
    for (at, r, f) in &posts {
        let body: Value = c
            .post(s.url("/api/v1/sids/telemetry"))
            .bearer_auth(&rxs[*r].token)
            .form(&form(&rxs[*r], *at, f))
            .json_value()
            .await;
        let id = body["pass_id"].as_i64().unwrap_or_else(|| panic!("{body}"));
        assert_eq!(*pass.get_or_insert(id), id, "one live pass: {body}");
        dup += usize::from(body["duplicate"] == true);
    }
    assert!(dup > 0, "pass {p}: no beacon heard by both");
    (pass.unwrap(), posts.last().unwrap().0, anyone)
}

/// The run of a closed pass, worked by the queue.
async fn closed_run(c: &reqwest::Client, s: &mut Server, admin: &str, pass: i64) -> Value {
    let runs = get_json(c, s, admin, &format!("/api/v1/passes/{pass}/runs")).await;
    let runs = runs
        .as_array()
        .or_else(|| runs["items"].as_array())
        .cloned()
        .unwrap();
    assert_eq!(runs.len(), 1, "a run for closed pass {pass}: {runs:?}");
    wait_run(c, s, admin, runs[0]["id"].as_i64().unwrap(), 120).await
}

/// The pass, its run and the clock: calibration-only and successful, its bias within 3σ of the
/// truth, the offset 6 578 026 s plus the stations' sub-second latency; its samples at the
/// true times (+ that latency).
fn check_pass(pass: &Value, run: &Value, b: &Beaconed) -> ([f64; 3], [f64; 3]) {
    assert_eq!(run["status"], "succeeded", "{run}");
    let res = &run["result"];
    assert_eq!(res["mode"], "calibration_only", "{res}");
    assert_eq!(res["uplink"]["source"], "calibration", "{res}");
    let clock = &pass["clock"];
    let offset = clock["offset_s"].as_f64().unwrap();
    assert!((offset - SLOW_S as f64).abs() < 1.3, "{clock}");
    assert!(clock["spread_s"].as_f64().unwrap() < 1.0, "{clock}");
    assert_eq!(pass["warnings"], json!([]), "{pass}");
    let start = estimator::time::parse_utc(pass["start_utc"].as_str().unwrap()).unwrap();
    let first = (start - b.samples[0].time).num_milliseconds() % 30_000;
    assert!((0..1300).contains(&first), "{pass}");
    let (mut bias, mut sigma) = ([0.0; 3], [0.0; 3]);
    for i in 0..3 {
        bias[i] = res["uplink"]["mag_bias_nT"][i].as_f64().unwrap();
        sigma[i] = res["uplink"]["mag_bias_sigma_nT"][i].as_f64().unwrap();
        let truth = b.sc.mag_bias_nt[i];
        assert!(
            (bias[i] - truth).abs() < 3.0 * sigma[i],
            "axis {i}: {bias:?} ± {sigma:?}"
        );
    }
    eprintln!(
        "pass {}: {} samples, offset {offset:.3} s ± {:.3} s, bias error {}",
        pass["id"],
        pass["samples"],
        clock["spread_s"].as_f64().unwrap(),
        (0..3)
            .map(|i| format!("{:+.0} ± {:.0}", bias[i] - b.sc.mag_bias_nt[i], sigma[i]))
            .collect::<Vec<_>>()
            .join(", ")
    );
    (bias, sigma)
}

/// The day's multi-pass calibration, queued and worked.
async fn calibrate_day(c: &reqwest::Client, s: &mut Server, admin: &str, sat: i64) -> Value {
    let day = estimator::time::parse_utc(DAY).unwrap();
    let span = json!({"from": DAY, "to": estimator::time::format_utc(&(day + Duration::days(1)))});
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/calibrations")))
        .bearer_auth(admin)
        .json(&span)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    loop {
        s.drive().await;
        let cal = get_json(c, s, admin, &location).await;
        if cal["status"] == "succeeded" || cal["status"] == "failed" {
            return cal;
        }
        assert!(std::time::Instant::now() < deadline, "{cal}");
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_day_of_sids_beacons_from_two_stations_calibrates_through_the_live_path() {
    let dir = tempfile::tempdir().unwrap();
    // The frames are of 2019: no window of reception times around now.
    let mut w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_time_window = None)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &mut w.s;
    let sat = preset(&c, s, &admin).await;
    let rxs = receivers(&c, s, &admin).await;
    let pool = pool(&db).await;
    // The preset's own TLE flies the simulated satellite.
    let tles = get_json(&c, s, &admin, &format!("/api/v1/satellites/{sat}/tles")).await;
    let lines =
        [&tles["items"][0]["line1"], &tles["items"][0]["line2"]].map(|l| l.as_str().unwrap());
    let tle =
        estimator::orbit::Tle::parse(&format!("SIRIUSSAT-1\n{}\n{}", lines[0], lines[1])).unwrap();

    let mut passes = Vec::new();
    let mut biases = Vec::new();
    for (p, w) in windows(&tle, &rxs[0].site).into_iter().enumerate() {
        let b = beaconed(lines, w, p as u64);
        let (pass, last, heard) = post_pass(&c, s, &rxs, &tle, p as u64, &b).await;
        let arrived = Utc::now();
        let open = get_json(&c, s, &admin, &format!("/api/v1/passes/{pass}")).await;
        assert!(
            open["live_until"].is_string() && open["clock"].is_null(),
            "{open}"
        );
        // The closer's check 5 minutes after the last frame leaves it open, 11 minutes after
        // closes it.
        for (after, want) in [(5, vec![]), (11, vec![pass])] {
            let now = last.max(arrived) + Duration::minutes(after);
            let closed = magops::app::live::close_due(
                &pool,
                now,
                32,
                magops::config::DEFAULT_MAX_PASS_HOURS * 3600.0,
            )
            .await
            .unwrap();
            assert_eq!(closed, want, "pass {p}, {after} min after its last frame");
        }
        let run = closed_run(&c, s, &admin, pass).await;
        let got = get_json(&c, s, &admin, &format!("/api/v1/passes/{pass}")).await;
        assert_eq!(
            got["samples"], heard,
            "each beacon heard once a sample: {got}"
        );
        biases.push(check_pass(&got, &run, &b));
        passes.push((pass, b));
    }
    // The passes agree with each other within 3σ of their difference.
    for (i, (bi, si)) in biases.iter().enumerate() {
        for (bj, sj) in &biases[i + 1..] {
            for a in 0..3 {
                let d = (bi[a] - bj[a]).abs();
                assert!(d < 3.0 * si[a].hypot(sj[a]), "axis {a}: {bi:?} vs {bj:?}");
            }
        }
    }
    let failed: (i64, i64) = sqlx::query_as("SELECT (SELECT count(*) FROM runs WHERE status <> 'succeeded'), (SELECT count(*) FROM webhook_events WHERE kind = 'run.failed')")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(failed, (0, 0), "no failed run and no run.failed event");

    let cal = calibrate_day(&c, s, &admin, sat).await;
    assert_eq!(cal["status"], "succeeded", "{cal}");
    let res = &cal["result"];
    let used: Vec<i64> = res["passes_used"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["pass_id"].as_i64().unwrap())
        .collect();
    assert_eq!(
        used,
        passes.iter().map(|(id, _)| *id).collect::<Vec<_>>(),
        "{res}"
    );
    assert_eq!(res["passes_set_aside"], json!([]), "{res}");
    let truth = passes[0].1.sc.mag_bias_nt;
    let mut figures = Vec::new();
    for i in 0..3 {
        let b = res["mag_bias_nT"][i].as_f64().unwrap();
        let sigma = res["mag_bias_sigma_nT"][i].as_f64().unwrap();
        assert!(
            (b - truth[i]).abs() < 3.0 * sigma,
            "axis {i}: {b} ± {sigma} vs {}",
            truth[i]
        );
        assert!(
            biases.iter().all(|(_, s)| sigma < s[i]),
            "axis {i}: σ {sigma}"
        );
        figures.push(format!("{:+.0} ± {sigma:.0}", b - truth[i]));
    }
    eprintln!(
        "multi-pass over {} readings: bias error (nT) {}",
        res["samples"],
        figures.join(", ")
    );
}
