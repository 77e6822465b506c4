//! Running a mission through the API: stations, satellites, TLEs and users edited and deleted
//! (validated, audited, role-checked, refused where something depends on them), what is on
//! board after a package is sent, and a demo whose TLE is today's.
use crate::common::*;
use serde_json::{json, Value};

/// A list answer: an array, or a page of one.
fn items(v: &Value) -> Vec<Value> {
    v.as_array()
        .or_else(|| v["items"].as_array())
        .cloned()
        .unwrap_or_default()
}

async fn send(r: reqwest::RequestBuilder) -> (u16, Value) {
    let r = r.send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread")]
async fn stations_satellites_and_tles_are_edited_and_deleted_where_nothing_depends() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::empty(dir.path());
    a_station_is_edited_by_merge_patch_and_deleted(&w).await;
    // A satellite with a TLE and a pass: edits; limits need an admin; the NORAD id stays.
    let sat = preset(&w.c, &w.s, &w.operator.token).await;
    a_satellite_is_edited_and_keeps_its_norad_id(&w, sat).await;
    the_tle_a_run_used_stays(&w, sat).await;
    a_satellite_with_passes_stays(&w, sat).await;
    every_change_is_audited_by_its_actor(&w).await;
    w.s.drive().await;
}

/// A station: created, edited by merge patch (validated like a new one), deleted.
async fn a_station_is_edited_by_merge_patch_and_deleted(w: &World) {
    let (c, s, admin, oleg, vera) = (
        &w.c,
        &w.s,
        &w.admin.token,
        &w.operator.token,
        &w.viewer.token,
    );
    let (st, body) = send(c.post(s.url("/api/v1/stations")).bearer_auth(oleg).json(&json!({"name": "Kaliningrad", "lat_deg": 54.7, "lon_deg": 20.5, "min_elevation_deg": 10.0}))).await;
    assert_eq!(st, 201, "{body}");
    let station = body["id"].as_i64().unwrap();
    let url = s.url(&format!("/api/v1/stations/{station}"));
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(oleg)
            .json(&json!({"min_elevation_deg": 7.5, "callsign": "ua2abc-3"})),
    )
    .await;
    assert_eq!(st, 200, "{body}");
    assert_eq!(
        (
            body["min_elevation_deg"].as_f64(),
            body["callsign"].as_str(),
            body["lat_deg"].as_f64()
        ),
        (Some(7.5), Some("UA2ABC-3"), Some(54.7))
    );
    for (patch, field) in [
        (json!({"lat_deg": 91.0}), "lat_deg"),
        (json!({"callsign": "TOOLONG7"}), "callsign"),
        (json!({"colour": "red"}), ""),
        (json!({"name": "   "}), "name"),
    ] {
        let (st, body) = send(c.patch(&url).bearer_auth(oleg).json(&patch)).await;
        assert_eq!(st, 422, "{patch}: {body}");
        if !field.is_empty() {
            assert_eq!(body["field"], field, "{body}");
        }
    }
    let (st, _) = send(c.patch(&url).bearer_auth(vera).json(&json!({"alt_m": 1.0}))).await;
    assert_eq!(st, 403, "a viewer edits a station");
    let (st, _) = send(c.delete(&url).bearer_auth(oleg)).await;
    assert_eq!(st, 403, "an operator deletes a station");
    let (st, _) = send(c.delete(&url).bearer_auth(admin)).await;
    assert_eq!(st, 204);
    assert_eq!(c.get(&url).bearer_auth(vera).status_code().await, 404);
}

/// A satellite's edits: the noise figures and limits are an admin's; the NORAD id stays; the
/// inertia is validated.
async fn a_satellite_is_edited_and_keeps_its_norad_id(w: &World, sat: i64) {
    let (c, s, admin, oleg) = (&w.c, &w.s, &w.admin.token, &w.operator.token);
    let url = s.url(&format!("/api/v1/satellites/{sat}"));
    // The noise figures are an admin's (security review F3; tests/satellite_admin.rs).
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(admin)
            .json(&json!({"mag_noise_nT": 250.0, "callsign": "RS13S-1"})),
    )
    .await;
    assert_eq!(st, 200, "{body}");
    assert_eq!(body["params"]["mag_noise_nT"], 250.0);
    assert_eq!(body["callsign"], "RS13S-1");
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(oleg)
            .json(&json!({"limits": {"max_mag_bias_sigma_nT": 5000.0}})),
    )
    .await;
    assert_eq!((st, body["field"].as_str()), (403, Some("limits")));
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(admin)
            .json(&json!({"limits": {"max_mag_bias_sigma_nT": 80.0}})),
    )
    .await;
    assert_eq!(st, 200, "{body}");
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(oleg)
            .json(&json!({"norad_id": 12345})),
    )
    .await;
    assert_eq!((st, body["field"].as_str()), (409, Some("norad_id")));
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(oleg)
            .json(&json!({"inertia_kgm2": [[1.0, 0.0], [0.0, 1.0]]})),
    )
    .await;
    assert_eq!(st, 422, "{body}");
    assert!(
        body["field"].as_str().unwrap().starts_with("inertia_kgm2"),
        "{body}"
    );
    let (st, body) = send(
        c.patch(&url)
            .bearer_auth(oleg)
            .json(&json!({"inertia_kgm2": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]})),
    )
    .await;
    assert_eq!(st, 422, "a non-positive-definite inertia: {body}");
}

/// The TLE a run used stays; a spare one goes.
async fn the_tle_a_run_used_stays(w: &World, sat: i64) {
    let (c, s, oleg, vera) = (&w.c, &w.s, &w.operator.token, &w.viewer.token);
    let (_, sim) = simulated(300.0);
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(oleg)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap();
    let used = get_json(c, s, vera, &format!("/api/v1/runs/{run}")).await["tle_id"].as_i64();
    let tles = items(&get_json(c, s, vera, &format!("/api/v1/satellites/{sat}/tles")).await);
    let used = used.unwrap_or_else(|| tles[0]["id"].as_i64().unwrap());
    let (st, _) = send(
        c.delete(s.url(&format!("/api/v1/tles/{used}")))
            .bearer_auth(oleg),
    )
    .await;
    assert_eq!(st, 409, "the TLE of a run");
    let spare = "SIRIUSSAT-1\n1 43595U 98067PG  19298.76289908 +.00016989 +00000-0 +18100-3 0  9990\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869";
    let added = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/tles")))
        .bearer_auth(oleg)
        .header("content-type", "text/plain")
        .body(spare)
        .json_value()
        .await;
    let spare_id = added["ids"][0].as_i64().expect("the spare TLE is new");
    let (st, _) = send(
        c.delete(s.url(&format!("/api/v1/tles/{spare_id}")))
            .bearer_auth(oleg),
    )
    .await;
    assert_eq!(st, 204);
}

/// A satellite with passes stays; a new empty one goes.
async fn a_satellite_with_passes_stays(w: &World, sat: i64) {
    let (c, s, admin, oleg) = (&w.c, &w.s, &w.admin.token, &w.operator.token);
    let url = s.url(&format!("/api/v1/satellites/{sat}"));
    let (st, body) = send(c.delete(&url).bearer_auth(admin)).await;
    assert_eq!(st, 409);
    assert!(
        body["detail"].as_str().unwrap().contains("1 passes"),
        "{body}"
    );
    let empty = c.post(s.url("/api/v1/satellites")).bearer_auth(oleg).json(&json!({"name": "TEST", "inertia_kgm2": [[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.002]], "dipole_max_Am2": 0.1})).json_value().await["id"].as_i64().unwrap();
    let (st, _) = send(
        c.delete(s.url(&format!("/api/v1/satellites/{empty}")))
            .bearer_auth(admin),
    )
    .await;
    assert_eq!(st, 204);
}

/// Every change is in the audit, by its actor.
async fn every_change_is_audited_by_its_actor(w: &World) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    let audit = items(&get_json(c, s, admin, "/api/v1/audit?limit=500").await);
    for (action, who) in [
        ("station.edit", "oleg"),
        ("station.delete", "admin"),
        ("satellite.edit", "admin"),
        ("tle.delete", "oleg"),
        ("satellite.delete", "admin"),
    ] {
        assert!(
            audit
                .iter()
                .any(|a| a["action"] == action && a["user"] == who),
            "no {action} by {who}"
        );
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_sent_package_sets_what_is_on_board_and_roles_change() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::new(dir.path()).await;
    let sat = w.sat();
    let (_, sim) = simulated(900.0);
    let run = w.upload_csv(sim.telemetry.to_csv()).await;
    assert_eq!(w.run_of(run).await["status"], "succeeded");
    let onboard = format!("/api/v1/satellites/{sat}/onboard");
    assert!(items(&w.get(&onboard, &w.operator).await.1).is_empty());
    let body = json!({"run_id": run, "k_omega": 2.5e4, "k_a": 12.0});
    let (_, u) = w.draft_as(sat, &body, &w.operator).await;
    let id = u["id"].as_i64().unwrap();
    assert_eq!(w.approve(id, &w.approver).await.0, 200);
    assert!(
        items(&w.get(&onboard, &w.operator).await.1).is_empty(),
        "approved is not on board yet"
    );
    let sent = format!("/api/v1/uplinks/{id}/sent");
    assert_eq!(w.post(&sent, &w.operator).await.0, 200);
    let history = items(&w.get(&onboard, &w.operator).await.1);
    assert_eq!(history.len(), 1);
    assert_eq!(history[0]["uplink_id"], id);
    assert_eq!(history[0]["set_by"], w.operator.name.as_str());
    assert_eq!(history[0]["values"]["k_omega"], 25000.0);
    assert_eq!(
        history[0]["values"]["mag_bias_nT"],
        u["fields"]["mag_bias_nT"]
    );
    let (_, satellite) = w
        .get(&format!("/api/v1/satellites/{sat}"), &w.operator)
        .await;
    assert_eq!(satellite["gains"], json!({"k_omega": 25000.0, "k_a": 12.0}));
    // The next gain design weighs its proposal against the gains now on board.
    let proposal = format!("/api/v1/satellites/{sat}/gains/proposal?run_id={run}");
    let (_, design) = w.get(&proposal, &w.operator).await;
    let p = &design["proposal"];
    assert!(p["k_omega"].as_f64().unwrap() > 0.0, "{design}");
    assert_eq!(p["onboard"]["k_omega"], 25000.0, "{design}");
    assert_eq!(p["onboard"]["k_a"], 12.0, "{design}");
    assert_eq!(p["onboard"]["starts"], p["starts"], "{design}");
    // Roles: an admin changes another's role (not its own), audited.
    let oleg_id = w.get("/api/v1/me", &w.operator).await.1["id"]
        .as_i64()
        .unwrap();
    let admin_id = w.get("/api/v1/me", &w.admin).await.1["id"]
        .as_i64()
        .unwrap();
    let role = |r: &str| json!({ "role": r });
    let oleg_path = format!("/api/v1/users/{oleg_id}");
    let admin_path = format!("/api/v1/users/{admin_id}");
    assert_eq!(
        w.patch_json(&oleg_path, &role("viewer"), &w.admin).await.0,
        204
    );
    assert_eq!(w.get("/api/v1/me", &w.operator).await.1["role"], "viewer");
    assert_eq!(
        w.patch_json(&admin_path, &role("viewer"), &w.admin).await.0,
        409
    );
    assert_eq!(
        w.patch_json(&oleg_path, &role("pilot"), &w.admin).await.0,
        422
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn the_demo_satellite_has_a_tle_of_today_and_passes_ahead() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("demo.db");
    let pool = crate::common::pool(&db).await;
    let admin = magops::demo::seed(&pool, 90)
        .await
        .unwrap()
        .expect("seeded");
    pool.close().await;
    let mut s = Server::in_process(&db, None);
    let c = client();
    let tles = items(&get_json(&c, &s, &admin, "/api/v1/satellites/1/tles").await);
    let epoch =
        chrono::DateTime::parse_from_rfc3339(tles[0]["epoch_utc"].as_str().unwrap()).unwrap();
    assert_eq!(epoch.date_naive(), chrono::Utc::now().date_naive());
    let next = get_json(
        &c,
        &s,
        &admin,
        "/api/v1/satellites/1/predicted-passes?station=1&hours=24",
    )
    .await;
    assert!(!next["passes"].as_array().unwrap().is_empty(), "{next}");
    // Its pass reconstructs as well as the 2019 one did.
    s.drive().await;
    let r = get_json(&c, &s, &admin, "/api/v1/runs/1").await;
    assert_eq!(r["status"], "succeeded", "{r}");
}

/// CelesTrak OMM JSON on the TLE route: the element set the satellite already has (written as
/// OMM by the `sgp4` crate) comes back as a TLE with the very same elements (its text may
/// differ: `+` signs and leading zeros are the provider's style), a newer one is added, and a
/// broken one is refused naming the element and keyword.
#[tokio::test(flavor = "multi_thread")]
async fn omm_json_is_taken_as_tles() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let (c, s, oleg) = (&w.c, &w.s, &w.operator.token);
    let sat = preset(c, s, oleg).await;
    let stored =
        items(&get_json(c, s, oleg, &format!("/api/v1/satellites/{sat}/tles")).await)[0].clone();
    let (l1, l2) = (
        stored["line1"].as_str().unwrap(),
        stored["line2"].as_str().unwrap(),
    );
    let elements =
        sgp4::Elements::from_tle(Some("SIRIUSSAT-1".into()), l1.as_bytes(), l2.as_bytes()).unwrap();
    let same = serde_json::to_value(&elements).unwrap();
    let mut newer = same.clone();
    newer["EPOCH"] = json!("2019-10-25T18:18:34.480512");
    let url = s.url(&format!("/api/v1/satellites/{sat}/tles"));
    let (st, body) = send(c.post(&url).bearer_auth(oleg).json(&json!([same, newer]))).await;
    assert_eq!(st, 201, "{body}");
    assert_eq!(body["received"].as_u64(), Some(2), "{body}");
    let tles = items(&get_json(c, s, oleg, &format!("/api/v1/satellites/{sat}/tles")).await);
    assert!(
        tles.iter().any(|t| t["epoch_utc"]
            .as_str()
            .unwrap()
            .starts_with("2019-10-25T18:18:34")),
        "{tles:?}"
    );
    let first = body["ids"][0].as_i64().unwrap();
    let row = tles.iter().find(|t| t["id"] == first).unwrap();
    let (r1, r2) = (
        row["line1"].as_str().unwrap(),
        row["line2"].as_str().unwrap(),
    );
    let mut again = sgp4::Elements::from_tle(None, r1.as_bytes(), r2.as_bytes()).unwrap();
    again.object_name = elements.object_name.clone();
    assert_eq!(again, elements, "{r1} / {r2}");
    let mut broken = same.clone();
    broken["MEAN_MOTION"] = json!("fast");
    let (st, body) = send(c.post(&url).bearer_auth(oleg).json(&json!([newer, broken]))).await;
    assert_eq!(st, 422, "{body}");
    assert_eq!(body["field"], "[1].MEAN_MOTION", "{body}");
    let mut other = same.clone();
    other["NORAD_CAT_ID"] = json!(25544);
    let (st, body) = send(c.post(&url).bearer_auth(oleg).json(&other)).await;
    assert_eq!(st, 422, "another satellite's elements: {body}");
}
