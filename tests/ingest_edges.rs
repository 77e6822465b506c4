//! Ingest at its edges (issue 26, "also open"): a CSV with a byte-order mark and CRLF line ends
//! reads as the same pass as plain LF; rows out of order, a repeated time and one sample over
//! `MAX_SAMPLES` are refused naming the row, with nothing stored; frames out of order are
//! sorted by their on-board time, and a frame that repeats an on-board time is kept as an
//! error frame saying so, not as a second sample.
use crate::common::*;
use serde_json::Value;

async fn pass_count(w: &World) -> usize {
    let (st, list) = w
        .get(
            &format!("/api/v1/satellites/{}/passes?limit=500", w.sat()),
            &w.admin,
        )
        .await;
    assert_eq!(st, 200, "{list}");
    list["items"].as_array().unwrap().len()
}

async fn samples_of(w: &World, pass: &Value) -> Value {
    let (st, t) = w
        .get(
            &format!("/api/v1/passes/{}/telemetry", pass["id"]),
            &w.admin,
        )
        .await;
    assert_eq!(st, 200, "{t}");
    t["samples"].clone()
}

#[tokio::test(flavor = "multi_thread")]
async fn csv_edges_read_alike_or_are_refused_by_row() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let (_, sim) = simulated(120.0);
    let csv = sim.telemetry.to_csv();
    let (st, plain) = w.upload_to(w.sat(), csv.clone(), &w.operator).await;
    assert!(st == 201 || st == 202, "{st}: {plain}");
    // The same rows as a spreadsheet on Windows writes them: BOM, CRLF.
    let windows = format!("\u{feff}{}", csv.replace('\n', "\r\n"));
    let (st, bom) = w.upload_to(w.sat(), windows, &w.operator).await;
    assert!(st == 201 || st == 202, "{st}: {bom}");
    assert_ne!(plain["id"], bom["id"], "different bytes, another pass");
    let (a, b) = (samples_of(&w, &plain).await, samples_of(&w, &bom).await);
    assert_eq!(a.as_array().unwrap().len(), 121);
    assert_eq!(a, b, "a BOM or CRLF changed what was read");
    let stored = pass_count(&w).await;

    let lines: Vec<&str> = csv.lines().collect();
    let swapped = {
        let mut l = lines.clone();
        l.swap(10, 11);
        l.join("\n") + "\n"
    };
    let repeated = {
        let mut l = lines.clone();
        l.insert(21, lines[20]);
        l.join("\n") + "\n"
    };
    // Line k of the file is row k + 1 (the header is row 1).
    for (name, body, row) in [("swapped", swapped, 12), ("repeated", repeated, 22)] {
        let (st, p) = w.upload_to(w.sat(), body, &w.operator).await;
        assert_eq!(st, 422, "{name}: {p}");
        assert_eq!(p["row"], Value::from(row), "{name}: {p}");
        assert_eq!(p["field"], "time_utc", "{name}: {p}");
        assert!(
            p["detail"]
                .as_str()
                .unwrap()
                .contains("is not after the previous row"),
            "{name}: {p}"
        );
    }

    // One row more than a pass may hold, 0.1 s apart (6 MB, under the body limit).
    let max = estimator::telemetry::MAX_SAMPLES;
    let t0 = estimator::time::parse_utc("2019-10-24T18:30:00Z").unwrap();
    let mut big = String::with_capacity((max + 2) * 40);
    big.push_str("time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n");
    for i in 0..=max {
        let t = t0 + chrono::Duration::milliseconds(100 * i as i64);
        big.push_str(&estimator::time::format_utc(&t));
        big.push_str(",20000,1000,-30000\n");
    }
    let (st, p) = w.upload_to(w.sat(), big, &w.operator).await;
    assert_eq!(st, 422, "{p}");
    assert_eq!(p["row"], Value::from(max + 2), "{p}");
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains(&format!("at most {max} samples")),
        "{p}"
    );
    assert_eq!(
        pass_count(&w).await,
        stored,
        "a refused upload stored a pass"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn frames_sort_by_onboard_time_and_a_repeat_is_an_error_frame() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    // On-board times 2019-10-24T18:30:00Z + 30, 10, 20, 20 s: out of order, one repeated.
    let t0: i64 = 1_571_941_800;
    let lines: String = [(30, 3.0), (10, 1.0), (20, 2.0), (20, 9.0)]
        .iter()
        .map(|&(dt, x)| {
            let f = magops::beacons::encode_extended_beacon(
                "RS13S",
                "R2ANF",
                [20000.0 + x, 1000.0, -30000.0],
                [2.0, -3.0, 4.0],
                (t0 + dt) as i32,
            );
            format!("{}\n", hex::encode(f))
        })
        .collect();
    let req =
        w.c.post(w.url(&format!(
            "/api/v1/satellites/{}/passes?format=ax25-hex",
            w.sat()
        )))
        .header("content-type", "application/octet-stream")
        .body(lines);
    let (st, up) = w.send(req, &w.operator).await;
    assert!(st == 201 || st == 202, "{st}: {up}");
    assert_eq!(up["samples"], 3, "{up}");
    let samples = samples_of(&w, &up).await;
    let got: Vec<(String, f64)> = samples
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["time_utc"].as_str().unwrap().to_string(),
                s["mag_nT"][0].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        got,
        vec![
            ("2019-10-24T18:30:10.000Z".to_string(), 20001.0),
            ("2019-10-24T18:30:20.000Z".to_string(), 20002.0),
            ("2019-10-24T18:30:30.000Z".to_string(), 20003.0),
        ],
        "sorted by on-board time, the first of a repeated time kept"
    );
    let (st, frames) = w
        .get(&format!("/api/v1/passes/{}/frames", up["id"]), &w.admin)
        .await;
    assert_eq!(st, 200, "{frames}");
    let frames = frames["items"].as_array().unwrap();
    assert_eq!(frames.len(), 4, "every frame is kept");
    let errors: Vec<&Value> = frames.iter().filter(|f| f["kind"] == "error").collect();
    assert_eq!(errors.len(), 1, "{frames:?}");
    assert_eq!(errors[0]["index"], 3, "{frames:?}");
    assert!(
        errors[0]["error"]
            .as_str()
            .unwrap()
            .contains("onboard time 2019-10-24T18:30:20.000Z repeats an earlier frame's"),
        "{frames:?}"
    );
}
