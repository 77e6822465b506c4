//! Lists by cursor (`{"items", "next"}` with `Link: rel="next"`), their filters and refusals;
//! duplicate uploads; compressed answers; the raw upload's ETag and 304.
use crate::common::*;
use reqwest::header;
use serde_json::{json, Value};

/// The pass CSVs of the tests: one short simulated pass, shifted by `i` hours (distinct bytes).
fn pass_csv(t: &estimator::telemetry::Telemetry, i: usize) -> String {
    let mut t = t.clone();
    for x in &mut t.samples {
        x.time = estimator::time::add_seconds(&x.time, 3600.0 * i as f64);
    }
    t.to_csv()
}

async fn upload(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    sat: i64,
    q: &str,
    body: String,
) -> reqwest::Response {
    c.post(s.url(&format!("/api/v1/satellites/{sat}/passes{q}")))
        .bearer_auth(token)
        .header("content-type", "text/csv")
        .body(body)
        .send()
        .await
        .unwrap()
}

/// Follows `next` from `first`, checking that the body's `next` and the `Link` header agree;
/// the ids of every item, in order, and the number of pages.
async fn walk(c: &reqwest::Client, s: &Server, token: &str, first: &str) -> (Vec<i64>, usize) {
    let (mut ids, mut pages, mut path) = (Vec::new(), 0, Some(first.to_string()));
    while let Some(p) = path {
        let r = c.get(s.url(&p)).bearer_auth(token).send().await.unwrap();
        assert_eq!(r.status(), 200, "{p}");
        let link = r
            .headers()
            .get(header::LINK)
            .map(|l| l.to_str().unwrap().to_string());
        let body: Value = r.json().await.unwrap();
        let next = body["next"].as_str().map(str::to_string);
        assert_eq!(
            link,
            next.as_ref().map(|n| format!("<{n}>; rel=\"next\"")),
            "{p}"
        );
        ids.extend(
            body["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x["id"].as_i64().unwrap()),
        );
        pages += 1;
        path = next;
    }
    (ids, pages)
}

async fn problem(c: &reqwest::Client, s: &Server, token: &str, path: &str) -> (u16, Value) {
    let r = c.get(s.url(path)).bearer_auth(token).send().await.unwrap();
    let status = r.status().as_u16();
    assert_eq!(
        r.headers()[header::CONTENT_TYPE],
        "application/problem+json",
        "{path}"
    );
    (status, r.json().await.unwrap())
}

#[tokio::test(flavor = "multi_thread")]
async fn lists_page_by_cursor_newest_first_with_filters() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let (_, sim) = simulated(30.0);
    let t0 = sim.telemetry.samples[0].time;
    // 120 passes an hour apart; every third from the station.
    let mut uploaded = Vec::new();
    for i in 0..120 {
        let q = if i % 3 == 0 {
            format!("?station_id={}", w.station())
        } else {
            String::new()
        };
        let r = upload(
            &w.c,
            &w.s,
            &w.admin.token,
            w.sat(),
            &q,
            pass_csv(&sim.telemetry, i),
        )
        .await;
        assert_eq!(r.status(), 201);
        uploaded.push(r.json::<Value>().await.unwrap()["id"].as_i64().unwrap());
    }
    pages_of_fifty_newest_first(&w, &uploaded).await;
    filters_by_station_and_time_keep_paging(&w, &uploaded, t0).await;
    let pass = uploaded[0];
    runs_uplinks_and_the_other_lists(&w, pass).await;
    the_audit_log_pages_and_filters(&w, pass).await;
    refusals_name_the_parameter(&w, pass).await;
}

/// Pages of 50: 50, 50, 20, each pass once, newest first, `next` and Link agreeing.
async fn pages_of_fifty_newest_first(w: &World, uploaded: &[i64]) {
    let (c, s, admin, sat) = (&w.c, &w.s, &w.admin.token, w.sat());
    let newest_first: Vec<i64> = uploaded.iter().rev().copied().collect();
    // Pages of 50: 50, 50, 20, each pass once, newest first, `next` and Link agreeing.
    let (ids, pages) = walk(
        c,
        s,
        admin,
        &format!("/api/v1/satellites/{sat}/passes?limit=50"),
    )
    .await;
    assert_eq!(pages, 3);
    assert_eq!(ids, newest_first);
    // The default page is 50; the last page has no next.
    let first = get_json(c, s, admin, &format!("/api/v1/satellites/{sat}/passes")).await;
    assert_eq!(first["items"].as_array().unwrap().len(), 50);
    assert!(first["next"].as_str().unwrap().contains("cursor="));
    let all = get_json(
        c,
        s,
        admin,
        &format!("/api/v1/satellites/{sat}/passes?limit=500"),
    )
    .await;
    assert_eq!(all["items"].as_array().unwrap().len(), 120);
    assert!(all["next"].is_null());
}

/// Filters: station, and a start-time range [t0 + 10 h, t0 + 20 h); paging keeps them.
async fn filters_by_station_and_time_keep_paging(
    w: &World,
    uploaded: &[i64],
    t0: estimator::time::Epoch,
) {
    let (c, s, admin, sat, station) = (&w.c, &w.s, &w.admin.token, w.sat(), w.station());
    // Filters: station, and a start-time range [t0 + 10 h, t0 + 20 h); paging keeps them.
    let (ids, pages) = walk(
        c,
        s,
        admin,
        &format!("/api/v1/satellites/{sat}/passes?station={station}&limit=7"),
    )
    .await;
    let expected: Vec<i64> = (0..120)
        .rev()
        .filter(|i| i % 3 == 0)
        .map(|i| uploaded[i])
        .collect();
    assert_eq!(ids, expected);
    assert_eq!(pages, 6);
    // `station_id` is the name; `station` its alias for one release; the two may not differ.
    let (by_name, _) = walk(
        c,
        s,
        admin,
        &format!("/api/v1/satellites/{sat}/passes?station_id={station}&limit=7"),
    )
    .await;
    assert_eq!(by_name, expected);
    let (status, e) = w
        .get(
            &format!("/api/v1/satellites/{sat}/passes?station_id={station}&station=999"),
            &w.viewer,
        )
        .await;
    assert_eq!(
        (status, e["field"].as_str()),
        (422, Some("station_id")),
        "{e}"
    );
    let at = |h: f64| estimator::time::format_utc(&estimator::time::add_seconds(&t0, 3600.0 * h));
    let range = format!(
        "/api/v1/satellites/{sat}/passes?from={}&to={}&limit=4",
        at(10.0),
        at(20.0)
    );
    let (ids, _) = walk(c, s, admin, &range).await;
    let expected: Vec<i64> = (10..20).rev().map(|i| uploaded[i]).collect();
    assert_eq!(ids, expected);
}

/// Runs of a pass by status, uplinks by state, and the other lists' paging.
async fn runs_uplinks_and_the_other_lists(w: &World, pass: i64) {
    let (c, s, admin, sat) = (&w.c, &w.s, &w.admin.token, w.sat());
    // Runs of a pass by status (the first pass's run waits: no workers here); the other lists
    // take the same paging.
    let queued = get_json(
        c,
        s,
        admin,
        &format!("/api/v1/passes/{pass}/runs?status=queued"),
    )
    .await;
    let n_queued = queued["items"].as_array().unwrap().len();
    assert_eq!(
        n_queued, 1,
        "the upload's run, queued (no workers here): {queued}"
    );
    let ok = get_json(
        c,
        s,
        admin,
        &format!("/api/v1/passes/{pass}/runs?status=succeeded"),
    )
    .await;
    assert_eq!(ok["items"], json!([]));
    let ups = get_json(
        c,
        s,
        admin,
        &format!("/api/v1/satellites/{sat}/uplinks?state=draft"),
    )
    .await;
    assert_eq!(ups["items"], json!([]));
    for path in [
        "/api/v1/satellites?limit=1",
        "/api/v1/stations?limit=1",
        "/api/v1/users?limit=1",
        &format!("/api/v1/satellites/{sat}/tles?limit=1"),
    ] {
        let (ids, _) = walk(c, s, admin, path).await;
        assert!(!ids.is_empty(), "{path}");
        let mut sorted = ids.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), ids.len(), "{path}: each once");
    }
}

/// The audit log: newest first, filters by actor, action, object, time; pages.
async fn the_audit_log_pages_and_filters(w: &World, pass: i64) {
    let (c, s, admin) = (&w.c, &w.s, &w.admin.token);
    // The audit log: newest first, filters by actor, action, object, time; pages.
    let (ids, _) = walk(c, s, admin, "/api/v1/audit?limit=50").await;
    assert!(ids.len() > 120);
    assert!(ids.windows(2).all(|w| w[0] > w[1]), "newest first");
    let (uploads, pages) = walk(
        c,
        s,
        admin,
        "/api/v1/audit?action=pass.upload&actor=admin&limit=50",
    )
    .await;
    assert_eq!(uploads.len(), 120);
    assert_eq!(pages, 3);
    let nobody = get_json(c, s, admin, "/api/v1/audit?actor=nobody").await;
    assert_eq!(nobody["items"], json!([]));
    let one = get_json(c, s, admin, &format!("/api/v1/audit?object=pass/{pass}")).await;
    assert_eq!(one["items"][0]["action"], "pass.upload");
    let future = get_json(c, s, admin, "/api/v1/audit?from=2100-01-01T00:00:00Z").await;
    assert_eq!(future["items"], json!([]));
    let past = get_json(c, s, admin, "/api/v1/audit?to=2000-01-01T00:00:00Z").await;
    assert_eq!(past["items"], json!([]));
}

/// Refusals: 422 problems naming the parameter.
async fn refusals_name_the_parameter(w: &World, pass: i64) {
    let (c, s, admin, sat) = (&w.c, &w.s, &w.admin.token, w.sat());
    // Refusals: 422 problems naming the parameter.
    let cursor_of_text = hex::encode("abc");
    for (path, field) in [
        (
            format!("/api/v1/satellites/{sat}/passes?limit=501"),
            "limit",
        ),
        (format!("/api/v1/satellites/{sat}/passes?limit=0"), "limit"),
        (
            format!("/api/v1/satellites/{sat}/passes?limit=ten"),
            "limit",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?cursor=zz"),
            "cursor",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?cursor={cursor_of_text}"),
            "cursor",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?station=north"),
            "station",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?station_id=north"),
            "station_id",
        ),
        (
            format!("/api/v1/satellites/{sat}/predicted-passes?hours=1"),
            "station_id",
        ),
        (
            format!("/api/v1/satellites/{sat}/passes?from=yesterday"),
            "from",
        ),
        (format!("/api/v1/passes/{pass}/runs?status=done"), "status"),
        (
            format!("/api/v1/satellites/{sat}/uplinks?state=lost"),
            "state",
        ),
        (
            format!("/api/v1/satellites/{sat}/tles?cursor={cursor_of_text}"),
            "cursor",
        ),
        ("/api/v1/audit?to=2026-13-01".to_string(), "to"),
        ("/api/v1/audit?limit=100000".to_string(), "limit"),
    ] {
        let (status, p) = problem(c, s, admin, &path).await;
        assert_eq!(status, 422, "{path}: {p}");
        assert_eq!(p["field"], field, "{path}: {p}");
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn duplicate_uploads_are_409_unless_allowed_and_raw_has_a_strong_etag() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat = preset(&c, s, &admin).await;
    let (_, sim) = simulated(30.0);
    let csv = pass_csv(&sim.telemetry, 0);
    let r = upload(&c, s, &admin, sat, "", csv.clone()).await;
    assert_eq!(r.status(), 201);
    let first = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let count = || async {
        get_json(&c, s, &admin, &format!("/api/v1/satellites/{sat}/passes")).await["items"]
            .as_array()
            .unwrap()
            .len()
    };

    // The same bytes again: 409 naming the pass, nothing stored.
    let r = upload(&c, s, &admin, sat, "", csv.clone()).await;
    assert_eq!(r.status(), 409);
    assert_eq!(
        r.headers()[header::CONTENT_TYPE],
        "application/problem+json"
    );
    let p: Value = r.json().await.unwrap();
    assert_eq!(p["existing_id"], first, "{p}");
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains(&format!("/api/v1/passes/{first}")),
        "{p}"
    );
    assert_eq!(count().await, 1);
    let audit = get_json(&c, s, &admin, "/api/v1/audit?action=pass.upload").await;
    assert_eq!(audit["items"].as_array().unwrap().len(), 1);
    // Unless asked for; a bad value of the switch is 422.
    let r = upload(&c, s, &admin, sat, "?duplicate=yes", csv.clone()).await;
    assert_eq!(r.status(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["field"], "duplicate");
    let r = upload(&c, s, &admin, sat, "?duplicate=allow", csv.clone()).await;
    assert_eq!(r.status(), 201);
    assert_eq!(count().await, 2);
    // Other bytes are another pass; the same bytes for another satellite too.
    let other: Value = c
        .post(s.url("/api/v1/satellites/presets/siriussat-2"))
        .bearer_auth(&admin)
        .json_value()
        .await;
    let r = upload(
        &c,
        s,
        &admin,
        other["id"].as_i64().unwrap(),
        "",
        csv.clone(),
    )
    .await;
    assert_eq!(r.status(), 201);
    assert_eq!(
        upload(&c, s, &admin, sat, "", pass_csv(&sim.telemetry, 1))
            .await
            .status(),
        201
    );

    // The raw upload: a strong ETag (the SHA-256 of the bytes), 304 on If-None-Match.
    let raw = s.url(&format!("/api/v1/passes/{first}/raw"));
    let r = c.get(&raw).bearer_auth(&admin).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let etag = r.headers()[header::ETAG].to_str().unwrap().to_string();
    let sha = {
        use sha2::Digest;
        hex::encode(sha2::Sha256::digest(csv.as_bytes()))
    };
    assert_eq!(etag, format!("\"{sha}\""));
    assert_eq!(r.bytes().await.unwrap(), csv.as_bytes());
    for tag in [etag.clone(), format!("\"x\", W/{etag}"), "*".into()] {
        let r = c
            .get(&raw)
            .bearer_auth(&admin)
            .header(header::IF_NONE_MATCH, &tag)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 304, "{tag}");
        assert_eq!(r.headers()[header::ETAG], etag.as_str());
        assert_eq!(r.headers()["x-content-type-options"], "nosniff");
        assert!(r.bytes().await.unwrap().is_empty());
    }
    let r = c
        .get(&raw)
        .bearer_auth(&admin)
        .header(header::IF_NONE_MATCH, "\"other\"")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
}

#[tokio::test(flavor = "multi_thread")]
async fn answers_are_compressed_as_accepted_with_their_security_headers() {
    use std::io::Read;
    let dir = tempfile::tempdir().unwrap();
    let w = World::empty(dir.path());
    let admin = w.admin.token.clone();
    let c = w.c.clone();
    let s = &w.s;
    let sat: Value = c
        .post(s.url("/api/v1/satellites/presets/siriussat-1"))
        .bearer_auth(&admin)
        .json_value()
        .await;
    let plain: Value = get_json(&c, s, &admin, "/api/v1/satellites").await;
    for path in ["/api/v1/satellites", "/api/v1/openapi.json", "/app.js"] {
        let r = c
            .get(s.url(path))
            .bearer_auth(&admin)
            .header(header::ACCEPT_ENCODING, "gzip")
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "{path}");
        assert_eq!(r.headers()[header::CONTENT_ENCODING], "gzip", "{path}");
        assert_eq!(r.headers()["x-content-type-options"], "nosniff", "{path}");
        assert!(
            r.headers().contains_key(header::CONTENT_SECURITY_POLICY),
            "{path}"
        );
        let zipped = r.bytes().await.unwrap();
        let mut text = String::new();
        flate2::read::GzDecoder::new(&zipped[..])
            .read_to_string(&mut text)
            .unwrap();
        assert!(zipped.len() < text.len(), "{path}: compressed");
        if path == "/api/v1/satellites" {
            assert_eq!(serde_json::from_str::<Value>(&text).unwrap(), plain);
            assert_eq!(plain["items"][0]["id"], sat["id"]);
        }
    }
    let r = c
        .get(s.url("/api/v1/openapi.json"))
        .header(header::ACCEPT_ENCODING, "br")
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()[header::CONTENT_ENCODING], "br");
    // Without Accept-Encoding, identity; problems stay problem+json either way.
    let r = c.get(s.url("/api/v1/openapi.json")).send().await.unwrap();
    assert!(r.headers().get(header::CONTENT_ENCODING).is_none());
    let r = c
        .get(s.url("/api/v1/satellites?limit=x"))
        .bearer_auth(&admin)
        .header(header::ACCEPT_ENCODING, "gzip")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert_eq!(
        r.headers()[header::CONTENT_TYPE],
        "application/problem+json"
    );
}
