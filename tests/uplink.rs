//! Uplink packages end to end: two-person approval, refusals, concurrent sequence numbers,
//! downloads decoded back.
use crate::common::*;
use serde_json::{json, Value};

struct Ctx {
    s: Server,
    admin: String,
    anna: String,
    boris: String,
    oleg: String,
    vera: String,
    sat: i64,
    run: i64,
}

async fn setup(dir: &std::path::Path) -> Ctx {
    let db = dir.join("u.db");
    let admin = token(&db, "admin", "admin");
    let anna = token(&db, "anna", "approver");
    let boris = token(&db, "boris", "approver");
    let oleg = token(&db, "oleg", "operator");
    let vera = token(&db, "vera", "viewer");
    let mut s = Server::in_process(&db, None);
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let r = c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"})).send().await.unwrap();
    assert_eq!(r.status(), 201);
    let (_, sim) = simulated(900.0);
    let up: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    assert_eq!(
        wait_run(&c, &mut s, &admin, run, 120).await["status"],
        "succeeded"
    );
    Ctx {
        s,
        admin,
        anna,
        boris,
        oleg,
        vera,
        sat,
        run,
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn author_is_not_approver_and_the_bytes_decode_back() {
    let dir = tempfile::tempdir().unwrap();
    let x = setup(dir.path()).await;
    let c = client();
    let url = x.s.url(&format!("/api/v1/satellites/{}/uplinks", x.sat));
    // A viewer may not build one.
    assert_eq!(
        c.post(&url)
            .bearer_auth(&x.vera)
            .json(&json!({"run_id": x.run, "k_omega": 2e4, "k_a": 10.0}))
            .status_code()
            .await,
        403
    );
    let r = c
        .post(&url)
        .bearer_auth(&x.anna)
        .json(&json!({"run_id": x.run, "k_omega": 2e4, "k_a": 10.0}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let u: Value = r.json().await.unwrap();
    let id = u["id"].as_i64().unwrap();
    assert_eq!(u["state"], "draft");
    assert_eq!(u["fields"]["norad_id"], 43595);
    assert!((u["fields"]["mag_bias_nT"][0].as_f64().unwrap() - 4980.0).abs() < 100.0);
    assert!((u["fields"]["gyro_bias_dps"][0].as_f64().unwrap() - 5.94).abs() < 0.02);
    // Drafts are not for sending.
    assert_eq!(
        c.get(x.s.url(&format!("/api/v1/uplinks/{id}/download")))
            .bearer_auth(&x.oleg)
            .status_code()
            .await,
        409
    );
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/uplinks/{id}/sent")))
            .bearer_auth(&x.oleg)
            .status_code()
            .await,
        409
    );
    // Two-person rule: the author cannot approve; an operator has no approval right; another approver can.
    let r = c
        .post(x.s.url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&x.anna)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403);
    assert!(r.text().await.unwrap().contains("two-person"));
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/uplinks/{id}/approve")))
            .bearer_auth(&x.oleg)
            .status_code()
            .await,
        403
    );
    let r = c
        .post(x.s.url(&format!("/api/v1/uplinks/{id}/approve")))
        .bearer_auth(&x.boris)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["approved_by"], "boris");
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/uplinks/{id}/approve")))
            .bearer_auth(&x.admin)
            .status_code()
            .await,
        409
    );
    // Pass prediction over the station, with a look-angle track.
    let st: Value = c
        .get(x.s.url("/api/v1/stations"))
        .bearer_auth(&x.vera)
        .json_value()
        .await;
    let p: Value = c.get(x.s.url(&format!("/api/v1/satellites/{}/predicted-passes?station={}&hours=24&from=2019-10-24T18:30:00Z&track_step_s=30", x.sat, st["items"][0]["id"]))).bearer_auth(&x.vera).json_value().await;
    let passes = p["passes"].as_array().unwrap_or_else(|| panic!("{p}"));
    assert!(passes.len() >= 2, "{p}");
    for q in passes {
        assert!(q["max_elevation_deg"].as_f64().unwrap() >= 5.0);
        assert!(
            q["aos_utc"].as_str().unwrap() < q["tca_utc"].as_str().unwrap()
                && q["tca_utc"].as_str().unwrap() < q["los_utc"].as_str().unwrap()
        );
        assert_eq!(q["aos_reference"], "mask");
        assert!(q["track"].as_array().unwrap().len() > 2);
    }
    // Every download decodes back to the same fields.
    for format in ["raw", "ax25", "kiss"] {
        let bytes = c
            .get(x.s.url(&format!("/api/v1/uplinks/{id}/download?format={format}")))
            .bearer_auth(&x.oleg)
            .send()
            .await
            .unwrap()
            .bytes()
            .await
            .unwrap();
        let d: Value = c
            .post(x.s.url("/api/v1/uplinks/decode"))
            .bearer_auth(&x.vera)
            .header("content-type", "application/octet-stream")
            .body(bytes.to_vec())
            .json_value()
            .await;
        assert_eq!(d["fields"], u["fields"], "{format}");
        let mut bad = bytes.to_vec();
        let n = bad.len();
        bad[n / 2] ^= 0x10;
        let r = c
            .post(x.s.url("/api/v1/uplinks/decode"))
            .bearer_auth(&x.vera)
            .header("content-type", "application/octet-stream")
            .body(bad)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422, "{format}");
        let detail = r.json::<Value>().await.unwrap()["detail"]
            .as_str()
            .unwrap()
            .to_string();
        assert!(
            detail.contains("CRC") || detail.contains("FCS") || detail.contains("KISS"),
            "{format}: {detail}"
        );
        let r = c
            .post(x.s.url("/api/v1/uplinks/decode"))
            .bearer_auth(&x.vera)
            .header("content-type", "application/octet-stream")
            .body(bytes[..n - 9].to_vec())
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422);
    }
    let hex = c
        .get(x.s.url(&format!("/api/v1/uplinks/{id}/download?format=hex")))
        .bearer_auth(&x.oleg)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let package = hex::decode(hex.trim()).unwrap();
    let decoded: Value = c
        .post(x.s.url("/api/v1/uplinks/decode"))
        .bearer_auth(&x.vera)
        .header("content-type", "application/octet-stream")
        .body(package)
        .json_value()
        .await;
    assert_eq!(decoded["encoded"], u["encoded"]);
    assert!(u.get("hex").is_none() && u.get("kiss_hex").is_none());
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/uplinks/{id}/sent")))
            .bearer_auth(&x.oleg)
            .status_code()
            .await,
        200
    );
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/uplinks/{id}/cancel")))
            .bearer_auth(&x.oleg)
            .status_code()
            .await,
        409
    );
    // The audit trail names who did what.
    let audit: Value = c
        .get(x.s.url("/api/v1/audit?limit=500"))
        .bearer_auth(&x.vera)
        .json_value()
        .await;
    // Newest first: reversed, oldest first.
    let actions: Vec<(String, String)> = audit["items"]
        .as_array()
        .unwrap()
        .iter()
        .rev()
        .filter(|a| a["object"] == format!("uplink/{id}"))
        .map(|a| {
            (
                a["action"].as_str().unwrap().to_string(),
                a["user"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect();
    assert_eq!(actions[0], ("uplink.create".into(), "anna".into()));
    assert_eq!(actions[1], ("uplink.approve".into(), "boris".into()));
    assert_eq!(
        actions.iter().filter(|a| a.0 == "uplink.download").count(),
        4
    );
    assert_eq!(
        actions.last().unwrap(),
        &("uplink.sent".to_string(), "oleg".to_string())
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn refused_packages_and_fifty_concurrent_sequence_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let mut x = setup(dir.path()).await;
    let c = client();
    let url = x.s.url(&format!("/api/v1/satellites/{}/uplinks", x.sat));
    // Out of bounds, half a gain pair, a run of another satellite, a failed run.
    for (body, field) in [
        (
            json!({"run_id": x.run, "k_omega": 1e9, "k_a": 10.0}),
            "k_omega",
        ),
        (json!({"run_id": x.run, "k_omega": 2e4}), "k_a"),
        (
            json!({"run_id": x.run, "k_omega": -1.0, "k_a": 10.0}),
            "k_omega",
        ),
        (
            json!({"run_id": 999, "k_omega": 2e4, "k_a": 10.0}),
            "run_id",
        ),
    ] {
        let r = c
            .post(&url)
            .bearer_auth(&x.oleg)
            .json(&body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 422, "{body}");
        assert_eq!(r.json::<Value>().await.unwrap()["field"], field);
    }
    let bad_csv = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n2019-10-24T18:30:00Z,1,2,3\n2019-10-24T18:30:01Z,1,2,3\n";
    let up: Value = c
        .post(x.s.url(&format!("/api/v1/satellites/{}/passes", x.sat)))
        .bearer_auth(&x.oleg)
        .header("content-type", "text/csv")
        .body(bad_csv)
        .json_value()
        .await;
    let failed = up["run_id"].as_i64().unwrap();
    assert_eq!(
        wait_run(&c, &mut x.s, &x.admin, failed, 60).await["status"],
        "failed"
    );
    let r = c
        .post(&url)
        .bearer_auth(&x.oleg)
        .json(&json!({"run_id": failed, "k_omega": 2e4, "k_a": 10.0}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert!(r.json::<Value>().await.unwrap()["detail"]
        .as_str()
        .unwrap()
        .contains("failed"));
    // A satellite whose limit the bias σ exceeds.
    let strict: Value = c
        .post(x.s.url("/api/v1/satellites"))
        .bearer_auth(&x.admin)
        .json(&json!({"name": "STRICT", "norad_id": 43596, "callsign": "RS14S", "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1, "limits": {"max_mag_bias_sigma_nT": 0.5}}))
        .json_value().await;
    let sid = strict["id"].as_i64().unwrap();
    let tle = "1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876\n";
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/satellites/{sid}/tles")))
            .bearer_auth(&x.admin)
            .body(tle)
            .status_code()
            .await,
        201
    );
    // The pass is simulated on STRICT's own orbit: a pass whose orbit is not its TLE's is
    // refused by the gate for its residual before any σ limit is looked at.
    let (mut sc, _) = simulated(1.0);
    sc.tle = tle.lines().map(String::from).collect();
    sc.duration_s = 600.0;
    let sim = estimator::sim::simulate(&sc).unwrap();
    let up: Value = c
        .post(x.s.url(&format!("/api/v1/satellites/{sid}/passes")))
        .bearer_auth(&x.oleg)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let srun = up["run_id"].as_i64().unwrap();
    wait_run(&c, &mut x.s, &x.admin, srun, 120).await;
    let r = c
        .post(x.s.url(&format!("/api/v1/satellites/{sid}/uplinks")))
        .bearer_auth(&x.oleg)
        .json(&json!({"run_id": srun, "k_omega": 2e4, "k_a": 10.0}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let detail = r.json::<Value>().await.unwrap()["detail"].clone();
    assert!(
        detail
            .as_str()
            .unwrap()
            .contains("above the satellite's limit"),
        "{detail}"
    );

    // 50 at once: 50 distinct sequence numbers, increasing with creation order.
    let tasks: Vec<_> = (0..50)
        .map(|_| {
            let (c, url, tok, run) = (c.clone(), url.clone(), x.oleg.clone(), x.run);
            tokio::spawn(async move {
                c.post(url)
                    .bearer_auth(tok)
                    .json(&json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0}))
                    .json_value()
                    .await
            })
        })
        .collect();
    let mut got: Vec<(i64, i64)> = Vec::new();
    for t in tasks {
        let u = t.await.unwrap();
        got.push((
            u["id"].as_i64().expect("created"),
            u["sequence"].as_i64().unwrap(),
        ));
    }
    got.sort();
    let seqs: Vec<i64> = got.iter().map(|g| g.1).collect();
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{seqs:?}");
    let mut uniq = seqs.clone();
    uniq.dedup();
    assert_eq!(uniq.len(), 50);
}

/// POSTs a draft and returns (status, body).
async fn draft(c: &reqwest::Client, x: &Ctx, sat: i64, body: &Value) -> (u16, Value) {
    let r = c
        .post(x.s.url(&format!("/api/v1/satellites/{sat}/uplinks")))
        .bearer_auth(&x.oleg)
        .json(body)
        .send()
        .await
        .unwrap();
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

/// `GET /gains/proposal` for a run, as the operator.
async fn get_proposal(c: &reqwest::Client, x: &Ctx, sat: i64, run: i64) -> reqwest::Response {
    c.get(x.s.url(&format!(
        "/api/v1/satellites/{sat}/gains/proposal?run_id={run}"
    )))
    .bearer_auth(&x.oleg)
    .send()
    .await
    .unwrap()
}

async fn patch_sat(c: &reqwest::Client, x: &Ctx, sat: i64, patch: Value) {
    let r = c
        .patch(x.s.url(&format!("/api/v1/satellites/{sat}")))
        .bearer_auth(&x.admin)
        .json(&patch)
        .send()
        .await
        .unwrap();
    let status = r.status();
    assert_eq!(status, 200, "{patch}: {}", r.text().await.unwrap());
}

/// Uploads a pass to `sat` and returns its finished run.
async fn run_of(c: &reqwest::Client, x: &mut Ctx, sat: i64, csv: String) -> Value {
    let up: Value = c
        .post(x.s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&x.oleg)
        .header("content-type", "text/csv")
        .body(csv)
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"));
    wait_run(c, &mut x.s, &x.admin, run, 180).await
}

/// Every refusal of the uplink gate, one row each, with the field its 422 names: limits set
/// on the satellite to trip each σ and value bound, each gain bound, the validity window, the
/// station, a real succeeded run of another satellite, a failed run, a satellite without a
/// NORAD id or callsign, a batch that did not converge, a bias step in the last 10 minutes and
/// a residual above 1.5× the declared noise. The same request passes once the limit is lifted,
/// so each row is refused for its own reason. Then the gain proposal is asked for, by
/// `GET /gains/proposal` and by a draft without gains.
#[tokio::test(flavor = "multi_thread")]
async fn every_uplink_gate_refuses_naming_its_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut x = setup(dir.path()).await;
    let c = client();
    let (sat, run) = (x.sat, x.run);
    let ok = json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0});
    assert_eq!(draft(&c, &x, sat, &ok).await.0, 201, "the baseline passes");

    // Limits that trip one check each (the run's σ are a few nT and 1e-3 deg/s, its bias
    // ~5000 nT and ~6 deg/s).
    for (limits, field, needle) in [
        (json!({"max_mag_bias_sigma_nT": 1e-3}), "mag_bias_x_nT", "σ"),
        (
            json!({"max_gyro_bias_sigma_dps": 1e-7}),
            "gyro_bias_x_dps",
            "σ",
        ),
        (json!({"max_mag_bias_nT": 10.0}), "mag_bias_x_nT", "outside"),
        (
            json!({"max_gyro_bias_dps": 0.5}),
            "gyro_bias_x_dps",
            "outside",
        ),
        (json!({"max_k_omega": 1e4}), "k_omega", "bounds"),
        (json!({"max_k_a": 5.0}), "k_a", "bounds"),
    ] {
        patch_sat(&c, &x, sat, json!({ "limits": limits })).await;
        let (status, body) = draft(&c, &x, sat, &ok).await;
        assert_eq!(status, 422, "{limits}: {body}");
        assert_eq!(body["field"], field, "{limits}: {body}");
        assert!(
            body["detail"].as_str().unwrap().contains(needle),
            "{limits}: {body}"
        );
        patch_sat(&c, &x, sat, json!({ "limits": null })).await;
        assert_eq!(draft(&c, &x, sat, &ok).await.0, 201, "{limits} lifted");
    }

    // Request values.
    let silent = c.post(x.s.url("/api/v1/stations")).bearer_auth(&x.admin).json(&json!({"name": "Silent", "lat_deg": 10.0, "lon_deg": 10.0, "alt_m": 0.0, "min_elevation_deg": 5.0})).json_value().await;
    let silent = silent["id"].as_i64().unwrap();
    for (body, field) in [
        (
            json!({"run_id": run, "k_omega": 1e9, "k_a": 10.0}),
            "k_omega",
        ),
        (
            json!({"run_id": run, "k_omega": -1.0, "k_a": 10.0}),
            "k_omega",
        ),
        (json!({"run_id": run, "k_omega": 2e4, "k_a": -1.0}), "k_a"),
        (json!({"run_id": run, "k_omega": 2e4}), "k_a"),
        (json!({"run_id": run, "k_a": 10.0}), "k_a"),
        (
            json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0, "valid_hours": 0.0}),
            "valid_hours",
        ),
        (
            json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0, "valid_hours": 721.0}),
            "valid_hours",
        ),
        (
            json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0, "station_id": 999}),
            "station_id",
        ),
        (
            json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0, "station_id": silent}),
            "station_id",
        ),
        (
            json!({"run_id": 999, "k_omega": 2e4, "k_a": 10.0}),
            "run_id",
        ),
    ] {
        let (status, got) = draft(&c, &x, sat, &body).await;
        assert_eq!(status, 422, "{body}: {got}");
        assert_eq!(got["field"], field, "{body}: {got}");
    }

    // A real, succeeded run of another satellite (SiriusSat-2, on its own orbit).
    let other = c.post(x.s.url("/api/v1/satellites")).bearer_auth(&x.admin).json(&json!({"name": "OTHER", "norad_id": 43596, "callsign": "RS14S", "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1})).json_value().await;
    let other = other["id"].as_i64().unwrap_or_else(|| panic!("{other}"));
    let tle = "1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876\n";
    assert_eq!(
        c.post(x.s.url(&format!("/api/v1/satellites/{other}/tles")))
            .bearer_auth(&x.admin)
            .body(tle)
            .status_code()
            .await,
        201
    );
    let (mut sc, _) = simulated(1.0);
    sc.tle = tle.lines().map(String::from).collect();
    sc.duration_s = 600.0;
    let sim = estimator::sim::simulate(&sc).unwrap();
    let other_run = run_of(&c, &mut x, other, sim.telemetry.to_csv()).await;
    assert_eq!(other_run["status"], "succeeded", "{other_run}");
    let other_run = other_run["id"].as_i64().unwrap();
    let (status, body) = draft(
        &c,
        &x,
        sat,
        &json!({"run_id": other_run, "k_omega": 2e4, "k_a": 10.0}),
    )
    .await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("run_id")),
        "{body}"
    );
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("not a run of satellite"),
        "{body}"
    );

    // A failed run.
    let failed = run_of(&c, &mut x, sat, "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n2019-10-24T18:30:00Z,1,2,3\n2019-10-24T18:30:01Z,1,2,3\n".into()).await;
    assert_eq!(failed["status"], "failed");
    let (status, body) = draft(
        &c,
        &x,
        sat,
        &json!({"run_id": failed["id"], "k_omega": 2e4, "k_a": 10.0}),
    )
    .await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("run_id")),
        "{body}"
    );
    assert!(
        body["detail"].as_str().unwrap().contains("not succeeded"),
        "{body}"
    );

    // A satellite without a NORAD id, and one without a callsign.
    for (doc, field) in [
        (
            json!({"name": "NONORAD", "callsign": "RS16S", "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1}),
            "norad_id",
        ),
        (
            json!({"name": "NOCALL", "norad_id": 43597, "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1}),
            "callsign",
        ),
    ] {
        let s: Value = c
            .post(x.s.url("/api/v1/satellites"))
            .bearer_auth(&x.admin)
            .json(&doc)
            .json_value()
            .await;
        let (status, body) = draft(&c, &x, s["id"].as_i64().unwrap(), &ok).await;
        assert_eq!(
            (status, body["field"].as_str()),
            (422, Some(field)),
            "{body}"
        );
    }

    // A batch that did not converge: the stored result says so (no honest input makes the
    // batch stop early within a test's time, so the document is edited and restored).
    let pool = crate::common::pool(&x.s.db).await;
    let stored: String = sqlx::query_scalar("SELECT result FROM runs WHERE id = $1")
        .bind(run)
        .fetch_one(&pool)
        .await
        .unwrap();
    let set_converged = |v: bool| {
        let mut doc: Value = serde_json::from_str(&stored).unwrap();
        doc["batch"]["converged"] = json!(v);
        sqlx::query("UPDATE runs SET result = $1 WHERE id = $2")
            .bind(doc.to_string())
            .bind(run)
    };
    set_converged(false).execute(&pool).await.unwrap();
    let (status, body) = draft(&c, &x, sat, &ok).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("run_id")),
        "{body}"
    );
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("did not converge"),
        "{body}"
    );
    set_converged(true).execute(&pool).await.unwrap();
    assert_eq!(draft(&c, &x, sat, &ok).await.0, 201);

    // A bias step of 3000 nT 5 minutes before the end of a 15-minute pass.
    let (mut sc, _) = simulated(1.0);
    sc.duration_s = 900.0;
    sc.mag_bias_step = Some(
        serde_json::from_value(json!({"at_s": 600.0, "delta_nT": [3000.0, -2000.0, 2500.0]}))
            .unwrap(),
    );
    let stepped = run_of(
        &c,
        &mut x,
        sat,
        estimator::sim::simulate(&sc).unwrap().telemetry.to_csv(),
    )
    .await;
    assert_eq!(stepped["status"], "succeeded", "{stepped}");
    let (status, body) = draft(
        &c,
        &x,
        sat,
        &json!({"run_id": stepped["id"], "k_omega": 2e4, "k_a": 10.0}),
    )
    .await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("run_id")),
        "{body}"
    );
    let reasons = body["reasons"].to_string();
    assert!(reasons.contains("last 10 minutes"), "{body}");

    // A residual above 1.5× the noise the satellite declares (10 nT, the data has 300).
    patch_sat(&c, &x, sat, json!({"mag_noise_nT": 10.0})).await;
    let (_, sim) = simulated(600.0);
    let noisy = run_of(&c, &mut x, sat, sim.telemetry.to_csv()).await;
    patch_sat(&c, &x, sat, json!({"mag_noise_nT": 300.0})).await;
    assert_eq!(noisy["status"], "succeeded", "{noisy}");
    let (status, body) = draft(
        &c,
        &x,
        sat,
        &json!({"run_id": noisy["id"], "k_omega": 2e4, "k_a": 10.0}),
    )
    .await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some("run_id")),
        "{body}"
    );
    let reasons = body["reasons"].to_string();
    assert!(reasons.contains("1.5 × the magnetometer noise"), "{body}");
    // The σ over 10 nT noise are too small for the estimates to agree, too.
    assert!(reasons.contains("disagree"), "{body}");

    // The gain proposal: by GET, and as the gains of a draft made without them.
    let r = get_proposal(&c, &x, sat, run).await;
    assert_eq!(r.status(), 200);
    let proposal: Value = r.json::<Value>().await.unwrap()["proposal"].clone();
    let (kw, ka) = (
        proposal["k_omega"].as_f64().unwrap(),
        proposal["k_a"].as_f64().unwrap(),
    );
    assert!(kw > 0.0 && ka > 0.0, "{proposal}");
    let (status, u) = draft(&c, &x, sat, &json!({"run_id": run})).await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(
        u["fields"]["k_omega"].as_f64().unwrap(),
        kw as f32 as f64,
        "{u} vs {proposal}"
    );
    assert_eq!(
        u["fields"]["k_a"].as_f64().unwrap(),
        ka as f32 as f64,
        "{u} vs {proposal}"
    );
    assert_eq!(u["design"]["k_omega"], proposal["k_omega"], "{u}");
    let r = get_proposal(&c, &x, sat, other_run).await;
    assert_eq!(r.status(), 422, "another satellite's run");

    // The design is bounded: with no permit free (an instance configured with none), both ask
    // again later, 503 with Retry-After, and nothing is drafted; gains given need no design.
    let db = x.s.db.clone();
    x.s = Server::in_process_with(&db, |c| c.design_permits = 0);
    let r = get_proposal(&c, &x, sat, run).await;
    assert_eq!(r.status(), 503);
    assert!(r.headers().contains_key("retry-after"), "{:?}", r.headers());
    let drafts = |x: &Ctx| {
        let (c, url, t) = (
            c.clone(),
            x.s.url(&format!("/api/v1/satellites/{sat}/uplinks")),
            x.oleg.clone(),
        );
        async move {
            let v: Value = c.get(url).bearer_auth(t).json_value().await;
            v["items"].as_array().map_or(0, Vec::len)
        }
    };
    let before = drafts(&x).await;
    let (status, body) = draft(&c, &x, sat, &json!({"run_id": run})).await;
    assert_eq!(status, 503, "{body}");
    assert_eq!(drafts(&x).await, before, "nothing drafted");
    assert_eq!(
        draft(&c, &x, sat, &ok).await.0,
        201,
        "gains given: no design"
    );
}

/// A pass of 15 beacons 30 s apart (as SiriusSat sends them) cannot give the attitude: its run
/// succeeds as a calibration-only result (no `run.failed`), whose reason gives the numbers and
/// whose bias is within 3σ of the truth. Its package keeps the gyro bias on board: refused
/// while no package was ever sent, then drafted with the calibration's bias and the on-board
/// gyro bias once one was, both named in the audit.
#[tokio::test(flavor = "multi_thread")]
async fn a_beacon_pass_is_calibration_only_and_its_bias_may_go_up() {
    let dir = tempfile::tempdir().unwrap();
    let mut x = setup(dir.path()).await;
    let c = client();
    let mut sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../examples/tumble.json")).unwrap();
    sc.start = "2019-10-24T20:10:00Z".into();
    sc.duration_s = 420.0;
    sc.sample_s = 30.0;
    sc.seed = 21;
    let sim = estimator::sim::simulate(&sc).unwrap();
    assert_eq!(sim.telemetry.samples.len(), 15);
    let sat = x.sat;
    let run = run_of(&c, &mut x, sat, sim.telemetry.to_csv()).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    let id = run["id"].as_i64().unwrap();
    let res = &run["result"];
    assert_eq!(res["mode"], "calibration_only");
    assert!(
        res.get("batch").is_none() && res.get("ekf").is_none(),
        "{res}"
    );
    let why = res["unobservable"]["attitude"].as_str().unwrap();
    assert!(
        why.starts_with("15 magnetometer samples over 420 s, 30 s apart"),
        "{why}"
    );
    assert_eq!(res["uplink"]["source"], "calibration");
    for i in 0..3 {
        let b = res["uplink"]["mag_bias_nT"][i].as_f64().unwrap();
        let s = res["uplink"]["mag_bias_sigma_nT"][i].as_f64().unwrap();
        assert!(
            (b - sc.mag_bias_nt[i]).abs() < 3.0 * s,
            "axis {i}: {b} ± {s}"
        );
    }
    let db = dir.path().join("u.db");
    let failed: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM webhook_events WHERE kind = 'run.failed'")
            .fetch_one(&pool(&db).await)
            .await
            .unwrap();
    assert_eq!(failed, 0);
    // Its plot of the field magnitude is drawn; the attitude export has nothing to give.
    let r = c
        .get(x.s.url(&format!("/api/v1/runs/{id}/plots/field_magnitude.svg")))
        .bearer_auth(&x.vera)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    // Nothing on board yet says which gyro bias to keep.
    let body = json!({"run_id": id, "k_omega": 2e4, "k_a": 10.0});
    let (status, e) = draft(&c, &x, x.sat, &body).await;
    assert_eq!(
        (status, e["field"].as_str()),
        (422, Some("gyro_bias_dps")),
        "{e}"
    );
    assert!(
        e["detail"].as_str().unwrap().contains("calibration-only"),
        "{e}"
    );
    // A full run's package goes up …
    let (status, u) = draft(
        &c,
        &x,
        x.sat,
        &json!({"run_id": x.run, "k_omega": 2e4, "k_a": 10.0}),
    )
    .await;
    assert_eq!(status, 201, "{u}");
    let full = u["id"].as_i64().unwrap();
    let on_board = u["fields"]["gyro_bias_dps"].clone();
    for (who, what) in [(&x.anna, "approve"), (&x.oleg, "sent")] {
        let r = c
            .post(x.s.url(&format!("/api/v1/uplinks/{full}/{what}")))
            .bearer_auth(who)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{what}: {}", r.text().await.unwrap());
    }
    // … and then the beacon pass's bias may follow, under the same σ limit as any bias: a
    // single beacon pass's σ (about 140 nT here) is above the default 100 nT, and within a
    // limit an admin widened to 300 nT, with the gyro bias left as it is.
    let (status, e) = draft(&c, &x, x.sat, &body).await;
    assert_eq!(
        (status, e["field"].as_str()),
        (422, Some("mag_bias_x_nT")),
        "{e}"
    );
    patch_sat(
        &c,
        &x,
        x.sat,
        json!({"limits": {"max_mag_bias_sigma_nT": 300.0}}),
    )
    .await;
    let (status, u) = draft(&c, &x, x.sat, &body).await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(u["fields"]["gyro_bias_dps"], on_board);
    for i in 0..3 {
        let sent = u["fields"]["mag_bias_nT"][i].as_f64().unwrap();
        let b = res["uplink"]["mag_bias_nT"][i].as_f64().unwrap();
        assert!((sent - b).abs() <= 0.5, "axis {i}: {sent} for {b}");
    }
    let audit = get_json(&c, &x.s, &x.admin, "/api/v1/audit?action=uplink.create").await;
    let detail = audit["items"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains(&format!("run {id}"))
            && detail.contains("bias from calibration")
            && detail.contains("gyro bias from on_board"),
        "{detail}"
    );
}

/// The AX.25 frame inside a KISS download, unescaped by hand (not by the crate under test):
/// FEND, port 0 data, the frame with FEND/FESC escaped, FEND.
fn kiss_frame_by_hand(kiss: &[u8]) -> Vec<u8> {
    assert_eq!(
        (kiss[0], kiss[1], kiss[kiss.len() - 1]),
        (0xC0, 0x00, 0xC0),
        "{kiss:02x?}"
    );
    let mut out = Vec::new();
    let mut it = kiss[2..kiss.len() - 1].iter();
    while let Some(&b) = it.next() {
        assert_ne!(b, 0xC0, "a bare FEND inside the frame");
        out.push(match b {
            0xDB => match it.next() {
                Some(0xDC) => 0xC0,
                Some(0xDD) => 0xDB,
                other => panic!("bad escape {other:?}"),
            },
            b => b,
        });
    }
    out
}

/// CRC-16/X.25 bit by bit (reflected 0x1021, init and final XOR 0xFFFF), independent of the
/// `crc` crate the server uses.
fn crc16_x25_by_hand(data: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x8408
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Cancelling a draft and an approved package through the API, and every download after
/// `cancel` and after `sent` refused in every format (409, nothing audited). Fails on
/// `downloadable` as `matches!(self, Approved | Cancelled)`, `state != Draft` or `!= Cancelled`
/// (each lets one of these downloads through), and on a cancel that does not take.
///
/// The downloaded frame's addresses decoded by hand from the KISS and AX.25 downloads:
/// destination the satellite's callsign (RS13S, SSID 0), source the station's (R2ANF, SSID 0,
/// the last-address bit set), control UI and PID F0, the raw download as the info field and an
/// FCS recomputed here. With `station_id` naming a second station (UA3ABC-2), that station is
/// the source with its SSID. Fails on source and destination swapped in `frame_of`, an SSID
/// dropped, or the first station with a callsign used instead of the one requested.
#[tokio::test(flavor = "multi_thread")]
async fn cancelled_and_sent_packages_never_download_and_the_frame_is_addressed() {
    let dir = tempfile::tempdir().unwrap();
    let x = setup(dir.path()).await;
    let c = client();
    assert_eq!(
        crc16_x25_by_hand(b"123456789"),
        0x906E,
        "the CRC's check value"
    );
    let second: Value = c
        .post(x.s.url("/api/v1/stations"))
        .bearer_auth(&x.admin)
        .json(&json!({"name": "Kavkaz", "lat_deg": 43.7, "lon_deg": 42.7, "alt_m": 2000.0, "min_elevation_deg": 5.0, "callsign": "UA3ABC-2"}))
        .json_value()
        .await;
    let second = second["id"].as_i64().unwrap_or_else(|| panic!("{second}"));
    let gains = json!({"run_id": x.run, "k_omega": 2e4, "k_a": 10.0});
    let post = |id: i64, what: &'static str, who: String| {
        let (c, url) = (c.clone(), x.s.url(&format!("/api/v1/uplinks/{id}/{what}")));
        async move {
            let r = c.post(url).bearer_auth(who).send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.json::<Value>().await.unwrap_or(Value::Null))
        }
    };
    let download = |id: i64, format: &'static str| {
        let (c, url, tok) = (
            c.clone(),
            x.s.url(&format!("/api/v1/uplinks/{id}/download?format={format}")),
            x.oleg.clone(),
        );
        async move {
            let r = c.get(url).bearer_auth(tok).send().await.unwrap();
            let status = r.status().as_u16();
            (status, r.bytes().await.unwrap().to_vec())
        }
    };
    let audited_downloads = |id: i64| {
        let (c, url, tok) = (
            c.clone(),
            x.s.url("/api/v1/audit?action=uplink.download&limit=500"),
            x.vera.clone(),
        );
        async move {
            let v: Value = c.get(url).bearer_auth(tok).json_value().await;
            let items = v["items"].as_array().unwrap_or_else(|| panic!("{v}"));
            items
                .iter()
                .filter(|a| a["object"] == format!("uplink/{id}"))
                .count()
        }
    };
    let formats = ["raw", "ax25", "kiss", "hex"];

    // A draft cancelled: cancelled, never approvable, never downloadable.
    let (status, d) = draft(&c, &x, x.sat, &gains).await;
    assert_eq!(status, 201, "{d}");
    let d = d["id"].as_i64().unwrap();
    let (status, body) = post(d, "cancel", x.oleg.clone()).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["state"], "cancelled", "{body}");
    assert!(body["cancelled_at"].is_string(), "{body}");
    assert_eq!(body["downloadable"], false, "{body}");
    assert_eq!(post(d, "approve", x.boris.clone()).await.0, 409);
    assert_eq!(post(d, "sent", x.oleg.clone()).await.0, 409);
    assert_eq!(post(d, "cancel", x.oleg.clone()).await.0, 409);
    for format in formats {
        assert_eq!(
            download(d, format).await.0,
            409,
            "cancelled draft, {format}"
        );
    }

    // An approved package cancelled: downloadable before, not after, in no format.
    let (status, a) = draft(&c, &x, x.sat, &gains).await;
    assert_eq!(status, 201, "{a}");
    let a = a["id"].as_i64().unwrap();
    let (status, body) = post(a, "approve", x.boris.clone()).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["downloadable"], true, "{body}");
    assert_eq!(download(a, "raw").await.0, 200);
    let (status, body) = post(a, "cancel", x.oleg.clone()).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(
        (body["state"].as_str(), body["downloadable"].as_bool()),
        (Some("cancelled"), Some(false)),
        "{body}"
    );
    assert_eq!(body["approved_by"], "boris", "the approval stays on record");
    for format in formats {
        let (status, bytes) = download(a, format).await;
        assert_eq!(status, 409, "cancelled approved package, {format}");
        let detail: Value = serde_json::from_slice(&bytes).unwrap();
        assert!(
            detail["detail"].as_str().unwrap().contains("is cancelled"),
            "{detail}"
        );
    }
    assert_eq!(post(a, "sent", x.oleg.clone()).await.0, 409);
    assert_eq!(post(a, "approve", x.boris.clone()).await.0, 409);
    assert_eq!(
        audited_downloads(a).await,
        1,
        "only the download before the cancel"
    );

    // An approved package from the default station (the first with a callsign: Sirius, R2ANF):
    // its frame, then sent, then never again.
    let (status, u) = draft(&c, &x, x.sat, &gains).await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(
        (u["source"].as_str(), u["destination"].as_str()),
        (Some("R2ANF"), Some("RS13S")),
        "{u}"
    );
    let s = u["id"].as_i64().unwrap();
    assert_eq!(post(s, "approve", x.boris.clone()).await.0, 200);
    let (_, raw) = download(s, "raw").await;
    let (_, ax25) = download(s, "ax25").await;
    let (_, kiss) = download(s, "kiss").await;
    let (_, hex_text) = download(s, "hex").await;
    let (dest, src) = (
        hex::decode("a4a66266a64060").unwrap(), // RS13S, SSID 0
        hex::decode("a464829c8c4061").unwrap(), // R2ANF, SSID 0, last address
    );
    let frame = kiss_frame_by_hand(&kiss);
    assert_eq!(&frame[..7], &dest[..], "destination: {:02x?}", &frame[..14]);
    assert_eq!(&frame[7..14], &src[..], "source: {:02x?}", &frame[..14]);
    assert_eq!(&frame[14..16], &[0x03, 0xF0], "UI, no layer 3");
    assert_eq!(&frame[16..], &raw[..], "the info field is the package");
    assert_eq!(
        &ax25[..ax25.len() - 2],
        &frame[..],
        "the AX.25 frame is the KISS one"
    );
    let fcs = crc16_x25_by_hand(&frame).to_le_bytes();
    assert_eq!(&ax25[ax25.len() - 2..], &fcs[..], "FCS, low byte first");
    assert_eq!(
        hex::decode(String::from_utf8(hex_text).unwrap().trim()).unwrap(),
        raw,
        "hex is the package"
    );
    // The service's decoder reads the same addresses back.
    for bytes in [&kiss, &ax25] {
        let d: Value = c
            .post(x.s.url("/api/v1/uplinks/decode"))
            .bearer_auth(&x.vera)
            .header("content-type", "application/octet-stream")
            .body(bytes.clone())
            .json_value()
            .await;
        assert_eq!(
            (d["source"].as_str(), d["destination"].as_str()),
            (Some("R2ANF"), Some("RS13S")),
            "{d}"
        );
    }
    let (status, body) = post(s, "sent", x.oleg.clone()).await;
    assert_eq!(
        (status, body["state"].as_str()),
        (200, Some("sent")),
        "{body}"
    );
    assert_eq!(body["downloadable"], false, "{body}");
    for format in formats {
        let (status, bytes) = download(s, format).await;
        assert_eq!(status, 409, "sent package, {format}");
        let detail: Value = serde_json::from_slice(&bytes).unwrap();
        assert!(
            detail["detail"].as_str().unwrap().contains("is sent"),
            "{detail}"
        );
    }
    assert_eq!(
        post(s, "sent", x.oleg.clone()).await.0,
        409,
        "not sent twice"
    );
    assert_eq!(audited_downloads(s).await, 4);

    // From the second station named: its callsign and SSID are the source.
    let (status, u) = draft(
        &c,
        &x,
        x.sat,
        &json!({"run_id": x.run, "k_omega": 2e4, "k_a": 10.0, "station_id": second}),
    )
    .await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(u["source"], "UA3ABC-2", "{u}");
    let k = u["id"].as_i64().unwrap();
    assert_eq!(post(k, "approve", x.boris.clone()).await.0, 200);
    let (status, kiss) = download(k, "kiss").await;
    assert_eq!(status, 200);
    let frame = kiss_frame_by_hand(&kiss);
    assert_eq!(&frame[..7], &dest[..], "destination: {:02x?}", &frame[..14]);
    // U A 3 A B C shifted left, then 0x60 | SSID 2 << 1 | last.
    assert_eq!(
        &frame[7..14],
        &hex::decode("aa826682848665").unwrap()[..],
        "source: {:02x?}",
        &frame[..14]
    );
    let d: Value = c
        .post(x.s.url("/api/v1/uplinks/decode"))
        .bearer_auth(&x.vera)
        .header("content-type", "application/octet-stream")
        .body(kiss)
        .json_value()
        .await;
    assert_eq!(d["source"], "UA3ABC-2", "{d}");
}
