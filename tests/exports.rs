//! Run summary and series, the exports (series CSV, result file, CCSDS AEM) and the 304s of
//! finished runs and their plots; the AEM read back by an independent CCSDS reader.
use crate::common::*;
use serde_json::Value;

/// The world with one succeeded run of a simulated pass, uploaded by the admin, whose
/// telemetry has an extra column with commas in it. Returns the world and the run.
async fn with_run(dir: &std::path::Path) -> (World, Value) {
    let mut w = World::new(dir).await;
    let (_, sim) = simulated(600.0);
    let mut t = sim.telemetry.clone();
    t.extra_columns = vec!["note".into()];
    for (i, x) in t.samples.iter_mut().enumerate() {
        x.extra = vec![format!("mode {i}, \"safe\", ok")];
    }
    let (status, up) = w.upload_to(w.sat(), t.to_csv(), &w.admin).await;
    assert_eq!(status, 201);
    let run = w.run_of(up["run_id"].as_i64().unwrap()).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    (w, run)
}

#[tokio::test(flavor = "multi_thread")]
async fn summary_series_csv_and_exports() {
    let dir = tempfile::tempdir().unwrap();
    let (w, run) = with_run(dir.path()).await;
    let id = run["id"].as_i64().unwrap();
    // The summary has everything but the series.
    assert!(run["result"].get("series").is_none(), "{}", run["result"]);
    assert!(run["result"]["batch"]["mag_bias_nT"].is_array());
    // The series as JSON.
    let (_, series) = w.get(&format!("/api/v1/runs/{id}/series"), &w.admin).await;
    let n = series["time_utc"].as_array().unwrap().len();
    assert_eq!(n, 601);
    assert_eq!(series["batch_q"].as_array().unwrap().len(), n);
    the_series_as_csv(&w, id, &series).await;
    the_telemetry_export_keeps_cells_whole(&w, &run, n).await;
    the_result_file_and_the_summary(&w, &run, &series).await;
    the_aem(&w, id, &series).await;
}

/// The series as CSV: a header and one row per sample, every row as wide as the header; by
/// `Accept` or `?format=csv`.
async fn the_series_as_csv(w: &World, id: i64, series: &Value) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let n = series["time_utc"].as_array().unwrap().len();
    // And as CSV: a header and one row per sample, every row as wide as the header.
    let r = c
        .get(s.url(&format!("/api/v1/runs/{id}/series")))
        .bearer_auth(admin)
        .header("accept", "text/csv")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/csv"));
    let text = r.text().await.unwrap();
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header = rd.headers().unwrap().clone();
    assert_eq!(&header[0], "time_utc");
    assert_eq!(&header[4], "batch_q4_orbital_to_body");
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), n);
    let q0: Vec<f64> = (1..5).map(|i| rows[0][i].parse().unwrap()).collect();
    for (i, want) in series["batch_q"][0].as_array().unwrap().iter().enumerate() {
        assert_eq!(q0[i], want.as_f64().unwrap());
    }
    // `?format=csv` is the same CSV (for links); another format is a 400 naming the field.
    let r = c
        .get(s.url(&format!("/api/v1/runs/{id}/series?format=csv")))
        .bearer_auth(admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.text().await.unwrap(), text);
    let bad = c
        .get(s.url(&format!("/api/v1/runs/{id}/series?format=xml")))
        .bearer_auth(admin)
        .json_value()
        .await;
    assert_eq!(bad["status"], 400);
    assert!(bad.to_string().contains("format"), "{bad}");
}

/// The telemetry export keeps a cell with commas and quotes as one cell.
async fn the_telemetry_export_keeps_cells_whole(w: &World, run: &Value, n: usize) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let r = c
        .get(s.url(&format!(
            "/api/v1/passes/{}/telemetry?format=csv",
            run["pass_id"]
        )))
        .bearer_auth(admin)
        .send()
        .await
        .unwrap();
    let text = r.text().await.unwrap();
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header = rd.headers().unwrap().clone();
    let note = header
        .iter()
        .position(|h| h == "note")
        .expect("the note column");
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), n);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    assert_eq!(&rows[7][note], "mode 7, \"safe\", ok");
}

/// The result file: the whole document, as a download; the summary stored apart.
async fn the_result_file_and_the_summary(w: &World, run: &Value, series: &Value) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let id = run["id"].as_i64().unwrap();
    let r = c
        .get(s.url(&format!("/api/v1/runs/{id}/result.json")))
        .bearer_auth(admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(
        r.headers()["content-disposition"],
        format!("attachment; filename=\"run-{id}-result.json\"").as_str()
    );
    let doc: Value = r.json().await.unwrap();
    assert_eq!(&doc["series"], series);
    assert_eq!(doc["batch"], run["result"]["batch"]);
    // The summary is stored apart when the run succeeds; a run stored before summaries were
    // gets the same one, split from its document on the first read and kept.
    let mut whole = doc.clone();
    whole.as_object_mut().unwrap().remove("series");
    assert_eq!(run["result"], whole);
    let pool = crate::common::pool(&s.db).await;
    sqlx::query("UPDATE runs SET summary = NULL WHERE id = $1")
        .bind(id)
        .execute(&pool)
        .await
        .unwrap();
    let again = get_json(c, s, admin, &format!("/api/v1/runs/{id}")).await;
    assert_eq!(again["result"], run["result"]);
    let kept: Option<String> = sqlx::query_scalar("SELECT summary FROM runs WHERE id = $1")
        .bind(id)
        .fetch_one(&pool)
        .await
        .unwrap();
    assert!(kept.is_some(), "the summary is kept after the first read");
}

/// The AEM: the frames, one data line per sample, the quaternion RTN → body scalar last.
async fn the_aem(w: &World, id: i64, series: &Value) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let n = series["time_utc"].as_array().unwrap().len();
    let r = c
        .get(s.url(&format!("/api/v1/runs/{id}/attitude.aem")))
        .bearer_auth(admin)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let aem = r.text().await.unwrap();
    for line in [
        "CCSDS_AEM_VERS       = 1.0",
        "ORIGINATOR           = MAGOPS",
        "OBJECT_NAME          = SIRIUSSAT-1",
        "OBJECT_ID            = 43595",
        "REF_FRAME_A          = RTN",
        "REF_FRAME_B          = SC_BODY_1",
        "ATTITUDE_DIR         = A2B",
        "QUATERNION_TYPE      = LAST",
    ] {
        assert!(aem.lines().any(|l| l == line), "{line} missing:\n{aem}");
    }
    let data: Vec<&str> = aem
        .split("DATA_START\n")
        .nth(1)
        .unwrap()
        .lines()
        .take_while(|l| *l != "DATA_STOP")
        .collect();
    assert_eq!(data.len(), n);
    let q: Vec<f64> = series["batch_q"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let want = magops::exports::aem::rtn_to_body(&[q[0], q[1], q[2], q[3]]);
    let got: Vec<f64> = data[0]
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    for i in 0..4 {
        assert!((got[i] - want[i]).abs() < 1e-11, "{got:?} vs {want:?}");
    }
}

/// A header value as text.
fn header(r: &reqwest::Response, name: &str) -> String {
    r.headers()[name].to_str().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread")]
async fn finished_runs_and_plots_answer_if_none_match_with_304() {
    let dir = tempfile::tempdir().unwrap();
    let (w, run) = with_run(dir.path()).await;
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let id = run["id"].as_i64().unwrap();
    for path in [
        format!("/api/v1/runs/{id}"),
        format!("/api/v1/runs/{id}/series"),
        format!("/api/v1/runs/{id}/result.json"),
        format!("/api/v1/runs/{id}/attitude.aem"),
        format!("/api/v1/runs/{id}/plots/quaternion.svg"),
        format!("/api/v1/runs/{id}/plots/ekf_bias.svg?from_s=60&to_s=300"),
    ] {
        let first = c.get(s.url(&path)).bearer_auth(admin).send().await.unwrap();
        assert_eq!(first.status(), 200, "{path}");
        let tag = header(&first, "etag");
        assert!(
            tag.starts_with('"') && tag.ends_with('"'),
            "{path}: strong tag {tag}"
        );
        let body = first.bytes().await.unwrap();
        let again = c
            .get(s.url(&path))
            .bearer_auth(admin)
            .header("if-none-match", &tag)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), 304, "{path}");
        assert_eq!(header(&again, "etag"), tag);
        assert!(again.bytes().await.unwrap().is_empty());
        // Another tag, or none: the whole body again, the same bytes (a cached plot too).
        let other = c
            .get(s.url(&path))
            .bearer_auth(admin)
            .header("if-none-match", "\"something-else\"")
            .send()
            .await
            .unwrap();
        assert_eq!(other.status(), 200, "{path}");
        assert_eq!(header(&other, "etag"), tag);
        assert_eq!(other.bytes().await.unwrap(), body, "{path}");
    }
    // The CSV series is another representation, with another tag.
    let json_tag = header(
        &c.get(s.url(&format!("/api/v1/runs/{id}/series")))
            .bearer_auth(admin)
            .send()
            .await
            .unwrap(),
        "etag",
    );
    let csv = c
        .get(s.url(&format!("/api/v1/runs/{id}/series")))
        .bearer_auth(admin)
        .header("accept", "text/csv")
        .header("if-none-match", &json_tag)
        .send()
        .await
        .unwrap();
    assert_eq!(csv.status(), 200);
    assert_ne!(header(&csv, "etag"), json_tag);
}

#[tokio::test(flavor = "multi_thread")]
async fn exports_of_an_unfinished_or_missing_run_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    for path in ["series", "attitude.aem", "result.json"] {
        let r = c
            .get(s.url(&format!("/api/v1/runs/999/{path}")))
            .bearer_auth(admin)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 404, "{path}");
        assert_eq!(r.headers()["content-type"], "application/problem+json");
    }
}

/// The AEM that MagOps writes for a fixed input (the simulated tumble's true attitude, every
/// 10th sample of its first 120 s), read back by ccsds-ndm, an independent Python CCSDS reader:
/// `tests/data/aem/ccsds-ndm.json` is `tests/tools/read_aem.py tests/data/aem/magops.aem`
/// (command and pip install in `tests/data/aem/README.md`). The writer's output for the input
/// must equal the committed file, and the reader's values must be the quaternions the writer
/// meant (RTN → body, scalar `QC` last), the frames, direction and times.
#[test]
fn val_aem_read_back_by_ccsds_ndm() {
    let (_, sim) = simulated(120.0);
    let picked: Vec<_> = sim.truth.iter().step_by(10).collect();
    let times: Vec<String> = picked
        .iter()
        .map(|t| {
            estimator::time::format_utc(
                &(sim.telemetry.samples[0].time
                    + chrono::Duration::milliseconds((t.t_s * 1e3).round() as i64)),
            )
        })
        .collect();
    let q: Vec<[f64; 4]> = picked.iter().map(|t| t.q).collect();
    let aem = magops::exports::aem::write(&magops::exports::aem::AemInput {
        object_name: "SiriusSat-1",
        object_id: "43595".into(),
        creation_utc: "2024-06-01T00:00:00Z",
        times_utc: &times,
        q_orbital_to_body: &q,
        comments: vec!["val_aem fixed input: simulated tumble, true attitude".into()],
    })
    .unwrap();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/aem");
    if let Ok(out) = std::env::var("MAGOPS_WRITE_AEM") {
        std::fs::write(&out, &aem).unwrap();
    }
    let committed = std::fs::read_to_string(dir.join("magops.aem")).unwrap();
    assert_eq!(
        aem, committed,
        "the writer's output changed: regenerate (README)"
    );
    let read: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("ccsds-ndm.json")).unwrap())
            .unwrap();
    let meta = &read["metadata"];
    assert_eq!(meta["REF_FRAME_A"], "RTN");
    assert_eq!(meta["REF_FRAME_B"], "SC_BODY_1");
    assert_eq!(meta["ATTITUDE_DIR"], "A2B");
    assert_eq!(meta["TIME_SYSTEM"], "UTC");
    assert_eq!(meta["ATTITUDE_TYPE"], "QUATERNION");
    assert_eq!(meta["QUATERNION_TYPE"], "LAST");
    assert_eq!(meta["OBJECT_ID"], "43595");
    assert_eq!(meta["CENTER_NAME"], "EARTH");
    let rows = read["data"].as_array().unwrap();
    assert_eq!(rows.len(), times.len());
    for ((row, t), q) in rows.iter().zip(&times).zip(&q) {
        assert_eq!(row["epoch"].as_str().unwrap(), t.trim_end_matches('Z'));
        let want = magops::exports::aem::rtn_to_body(q);
        for (i, k) in ["Q1", "Q2", "Q3", "QC"].iter().enumerate() {
            let got = row[k].as_f64().unwrap();
            assert!(
                (got - want[i]).abs() < 1e-11,
                "{t} {k}: {got} vs {}",
                want[i]
            );
        }
    }
}
