//! OMM kept natively on both backends (in `tests/api.rs`, which CI runs on PostgreSQL too):
//! migration 0018's nullable lines, the OMM's uniqueness and the OMM column read back.
use crate::common::*;
use serde_json::{json, Value};

/// A six-digit NORAD id's OMM stored without lines, not twice, with predicted passes. On the
/// old code the upload was refused 422 (the TLE's five digits).
#[tokio::test(flavor = "multi_thread")]
async fn a_six_digit_norad_omm_is_stored_once_and_predicts_passes() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let oleg = w.operator.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let r = c
        .post(s.url("/api/v1/satellites"))
        .bearer_auth(&oleg)
        .json(&json!({
            "name": "Next", "norad_id": 234567,
            "inertia_kgm2": [[6.9e-3, 0.3e-3, 0.0], [0.3e-3, 6.9e-3, 0.0], [0.0, 0.0, 2.9e-3]],
            "dipole_max_Am2": 0.1
        }));
    let sat = r.json_value().await["id"].as_i64().unwrap();
    let (_, text) = magops::domain::satellites::preset("siriussat-1").unwrap();
    let mut e = estimator::orbit::Tle::parse(text).unwrap().elements;
    e.norad_id = 234567;
    let omm = serde_json::to_value(&e).unwrap();
    let url = s.url(&format!("/api/v1/satellites/{sat}/tles"));
    for expected in [1, 0] {
        let added = c
            .post(&url)
            .bearer_auth(&oleg)
            .json(&omm)
            .json_value()
            .await;
        assert_eq!(added["added"], expected, "{added}");
    }
    let tles = get_json(&c, s, &oleg, &format!("/api/v1/satellites/{sat}/tles")).await;
    let items = tles["items"].as_array().unwrap();
    assert_eq!(items.len(), 1, "{tles}");
    assert_eq!(
        (&items[0]["line1"], &items[0]["omm"]["NORAD_CAT_ID"]),
        (&Value::Null, &json!(234567)),
        "{tles}"
    );
    let station = c.post(s.url("/api/v1/stations")).bearer_auth(&oleg).json(&json!({"name": "Samara", "lat_deg": 53.2123, "lon_deg": 50.1785, "min_elevation_deg": 10.0})).json_value().await;
    let predicted = get_json(
        &c,
        s,
        &oleg,
        &format!(
            "/api/v1/satellites/{sat}/predicted-passes?station={}&hours=24&from=2019-10-24T18:00:00Z",
            station["id"]
        ),
    )
    .await;
    assert!(
        predicted["passes"]
            .as_array()
            .is_some_and(|p| !p.is_empty()),
        "{predicted}"
    );
}
