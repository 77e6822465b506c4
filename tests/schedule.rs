//! The pass schedule across satellites and stations: sorted by AOS, the same passes as each
//! pair's predicted passes, overlaps at one station marked, iCalendar, and bounded work.
use crate::common::{self, client, get_json, Fetch, Server};
use serde_json::{json, Value};

/// A demo mission (satellite 1 with today's TLE, its station) plus a second station 30 km away,
/// so that the two stations see the same passes at nearly the same times.
async fn mission() -> (tempfile::TempDir, Server, String) {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.db");
    let pool = common::pool(&db).await;
    let admin = magops::demo::seed(&pool, 90)
        .await
        .unwrap()
        .expect("seeded");
    pool.close().await;
    let s = Server::in_process(&db, None);
    let c = client();
    let st = get_json(&c, &s, &admin, "/api/v1/stations/1").await;
    let status = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(&admin)
        .json(&json!({"name": "Neighbour", "lat_deg": st["lat_deg"].as_f64().unwrap() + 0.27, "lon_deg": st["lon_deg"], "alt_m": 0.0, "min_elevation_deg": st["min_elevation_deg"]}))
        .status_code()
        .await;
    assert_eq!(status, 201);
    (dir, s, admin)
}

#[tokio::test(flavor = "multi_thread")]
async fn the_schedule_is_every_pair_s_passes_sorted_by_aos_with_overlaps_marked() {
    let (_dir, s, admin) = mission().await;
    let c = client();
    let sched = get_json(&c, &s, &admin, "/api/v1/schedule?hours=24").await;
    let passes = sched["passes"].as_array().expect("passes").clone();
    assert!(
        passes.len() >= 4,
        "two stations see several passes a day: {sched}"
    );
    let aos: Vec<&str> = passes
        .iter()
        .map(|p| p["aos_utc"].as_str().unwrap())
        .collect();
    let mut sorted = aos.clone();
    sorted.sort();
    assert_eq!(aos, sorted, "sorted by AOS");
    // The same passes as each station's own prediction from the same start (a bug that drops a
    // pair, or predicts from another time, fails here).
    let from = sched["from_utc"].as_str().unwrap().to_string();
    for station in [1, 2] {
        let own = get_json(
            &c,
            &s,
            &admin,
            &format!(
                "/api/v1/satellites/1/predicted-passes?station={station}&hours=24&from={}",
                from.replace('+', "%2B")
            ),
        )
        .await;
        let own: Vec<String> = own["passes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["aos_utc"].as_str().unwrap().to_string())
            .collect();
        let mine: Vec<String> = passes
            .iter()
            .filter(|p| p["station_id"] == station)
            .map(|p| p["aos_utc"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(mine, own, "station {station}");
    }
    // Overlaps only at one station, and symmetric; the two stations' passes overlap in time
    // but are not marked, since they are different stations.
    for (i, p) in passes.iter().enumerate() {
        for j in p["overlaps"].as_array().unwrap() {
            let j = j.as_u64().unwrap() as usize;
            assert_eq!(passes[j]["station_id"], p["station_id"]);
            assert!(passes[j]["overlaps"]
                .as_array()
                .unwrap()
                .contains(&json!(i)));
        }
    }
    // Look angles on request.
    let with_track = get_json(&c, &s, &admin, "/api/v1/schedule?hours=24&track_step_s=30").await;
    let first = &with_track["passes"][0];
    let track = first["track"]
        .as_array()
        .unwrap_or_else(|| panic!("a track: {with_track}"));
    assert!(!track.is_empty());
    assert!(track[0]["elevation_deg"].is_number() && track[0]["azimuth_deg"].is_number());
}

#[tokio::test(flavor = "multi_thread")]
async fn the_schedule_as_icalendar_has_one_event_per_pass() {
    let (_dir, s, admin) = mission().await;
    let c = client();
    let sched = get_json(&c, &s, &admin, "/api/v1/schedule?hours=24").await;
    let n = sched["passes"].as_array().unwrap().len();
    let r = c
        .get(s.url("/api/v1/schedule?hours=24"))
        .bearer_auth(&admin)
        .header("Accept", "text/calendar")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/calendar"));
    let ics = r.text().await.unwrap();
    assert!(ics.starts_with("BEGIN:VCALENDAR\r\n") && ics.ends_with("END:VCALENDAR\r\n"));
    assert_eq!(ics.matches("BEGIN:VEVENT\r\n").count(), n);
    assert_eq!(ics.matches("END:VEVENT\r\n").count(), n);
    // Every DTSTART is the AOS of the JSON's pass, in RFC 5545's basic UTC form.
    let first_aos = sched["passes"][0]["aos_utc"].as_str().unwrap();
    let t = chrono::DateTime::parse_from_rfc3339(first_aos).unwrap();
    assert!(ics.contains(&format!("DTSTART:{}\r\n", t.format("%Y%m%dT%H%M%SZ"))));
    assert!(ics.split("\r\n").all(|l| l.len() <= 75));
}

#[tokio::test(flavor = "multi_thread")]
async fn the_schedule_refuses_unbounded_work_and_strangers() {
    let (_dir, s, admin) = mission().await;
    let c = client();
    for (q, field) in [
        ("hours=1e9", "hours"),
        ("hours=0", "hours"),
        ("hours=NaN", "hours"),
        ("track_step_s=0", "track_step_s"),
        ("format=xml", "format"),
        ("from=yesterday", "from"),
    ] {
        let r = c
            .get(s.url(&format!("/api/v1/schedule?{q}")))
            .bearer_auth(&admin)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        let body: Value = r.json().await.unwrap_or(Value::Null);
        assert!((400..500).contains(&status), "{q}: {status} {body}");
        if status == 422 {
            assert_eq!(body["field"], field, "{q}: {body}");
        }
    }
    assert_eq!(
        c.get(s.url("/api/v1/schedule")).status_code().await,
        401,
        "no credentials"
    );
}
