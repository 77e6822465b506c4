//! The service end to end through real HTTP: in-process (`magops::run` on port 0) for most
//! tests, a real `magops serve` process for SIGKILL and resume, SIGTERM and the demo seed.
use crate::common::*;
use serde_json::{json, Value};

/// A service (in-process, or a process) with an admin and SiriusSat-1.
pub(crate) async fn setup(dir: &std::path::Path) -> (Server, String, i64) {
    setup_on(dir, false).await
}

pub(crate) async fn setup_on(dir: &std::path::Path, process: bool) -> (Server, String, i64) {
    let db = dir.join("m.db");
    let admin = token(&db, "admin", "admin");
    let s = if process {
        Server::start(&db, &["--no-demo"])
    } else {
        Server::in_process(&db, None)
    };
    let c = client();
    let id = preset(&c, &s, &admin).await;
    (s, admin, id)
}

#[tokio::test(flavor = "multi_thread")]
async fn csv_and_json_uploads_reconstruct_to_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let (mut s, admin, sat) = setup(dir.path()).await;
    let c = client();
    let (sc, sim) = simulated(900.0);
    let csv = sim.telemetry.to_csv();
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.unwrap();
    assert_eq!(up["samples"], 901);
    let run = wait_run(&c, &mut s, &admin, up["run_id"].as_i64().unwrap(), 120).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    let res = &run["result"];
    assert!(attitude_rms_deg(&c, &s, &admin, &run, &sim.truth).await < 0.3);
    for i in 0..3 {
        assert!(
            (res["batch"]["mag_bias_nT"][i].as_f64().unwrap() - sc.mag_bias_nt[i]).abs() < 100.0
        );
        assert!((res["gyro_bias_dps"][i].as_f64().unwrap() - sc.gyro_bias_dps[i]).abs() < 0.02);
    }
    // The stored samples come back as the same CSV, and as JSON.
    let pass = up["id"].as_i64().unwrap();
    let back = c
        .get(s.url(&format!("/api/v1/passes/{pass}/telemetry")))
        .bearer_auth(&admin)
        .header("accept", "text/csv")
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(back, csv);
    let raw = c
        .get(s.url(&format!("/api/v1/passes/{pass}/raw")))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(raw, csv);
    let as_json: Value = c
        .get(s.url(&format!("/api/v1/passes/{pass}/telemetry")))
        .bearer_auth(&admin)
        .json_value()
        .await;
    assert_eq!(as_json["samples"].as_array().unwrap().len(), 901);

    // The JSON format, uploaded: a second pass and run.
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .json(&as_json)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let up2: Value = r.json().await.unwrap();
    let run2 = wait_run(&c, &mut s, &admin, up2["run_id"].as_i64().unwrap(), 120).await;
    assert_eq!(run2["status"], "succeeded");
    assert!(attitude_rms_deg(&c, &s, &admin, &run2, &sim.truth).await < 0.3);

    // A rerun with other options, then the comparison.
    let r = c
        .post(s.url(&format!("/api/v1/passes/{pass}/runs")))
        .bearer_auth(&admin)
        .json(&json!({"options": {"estimate_inertia": false, "estimate_residual_dipole": false}}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let rerun = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    wait_run(&c, &mut s, &admin, rerun, 120).await;
    let cmp: Value = c
        .get(s.url(&format!("/api/v1/runs/compare?a={}&b={rerun}", run["id"])))
        .bearer_auth(&admin)
        .json_value()
        .await;
    let d = &cmp["differences"]["batch.mag_bias_nT"];
    for i in 0..3 {
        assert!(d["z"][i].as_f64().unwrap().abs() < 3.0, "{cmp}");
    }
    assert!(
        cmp["differences"]["batch.attitude_difference_deg"]["rms"]
            .as_f64()
            .unwrap()
            < 0.2
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn raw_frame_uploads_decode_and_reconstruct() {
    let dir = tempfile::tempdir().unwrap();
    let (mut s, admin, sat) = setup(dir.path()).await;
    let c = client();
    let (sc, sim) = simulated(600.0);
    let frames: Vec<Vec<u8>> = sim
        .telemetry
        .samples
        .iter()
        .map(|x| {
            let f = |v: &[Option<f64>; 3]| {
                [
                    v[0].unwrap() as f32,
                    v[1].unwrap() as f32,
                    v[2].unwrap() as f32,
                ]
            };
            magops::beacons::encode_extended_beacon(
                "RS13S-1",
                "R2ANF",
                f(&x.mag_nt),
                f(&x.gyro_dps),
                x.time.timestamp() as i32,
            )
        })
        .collect();
    let hex_lines: String = frames
        .iter()
        .map(|f| format!("{}\n", hex::encode(f)))
        .collect();
    let kiss: Vec<u8> = frames
        .iter()
        .flat_map(|f| magops::radio::kiss::wrap(f))
        .collect();
    // Each frame with its own reception time, as a SatNOGS DB export has them (one time for
    // all 601 would be an on-board clock 600 s adrift, and no run): here the on-board clock
    // is right, so the offset is zero and the samples keep their times.
    let satnogs = Value::Array(
        frames
            .iter()
            .zip(&sim.telemetry.samples)
            .map(|(f, x)| json!({"frame": hex::encode_upper(f), "timestamp": estimator::time::format_utc(&x.time)}))
            .collect(),
    )
    .to_string()
    .into_bytes();
    for (format, body) in [
        ("ax25-hex", hex_lines.into_bytes()),
        ("kiss", kiss),
        ("satnogs", satnogs),
    ] {
        let r = c
            .post(s.url(&format!("/api/v1/satellites/{sat}/passes?format={format}")))
            .bearer_auth(&admin)
            .header("content-type", "application/octet-stream")
            .body(body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201, "{format}: {}", r.text().await.unwrap());
        let up: Value = r.json().await.unwrap();
        assert_eq!(up["samples"], 601, "{format}");
        if format == "satnogs" {
            assert_eq!(up["clock"]["offset_s"], 0.0, "{format}: {}", up["clock"]);
            assert_eq!(up["clock"]["frames"], 601, "{format}");
        } else {
            assert!(up["clock"].is_null(), "no reception times: {}", up["clock"]);
        }
        assert!(up["frames"]
            .as_array()
            .unwrap()
            .iter()
            .all(|f| f["kind"] == "extended_beacon"));
        let run = wait_run(&c, &mut s, &admin, up["run_id"].as_i64().unwrap(), 120).await;
        assert_eq!(run["status"], "succeeded", "{format}: {run}");
        assert!(
            attitude_rms_deg(&c, &s, &admin, &run, &sim.truth).await < 0.5,
            "{format}"
        );
        for i in 0..3 {
            assert!(
                (run["result"]["gyro_bias_dps"][i].as_f64().unwrap() - sc.gyro_bias_dps[i]).abs()
                    < 0.05,
                "{format}"
            );
        }
    }
}

pub(crate) const REAL: [&str; 6] = [
    "13-46-52", "13-47-22", "13-48-22", "13-48-52", "13-49-22", "13-50-22",
];

pub(crate) fn real_frame(stamp: &str) -> Vec<u8> {
    let path = format!(
        "{}/../tests/data/satnogs-219992/data_219992_2018-08-22T{stamp}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[tokio::test(flavor = "multi_thread")]
async fn the_six_real_satnogs_frames_are_reported_frame_by_frame() {
    let dir = tempfile::tempdir().unwrap();
    let (s, admin, sat) = setup(dir.path()).await;
    let c = client();
    // One raw data_* file at a time, as SatNOGS stores them…
    for stamp in REAL {
        let r = c
            .post(s.url(&format!(
                "/api/v1/satellites/{sat}/passes?format=satnogs&duplicate=allow"
            )))
            .bearer_auth(&admin)
            .header("content-type", "application/octet-stream")
            .body(real_frame(stamp))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
        let up: Value = r.json().await.unwrap();
        assert_eq!(up["samples"], 0);
        assert!(up["run_id"].is_null());
    }
    // …and all six in one SatNOGS JSON export.
    let export = Value::Array(REAL.iter().map(|st| json!({"timestamp": format!("2018-08-22T{}Z", st.replace('-', ":")), "frame": hex::encode(real_frame(st))})).collect());
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes?format=satnogs")))
        .bearer_auth(&admin)
        .header("content-type", "application/octet-stream")
        .body(export.to_string())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.unwrap();
    let kinds: Vec<&str> = up["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds.iter().filter(|k| **k == "beacon").count(), 3);
    assert_eq!(
        kinds.iter().filter(|k| **k == "all_zero_sensors").count(),
        3
    );
    let frames: Value = c
        .get(s.url(&format!("/api/v1/passes/{}/frames", up["id"])))
        .bearer_auth(&admin)
        .json_value()
        .await;
    let beacons: Vec<&Value> = frames["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["kind"] == "beacon")
        .collect();
    let volts: Vec<i64> = beacons
        .iter()
        .map(|b| {
            b["decoded"]["fields"]["battery_voltage_mV"]
                .as_i64()
                .unwrap()
        })
        .collect();
    assert_eq!(volts, [7963, 7956, 7956]);
    assert!(frames["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["kind"] == "all_zero_sensors")
        .all(|f| f["error"].as_str().unwrap().contains("zero")));
}

#[tokio::test(flavor = "multi_thread")]
async fn every_role_boundary_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (s, admin, sat) = setup(dir.path()).await;
    let c = client();
    let mk = |name: &str, role: &str| {
        let (c, s, admin) = (c.clone(), s.url("/api/v1/users"), admin.clone());
        let (name, role) = (name.to_string(), role.to_string());
        async move {
            let code = c
                .post(s.clone())
                .bearer_auth(admin)
                .json(&json!({"name": name, "role": role}))
                .json_value()
                .await["enrolment_code"]
                .as_str()
                .unwrap()
                .to_string();
            c.post(s.replace("/users", "/enrol"))
                .json(&json!({"code": code}))
                .json_value()
                .await["token"]
                .as_str()
                .unwrap()
                .to_string()
        }
    };
    let viewer = mk("vera", "viewer").await;
    let operator = mk("oleg", "operator").await;
    let approver = mk("anna", "approver").await;
    // No or bad credentials: 401 everywhere but /healthz.
    assert_eq!(c.get(s.url("/healthz")).status_code().await, 200);
    assert_eq!(c.get(s.url("/api/v1/satellites")).status_code().await, 401);
    assert_eq!(
        c.get(s.url("/api/v1/satellites"))
            .bearer_auth("mgo_forged")
            .status_code()
            .await,
        401
    );
    assert_eq!(
        c.get(s.url("/api/v1/satellites"))
            .header("authorization", "Basic abc")
            .status_code()
            .await,
        401
    );
    // Viewer reads, does not write.
    assert_eq!(
        c.get(s.url("/api/v1/satellites"))
            .bearer_auth(&viewer)
            .status_code()
            .await,
        200
    );
    assert_eq!(
        c.get(s.url("/api/v1/audit"))
            .bearer_auth(&viewer)
            .status_code()
            .await,
        200
    );
    let csv = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n2019-10-24T18:30:00Z,1,2,3\n";
    for (tok, want) in [(&viewer, 403), (&operator, 201)] {
        let r = c
            .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
            .bearer_auth(tok)
            .header("content-type", "text/csv")
            .body(csv);
        assert_eq!(r.status_code().await, want);
    }
    assert_eq!(
        c.post(s.url("/api/v1/stations"))
            .bearer_auth(&viewer)
            .json(&json!({"name": "x", "lat_deg": 1.0, "lon_deg": 2.0}))
            .status_code()
            .await,
        403
    );
    assert_eq!(
        c.post(s.url("/api/v1/satellites/presets/siriussat-2"))
            .bearer_auth(&viewer)
            .status_code()
            .await,
        403
    );
    // Operators and approvers do not manage users; admins do.
    for tok in [&viewer, &operator, &approver] {
        assert_eq!(
            c.post(s.url("/api/v1/users"))
                .bearer_auth(tok)
                .json(&json!({"name": "eve", "role": "admin"}))
                .status_code()
                .await,
            403
        );
        assert_eq!(
            c.get(s.url("/api/v1/users"))
                .bearer_auth(tok)
                .status_code()
                .await,
            403
        );
    }
    assert_eq!(
        c.get(s.url("/api/v1/users"))
            .bearer_auth(&admin)
            .status_code()
            .await,
        200
    );
    // The session cookie: HttpOnly, SameSite, and it stands for the token.
    let r = c
        .post(s.url("/api/v1/login"))
        .json(&json!({"token": viewer}))
        .send()
        .await
        .unwrap();
    let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"));
    let pair = cookie.split(';').next().unwrap().to_string();
    assert_eq!(
        c.get(s.url("/api/v1/me"))
            .header("cookie", &pair)
            .status_code()
            .await,
        200
    );
    assert_eq!(
        c.post(s.url("/api/v1/stations"))
            .header("cookie", &pair)
            .json(&json!({"name": "x", "lat_deg": 1.0, "lon_deg": 2.0}))
            .status_code()
            .await,
        403
    );
    // Problems are problem+json.
    let r = c.get(s.url("/api/v1/satellites")).send().await.unwrap();
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    // The OpenAPI document lists every route.
    let doc: Value = c.get(s.url("/api/v1/openapi.json")).json_value().await;
    for p in [
        "/api/v1/satellites",
        "/api/v1/satellites/{id}/passes",
        "/api/v1/runs/{id}",
        "/api/v1/passes/{id}/runs",
        "/healthz",
    ] {
        assert!(doc["paths"].get(p).is_some(), "{p} missing from OpenAPI");
    }
}
