//! Uplink packages end to end: two-person approval, refusals, concurrent sequence numbers,
//! downloads decoded back.
use crate::common::*;
use serde_json::{json, Value};

/// The world with a reconstructed 15-minute pass of its satellite; the run's id.
async fn setup(dir: &std::path::Path) -> (World, i64) {
    let mut w = World::new(dir).await;
    let (_, sim) = simulated(900.0);
    let run = w.upload_csv(sim.telemetry.to_csv()).await;
    assert_eq!(w.run_of(run).await["status"], "succeeded");
    (w, run)
}

/// The gains every test drafts with, from `run`.
fn gains(run: i64) -> Value {
    json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0})
}

/// `POST /uplinks/decode` of `bytes` as the viewer.
async fn decode(w: &World, bytes: Vec<u8>) -> (u16, Value) {
    let req =
        w.c.post(w.url("/api/v1/uplinks/decode"))
            .header("content-type", "application/octet-stream")
            .body(bytes);
    w.send(req, &w.viewer).await
}

/// `POST /uplinks/{id}/{what}` as `who`.
async fn act(w: &World, id: i64, what: &str, who: &User) -> (u16, Value) {
    w.post(&format!("/api/v1/uplinks/{id}/{what}"), who).await
}

/// A download of `id` in `format` as the operator.
async fn download(w: &World, id: i64, format: &str) -> (u16, Vec<u8>) {
    let path = format!("/api/v1/uplinks/{id}/download?format={format}");
    w.get_bytes(&path, &w.operator).await
}

/// PATCHes the satellite as the admin, which must take.
async fn patch_sat(w: &World, sat: i64, patch: Value) {
    let (status, body) = w
        .patch_json(&format!("/api/v1/satellites/{sat}"), &patch, &w.admin)
        .await;
    assert_eq!(status, 200, "{patch}: {body}");
}

/// SiriusSat-2's TLE, for a satellite on an orbit of its own.
const OTHER_TLE: &str = "1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876\n";

/// A satellite created from `doc` by the admin with [`OTHER_TLE`], and a 10-minute pass
/// simulated on that orbit (a pass whose orbit is not its TLE's is refused by the gate for its
/// residual before anything else is looked at).
async fn on_other_orbit(w: &World, doc: Value) -> (i64, String) {
    let (_, sat) = w.post_json("/api/v1/satellites", &doc, &w.admin).await;
    let sat = sat["id"].as_i64().unwrap_or_else(|| panic!("{sat}"));
    let (status, _) = w
        .send(
            w.c.post(w.url(&format!("/api/v1/satellites/{sat}/tles")))
                .body(OTHER_TLE),
            &w.admin,
        )
        .await;
    assert_eq!(status, 201);
    let (mut sc, _) = simulated(1.0);
    sc.tle = OTHER_TLE.lines().map(String::from).collect();
    sc.duration_s = 600.0;
    let sim = estimator::sim::simulate(&sc).unwrap();
    (sat, sim.telemetry.to_csv())
}

/// A two-line pass that reconstructs to a failed run.
const FAILING_CSV: &str =
    "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n2019-10-24T18:30:00Z,1,2,3\n2019-10-24T18:30:01Z,1,2,3\n";

#[tokio::test(flavor = "multi_thread")]
async fn author_is_not_approver_and_the_bytes_decode_back() {
    let dir = tempfile::tempdir().unwrap();
    let (w, run) = setup(dir.path()).await;
    let (id, u) = drafted_and_approved_by_two(&w, run).await;
    predicted_passes_over_the_station(&w).await;
    downloads_decode_back(&w, id, &u).await;
    let hex = download(&w, id, "hex").await.1;
    let package = hex::decode(String::from_utf8(hex).unwrap().trim()).unwrap();
    let (_, decoded) = decode(&w, package).await;
    assert_eq!(decoded["encoded"], u["encoded"]);
    assert!(u.get("hex").is_none() && u.get("kiss_hex").is_none());
    assert_eq!(act(&w, id, "sent", &w.operator).await.0, 200);
    assert_eq!(act(&w, id, "cancel", &w.operator).await.0, 409);
    // The audit trail names who did what.
    let (_, audit) = w.get("/api/v1/audit?limit=500", &w.viewer).await;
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
    assert_eq!(
        actions[0],
        ("uplink.create".into(), w.approver.name.clone())
    );
    assert_eq!(
        actions[1],
        ("uplink.approve".into(), w.approver2.name.clone())
    );
    assert_eq!(
        actions.iter().filter(|a| a.0 == "uplink.download").count(),
        4
    );
    assert_eq!(
        actions.last().unwrap(),
        &("uplink.sent".to_string(), w.operator.name.clone())
    );
}

/// A viewer may not draft; the first approver drafts, the second approves (the author and an
/// operator may not), and a draft is neither downloadable nor sendable. The package and its id.
async fn drafted_and_approved_by_two(w: &World, run: i64) -> (i64, Value) {
    let sat = w.sat();
    assert_eq!(w.draft_as(sat, &gains(run), &w.viewer).await.0, 403);
    let (status, u) = w.draft_as(sat, &gains(run), &w.approver).await;
    assert_eq!(status, 201);
    let id = u["id"].as_i64().unwrap();
    assert_eq!(u["state"], "draft");
    assert_eq!(u["fields"]["norad_id"], 43595);
    assert!((u["fields"]["mag_bias_nT"][0].as_f64().unwrap() - 4980.0).abs() < 100.0);
    assert!((u["fields"]["gyro_bias_dps"][0].as_f64().unwrap() - 5.94).abs() < 0.02);
    // Drafts are not for sending.
    let path = format!("/api/v1/uplinks/{id}/download");
    assert_eq!(w.get_bytes(&path, &w.operator).await.0, 409);
    assert_eq!(act(w, id, "sent", &w.operator).await.0, 409);
    // Two-person rule: the author cannot approve; an operator has no approval right; another approver can.
    let (status, body) = w.approve(id, &w.approver).await;
    assert_eq!(status, 403);
    assert!(body.to_string().contains("two-person"), "{body}");
    assert_eq!(w.approve(id, &w.operator).await.0, 403);
    let (status, body) = w.approve(id, &w.approver2).await;
    assert_eq!(status, 200);
    assert_eq!(body["approved_by"], w.approver2.name.as_str());
    assert_eq!(w.approve(id, &w.admin).await.0, 409);
    (id, u)
}

/// Pass prediction over the station, with a look-angle track.
async fn predicted_passes_over_the_station(w: &World) {
    let (_, st) = w.get("/api/v1/stations", &w.viewer).await;
    let path = format!("/api/v1/satellites/{}/predicted-passes?station={}&hours=24&from=2019-10-24T18:30:00Z&track_step_s=30", w.sat(), st["items"][0]["id"]);
    let (_, p) = w.get(&path, &w.viewer).await;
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
}

/// Every download decodes back to the same fields; a flipped bit or a cut tail is refused.
async fn downloads_decode_back(w: &World, id: i64, u: &Value) {
    for format in ["raw", "ax25", "kiss"] {
        let (_, bytes) = download(w, id, format).await;
        let (_, d) = decode(w, bytes.clone()).await;
        assert_eq!(d["fields"], u["fields"], "{format}");
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n / 2] ^= 0x10;
        let (status, body) = decode(w, bad).await;
        assert_eq!(status, 422, "{format}");
        let detail = body["detail"].as_str().unwrap().to_string();
        assert!(
            detail.contains("CRC") || detail.contains("FCS") || detail.contains("KISS"),
            "{format}: {detail}"
        );
        assert_eq!(decode(w, bytes[..n - 9].to_vec()).await.0, 422);
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn refused_packages_and_fifty_concurrent_sequence_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let (mut w, run) = setup(dir.path()).await;
    let sat = w.sat();
    // Out of bounds, half a gain pair, a run of another satellite, a failed run.
    for (body, field) in [
        (
            json!({"run_id": run, "k_omega": 1e9, "k_a": 10.0}),
            "k_omega",
        ),
        (json!({"run_id": run, "k_omega": 2e4}), "k_a"),
        (
            json!({"run_id": run, "k_omega": -1.0, "k_a": 10.0}),
            "k_omega",
        ),
        (
            json!({"run_id": 999, "k_omega": 2e4, "k_a": 10.0}),
            "run_id",
        ),
    ] {
        let (status, got) = w.draft_as(sat, &body, &w.operator).await;
        assert_eq!(status, 422, "{body}");
        assert_eq!(got["field"], field);
    }
    let failed = w.upload_csv(FAILING_CSV.into()).await;
    assert_eq!(w.run_of(failed).await["status"], "failed");
    let (status, body) = w.draft_as(sat, &gains(failed), &w.operator).await;
    assert_eq!(status, 422);
    assert!(body["detail"].as_str().unwrap().contains("failed"));
    // A satellite whose limit the bias σ exceeds.
    let strict = json!({"name": "STRICT", "norad_id": 43596, "callsign": "RS14S", "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1, "limits": {"max_mag_bias_sigma_nT": 0.5}});
    let (sid, csv) = on_other_orbit(&w, strict).await;
    let srun = w.finished_run(sid, csv).await["id"].as_i64().unwrap();
    let (status, body) = w.draft_as(sid, &gains(srun), &w.operator).await;
    assert_eq!(status, 422);
    let detail = body["detail"].clone();
    assert!(
        detail
            .as_str()
            .unwrap()
            .contains("above the satellite's limit"),
        "{detail}"
    );

    // 50 at once: 50 distinct sequence numbers, increasing with creation order.
    let url = w.url(&format!("/api/v1/satellites/{sat}/uplinks"));
    let tasks: Vec<_> = (0..50)
        .map(|_| {
            let (c, url, tok) = (w.c.clone(), url.clone(), w.operator.token.clone());
            tokio::spawn(async move {
                c.post(url)
                    .bearer_auth(tok)
                    .json(&gains(run))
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
    uniq.sort_unstable();
    uniq.dedup();
    assert_eq!(uniq.len(), 50);
}

/// A draft of the world's satellite as the operator.
async fn draft(w: &World, body: &Value) -> (u16, Value) {
    w.draft_as(w.sat(), body, &w.operator).await
}

/// A draft of the world's satellite from `run`, refused naming `field`; the refusal.
async fn refused(w: &World, run: &Value, field: &str) -> Value {
    let (status, body) = draft(w, &json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0})).await;
    assert_eq!(
        (status, body["field"].as_str()),
        (422, Some(field)),
        "{body}"
    );
    body
}

/// `GET /gains/proposal` for a run, as the operator.
async fn get_proposal(w: &World, run: i64) -> (u16, Value) {
    let path = format!("/api/v1/satellites/{}/gains/proposal?run_id={run}", w.sat());
    w.get(&path, &w.operator).await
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
    let (mut w, run) = setup(dir.path()).await;
    assert_eq!(draft(&w, &gains(run)).await.0, 201, "the baseline passes");
    limits_trip_one_check_each(&w, run).await;
    request_values_are_bounded(&w, run).await;
    let other_run = a_run_of_another_satellite(&mut w).await;
    // A failed run.
    let failed = w.finished_run(w.sat(), FAILING_CSV.into()).await;
    assert_eq!(failed["status"], "failed");
    let body = refused(&w, &failed["id"], "run_id").await;
    assert!(
        body["detail"].as_str().unwrap().contains("not succeeded"),
        "{body}"
    );
    satellites_without_an_address(&w, run).await;
    a_batch_that_did_not_converge(&w, run).await;
    a_late_bias_step_and_a_noisy_residual(&mut w).await;
    the_gain_proposal(&w, run, other_run).await;
    the_design_is_bounded(&mut w, run).await;
}

/// Limits that trip one check each (the run's σ are a few nT and 1e-3 deg/s, its bias ~5000 nT
/// and ~6 deg/s), lifted again after each.
async fn limits_trip_one_check_each(w: &World, run: i64) {
    let (sat, ok) = (w.sat(), gains(run));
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
        patch_sat(w, sat, json!({ "limits": limits })).await;
        let (status, body) = draft(w, &ok).await;
        assert_eq!(status, 422, "{limits}: {body}");
        assert_eq!(body["field"], field, "{limits}: {body}");
        assert!(
            body["detail"].as_str().unwrap().contains(needle),
            "{limits}: {body}"
        );
        patch_sat(w, sat, json!({ "limits": null })).await;
        assert_eq!(draft(w, &ok).await.0, 201, "{limits} lifted");
    }
}

/// Gains, validity and station out of bounds or unknown.
async fn request_values_are_bounded(w: &World, run: i64) {
    let station = json!({"name": "Silent", "lat_deg": 10.0, "lon_deg": 10.0, "alt_m": 0.0, "min_elevation_deg": 5.0});
    let (_, silent) = w.post_json("/api/v1/stations", &station, &w.admin).await;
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
        let (status, got) = draft(w, &body).await;
        assert_eq!(status, 422, "{body}: {got}");
        assert_eq!(got["field"], field, "{body}: {got}");
    }
}

/// A real, succeeded run of another satellite (SiriusSat-2, on its own orbit) is refused; its id.
async fn a_run_of_another_satellite(w: &mut World) -> i64 {
    let doc = json!({"name": "OTHER", "norad_id": 43596, "callsign": "RS14S", "inertia_kgm2": [[6.9e-3, 0.3e-3, 0], [0.3e-3, 6.9e-3, 0], [0, 0, 2.9e-3]], "dipole_max_Am2": 0.1});
    let (other, csv) = on_other_orbit(w, doc).await;
    let other_run = w.finished_run(other, csv).await;
    assert_eq!(other_run["status"], "succeeded", "{other_run}");
    let body = refused(w, &other_run["id"], "run_id").await;
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("not a run of satellite"),
        "{body}"
    );
    other_run["id"].as_i64().unwrap()
}

/// A satellite without a NORAD id, and one without a callsign.
async fn satellites_without_an_address(w: &World, run: i64) {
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
        let (_, s) = w.post_json("/api/v1/satellites", &doc, &w.admin).await;
        let (status, body) = w
            .draft_as(s["id"].as_i64().unwrap(), &gains(run), &w.operator)
            .await;
        assert_eq!(
            (status, body["field"].as_str()),
            (422, Some(field)),
            "{body}"
        );
    }
}

/// A batch that did not converge: the stored result says so (no honest input makes the batch
/// stop early within a test's time, so the document is edited and restored).
async fn a_batch_that_did_not_converge(w: &World, run: i64) {
    let pool = w.pool().await;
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
    let body = refused(w, &json!(run), "run_id").await;
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("did not converge"),
        "{body}"
    );
    set_converged(true).execute(&pool).await.unwrap();
    assert_eq!(draft(w, &gains(run)).await.0, 201);
}

/// A bias step of 3000 nT 5 minutes before the end of a 15-minute pass, and a residual above
/// 1.5× the noise the satellite declares (10 nT, the data has 300).
async fn a_late_bias_step_and_a_noisy_residual(w: &mut World) {
    let sat = w.sat();
    let (mut sc, _) = simulated(1.0);
    sc.duration_s = 900.0;
    sc.mag_bias_step = Some(
        serde_json::from_value(json!({"at_s": 600.0, "delta_nT": [3000.0, -2000.0, 2500.0]}))
            .unwrap(),
    );
    let csv = estimator::sim::simulate(&sc).unwrap().telemetry.to_csv();
    let stepped = w.finished_run(sat, csv).await;
    assert_eq!(stepped["status"], "succeeded", "{stepped}");
    let body = refused(w, &stepped["id"], "run_id").await;
    let reasons = body["reasons"].to_string();
    assert!(reasons.contains("last 10 minutes"), "{body}");

    patch_sat(w, sat, json!({"mag_noise_nT": 10.0})).await;
    let (_, sim) = simulated(600.0);
    let noisy = w.finished_run(sat, sim.telemetry.to_csv()).await;
    patch_sat(w, sat, json!({"mag_noise_nT": 300.0})).await;
    assert_eq!(noisy["status"], "succeeded", "{noisy}");
    let body = refused(w, &noisy["id"], "run_id").await;
    let reasons = body["reasons"].to_string();
    assert!(reasons.contains("1.5 × the magnetometer noise"), "{body}");
    // The σ over 10 nT noise are too small for the estimates to agree, too.
    assert!(reasons.contains("disagree"), "{body}");
}

/// The gain proposal: by GET, and as the gains of a draft made without them.
async fn the_gain_proposal(w: &World, run: i64, other_run: i64) {
    let (status, body) = get_proposal(w, run).await;
    assert_eq!(status, 200);
    let proposal = body["proposal"].clone();
    let (kw, ka) = (
        proposal["k_omega"].as_f64().unwrap(),
        proposal["k_a"].as_f64().unwrap(),
    );
    assert!(kw > 0.0 && ka > 0.0, "{proposal}");
    let (status, u) = draft(w, &json!({"run_id": run})).await;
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
    assert_eq!(
        get_proposal(w, other_run).await.0,
        422,
        "another satellite's run"
    );
}

/// How many packages the world's satellite has.
async fn count_drafts(w: &World) -> usize {
    let path = format!("/api/v1/satellites/{}/uplinks", w.sat());
    let (_, v) = w.get(&path, &w.operator).await;
    // An error answer is not "no packages": it fails here.
    v["items"]
        .as_array()
        .unwrap_or_else(|| panic!("not a list of packages: {v}"))
        .len()
}

/// The design is bounded: with no permit free (an instance configured with none), both ask
/// again later, 503 with Retry-After, and nothing is drafted; gains given need no design.
async fn the_design_is_bounded(w: &mut World, run: i64) {
    let db = w.s.db.clone();
    w.s = Server::in_process_with(&db, |c| c.design_permits = 0);
    let r =
        w.c.get(w.url(&format!(
            "/api/v1/satellites/{}/gains/proposal?run_id={run}",
            w.sat()
        )))
        .bearer_auth(&w.operator.token)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 503);
    assert!(r.headers().contains_key("retry-after"), "{:?}", r.headers());
    let before = count_drafts(w).await;
    let (status, body) = draft(w, &json!({"run_id": run})).await;
    assert_eq!(status, 503, "{body}");
    assert_eq!(count_drafts(w).await, before, "nothing drafted");
    assert_eq!(draft(w, &gains(run)).await.0, 201, "gains given: no design");
}

/// A pass of 15 beacons 30 s apart (as SiriusSat sends them) cannot give the attitude: its run
/// succeeds as a calibration-only result (no `run.failed`), whose reason gives the numbers and
/// whose bias is within 3σ of the truth. Its package keeps the gyro bias on board: refused
/// while no package was ever sent, then drafted with the calibration's bias and the on-board
/// gyro bias once one was, both named in the audit.
#[tokio::test(flavor = "multi_thread")]
async fn a_beacon_pass_is_calibration_only_and_its_bias_may_go_up() {
    let dir = tempfile::tempdir().unwrap();
    let (mut w, full_run) = setup(dir.path()).await;
    let mut sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../examples/tumble.json")).unwrap();
    sc.start = "2019-10-24T20:10:00Z".into();
    sc.duration_s = 420.0;
    sc.sample_s = 30.0;
    sc.seed = 21;
    let sim = estimator::sim::simulate(&sc).unwrap();
    assert_eq!(sim.telemetry.samples.len(), 15);
    let run = w.finished_run(w.sat(), sim.telemetry.to_csv()).await;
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
    let failed: i64 =
        sqlx::query_scalar("SELECT COUNT(*) FROM webhook_events WHERE kind = 'run.failed'")
            .fetch_one(&w.pool().await)
            .await
            .unwrap();
    assert_eq!(failed, 0);
    // Its plot of the field magnitude is drawn; the attitude export has nothing to give.
    let plot = format!("/api/v1/runs/{id}/plots/field_magnitude.svg");
    assert_eq!(w.get_bytes(&plot, &w.viewer).await.0, 200);
    // Nothing on board yet says which gyro bias to keep.
    let body = json!({"run_id": id, "k_omega": 2e4, "k_a": 10.0});
    let (status, e) = draft(&w, &body).await;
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
    let (status, u) = draft(&w, &gains(full_run)).await;
    assert_eq!(status, 201, "{u}");
    let full = u["id"].as_i64().unwrap();
    let on_board = u["fields"]["gyro_bias_dps"].clone();
    for (who, what) in [(&w.approver, "approve"), (&w.operator, "sent")] {
        let (status, body) = act(&w, full, what, who).await;
        assert_eq!(status, 200, "{what}: {body}");
    }
    // … and then the beacon pass's bias may follow, under the same σ limit as any bias: a
    // single beacon pass's σ (about 140 nT here) is above the default 100 nT, and within a
    // limit an admin widened to 300 nT, with the gyro bias left as it is.
    let (status, e) = draft(&w, &body).await;
    assert_eq!(
        (status, e["field"].as_str()),
        (422, Some("mag_bias_x_nT")),
        "{e}"
    );
    patch_sat(
        &w,
        w.sat(),
        json!({"limits": {"max_mag_bias_sigma_nT": 300.0}}),
    )
    .await;
    let (status, u) = draft(&w, &body).await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(u["fields"]["gyro_bias_dps"], on_board);
    for i in 0..3 {
        let sent = u["fields"]["mag_bias_nT"][i].as_f64().unwrap();
        let b = res["uplink"]["mag_bias_nT"][i].as_f64().unwrap();
        assert!((sent - b).abs() <= 0.5, "axis {i}: {sent} for {b}");
    }
    let (_, audit) = w.get("/api/v1/audit?action=uplink.create", &w.admin).await;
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
    let (w, run) = setup(dir.path()).await;
    assert_eq!(
        crc16_x25_by_hand(b"123456789"),
        0x906E,
        "the CRC's check value"
    );
    let kavkaz = json!({"name": "Kavkaz", "lat_deg": 43.7, "lon_deg": 42.7, "alt_m": 2000.0, "min_elevation_deg": 5.0, "callsign": "UA3ABC-2"});
    let (_, second) = w.post_json("/api/v1/stations", &kavkaz, &w.admin).await;
    let second = second["id"].as_i64().unwrap_or_else(|| panic!("{second}"));
    a_cancelled_draft(&w, run).await;
    an_approved_package_cancelled(&w, run).await;
    sent_from_the_default_station(&w, run).await;
    // From the second station named: its callsign and SSID are the source.
    let (status, u) = draft(
        &w,
        &json!({"run_id": run, "k_omega": 2e4, "k_a": 10.0, "station_id": second}),
    )
    .await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(u["source"], "UA3ABC-2", "{u}");
    let k = u["id"].as_i64().unwrap();
    assert_eq!(w.approve(k, &w.approver2).await.0, 200);
    let (status, kiss) = download(&w, k, "kiss").await;
    assert_eq!(status, 200);
    let frame = kiss_frame_by_hand(&kiss);
    assert_eq!(
        &frame[..7],
        &RS13S[..],
        "destination: {:02x?}",
        &frame[..14]
    );
    // U A 3 A B C shifted left, then 0x60 | SSID 2 << 1 | last.
    assert_eq!(
        &frame[7..14],
        &hex::decode("aa826682848665").unwrap()[..],
        "source: {:02x?}",
        &frame[..14]
    );
    let (_, d) = decode(&w, kiss).await;
    assert_eq!(d["source"], "UA3ABC-2", "{d}");
}

const FORMATS: [&str; 4] = ["raw", "ax25", "kiss", "hex"];

/// The address field of RS13S, SSID 0.
const RS13S: [u8; 7] = [0xa4, 0xa6, 0x62, 0x66, 0xa6, 0x40, 0x60];

/// How many downloads of `id` the audit records.
async fn audited_downloads(w: &World, id: i64) -> usize {
    let (_, v) = w
        .get("/api/v1/audit?action=uplink.download&limit=500", &w.viewer)
        .await;
    let items = v["items"].as_array().unwrap_or_else(|| panic!("{v}"));
    items
        .iter()
        .filter(|a| a["object"] == format!("uplink/{id}"))
        .count()
}

/// Every download of `id` refused with 409, its detail containing `why`.
async fn no_download(w: &World, id: i64, why: &str) {
    for format in FORMATS {
        let (status, bytes) = download(w, id, format).await;
        assert_eq!(status, 409, "{why}, {format}");
        let detail: Value = serde_json::from_slice(&bytes).unwrap();
        assert!(detail["detail"].as_str().unwrap().contains(why), "{detail}");
    }
}

/// A draft cancelled: cancelled, never approvable, never downloadable.
async fn a_cancelled_draft(w: &World, run: i64) {
    let (status, d) = draft(w, &gains(run)).await;
    assert_eq!(status, 201, "{d}");
    let d = d["id"].as_i64().unwrap();
    let (status, body) = act(w, d, "cancel", &w.operator).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["state"], "cancelled", "{body}");
    assert!(body["cancelled_at"].is_string(), "{body}");
    assert_eq!(body["downloadable"], false, "{body}");
    assert_eq!(w.approve(d, &w.approver2).await.0, 409);
    assert_eq!(act(w, d, "sent", &w.operator).await.0, 409);
    assert_eq!(act(w, d, "cancel", &w.operator).await.0, 409);
    for format in FORMATS {
        assert_eq!(
            download(w, d, format).await.0,
            409,
            "cancelled draft, {format}"
        );
    }
}

/// An approved package cancelled: downloadable before, not after, in no format.
async fn an_approved_package_cancelled(w: &World, run: i64) {
    let (status, a) = draft(w, &gains(run)).await;
    assert_eq!(status, 201, "{a}");
    let a = a["id"].as_i64().unwrap();
    let (status, body) = w.approve(a, &w.approver2).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(body["downloadable"], true, "{body}");
    assert_eq!(download(w, a, "raw").await.0, 200);
    let (status, body) = act(w, a, "cancel", &w.operator).await;
    assert_eq!(status, 200, "{body}");
    assert_eq!(
        (body["state"].as_str(), body["downloadable"].as_bool()),
        (Some("cancelled"), Some(false)),
        "{body}"
    );
    assert_eq!(
        body["approved_by"],
        w.approver2.name.as_str(),
        "the approval stays on record"
    );
    no_download(w, a, "is cancelled").await;
    assert_eq!(act(w, a, "sent", &w.operator).await.0, 409);
    assert_eq!(w.approve(a, &w.approver2).await.0, 409);
    assert_eq!(
        audited_downloads(w, a).await,
        1,
        "only the download before the cancel"
    );
}

/// An approved package from the default station (the first with a callsign: Sirius, R2ANF):
/// its frame, then sent, then never again.
async fn sent_from_the_default_station(w: &World, run: i64) {
    let (status, u) = draft(w, &gains(run)).await;
    assert_eq!(status, 201, "{u}");
    assert_eq!(
        (u["source"].as_str(), u["destination"].as_str()),
        (Some("R2ANF"), Some("RS13S")),
        "{u}"
    );
    let s = u["id"].as_i64().unwrap();
    assert_eq!(w.approve(s, &w.approver2).await.0, 200);
    let (_, raw) = download(w, s, "raw").await;
    let (_, ax25) = download(w, s, "ax25").await;
    let (_, kiss) = download(w, s, "kiss").await;
    let (_, hex_text) = download(w, s, "hex").await;
    let (dest, src) = (
        hex::decode("a4a66266a64060").unwrap(), // RS13S, SSID 0
        hex::decode("a464829c8c4061").unwrap(), // R2ANF, SSID 0, last address
    );
    assert_eq!(dest, RS13S);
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
        let (_, d) = decode(w, bytes.clone()).await;
        assert_eq!(
            (d["source"].as_str(), d["destination"].as_str()),
            (Some("R2ANF"), Some("RS13S")),
            "{d}"
        );
    }
    let (status, body) = act(w, s, "sent", &w.operator).await;
    assert_eq!(
        (status, body["state"].as_str()),
        (200, Some("sent")),
        "{body}"
    );
    assert_eq!(body["downloadable"], false, "{body}");
    no_download(w, s, "is sent").await;
    assert_eq!(
        act(w, s, "sent", &w.operator).await.0,
        409,
        "not sent twice"
    );
    assert_eq!(audited_downloads(w, s).await, 4);
}
