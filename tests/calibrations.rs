//! Multi-pass calibrations end to end (docs/calibrations.md): simulated 30 s beacon passes of a
//! day uploaded as CSV, a calibration queued over the day and worked by the queue (driven by the
//! test, no sleeps but the poll's), its bias against the simulated truth; and the 4xx answers.
mod common;

use common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// The example scenario as a beacon pass: 600 s, every 30 s (21 readings), from `start`, with
/// its own tumble and noise seed.
fn beacons(start: &str, k: u64) -> estimator::sim::Scenario {
    let mut sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../examples/tumble.json")).unwrap();
    sc.start = start.into();
    sc.duration_s = 600.0;
    sc.sample_s = 30.0;
    sc.seed = 100 + k;
    let f = 1.0 + 0.15 * k as f64;
    sc.omega_rel0_dps = [2.0 * f, -3.0 + 0.5 * k as f64, 4.0 / f];
    sc
}

/// The CSV of a scenario's telemetry, its times shifted by `shift_s` (a wrong on-board clock).
fn csv(sc: &estimator::sim::Scenario, shift_s: f64) -> String {
    let mut t = estimator::sim::simulate(sc).unwrap().telemetry;
    for s in &mut t.samples {
        s.time = estimator::time::add_seconds(&s.time, shift_s);
    }
    t.to_csv()
}

async fn upload(c: &reqwest::Client, s: &Server, token: &str, sat: i64, body: String) -> Value {
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(token)
        .header("content-type", "text/csv")
        .body(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    r.json().await.unwrap()
}

const DAY: [&str; 6] = [
    "2019-10-24T01:10:00Z",
    "2019-10-24T04:25:00Z",
    "2019-10-24T08:40:00Z",
    "2019-10-24T12:05:00Z",
    "2019-10-24T16:50:00Z",
    "2019-10-24T21:15:00Z",
];

/// Six beacon passes of one day and a seventh whose on-board clock is 76 days off (simulated on
/// 9 August, stamped on the 24th), plus a 1 Hz pass the day before whose full run is the
/// consistency check: the day's calibration sets the wrong clock aside, pools the six (126
/// readings), lands within 3σ of the simulated bias with σ well below a single pass's, agrees
/// with the full run, and the uplink gate takes it as `multi_pass`.
#[tokio::test(flavor = "multi_thread")]
async fn a_day_of_beacon_passes_calibrates_to_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &mut w.s;
    let sat = preset(&c, s, &admin).await;

    let mut day = Vec::new();
    for (k, start) in DAY.iter().enumerate() {
        let up = upload(&c, s, &admin, sat, csv(&beacons(start, k as u64), 0.0)).await;
        assert_eq!(up["samples"], 21);
        day.push(up["id"].as_i64().unwrap());
    }
    let shift = 76.0 * 86_400.0;
    let wrong = beacons("2019-08-09T14:30:00Z", 9);
    let wrong_clock = upload(&c, s, &admin, sat, csv(&wrong, shift)).await["id"]
        .as_i64()
        .unwrap();
    let mut full = beacons("2019-10-23T20:00:00Z", 20);
    full.sample_s = 1.0;
    let full_up = upload(&c, s, &admin, sat, csv(&full, 0.0)).await;
    // The uploads' runs (calibration-only for the beacon passes, full for the 1 Hz one).
    s.drive().await;
    let run = get_json(
        &c,
        s,
        &admin,
        &format!("/api/v1/runs/{}", full_up["run_id"]),
    )
    .await;
    assert_eq!(run["status"], "succeeded", "{run}");

    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/calibrations")))
        .bearer_auth(&admin)
        .json(&json!({"from": "2019-10-24T00:00:00Z", "to": "2019-10-25T00:00:00Z"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let queued: Value = r.json().await.unwrap();
    assert_eq!(queued["status"], "queued");
    assert_eq!(queued["from"], "2019-10-24T00:00:00.000Z");
    let id = queued["id"].as_i64().unwrap();
    assert_eq!(location, format!("/api/v1/calibrations/{id}"));

    let deadline = Instant::now() + Duration::from_secs(120);
    let cal = loop {
        s.drive().await;
        let cal = get_json(&c, s, &admin, &location).await;
        let status = cal["status"].as_str().unwrap_or("").to_string();
        if status == "succeeded" || status == "failed" {
            break cal;
        }
        assert!(Instant::now() < deadline, "calibration {id} still {status}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(cal["status"], "succeeded", "{cal}");
    let res = &cal["result"];
    assert_eq!(res["source"], "multi_pass");

    let used: Vec<i64> = res["passes_used"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["pass_id"].as_i64().unwrap())
        .collect();
    assert_eq!(used, day, "{res}");
    let aside = res["passes_set_aside"].as_array().unwrap();
    assert_eq!(aside.len(), 1, "{res}");
    assert_eq!(aside[0]["pass_id"], wrong_clock);
    assert_eq!(aside[0]["reason"], "residual", "{}", aside[0]);
    let readings_aside = res["readings_set_aside"].as_array().unwrap().len() as u64;
    assert_eq!(res["samples"].as_u64().unwrap() + readings_aside, 6 * 21);

    let truth = full.mag_bias_nt;
    let mut single = [0.0; 3];
    for p in res["passes_used"].as_array().unwrap() {
        for (i, s) in single.iter_mut().enumerate() {
            *s = f64::max(*s, p["own"]["mag_bias_sigma_nT"][i].as_f64().unwrap());
        }
    }
    let mut figures = Vec::new();
    for i in 0..3 {
        let b = res["mag_bias_nT"][i].as_f64().unwrap();
        let sigma = res["mag_bias_sigma_nT"][i].as_f64().unwrap();
        assert!(
            (b - truth[i]).abs() < 3.0 * sigma,
            "axis {i}: {b} vs {} ± {sigma}",
            truth[i]
        );
        assert!(sigma < 100.0 && sigma < single[i], "axis {i}: σ {sigma}");
        figures.push(format!("{:+.0} ± {sigma:.0}", b - truth[i]));
    }
    eprintln!("multi-pass bias error (nT): {}", figures.join(", "));
    let consistency = &res["consistency"];
    assert_eq!(consistency["run_id"], run["id"], "{consistency}");
    assert_eq!(consistency["consistent"], true, "{consistency}");

    let gate = magops::domain::calibrations::multi_pass_bias(
        id,
        magops::domain::runs::RunStatus::Succeeded,
        Some(res),
    )
    .unwrap();
    assert_eq!(gate.source, "multi_pass");
    assert_eq!(gate.passes, 6);
    draft_from_the_calibration(&c, s, &admin, sat, run["id"].as_i64().unwrap(), id, res).await;

    let list = get_json(
        &c,
        s,
        &admin,
        &format!("/api/v1/satellites/{sat}/calibrations?limit=5"),
    )
    .await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
    assert_eq!(list["items"][0]["id"], id);
    assert!(list["next"].is_null());
    let audit = get_json(&c, s, &admin, "/api/v1/audit?action=calibration.queue").await;
    assert_eq!(
        audit["items"][0]["object"],
        format!("calibration/{id}"),
        "{audit}"
    );
}

/// Bad spans are 422 naming the field, a viewer may read but not queue (403), a span without
/// passes is 422, an unknown satellite or calibration 404.
#[tokio::test(flavor = "multi_thread")]
async fn bad_spans_roles_and_empty_spans_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let viewer = w.viewer.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &admin).await;
    upload(&c, s, &admin, sat, csv(&beacons(DAY[0], 0), 0.0)).await;
    let post = |token: &str, body: Value| {
        c.post(s.url(&format!("/api/v1/satellites/{sat}/calibrations")))
            .bearer_auth(token)
            .json(&body)
            .send()
    };
    for (body, field) in [
        (
            json!({"from": "yesterday", "to": "2019-10-25T00:00:00Z"}),
            "from",
        ),
        (json!({"from": "2019-10-24T00:00:00Z", "to": "soon"}), "to"),
        (
            json!({"from": "2019-10-24T00:00:00Z", "to": "2019-10-23T00:00:00Z"}),
            "to",
        ),
        (
            json!({"from": "2019-10-01T00:00:00Z", "to": "2019-11-15T00:00:00Z"}),
            "to",
        ),
        (json!({"from": "2019-10-24T00:00:00Z"}), "to"),
        (
            json!({"from": "2020-01-01T00:00:00Z", "to": "2020-01-08T00:00:00Z"}),
            "from",
        ),
    ] {
        let r = post(&admin, body.clone()).await.unwrap();
        assert_eq!(r.status(), 422, "{body}");
        assert_eq!(
            r.headers()["content-type"].to_str().unwrap(),
            "application/problem+json"
        );
        let p: Value = r.json().await.unwrap();
        assert_eq!(p["field"], field, "{body}: {p}");
    }
    let day = json!({"from": "2019-10-24T00:00:00Z", "to": "2019-10-25T00:00:00Z"});
    assert_eq!(post(&viewer, day.clone()).await.unwrap().status(), 403);
    let r = c
        .post(s.url("/api/v1/satellites/999/calibrations"))
        .bearer_auth(&admin)
        .json(&day)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    // The viewer reads: an empty list, and 404 for a calibration that does not exist.
    let list = get_json(
        &c,
        s,
        &viewer,
        &format!("/api/v1/satellites/{sat}/calibrations"),
    )
    .await;
    assert_eq!(list, json!({"items": [], "next": null}));
    let r = c
        .get(s.url("/api/v1/calibrations/999"))
        .bearer_auth(&viewer)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    // The day is accepted from an operator (the admin), answering 202.
    assert_eq!(post(&admin, day).await.unwrap().status(), 202);
}

/// A package drafted from the full run with `calibration_id` carries the pooled bias (to the
/// package's 1 nT step) and says so in the audit; a calibration id that is not this satellite's
/// is 422 naming `calibration_id`.
async fn draft_from_the_calibration(
    c: &reqwest::Client,
    s: &Server,
    admin: &str,
    sat: i64,
    run: i64,
    id: i64,
    res: &Value,
) {
    let r = c.post(s.url("/api/v1/stations")).bearer_auth(admin).json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"})).send().await.unwrap();
    assert_eq!(r.status(), 201);
    let url = s.url(&format!("/api/v1/satellites/{sat}/uplinks"));
    let body =
        |cal: i64| json!({"run_id": run, "calibration_id": cal, "k_omega": 2e4, "k_a": 10.0});
    let r = c
        .post(&url)
        .bearer_auth(admin)
        .json(&body(id + 1000))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let e: Value = r.json().await.unwrap();
    assert_eq!(e["field"], "calibration_id", "{e}");
    let r = c
        .post(&url)
        .bearer_auth(admin)
        .json(&body(id))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let u: Value = r.json().await.unwrap();
    for i in 0..3 {
        let sent = u["fields"]["mag_bias_nT"][i].as_f64().unwrap();
        let pooled = res["mag_bias_nT"][i].as_f64().unwrap();
        assert!(
            (sent - pooled).abs() <= 0.5,
            "axis {i}: {sent} for {pooled}"
        );
    }
    let audit = get_json(c, s, admin, "/api/v1/audit?action=uplink.create").await;
    let detail = audit["items"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains(&format!("bias from multi_pass (calibration {id}: 6 passes")),
        "{detail}"
    );
}
