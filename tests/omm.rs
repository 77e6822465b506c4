//! OMM kept natively (issue 25, item 2): a satellite with a six-digit NORAD id gets its orbit
//! from OMM JSON and has predicted passes, a schedule and a run of an uploaded pass; OMM XML is
//! answered 415, never read as TLE lines.
mod common;
use common::*;
use serde_json::{json, Value};

async fn send(r: reqwest::RequestBuilder) -> (u16, Value) {
    let r = r.send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// The simulated pass's elements as CelesTrak OMM JSON, under catalogue number `norad`.
fn omm_of(sim: &estimator::sim::Simulation, norad: u64) -> Value {
    let mut e = sim.tle.elements.clone();
    e.norad_id = norad;
    e.object_name = Some("SIRIUSSAT-NEXT".into());
    serde_json::to_value(&e).unwrap()
}

/// The whole way for NORAD 123456, which no TLE can hold. On the old code the OMM upload was
/// refused (422 "NORAD_CAT_ID 123456 does not fit the TLE's five digits"), so nothing after it
/// could work: this test fails there at the first upload.
#[tokio::test(flavor = "multi_thread")]
async fn a_six_digit_norad_id_gets_an_orbit_passes_a_schedule_and_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = World::empty(dir.path());
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &mut w.s;
    let (sc, sim) = simulated(900.0);
    let (st, sat) = send(
        c.post(s.url("/api/v1/satellites"))
            .bearer_auth(&oleg)
            .json(&json!({
                "name": "SiriusSat-Next", "norad_id": 123456,
                "inertia_kgm2": [[6.9e-3, 0.3e-3, 0.0], [0.3e-3, 6.9e-3, 0.0], [0.0, 0.0, 2.9e-3]],
                "dipole_max_Am2": 0.1
            })),
    )
    .await;
    assert_eq!(st, 201, "{sat}");
    let sat = sat["id"].as_i64().unwrap();
    let tles = format!("/api/v1/satellites/{sat}/tles");
    let omm = omm_of(&sim, 123_456);
    let (st, added) = send(c.post(s.url(&tles)).bearer_auth(&oleg).json(&json!([omm]))).await;
    assert_eq!((st, added["added"].as_u64()), (201, Some(1)), "{added}");
    // Stored as it came: the OMM, no TLE lines (they cannot hold it).
    let stored = get_json(&c, s, &oleg, &tles).await["items"][0].clone();
    assert_eq!(stored["line1"], Value::Null, "{stored}");
    assert_eq!(stored["omm"]["NORAD_CAT_ID"], 123456, "{stored}");
    assert_eq!(stored["omm"]["MEAN_MOTION"], omm["MEAN_MOTION"], "{stored}");
    // The same element set again is not stored twice.
    let (st, again) = send(c.post(s.url(&tles)).bearer_auth(&oleg).json(&omm)).await;
    assert_eq!((st, again["added"].as_u64()), (201, Some(0)), "{again}");
    // Another NORAD id is still refused.
    let (st, p) = send(
        c.post(s.url(&tles))
            .bearer_auth(&oleg)
            .json(&omm_of(&sim, 123_457)),
    )
    .await;
    assert_eq!((st, p["field"].as_str()), (422, Some("tle")), "{p}");

    // Predicted passes over Samara from the OMM, the same as the estimator's own prediction
    // from the same elements.
    let (st, station) = send(c.post(s.url("/api/v1/stations")).bearer_auth(&oleg).json(&json!({"name": "Samara SSAU", "lat_deg": 53.2123, "lon_deg": 50.1785, "alt_m": 140.0, "min_elevation_deg": 10.0}))).await;
    assert_eq!(st, 201, "{station}");
    let station_id = station["id"].as_i64().unwrap();
    let from = sc.start.clone();
    let predicted = get_json(
        &c,
        s,
        &oleg,
        &format!(
            "/api/v1/satellites/{sat}/predicted-passes?station={station_id}&hours=24&from={from}"
        ),
    )
    .await;
    let passes = predicted["passes"].as_array().cloned().unwrap_or_default();
    assert!(!passes.is_empty(), "{predicted}");
    let mut e = sim.tle.elements.clone();
    e.norad_id = 123_456;
    let orbit = estimator::orbit::Tle::from_elements(e).unwrap();
    let here = estimator::passes::Station {
        lat_deg: 53.2123,
        lon_deg: 50.1785,
        alt_m: 140.0,
        min_elevation_deg: 10.0,
    };
    let expected = estimator::passes::predict_passes(
        &orbit,
        &here,
        &estimator::time::parse_utc(&from).unwrap(),
        24.0,
    )
    .unwrap();
    assert_eq!(passes.len(), expected.len(), "{predicted}");
    assert_eq!(
        passes[0]["aos_utc"].as_str(),
        Some(expected[0].aos_utc.as_str())
    );
    // The schedule has them too.
    let sched = get_json(
        &c,
        s,
        &oleg,
        &format!("/api/v1/schedule?hours=24&from={from}"),
    )
    .await;
    let text = sched.to_string();
    assert!(
        sched["passes"]
            .as_array()
            .is_some_and(|p| p.iter().any(|p| p["satellite_id"] == sat)),
        "{text}"
    );

    // A pass uploaded for it reconstructs from the stored OMM.
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().unwrap_or_else(|| panic!("{up}"));
    let r = wait_run(&c, s, &oleg, run, 120).await;
    assert_eq!(r["status"], "succeeded", "{r}");
    assert_eq!(r["tle_id"], stored["id"], "{r}");
}

/// OMM XML (CCSDS 502.0-B-3 NDM/XML) is answered 415 problem+json naming the body, whether its
/// type says XML or only its first character does, and nothing is stored. On the old code it
/// was read as TLE lines and refused 422 ("incomplete TLE at line 1").
#[tokio::test(flavor = "multi_thread")]
async fn omm_xml_is_answered_415_never_read_as_a_tle() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &oleg).await;
    let url = s.url(&format!("/api/v1/satellites/{sat}/tles"));
    let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<ndm xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"><omm id="CCSDS_OMM_VERS" version="3.0"><header><CREATION_DATE>2026-01-01T00:00:00</CREATION_DATE><ORIGINATOR>TEST</ORIGINATOR></header><body><segment><metadata><OBJECT_NAME>SIRIUSSAT-1</OBJECT_NAME><OBJECT_ID>1998-067PG</OBJECT_ID><CENTER_NAME>EARTH</CENTER_NAME><REF_FRAME>TEME</REF_FRAME><TIME_SYSTEM>UTC</TIME_SYSTEM><MEAN_ELEMENT_THEORY>SGP4</MEAN_ELEMENT_THEORY></metadata><data><meanElements><EPOCH>2019-10-24T18:18:33.680512</EPOCH><MEAN_MOTION>15.64098836</MEAN_MOTION><ECCENTRICITY>.0003042</ECCENTRICITY><INCLINATION>51.6355</INCLINATION><RA_OF_ASC_NODE>57.5809</RA_OF_ASC_NODE><ARG_OF_PERICENTER>242.1498</ARG_OF_PERICENTER><MEAN_ANOMALY>117.9189</MEAN_ANOMALY></meanElements></data></segment></body></omm></ndm>"#;
    for (ct, body) in [
        ("application/xml", xml.to_string()),
        ("text/xml; charset=utf-8", xml.to_string()),
        ("text/plain", format!("\n  {xml}")),
        ("application/json", xml.to_string()),
    ] {
        let r = c
            .post(&url)
            .bearer_auth(&oleg)
            .header("content-type", ct)
            .body(body)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 415, "{ct}");
        assert_eq!(
            r.headers()["content-type"].to_str().unwrap(),
            "application/problem+json",
            "{ct}"
        );
        let p: Value = r.json().await.unwrap();
        assert_eq!(p["field"], "body", "{p}");
        assert!(p["detail"].as_str().unwrap().contains("XML"), "{p}");
    }
    let tles = get_json(&c, s, &oleg, &format!("/api/v1/satellites/{sat}/tles")).await;
    assert_eq!(tles["items"].as_array().map(Vec::len), Some(1), "{tles}");
}
