//! SiDS frames with the same bytes (issue 25 item 1), in the API suite so that it runs on
//! PostgreSQL too: one frame only when their reception times are within 5 s
//! (`magops::app::live::SAME_FRAME_WITHIN`), two beacons otherwise. Before, the six frames of SatNOGS
//! observation 219992 (three all-zero extended beacons 30 s and more apart among them) were
//! stored as 4 over SiDS, while the same files uploaded kept 6: this test failed there.
use crate::common::*;
use chrono::{DateTime, Duration, Utc};
use serde_json::{json, Value};

/// The reception time in a SatNOGS file name (`data_219992_2018-08-22T13-46-52`).
fn time_of(name: &str) -> DateTime<Utc> {
    let stamp = name.rsplit('_').next().unwrap();
    let (date, time) = stamp.split_once('T').unwrap();
    format!("{date}T{}Z", time.replace('-', ":"))
        .parse()
        .unwrap()
}

async fn station_token(
    c: &reqwest::Client,
    s: &Server,
    admin: &str,
    name: &str,
    call: &str,
) -> String {
    let st: Value = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(admin)
        .json(&json!({"name": name, "lat_deg": 53.2123, "lon_deg": 50.1785, "alt_m": 140.0, "min_elevation_deg": 10.0, "callsign": call}))
        .json_value()
        .await;
    let id = st["id"].as_i64().unwrap_or_else(|| panic!("{st}"));
    let issued: Value = c
        .post(s.url(&format!("/api/v1/stations/{id}/tokens")))
        .bearer_auth(admin)
        .json(&json!({"label": "receiver"}))
        .json_value()
        .await;
    issued["token"].as_str().unwrap().to_string()
}

#[tokio::test(flavor = "multi_thread")]
async fn equal_bytes_heard_apart_are_two_beacons_and_within_5_s_one_frame() {
    let dir = tempfile::tempdir().unwrap();
    // The frames are of 2018: no window of reception times around now.
    let w = World::users(
        dir.path(),
        Start::InProcess(Box::new(|c| c.sids_time_window = None)),
    );
    let db = w.s.db.clone();
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    preset(&c, s, &admin).await;
    let samara = station_token(&c, s, &admin, "Samara SSAU", "R2TST").await;
    let sochi = station_token(&c, s, &admin, "Sochi", "UA3ABC").await;
    let post = |token: &str, t: DateTime<Utc>, frame: &[u8]| {
        let url = s.url(&format!("/api/v1/sids/{token}/telemetry"));
        let source = if token == samara { "R2TST" } else { "UA3ABC-2" };
        let form = [
            ("noradID", "43595".to_string()),
            ("source", source.to_string()),
            ("timestamp", t.format("%Y-%m-%dT%H:%M:%S%.3fZ").to_string()),
            ("frame", hex::encode_upper(frame)),
        ];
        let c = c.clone();
        async move {
            let r = c.post(url).form(&form).send().await.unwrap();
            let status = r.status().as_u16();
            let body: Value = r.json().await.unwrap();
            assert_eq!(status, 201, "{body}");
            body
        }
    };
    let folder = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/satnogs-219992");
    let mut files: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 6);
    let mut pass = None;
    for (k, f) in files.iter().enumerate() {
        let t = time_of(f.file_name().unwrap().to_str().unwrap());
        let taken = post(&samara, t, &std::fs::read(f).unwrap()).await;
        assert_eq!(taken["duplicate"], false, "{}: {taken}", f.display());
        assert_eq!(taken["frame_index"], k as i64);
        assert_eq!(
            *pass.get_or_insert(taken["pass_id"].clone()),
            taken["pass_id"]
        );
    }
    let pass = pass.unwrap();
    // 13:46:52, 13:47:22 and 13:49:22 are the same all-zero bytes: three beacons.
    let first = std::fs::read(&files[0]).unwrap();
    assert_eq!(first, std::fs::read(&files[1]).unwrap());
    let t0 = time_of(files[0].file_name().unwrap().to_str().unwrap());
    // Another station's copy 1.5 s later, and one 4.9 s later: the same frame, two receptions.
    for dt in [1500, 4900] {
        let taken = post(&sochi, t0 + Duration::milliseconds(dt), &first).await;
        assert_eq!(
            (taken["duplicate"].as_bool(), taken["frame_index"].as_i64()),
            (Some(true), Some(0)),
            "+{dt} ms: {taken}"
        );
    }
    // 5.5 s after the first and 30 s before the second: neither, a beacon of its own.
    let taken = post(&sochi, t0 + Duration::milliseconds(5500), &first).await;
    assert_eq!(
        (taken["duplicate"].as_bool(), taken["frame_index"].as_i64()),
        (Some(false), Some(6)),
        "{taken}"
    );
    let frames = get_json(&c, s, &admin, &format!("/api/v1/passes/{pass}/frames")).await;
    let frames = frames["items"].as_array().unwrap();
    assert_eq!(frames.len(), 7, "{frames:?}");
    let all_zero = frames
        .iter()
        .filter(|f| f["kind"] == "all_zero_sensors")
        .count();
    assert_eq!(all_zero, 4, "{frames:?}");
    let pool = pool(&db).await;
    let receptions: i64 =
        sqlx::query_scalar("SELECT count(*) FROM sids_receptions WHERE pass_id = $1")
            .bind(pass.as_i64().unwrap())
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(receptions, 9);
    pool.close().await;
}
