//! Satellite data that the gates take as given (security review F3, F16, F6, F15, F11, F12;
//! issue 26 gap 4): who may set a satellite's uplink limits, noise figures and on-board gains,
//! that each change is audited and shown; unique callsigns; names without control characters;
//! the AEM as the finished run's document; CSV cells that no spreadsheet runs; OMM parsed by
//! streaming within a bounded multiple of the body; bulk TLEs in bounded transactions. Every
//! test here fails on main at 735583b (each says how).
mod common;
use common::*;
use serde_json::{json, Value};

const INERTIA: [[f64; 3]; 3] = [
    [6.9e-3, 0.3e-3, 0.0],
    [0.3e-3, 6.9e-3, 0.0],
    [0.0, 0.0, 2.9e-3],
];

/// A satellite document with `extra` members merged in (no NORAD id unless one is given: the
/// NORAD id is unique too).
fn sat_doc(name: &str, callsign: &str, extra: Value) -> Value {
    let mut doc =
        json!({"name": name, "callsign": callsign, "inertia_kgm2": INERTIA, "dipole_max_Am2": 0.1});
    for (k, v) in extra.as_object().unwrap() {
        doc[k] = v.clone();
    }
    doc
}

async fn send(r: reqwest::RequestBuilder) -> (u16, Value) {
    let r = r.send().await.unwrap();
    let st = r.status().as_u16();
    let text = r.text().await.unwrap();
    (
        st,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// The audit entries of an action on an object, newest first.
async fn audits(w: &World, action: &str, object: &str) -> Vec<Value> {
    let path = format!("/api/v1/audit?action={action}&object={object}");
    let (_, page) = w.get(&path, &w.admin).await;
    page["items"].as_array().cloned().unwrap_or_default()
}

/// F3/F16 and issue 26 gap 4: below admin, no satellite is created with limits, noise figures
/// or on-board gains of its own, and none of them is patched; an admin can, every change is
/// audited old → new, and the satellite document shows them. On 735583b an operator's create
/// with `limits` answered 201, a PATCH of `mag_noise_nT` or of `gains` 200, `gains` took any
/// JSON, and `GET /satellites/{id}` had no `limits`.
#[tokio::test(flavor = "multi_thread")]
async fn only_an_admin_sets_limits_noise_and_onboard_gains() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let twin = an_operator_creates_nothing_guarded(&w).await;
    an_operator_patches_nothing_guarded(&w, twin).await;
    gains_are_a_typed_document(&w, twin).await;
    an_admins_edit_is_audited_old_to_new(&w, twin).await;
    an_admin_creates_with_limits_of_its_own(&w).await;
}

/// Creation by an operator: each admin-only member refused, naming it, nothing stored; the
/// defaults spelled out are an operator's. The satellite so created.
async fn an_operator_creates_nothing_guarded(w: &World) -> i64 {
    for (extra, field) in [
        (
            json!({"limits": {"max_k_omega": 1e30, "max_k_a": 1e30}}),
            "limits",
        ),
        (json!({"limits": {"max_mag_bias_sigma_nT": 1e9}}), "limits"),
        (json!({"mag_noise_nT": 1e6}), "mag_noise_nT"),
        (json!({"gyro_noise_dps": 50.0}), "gyro_noise_dps"),
        (json!({"gains": {"k_omega": 1e29, "k_a": 1e29}}), "gains"),
    ] {
        let doc = sat_doc("TWIN", "RS99S", extra.clone());
        let (st, body) = w.post_json("/api/v1/satellites", &doc, &w.operator).await;
        assert_eq!(
            (st, body["field"].as_str()),
            (403, Some(field)),
            "{extra}: {body}"
        );
    }
    let (_, all) = w.get("/api/v1/satellites", &w.admin).await;
    assert_eq!(all["items"].as_array().unwrap().len(), 0, "nothing stored");
    // The defaults spelled out are an operator's (a client sending the whole document).
    let doc = sat_doc(
        "TWIN",
        "RS99S",
        json!({"mag_noise_nT": 300.0, "gyro_noise_dps": 0.1, "limits": {}, "gains": null}),
    );
    let (st, body) = w.post_json("/api/v1/satellites", &doc, &w.operator).await;
    assert_eq!(st, 201, "{body}");
    // The document shows the limits in force and the noise figures.
    assert_eq!(body["limits"]["max_k_omega"], 1e6, "{body}");
    assert_eq!(body["limits"]["max_mag_bias_sigma_nT"], 100.0, "{body}");
    assert_eq!(body["limits_default"], true, "{body}");
    assert_eq!(body["params"]["mag_noise_nT"], 300.0, "{body}");
    assert_eq!(body["gains"], Value::Null, "{body}");
    body["id"].as_i64().unwrap()
}

/// PATCH by an operator: every admin-only member refused, naming it, nothing changed; what an
/// operator may edit still goes.
async fn an_operator_patches_nothing_guarded(w: &World, twin: i64) {
    let one = format!("/api/v1/satellites/{twin}");
    for (patch, field) in [
        (json!({"mag_noise_nT": 2000.0}), "mag_noise_nT"),
        (
            json!({"gyro_noise_dps": 1.0, "name": "X"}),
            "gyro_noise_dps",
        ),
        (json!({"gains": {"k_omega": 1.0, "k_a": 1.0}}), "gains"),
        (json!({"limits": {"max_k_a": 1e9}}), "limits"),
    ] {
        let (st, body) = w.patch_json(&one, &patch, &w.operator).await;
        assert_eq!(
            (st, body["field"].as_str()),
            (403, Some(field)),
            "{patch}: {body}"
        );
    }
    let (_, now) = w.get(&one, &w.operator).await;
    assert_eq!(
        (now["name"].as_str(), now["params"]["mag_noise_nT"].as_f64()),
        (Some("TWIN"), Some(300.0))
    );
    // What an operator may edit still goes, and leaves the guarded values as they are.
    let rename = json!({"name": "TWIN-B", "mag_noise_nT": 300.0});
    let (st, body) = w.patch_json(&one, &rename, &w.operator).await;
    assert_eq!(st, 200, "{body}");
}

/// Gains are a typed document: not any JSON, positive and finite.
async fn gains_are_a_typed_document(w: &World, twin: i64) {
    let mut deep = json!(1);
    for _ in 0..100 {
        deep = json!({ "a": deep });
    }
    for (gains, field) in [
        (json!({"k_omega": 1.0, "k_a": 1.0, "nested": deep}), "gains"),
        (json!({"k_omega": -1.0, "k_a": 1.0}), "gains.k_omega"),
        (json!({"k_omega": 1.0, "k_a": 0.0}), "gains.k_a"),
        (json!({"k_omega": 1.0}), "gains"),
        (json!("fast"), "gains"),
    ] {
        let path = format!("/api/v1/satellites/{twin}");
        let (st, body) = w
            .patch_json(&path, &json!({ "gains": gains }), &w.admin)
            .await;
        assert_eq!(st, 422, "{gains}: {body}");
        assert!(
            body["field"].as_str().unwrap_or("").starts_with(field),
            "{gains}: {body}"
        );
    }
}

/// An admin can; the document shows it; the audit says who and old → new.
async fn an_admins_edit_is_audited_old_to_new(w: &World, twin: i64) {
    let patch = json!({"mag_noise_nT": 250.0, "gains": {"k_omega": 2e4, "k_a": 10.0}, "limits": {"max_k_omega": 5e4}});
    let (st, body) = w
        .patch_json(&format!("/api/v1/satellites/{twin}"), &patch, &w.admin)
        .await;
    assert_eq!(st, 200, "{body}");
    assert_eq!(body["params"]["mag_noise_nT"], 250.0, "{body}");
    assert_eq!(
        body["gains"],
        json!({"k_omega": 2e4, "k_a": 10.0}),
        "{body}"
    );
    assert_eq!(
        (
            body["limits"]["max_k_omega"].as_f64(),
            body["limits_default"].as_bool()
        ),
        (Some(5e4), Some(false)),
        "{body}"
    );
    let edits = audits(w, "satellite.edit", &format!("satellite/{twin}")).await;
    let last = &edits[0];
    assert_eq!(last["user"], w.admin.name.as_str(), "{last}");
    let detail = last["detail"].as_str().unwrap();
    for part in [
        "mag_noise_nT: 300.0 → 250.0",
        "limits.max_k_omega: 1000000.0 → 50000.0",
        "gains: null → {",
        r#""k_omega":20000.0"#,
        r#""k_a":10.0"#,
    ] {
        assert!(detail.contains(part), "{part} in {detail}");
    }
    // The operator's rename changed no guarded value, and its entry says none.
    assert!(
        !edits[1]["detail"].as_str().unwrap().contains('→'),
        "{}",
        edits[1]
    );
}

/// An admin may create with limits of its own; the creation audit lists them; removing them is
/// a change too, refused to an operator.
async fn an_admin_creates_with_limits_of_its_own(w: &World) {
    let doc = sat_doc(
        "STRICT",
        "RS98S",
        json!({"limits": {"max_mag_bias_sigma_nT": 0.5}, "mag_noise_nT": 150.0}),
    );
    let (st, body) = w.post_json("/api/v1/satellites", &doc, &w.admin).await;
    assert_eq!(st, 201, "{body}");
    let strict = body["id"].as_i64().unwrap();
    let created = audits(w, "satellite.create", &format!("satellite/{strict}")).await;
    let detail = created[0]["detail"].as_str().unwrap();
    assert!(
        detail.contains("limits.max_mag_bias_sigma_nT: 100.0 → 0.5")
            && detail.contains("mag_noise_nT: 300.0 → 150.0"),
        "{detail}"
    );
    let path = format!("/api/v1/satellites/{strict}");
    let (st, body) = w
        .patch_json(&path, &json!({"limits": null}), &w.operator)
        .await;
    assert_eq!(
        (st, body["field"].as_str()),
        (403, Some("limits")),
        "{body}"
    );
}

/// F3: satellites may not share a callsign (a package goes to the callsign). On 735583b a
/// second satellite with the real one's callsign was created (201).
#[tokio::test(flavor = "multi_thread")]
async fn callsigns_are_unique_among_satellites() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let (s, c, admin, oleg) = (&w.s, &w.c, &w.admin.token, &w.operator.token);
    let real = preset(c, s, oleg).await; // SIRIUSSAT-1, RS13S
    let url = s.url("/api/v1/satellites");
    for call in ["RS13S", "rs13s", " RS13S "] {
        let (st, body) = send(c.post(&url).bearer_auth(admin).json(&sat_doc(
            "TWIN",
            call,
            json!({}),
        )))
        .await;
        assert_eq!(
            (st, body["field"].as_str()),
            (409, Some("callsign")),
            "{call}: {body}"
        );
        assert_eq!(body["existing_id"], real, "{body}");
    }
    // The preset twice is the same satellite twice: its NORAD id (checked before its
    // callsign) is named.
    let (st, body) = send(
        c.post(s.url("/api/v1/satellites/presets/siriussat-1"))
            .bearer_auth(oleg),
    )
    .await;
    assert_eq!(
        (st, body["field"].as_str()),
        (409, Some("norad_id")),
        "{body}"
    );
    assert_eq!(body["existing_id"], real, "{body}");
    // Another SSID is another address.
    let (st, body) = send(c.post(&url).bearer_auth(oleg).json(&sat_doc(
        "TWIN",
        "RS13S-1",
        json!({}),
    )))
    .await;
    assert_eq!(st, 201, "{body}");
    let twin = body["id"].as_i64().unwrap();
    let one = s.url(&format!("/api/v1/satellites/{twin}"));
    let (st, body) = send(
        c.patch(&one)
            .bearer_auth(oleg)
            .json(&json!({"callsign": "RS13S"})),
    )
    .await;
    assert_eq!(
        (st, body["field"].as_str()),
        (409, Some("callsign")),
        "{body}"
    );
    // Its own callsign again, and no callsign, are fine.
    let (st, body) = send(
        c.patch(&one)
            .bearer_auth(oleg)
            .json(&json!({"callsign": "rs13s-1", "name": "TWIN-1"})),
    )
    .await;
    assert_eq!(st, 200, "{body}");
    let (st, body) = send(
        c.patch(&one)
            .bearer_auth(oleg)
            .json(&json!({"callsign": null})),
    )
    .await;
    assert_eq!((st, body["callsign"].clone()), (200, Value::Null), "{body}");
    let satellites = get_json(c, s, admin, "/api/v1/satellites").await;
    let calls: Vec<&Value> = satellites["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| &x["callsign"])
        .collect();
    assert_eq!(
        calls.iter().filter(|c| **c == "RS13S").count(),
        1,
        "{calls:?}"
    );
}

/// Issue 24 item 4: a NORAD id that another satellite has is a 409 in words naming the id and
/// that satellite, its `field` and `existing_id` set, on create and on edit (the old answer was
/// the database's "a satellite with this NORAD id already exists", naming neither).
#[tokio::test(flavor = "multi_thread")]
async fn a_duplicate_norad_id_names_the_satellite_that_has_it() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let (s, c, oleg) = (&w.s, &w.c, &w.operator.token);
    let real = preset(c, s, oleg).await; // SIRIUSSAT-1, NORAD 43595
    let url = s.url("/api/v1/satellites");
    let (st, body) = send(c.post(&url).bearer_auth(oleg).json(&sat_doc(
        "TWIN",
        "TW1N",
        json!({"norad_id": 43595}),
    )))
    .await;
    assert_eq!(st, 409, "{body}");
    assert_eq!(
        body["detail"],
        format!("a satellite with NORAD id 43595 exists already (id {real})"),
        "{body}"
    );
    assert_eq!(
        (body["field"].as_str(), body["existing_id"].as_i64()),
        (Some("norad_id"), Some(real)),
        "{body}"
    );
    // Another id is fine; patching it onto the real one's id is the same 409.
    let (st, body) = send(c.post(&url).bearer_auth(oleg).json(&sat_doc(
        "TWIN",
        "TW1N",
        json!({"norad_id": 99001}),
    )))
    .await;
    assert_eq!(st, 201, "{body}");
    let twin = body["id"].as_i64().unwrap();
    let one = s.url(&format!("/api/v1/satellites/{twin}"));
    let (st, body) = send(
        c.patch(&one)
            .bearer_auth(oleg)
            .json(&json!({"norad_id": 43595})),
    )
    .await;
    assert_eq!(st, 409, "{body}");
    assert_eq!(
        body["detail"],
        format!("a satellite with NORAD id 43595 exists already (id {real})"),
        "{body}"
    );
    // Its own id again is no conflict.
    let (st, body) = send(
        c.patch(&one)
            .bearer_auth(oleg)
            .json(&json!({"norad_id": 99001, "name": "TWIN-2"})),
    )
    .await;
    assert_eq!(st, 200, "{body}");
}

/// The migration copes with a database that already holds two satellites with one callsign
/// (it neither fails nor changes them), and from then on no third is made, nor is another
/// satellite renamed to it; the two can still be edited otherwise. The database at 0014 is
/// made by taking 0015 back out of a migrated one.
#[tokio::test(flavor = "multi_thread")]
async fn the_migration_keeps_existing_duplicate_callsigns_and_stops_new_ones() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("m.db");
    let admin = token(&db, "root", "admin");
    let pool = pool(&db).await;
    let undo = if magops::db::is_postgres(&pool) {
        "DROP TRIGGER satellites_callsign_unique ON satellites; DROP FUNCTION satellites_callsign_unique();"
    } else {
        "DROP TRIGGER satellites_callsign_unique_insert; DROP TRIGGER satellites_callsign_unique_update;"
    };
    for q in undo.split_inclusive(';') {
        sqlx::query(q).execute(&pool).await.unwrap();
    }
    sqlx::query("DELETE FROM _sqlx_migrations WHERE version = 15")
        .execute(&pool)
        .await
        .unwrap();
    for name in ["OLD-A", "OLD-B"] {
        sqlx::query("INSERT INTO satellites (name, callsign, params, created_at) VALUES ($1, 'RS13S', $2, '2024-01-01T00:00:00.000Z')")
            .bind(name)
            .bind(json!({"name": name, "inertia_kgm2": INERTIA, "dipole_max_Am2": 0.1}).to_string())
            .execute(&pool)
            .await
            .unwrap();
    }
    pool.close().await;
    // Migrated again (0015 applies over the duplicates) by the service's own opening.
    let s = Server::in_process(&db, None);
    let c = client();
    let listed = get_json(&c, &s, &admin, "/api/v1/satellites").await;
    let items = listed["items"].as_array().unwrap();
    assert_eq!(items.len(), 2, "{listed}");
    assert!(items.iter().all(|x| x["callsign"] == "RS13S"), "{listed}");
    let ids: Vec<i64> = items.iter().map(|x| x["id"].as_i64().unwrap()).collect();
    let (st, body) = send(
        c.patch(s.url(&format!("/api/v1/satellites/{}", ids[0])))
            .bearer_auth(&admin)
            .json(&json!({"name": "OLD-A2"})),
    )
    .await;
    assert_eq!(st, 200, "an existing duplicate is still editable: {body}");
    let (st, body) = send(
        c.post(s.url("/api/v1/satellites"))
            .bearer_auth(&admin)
            .json(&sat_doc("NEW", "RS13S", json!({"norad_id": null}))),
    )
    .await;
    assert_eq!(
        (st, body["field"].as_str()),
        (409, Some("callsign")),
        "{body}"
    );
    // The database refuses a third too, whoever writes (the service checks before it).
    let pool = crate::common::pool(&db).await;
    let r = sqlx::query("INSERT INTO satellites (name, callsign, params, created_at) VALUES ('RAW', 'RS13S', '{}', '2024-01-01T00:00:00.000Z')")
        .execute(&pool)
        .await;
    let e = r.expect_err("a third RS13S");
    assert!(
        e.to_string()
            .contains("another satellite has this callsign"),
        "{e}"
    );
    let r = sqlx::query("INSERT INTO satellites (name, callsign, params, created_at) VALUES ('RAW', 'RS20S', '{}', '2024-01-01T00:00:00.000Z')")
        .execute(&pool)
        .await;
    assert!(r.is_ok(), "{r:?}");
    let e = sqlx::query("UPDATE satellites SET callsign = 'RS13S' WHERE name = 'RAW'")
        .execute(&pool)
        .await
        .expect_err("renamed to a taken callsign");
    assert!(
        e.to_string()
            .contains("another satellite has this callsign"),
        "{e}"
    );
}

/// F12: control characters in satellite and station names are refused, naming `name`, on
/// creation and edit. On 735583b a name with a line break was stored (200/201).
#[tokio::test(flavor = "multi_thread")]
async fn names_with_control_characters_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let (s, c, admin) = (&w.s, &w.c, &w.admin.token);
    let sat = preset(c, s, admin).await;
    let st_body = |name: &str| json!({"name": name, "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0});
    let (st, station) = send(
        c.post(s.url("/api/v1/stations"))
            .bearer_auth(admin)
            .json(&st_body("Sirius")),
    )
    .await;
    assert_eq!(st, 201, "{station}");
    let station = station["id"].as_i64().unwrap();
    for bad in [
        "TWIN\nOBJECT_ID = 43595",
        "a\rb",
        "bell\u{7}",
        "tab\there",
        "del\u{7f}",
        "c1\u{85}x",
        "line\u{2028}sep",
    ] {
        let (st, body) = send(
            c.post(s.url("/api/v1/satellites"))
                .bearer_auth(admin)
                .json(&sat_doc(bad, "RS55S", json!({}))),
        )
        .await;
        assert_eq!(
            (st, body["field"].as_str()),
            (422, Some("name")),
            "{bad:?}: {body}"
        );
        let (st, body) = send(
            c.patch(s.url(&format!("/api/v1/satellites/{sat}")))
                .bearer_auth(admin)
                .json(&json!({ "name": bad })),
        )
        .await;
        assert_eq!(
            (st, body["field"].as_str()),
            (422, Some("name")),
            "{bad:?}: {body}"
        );
        let (st, body) = send(
            c.post(s.url("/api/v1/stations"))
                .bearer_auth(admin)
                .json(&st_body(bad)),
        )
        .await;
        assert_eq!(
            (st, body["field"].as_str()),
            (422, Some("name")),
            "{bad:?}: {body}"
        );
        let (st, body) = send(
            c.patch(s.url(&format!("/api/v1/stations/{station}")))
                .bearer_auth(admin)
                .json(&json!({ "name": bad })),
        )
        .await;
        assert_eq!(
            (st, body["field"].as_str()),
            (422, Some("name")),
            "{bad:?}: {body}"
        );
    }
    // Other Unicode is a name like any.
    let (st, body) = send(
        c.patch(s.url(&format!("/api/v1/satellites/{sat}")))
            .bearer_auth(admin)
            .json(&json!({"name": "Сириус-1 ✓"})),
    )
    .await;
    assert_eq!(
        (st, body["name"].as_str()),
        (200, Some("Сириус-1 ✓")),
        "{body}"
    );
}

/// The run whose pass carries extra columns that look like formulas (F11), on SiriusSat-1.
async fn run_with_formulas(s: &mut Server, token: &str) -> Value {
    let c = client();
    let sat = preset(&c, s, token).await;
    let (_, sim) = simulated(600.0);
    let mut t = sim.telemetry.clone();
    t.extra_columns = vec![
        r#"=HYPERLINK("http://evil.example/?x="&A2;"click")"#.into(),
        "mode".into(),
    ];
    for (i, x) in t.samples.iter_mut().enumerate() {
        x.extra = vec![
            "=cmd|' /C calc'!A0".into(),
            if i % 2 == 0 {
                "@SUM(1+1)*cmd|' /C calc'!A0".into()
            } else {
                "-4.5".into()
            },
        ];
    }
    // Written raw: the writer of today neutralises what it writes, an attacker's file is not.
    let mut csv = t.to_csv();
    csv = csv.replace("'=", "=").replace("'@", "@");
    let r = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(token)
        .header("content-type", "text/csv")
        .body(csv)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let up: Value = r.json().await.unwrap();
    let run = wait_run(&c, s, token, up["run_id"].as_i64().unwrap(), 120).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    run
}

/// F11 and F12 on the exports of a run. The telemetry CSV neutralises formula cells and
/// header names and keeps numbers as numbers (735583b echoed `=HYPERLINK(…)` verbatim). The
/// AEM is the finished run's document: a rename of the satellite changes neither its body nor
/// its ETag (735583b took the current name under the same ETag, so a renamed satellite's
/// cached and fresh files differed).
#[tokio::test(flavor = "multi_thread")]
async fn exports_neutralise_formulas_and_the_aem_keeps_the_runs_name() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &mut w.s;
    let run = run_with_formulas(s, &admin).await;
    let (id, pass) = (
        run["id"].as_i64().unwrap(),
        run["pass_id"].as_i64().unwrap(),
    );

    let text = c
        .get(s.url(&format!("/api/v1/passes/{pass}/telemetry?format=csv")))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header = rd.headers().unwrap().clone();
    assert!(
        header
            .iter()
            .any(|h| h == r#"'=HYPERLINK("http://evil.example/?x="&A2;"click")"#),
        "{header:?}"
    );
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    let at = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (evil, mode, mag_x) = (header.len() - 2, at("mode"), at("mag_x_nT"));
    assert_eq!(&rows[0][evil], "'=cmd|' /C calc'!A0");
    assert_eq!(&rows[0][mode], "'@SUM(1+1)*cmd|' /C calc'!A0");
    assert_eq!(&rows[1][mode], "-4.5", "a negative number stays a number");
    let negative = rows
        .iter()
        .find(|r| r[mag_x].starts_with('-'))
        .expect("a negative field reading");
    assert!(
        negative[mag_x].parse::<f64>().is_ok(),
        "{:?}",
        &negative[mag_x]
    );
    for r in &rows {
        for cell in r.iter() {
            let formula = cell.starts_with(['=', '+', '@', '\t', '\r'])
                || (cell.starts_with('-') && cell.parse::<f64>().is_err());
            assert!(!formula, "{cell:?}");
        }
    }
    // The series CSV too: numbers as numbers, no cell a formula.
    let series = c
        .get(s.url(&format!("/api/v1/runs/{id}/series?format=csv")))
        .bearer_auth(&admin)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    for cell in series.lines().skip(1).flat_map(|l| l.split(',')) {
        assert!(!cell.starts_with(['=', '+', '@', '\'']), "{cell:?}");
        if cell.starts_with('-') {
            assert!(cell.parse::<f64>().is_ok(), "{cell:?}");
        }
    }

    // The AEM: the name the run stored, the same bytes and ETag after a rename.
    let aem = s.url(&format!("/api/v1/runs/{id}/attitude.aem"));
    let r = c.get(&aem).bearer_auth(&admin).send().await.unwrap();
    let tag = r.headers()["etag"].to_str().unwrap().to_string();
    let before = r.text().await.unwrap();
    assert!(
        before.contains("OBJECT_NAME          = SIRIUSSAT-1\n"),
        "{before}"
    );
    let sat = run["params"]["satellite"]["norad_id"].clone();
    assert_eq!(sat, 43595);
    let sat_id = get_json(&c, s, &admin, "/api/v1/satellites").await["items"][0]["id"]
        .as_i64()
        .unwrap();
    let (st, body) = send(
        c.patch(s.url(&format!("/api/v1/satellites/{sat_id}")))
            .bearer_auth(&admin)
            .json(&json!({"name": "RENAMED OBJECT_ID = 1"})),
    )
    .await;
    assert_eq!(st, 200, "{body}");
    let r = c.get(&aem).bearer_auth(&admin).send().await.unwrap();
    assert_eq!(r.headers()["etag"].to_str().unwrap(), tag);
    let after = r.text().await.unwrap();
    assert_eq!(
        after, before,
        "the finished run's document did not change with the rename"
    );
    let r = c
        .get(&aem)
        .bearer_auth(&admin)
        .header("if-none-match", &tag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 304);
}

/// The VmHWM (peak resident set) of a process [kB].
fn vm_hwm_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmHWM in /proc/<pid>/status")
}

/// F6: an OMM upload is parsed by streaming. Two hostile 16 MiB bodies (8 million numbers in
/// a list, and one element whose unknown member is a list of as many) raise the peak memory
/// of a real `magops serve` by less than 4× the body; a valid list still loads. On 735583b the
/// first body took the process from 16 MB to 574 MB (the whole body as a `serde_json::Value`
/// first, about 17× the body).
#[tokio::test(flavor = "multi_thread")]
async fn omm_uploads_stay_within_four_times_the_body() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("o.db");
    let admin = token(&db, "root", "admin");
    let s = Server::start(&db, &["--no-demo", "--workers", "0"]);
    let pid = s.child.as_ref().unwrap().id();
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let url = s.url(&format!("/api/v1/satellites/{sat}/tles"));
    const BODY: usize = 16 << 20;
    let numbers = {
        let mut b = Vec::with_capacity(BODY);
        b.push(b'[');
        while b.len() < BODY - 2 {
            b.extend_from_slice(b"0,");
        }
        b.extend_from_slice(b"0]");
        b
    };
    let hidden = {
        let mut b = br#"[{"OBJECT_NAME":"X","junk":["#.to_vec();
        while b.len() < BODY - 5 {
            b.extend_from_slice(b"0,");
        }
        b.extend_from_slice(b"0]}]");
        b
    };
    // A request first, so that the baseline has the service's pools and buffers warmed.
    let (st, _) = send(
        c.post(&url)
            .bearer_auth(&admin)
            .header("content-type", "application/json")
            .body("[]"),
    )
    .await;
    assert_eq!(st, 201);
    let base = vm_hwm_kb(pid);
    for (name, body) in [("numbers", numbers), ("hidden", hidden)] {
        let len = body.len();
        let (st, problem) = send(
            c.post(&url)
                .bearer_auth(&admin)
                .header("content-type", "application/json")
                .body(body),
        )
        .await;
        assert_eq!(st, 422, "{name}: {problem}");
        assert_eq!(
            problem["field"].as_str().map(|f| f.starts_with("[0]")),
            Some(true),
            "{name}: {problem}"
        );
        let grown_kb = vm_hwm_kb(pid).saturating_sub(base);
        println!("{name}: body {} KiB, peak grew {grown_kb} kB", len / 1024);
        assert!(
            grown_kb * 1024 < 4 * len as u64,
            "{name}: peak grew {grown_kb} kB for a {len} B body"
        );
    }
    // A valid list still loads, elements named by index when one does not read.
    let stored = get_json(&c, &s, &admin, &format!("/api/v1/satellites/{sat}/tles")).await;
    let (l1, l2) = (
        stored["items"][0]["line1"].as_str().unwrap(),
        stored["items"][0]["line2"].as_str().unwrap(),
    );
    let e =
        sgp4::Elements::from_tle(Some("SIRIUSSAT-1".into()), l1.as_bytes(), l2.as_bytes()).unwrap();
    let mut newer = serde_json::to_value(&e).unwrap();
    newer["EPOCH"] = json!("2019-10-25T18:18:34.480512");
    let (st, body) = send(c.post(&url).bearer_auth(&admin).json(&json!(newer))).await;
    assert_eq!((st, body["added"].as_u64()), (201, Some(1)), "{body}");
    let mut broken = newer.clone();
    broken["MEAN_MOTION"] = json!("fast");
    let (st, body) = send(c.post(&url).bearer_auth(&admin).json(&broken)).await;
    assert_eq!(
        (st, body["field"].as_str()),
        (422, Some("[0].MEAN_MOTION")),
        "{body}"
    );
}

/// `n` distinct TLEs of SiriusSat-1 as one text: the preset's lines with element set numbers
/// 0–9999 and the epoch's last digit stepped every 10 000, checksums recomputed.
fn many_tles(n: usize) -> String {
    let l1 = "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999";
    let l2 = "2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869";
    let sum = |l: &str| {
        l.bytes()
            .map(|b| match b {
                b'0'..=b'9' => u32::from(b - b'0'),
                b'-' => 1,
                _ => 0,
            })
            .sum::<u32>()
            % 10
    };
    let mut out = String::with_capacity(n * 150);
    for k in 0..n {
        let mut line = l1[..64].to_string();
        line.replace_range(31..32, &((8 + k / 10_000) % 10).to_string());
        line.push_str(&format!("{:04}", k % 10_000));
        let check = sum(&line);
        out.push_str(&format!("{line}{check}\n{l2}\n"));
    }
    out
}

/// F15: a 20 000-TLE upload is stored whole, in write transactions of 500 (one audit entry
/// each), and a small write made while it runs is not held up for the upload's length. On
/// 735583b the upload was one transaction (one audit entry) that held the write lock
/// throughout.
#[tokio::test(flavor = "multi_thread")]
async fn twenty_thousand_tles_are_stored_in_batches() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let (s, c, admin) = (&w.s, &w.c, &w.admin.token);
    let sat = preset(c, s, admin).await;
    let body = many_tles(20_000);
    let url = s.url(&format!("/api/v1/satellites/{sat}/tles"));
    let upload = {
        let (c, url, admin) = (c.clone(), url.clone(), admin.clone());
        tokio::spawn(async move {
            let t = std::time::Instant::now();
            let r = send(
                c.post(&url)
                    .bearer_auth(&admin)
                    .header("content-type", "text/plain")
                    .body(body),
            )
            .await;
            (r, t.elapsed())
        })
    };
    // Station creates while it runs: each waits for one batch at most, not for the upload.
    let mut slowest = std::time::Duration::ZERO;
    let mut made = 0;
    while !upload.is_finished() {
        let t = std::time::Instant::now();
        let (st, body) = send(
            c.post(s.url("/api/v1/stations"))
                .bearer_auth(admin)
                .json(&json!({"name": format!("st {made}"), "lat_deg": 43.4, "lon_deg": 39.9})),
        )
        .await;
        assert_eq!(st, 201, "{body}");
        slowest = slowest.max(t.elapsed());
        made += 1;
    }
    let ((st, body), took) = upload.await.unwrap();
    assert_eq!(st, 201, "{body}");
    assert_eq!(
        (body["received"].as_u64(), body["added"].as_u64()),
        (Some(20_000), Some(20_000)),
        "{}",
        body["received"]
    );
    println!("20 000 TLEs in {took:?}; {made} station creates meanwhile, the slowest {slowest:?}");
    let pool = w.pool().await;
    let stored: i64 = sqlx::query_scalar("SELECT count(*) FROM tles WHERE satellite_id = $1")
        .bind(sat)
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(stored, 20_001, "the preset's and the upload's");
    let batches = audits(&w, "tle.upload", &format!("satellite/{sat}")).await;
    assert_eq!(batches.len(), 40, "one audit entry a batch of 500");
    assert!(
        batches[0]["detail"]
            .as_str()
            .unwrap()
            .contains("batch 40 of 40"),
        "{}",
        batches[0]
    );
    // Each create waits for one batch at most (measured: the slowest of 568 took 40 ms of a
    // 2.1 s upload; with the lock taken back at once after each commit, 1.5 s of 1.7 s; as one
    // transaction, the whole insert). The bound leaves a loaded machine room.
    let bound = std::time::Duration::from_millis(750).max(took / 4);
    assert!(
        made > 0 && slowest < bound,
        "a station create waited {slowest:?} of the upload's {took:?}"
    );
}
