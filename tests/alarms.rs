//! Housekeeping limits and alarms end to end: limits set by an admin only, every frame checked
//! at intake (file uploads and SiDS), an alarm per field and severity that counts further
//! violations until an operator acknowledges it, a `telemetry.limit` event and an audit entry
//! per alarm, `magops_alarms_open`, and the housekeeping series across passes.
use crate::common::World;
use chrono::{DateTime, Duration, Utc};
use serde_json::{json, Value};

fn t0() -> DateTime<Utc> {
    DateTime::parse_from_rfc3339("2019-10-24T18:30:00Z")
        .unwrap()
        .to_utc()
}

/// ax25-hex lines of housekeeping beacons, 30 s apart from `start`, each with these values.
fn beacons(start: DateTime<Utc>, values: &[Vec<(&str, f64)>]) -> String {
    values
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let f = magops::beacons::encode_beacon("RS13S", "R2ANF", v);
            let at = start + Duration::seconds(30 * k as i64);
            format!("{} {}\n", estimator::time::format_utc(&at), hex::encode(f))
        })
        .collect()
}

async fn upload_frames(w: &World, lines: String) -> (u16, Value) {
    let req =
        w.c.post(w.url(&format!(
            "/api/v1/satellites/{}/passes?format=ax25-hex",
            w.sat()
        )))
        .header("content-type", "application/octet-stream")
        .body(lines);
    w.send(req, &w.operator).await
}

async fn alarms(w: &World, query: &str) -> Vec<Value> {
    let (status, list) = w.get(&format!("/api/v1/alarms{query}"), &w.viewer).await;
    assert_eq!(status, 200, "{list}");
    list["items"].as_array().unwrap().clone()
}

async fn metric(w: &World, severity: &str) -> f64 {
    let text =
        w.c.get(w.url("/metrics"))
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
    let key = format!("magops_alarms_open{{severity=\"{severity}\"}} ");
    text.lines()
        .find_map(|l| l.strip_prefix(&key))
        .unwrap_or_else(|| panic!("no {key} in /metrics"))
        .trim()
        .parse()
        .unwrap()
}

#[tokio::test(flavor = "multi_thread")]
async fn limits_open_alarms_that_operators_acknowledge() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let sat = w.sat();
    let path = format!("/api/v1/satellites/{sat}/alarm-limits");

    limits_are_an_admins_and_checked(&w, &path).await;

    // One pass: nominal, low (warning), lower (warning again), critical with the flag set.
    let v = |mv: f64| vec![("battery_voltage_mV", mv), ("battery_temp1_degC", 12.0)];
    let mut last = v(6500.0);
    last.push(("uab_crit", 1.0));
    let (status, up) =
        upload_frames(&w, beacons(t0(), &[v(7900.0), v(6900.0), v(6800.0), last])).await;
    assert_eq!(status, 201, "{up}");
    let pass = up["id"].as_i64().unwrap();

    // A file's frames were each received once, when its lines say.
    let (status, rx) = w
        .get(&format!("/api/v1/passes/{pass}/receptions"), &w.viewer)
        .await;
    assert_eq!(status, 200, "{rx}");
    let rx = rx["items"].as_array().unwrap();
    assert_eq!(rx.len(), 4);
    assert_eq!(rx[2]["frame"], 2);
    assert_eq!(
        rx[2]["received_utc"],
        estimator::time::format_utc(&(t0() + Duration::seconds(60)))
    );
    assert!(rx[2]["source"].is_null());

    let open = alarms(&w, "").await;
    let got: Vec<(&str, &str, i64)> = open
        .iter()
        .map(|a| {
            (
                a["field"].as_str().unwrap(),
                a["severity"].as_str().unwrap(),
                a["violations"].as_i64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        got,
        [
            ("uab_crit", "critical", 1),
            ("battery_voltage_mV", "critical", 1),
            ("battery_voltage_mV", "warning", 2)
        ],
        "critical first, newest first; the second low reading counts on the open warning"
    );
    let warning = &open[2];
    assert_eq!(warning["limit"], "7000 ≤ battery_voltage_mV ≤ 8400");
    assert_eq!(
        (
            warning["first_value"].as_f64(),
            warning["last_value"].as_f64()
        ),
        (Some(6900.0), Some(6800.0))
    );
    assert_eq!(
        (
            warning["first_pass_id"].as_i64(),
            warning["first_frame"].as_i64()
        ),
        (Some(pass), Some(1))
    );
    assert_eq!(
        warning["first_utc"],
        estimator::time::format_utc(&(t0() + Duration::seconds(30)))
    );
    assert_eq!(warning["state"], "open");

    each_alarm_was_announced_once(&w).await;

    // Acknowledging: an operator's, once.
    let ack = format!("/api/v1/alarms/{}/ack", warning["id"]);
    let (status, _) = w.post(&ack, &w.viewer).await;
    assert_eq!(status, 403);
    let (status, a) = w.post(&ack, &w.operator).await;
    assert_eq!(status, 200, "{a}");
    assert_eq!(
        (a["state"].as_str(), a["acked_by"].as_str()),
        (Some("acknowledged"), Some("oleg"))
    );
    assert!(a["acked_at"].is_string());
    let (status, e) = w.post(&ack, &w.operator).await;
    assert_eq!(status, 409, "{e}");
    assert!(e["detail"].as_str().unwrap().contains("oleg"), "{e}");
    let (status, _) = w.post("/api/v1/alarms/999999/ack", &w.operator).await;
    assert_eq!(status, 404);
    let (_, audit) = w.get("/api/v1/audit?action=alarm.ack", &w.viewer).await;
    assert_eq!(
        audit["items"][0]["object"],
        format!("alarm/{}", warning["id"])
    );
    assert_eq!(alarms(&w, "").await.len(), 2);
    assert_eq!(alarms(&w, "?state=all").await.len(), 3);
    assert_eq!(alarms(&w, "?state=acknowledged").await.len(), 1);
    assert_eq!(alarms(&w, "?severity=critical&limit=1").await.len(), 1);
    let (status, e) = w.get("/api/v1/alarms?state=closed", &w.viewer).await;
    assert_eq!((status, e["field"].as_str()), (422, Some("state")), "{e}");
    assert_eq!(metric(&w, "warning").await, 0.0);

    paging_walks_every_alarm_once(&w).await;

    // After the acknowledgement, the next low reading opens a new warning.
    let later = t0() + Duration::hours(2);
    let (status, up2) = upload_frames(&w, beacons(later, &[v(6950.0), v(7950.0)])).await;
    assert_eq!(status, 201, "{up2}");
    let open = alarms(&w, "?severity=warning").await;
    assert_eq!(open.len(), 1);
    assert_ne!(open[0]["id"], warning["id"]);
    assert_eq!(open[0]["first_value"], 6950.0);
    let (status, one) = w
        .get(&format!("/api/v1/alarms/{}", open[0]["id"]), &w.viewer)
        .await;
    assert_eq!((status, &one["satellite"]), (200, &json!("SIRIUSSAT-1")));

    housekeeping_series_across_passes(&w, pass, &up2, later).await;
}

/// The SiriusSat defaults until an admin sets limits; an operator may not, a typo or an unknown
/// severity is refused naming it; a missing satellite is 404.
async fn limits_are_an_admins_and_checked(w: &World, path: &str) {
    // The SiriusSat defaults until an admin sets limits.
    let (status, d) = w.get(path, &w.viewer).await;
    assert_eq!(status, 200, "{d}");
    assert_eq!(d["defaults"], true);
    assert!(d["limits"]
        .as_array()
        .unwrap()
        .iter()
        .any(|l| l["field"] == "battery_voltage_mV"));
    assert!(d["flags"]
        .as_array()
        .unwrap()
        .iter()
        .any(|f| f["field"] == "uab_crit"));

    let set = json!({
        "limits": [
            {"field": "battery_voltage_mV", "min": 7000, "max": 8400, "severity": "warning"},
            {"field": "battery_voltage_mV", "min": 6600, "severity": "critical"}
        ],
        "flags": [{"field": "uab_crit", "severity": "critical"}]
    });
    let put = |body: Value, who| w.send(w.c.put(w.url(path)).json(&body), who);
    let (status, _) = put(set.clone(), &w.operator).await;
    assert_eq!(status, 403, "limits are an admin's");
    let typo =
        json!({"limits": [{"field": "battery_voltage_mv", "min": 1, "severity": "warning"}]});
    let (status, e) = put(typo, &w.admin).await;
    assert_eq!(
        (status, e["field"].as_str()),
        (422, Some("limits[0].field")),
        "{e}"
    );
    let (status, e) = put(
        json!({"limits": [{"field": "uab_crit", "severity": "loud"}]}),
        &w.admin,
    )
    .await;
    assert_eq!(status, 422, "{e}");
    let (status, got) = put(set, &w.admin).await;
    assert_eq!(status, 200, "{got}");
    assert_eq!(got["defaults"], false);
    assert_eq!(got["limits"].as_array().unwrap().len(), 2);
    let (status, e) = w
        .get("/api/v1/satellites/999999/alarm-limits", &w.viewer)
        .await;
    assert_eq!(status, 404, "{e}");
}

/// The housekeeping series: both passes (`pass`, then `up2`, the second at `later`), in time
/// order, JSON and CSV, paged; every numeric field without `fields`.
async fn housekeeping_series_across_passes(
    w: &World,
    pass: i64,
    up2: &Value,
    later: DateTime<Utc>,
) {
    let sat = w.sat();
    // The housekeeping series: both passes, in time order, JSON and CSV, paged.
    let hk = format!("/api/v1/satellites/{sat}/housekeeping?fields=battery_voltage_mV,uab_crit");
    let (status, h) = w.get(&hk, &w.viewer).await;
    assert_eq!(status, 200, "{h}");
    assert_eq!(h["fields"], json!(["battery_voltage_mV", "uab_crit"]));
    let volts: Vec<f64> = h["columns"]["battery_voltage_mV"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(volts, [7900.0, 6900.0, 6800.0, 6500.0, 6950.0, 7950.0]);
    assert_eq!(h["columns"]["uab_crit"][3], 1.0);
    assert_eq!(h["time_utc"][0], estimator::time::format_utc(&t0()));
    assert_eq!(h["pass_id"][5], up2["id"]);
    assert!(h["next"].is_null());
    let (status, h) = w
        .get(
            &format!("{hk}&to={}", estimator::time::format_utc(&later)),
            &w.viewer,
        )
        .await;
    assert_eq!((status, h["time_utc"].as_array().unwrap().len()), (200, 4));
    let (status, page) = w.get(&format!("{hk}&limit=4"), &w.viewer).await;
    assert_eq!(status, 200);
    assert_eq!(page["time_utc"].as_array().unwrap().len(), 4);
    let (_, rest) = w.get(page["next"].as_str().unwrap(), &w.viewer).await;
    assert_eq!(
        rest["columns"]["battery_voltage_mV"],
        json!([6950.0, 7950.0])
    );
    let r =
        w.c.get(w.url(&hk))
            .bearer_auth(&w.viewer.token)
            .header("accept", "text/csv")
            .send()
            .await
            .unwrap();
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/csv"));
    let csv = r.text().await.unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("time_utc,pass_id,frame,kind,battery_voltage_mV,uab_crit")
    );
    assert_eq!(
        lines.next().unwrap(),
        format!(
            "{},{pass},0,beacon,7900,0",
            estimator::time::format_utc(&t0())
        )
    );
    assert_eq!(lines.count(), 5);
    for (query, field) in [
        ("fields=nope", "fields"),
        ("limit=0", "limit"),
        ("from=yesterday", "from"),
        ("cursor=zz", "cursor"),
        ("format=xml", "format"),
    ] {
        let (status, e) = w
            .get(
                &format!("/api/v1/satellites/{sat}/housekeeping?{query}"),
                &w.viewer,
            )
            .await;
        assert_eq!(
            (status, e["field"].as_str()),
            (422, Some(field)),
            "{query}: {e}"
        );
    }
    let (status, _) = w
        .get("/api/v1/satellites/999999/housekeeping", &w.viewer)
        .await;
    assert_eq!(status, 404);
    // Without `fields`: every numeric field the frames carry.
    let (_, all) = w
        .get(&format!("/api/v1/satellites/{sat}/housekeeping"), &w.viewer)
        .await;
    let fields = all["fields"].as_array().unwrap();
    assert!(
        fields.contains(&json!("battery_temp1_degC")) && fields.contains(&json!("uab_min")),
        "{fields:?}"
    );
}

/// A SiDS frame is checked at intake like an uploaded one.
#[tokio::test(flavor = "multi_thread")]
async fn a_live_frame_out_of_limits_opens_an_alarm() {
    let dir = tempfile::tempdir().unwrap();
    let w = World::new(dir.path()).await;
    let frame = magops::beacons::encode_beacon(
        "RS13S",
        "R2ANF",
        &[
            ("battery_voltage_mV", 7950.0),
            ("board_temp_degC", 0.0),
            ("battery_temp3_degC", 52.0),
        ],
    );
    let form = [
        ("noradID", "43595".to_string()),
        ("source", "R2ANF".to_string()),
        ("timestamp", estimator::time::format_utc(&Utc::now())),
        ("frame", hex::encode_upper(frame)),
        ("locator", "longLat".to_string()),
        ("longitude", "39.950E".to_string()),
        ("latitude", "43.410N".to_string()),
    ];
    let req = w.c.post(w.url("/api/v1/sids/telemetry")).form(&form);
    let (status, taken) = w.send(req, &w.operator).await;
    assert_eq!(status, 201, "{taken}");
    let open = alarms(&w, "").await;
    assert_eq!(open.len(), 1, "{open:?}");
    assert_eq!(open[0]["field"], "battery_temp3_degC");
    assert_eq!(
        open[0]["severity"], "warning",
        "52 °C: above the defaults' 45 °C warning, below the 60 °C critical"
    );
    assert_eq!(open[0]["first_pass_id"], taken["pass_id"]);
    let (_, h) = w
        .get(
            &format!(
                "/api/v1/satellites/{}/housekeeping?fields=battery_temp3_degC",
                w.sat()
            ),
            &w.viewer,
        )
        .await;
    assert_eq!(h["columns"]["battery_temp3_degC"], json!([52.0]));
}

/// Each of the three alarms queued one `telemetry.limit` event and one audit entry, and the
/// metric counts them by severity.
async fn each_alarm_was_announced_once(w: &World) {
    // Each alarm queued one event and one audit entry.
    let pool = w.pool().await;
    let events: Vec<(String, String)> = sqlx::query_as(
        "SELECT object, payload FROM webhook_events WHERE kind = 'telemetry.limit' ORDER BY id",
    )
    .fetch_all(&pool)
    .await
    .unwrap();
    assert_eq!(events.len(), 3, "{events:?}");
    let first: Value = serde_json::from_str(&events[0].1).unwrap();
    assert_eq!(first["field"], "battery_voltage_mV");
    assert_eq!(first["severity"], "warning");
    assert_eq!(first["value"], 6900.0);
    let (_, audit) = w.get("/api/v1/audit?action=alarm.open", &w.viewer).await;
    assert_eq!(audit["items"].as_array().unwrap().len(), 3, "{audit}");
    assert_eq!(
        (metric(w, "critical").await, metric(w, "warning").await),
        (2.0, 1.0)
    );
}

/// Paging by cursor walks every alarm once, in order.
async fn paging_walks_every_alarm_once(w: &World) {
    // Paging by cursor walks every alarm once, in order.
    let mut seen = Vec::new();
    let mut next = Some("/api/v1/alarms?state=all&limit=1".to_string());
    while let Some(n) = next {
        let (status, page) = w.get(&n, &w.viewer).await;
        assert_eq!(status, 200, "{page}");
        seen.extend(
            page["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|a| a["id"].as_i64().unwrap()),
        );
        next = page["next"].as_str().map(String::from);
    }
    let all: Vec<i64> = alarms(w, "?state=all")
        .await
        .iter()
        .map(|a| a["id"].as_i64().unwrap())
        .collect();
    assert_eq!(seen, all);
}
