//! A TNC link (issue 25 item 3), through the real HTTP server: `POST /api/v1/uplinks/{id}/transmit`
//! hands an approved, unexpired package's KISS frame to a KISS-over-TCP TNC (here a local
//! listener standing in for Direwolf's port 8001), which checks the framing (FEND … FEND,
//! command 0x00, FESC/TFEND/TFESC escapes) and the AX.25 addresses by its own decoding; refused
//! as a download is, audited, and 503 without a TNC or with one that cannot be reached. Before
//! this there was no such route (404) and no `--tnc`.
mod common;

use common::*;
use serde_json::{json, Value};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::AsyncReadExt;

/// `k_a` whose float32 is C0 DB 20 41 (little-endian): the package then holds a FEND and a
/// FESC, so that the KISS frame must escape both.
fn k_a_with_fend_and_fesc() -> f64 {
    f64::from(f32::from_bits(0x4120_DBC0))
}

/// A KISS TNC on a local port: every connection's bytes, read to its end, in order.
struct Tnc {
    url: String,
    connections: Arc<AtomicUsize>,
    frames: tokio::sync::mpsc::UnboundedReceiver<Vec<u8>>,
}

async fn tnc() -> Tnc {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("kiss+tcp://{}", listener.local_addr().unwrap());
    let connections = Arc::new(AtomicUsize::new(0));
    let (tx, frames) = tokio::sync::mpsc::unbounded_channel();
    let count = connections.clone();
    tokio::spawn(async move {
        while let Ok((mut s, _)) = listener.accept().await {
            count.fetch_add(1, Ordering::SeqCst);
            let tx = tx.clone();
            tokio::spawn(async move {
                let mut got = Vec::new();
                let _ = s.read_to_end(&mut got).await;
                let _ = tx.send(got);
            });
        }
    });
    Tnc {
        url,
        connections,
        frames,
    }
}

/// The frames of a KISS stream, decoded here independently of the service: each (command
/// byte, unescaped bytes); panics on a stream that does not begin and end with FEND or on an
/// escape other than FESC TFEND / FESC TFESC.
fn kiss_frames(stream: &[u8]) -> Vec<(u8, Vec<u8>)> {
    assert_eq!(
        stream.first(),
        Some(&0xC0),
        "starts with FEND: {stream:02X?}"
    );
    assert_eq!(stream.last(), Some(&0xC0), "ends with FEND: {stream:02X?}");
    let mut out = Vec::new();
    for chunk in stream.split(|&b| b == 0xC0).filter(|c| !c.is_empty()) {
        let mut frame = Vec::new();
        let mut bytes = chunk[1..].iter();
        while let Some(&b) = bytes.next() {
            if b == 0xDB {
                match bytes.next() {
                    Some(0xDC) => frame.push(0xC0),
                    Some(0xDD) => frame.push(0xDB),
                    other => panic!("FESC followed by {other:02X?}"),
                }
            } else {
                frame.push(b);
            }
        }
        out.push((chunk[0], frame));
    }
    out
}

/// An AX.25 address field: (callsign, SSID, extension bit).
fn address(a: &[u8]) -> (String, u8, bool) {
    let call: String = a[..6].iter().map(|&b| char::from(b >> 1)).collect();
    (
        call.trim_end().to_string(),
        (a[6] >> 1) & 0x0F,
        a[6] & 1 == 1,
    )
}

struct Mission {
    s: Server,
    sat: i64,
    run: i64,
    admin: String,
    bob: String,
    oleg: String,
    vera: String,
}

/// A service with `tnc` as its TNC, SiriusSat-1, station R2ANF and a succeeded run.
async fn mission(dir: &std::path::Path, tnc: Option<&str>) -> Mission {
    let db = dir.join("tnc.db");
    let admin = token(&db, "admin", "admin");
    let bob = token(&db, "bob", "approver");
    let oleg = token(&db, "oleg", "operator");
    let vera = token(&db, "vera", "viewer");
    let addr = tnc.map(|t| magops::radio::tnc::TncAddr::parse(t).unwrap());
    let mut s = Server::in_process_with(&db, |c| c.tnc = addr);
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let station = c
        .post(s.url("/api/v1/stations"))
        .bearer_auth(&admin)
        .json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"}))
        .status_code()
        .await;
    assert_eq!(station, 201);
    let (_, sim) = simulated(900.0);
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let run = up["run_id"].as_i64().expect("a run queued");
    let done = wait_run(&c, &mut s, &admin, run, 300).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    Mission {
        s,
        sat,
        run,
        admin,
        bob,
        oleg,
        vera,
    }
}

impl Mission {
    /// A draft by the admin, valid for `hours`, approved by bob when `approve`; its id.
    async fn package(&self, hours: f64, approve: bool) -> i64 {
        let c = client();
        let r = c
            .post(self.s.url(&format!("/api/v1/satellites/{}/uplinks", self.sat)))
            .bearer_auth(&self.admin)
            .json(&json!({"run_id": self.run, "k_omega": 2e4, "k_a": k_a_with_fend_and_fesc(), "valid_hours": hours}))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 201);
        let id = r.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
        if approve {
            let (status, body) = self.act(id, "approve", &self.bob).await;
            assert_eq!(status, 200, "{body}");
        }
        id
    }

    async fn act(&self, id: i64, action: &str, who: &str) -> (u16, Value) {
        let r = client()
            .post(self.s.url(&format!("/api/v1/uplinks/{id}/{action}")))
            .bearer_auth(who)
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap_or(Value::Null))
    }

    /// `GET /download?format=…` by oleg: status and bytes.
    async fn download(&self, id: i64, format: &str) -> (u16, Vec<u8>) {
        let r = client()
            .get(
                self.s
                    .url(&format!("/api/v1/uplinks/{id}/download?format={format}")),
            )
            .bearer_auth(&self.oleg)
            .send()
            .await
            .unwrap();
        (r.status().as_u16(), r.bytes().await.unwrap().to_vec())
    }

    /// The audit entries of `action` on uplink `id`.
    async fn audited(&self, id: i64, action: &str) -> Vec<Value> {
        let page = get_json(
            &client(),
            &self.s,
            &self.admin,
            &format!("/api/v1/audit?action={action}&limit=100"),
        )
        .await;
        page["items"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["object"] == format!("uplink/{id}"))
            .cloned()
            .collect()
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn an_approved_package_goes_to_the_tnc_as_one_escaped_kiss_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut tnc = tnc().await;
    let m = mission(dir.path(), Some(&tnc.url)).await;
    let id = m.package(24.0, false).await;
    // A viewer may not; a draft is refused as its download is (409), and nothing is sent.
    assert_eq!(m.act(id, "transmit", &m.vera).await.0, 403);
    let (status, body) = m.act(id, "transmit", &m.oleg).await;
    assert_eq!(
        (status, m.download(id, "kiss").await.0),
        (409, 409),
        "{body}"
    );
    assert!(body["detail"]
        .as_str()
        .unwrap()
        .contains("only an approved package"));
    assert_eq!(m.act(999_999, "transmit", &m.oleg).await.0, 404);
    // Approved: the frame goes out.
    let (status, _) = m.act(id, "approve", &m.bob).await;
    assert_eq!(status, 200);
    let (status, out) = m.act(id, "transmit", &m.oleg).await;
    assert_eq!(status, 200, "{out}");
    let got = tokio::time::timeout(Duration::from_secs(30), tnc.frames.recv())
        .await
        .expect("the TNC got the frame")
        .unwrap();
    assert_eq!(
        tnc.connections.load(Ordering::SeqCst),
        1,
        "refusals connect to no TNC"
    );
    assert_eq!(
        out["bytes_accepted"].as_u64(),
        Some(got.len() as u64),
        "{out}"
    );
    assert_eq!(out["tnc"], tnc.url.as_str());
    // The same bytes as the KISS download, escaping a FEND and a FESC of the package.
    let (status, kiss) = m.download(id, "kiss").await;
    assert_eq!(status, 200);
    assert_eq!(got, kiss);
    assert!(
        got.windows(2).any(|w| w == [0xDB, 0xDC]),
        "a FEND escaped: {got:02X?}"
    );
    assert!(
        got.windows(2).any(|w| w == [0xDB, 0xDD]),
        "a FESC escaped: {got:02X?}"
    );
    let frames = kiss_frames(&got);
    assert_eq!(frames.len(), 1, "one KISS frame");
    let (command, frame) = &frames[0];
    assert_eq!(*command, 0x00, "data frame, port 0");
    // AX.25 UI frame: RS13S (the satellite) <- R2ANF (the station), no FCS (the TNC adds it).
    assert_eq!(address(&frame[0..7]), ("RS13S".to_string(), 0, false));
    assert_eq!(address(&frame[7..14]), ("R2ANF".to_string(), 0, true));
    assert_eq!((frame[14], frame[15]), (0x03, 0xF0), "UI, no layer 3");
    let (_, package) = m.download(id, "raw").await;
    assert_eq!(&frame[16..], package.as_slice());
    assert_eq!(
        &package[30..34],
        &[0xC0, 0xDB, 0x20, 0x41],
        "k_a as drafted"
    );
    assert_eq!(out["ax25_bytes"].as_u64(), Some(frame.len() as u64));
    assert_eq!(
        (out["source"].as_str(), out["destination"].as_str()),
        (Some("R2ANF"), Some("RS13S"))
    );
    // Audited like a download; the package stays approved until marked sent.
    let audit = m.audited(id, "uplink.transmit").await;
    assert_eq!(audit.len(), 1, "{audit:?}");
    assert!(
        audit[0]["detail"].as_str().unwrap().contains(&tnc.url),
        "{audit:?}"
    );
    let u = get_json(&client(), &m.s, &m.oleg, &format!("/api/v1/uplinks/{id}")).await;
    assert_eq!(u["state"], "approved");
    // Sent, cancelled and expired packages are refused, as their downloads are.
    let (status, _) = m.act(id, "sent", &m.oleg).await;
    assert_eq!(status, 200);
    let cancelled = m.package(24.0, true).await;
    assert_eq!(m.act(cancelled, "cancel", &m.oleg).await.0, 200);
    let expiring = m.package(3.0 / 3600.0, true).await;
    let deadline = Instant::now() + Duration::from_secs(30);
    while get_json(
        &client(),
        &m.s,
        &m.oleg,
        &format!("/api/v1/uplinks/{expiring}"),
    )
    .await["downloadable"]
        == true
    {
        assert!(
            Instant::now() < deadline,
            "uplink {expiring} did not expire"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    for (which, refused) in [
        ("sent", id),
        ("cancelled", cancelled),
        ("expired", expiring),
    ] {
        let (status, body) = m.act(refused, "transmit", &m.oleg).await;
        let download = m.download(refused, "kiss").await.0;
        assert_eq!((status, download), (409, 409), "{which}: {body}");
    }
    let (status, body) = m.act(expiring, "transmit", &m.oleg).await;
    assert!(
        body["detail"].as_str().unwrap().contains("expired"),
        "{status} {body}"
    );
    assert_eq!(
        tnc.connections.load(Ordering::SeqCst),
        1,
        "refusals connect to no TNC"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn no_tnc_or_an_unreachable_one_is_503_and_the_package_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    // A port just freed: nothing listens there.
    let closed = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("kiss+tcp://{}", l.local_addr().unwrap())
    };
    let m = mission(dir.path(), Some(&closed)).await;
    let id = m.package(24.0, true).await;
    let (status, body) = m.act(id, "transmit", &m.oleg).await;
    assert_eq!(status, 503, "{body}");
    assert!(
        body["detail"].as_str().unwrap().contains("did not take"),
        "{body}"
    );
    assert_eq!(m.audited(id, "uplink.transmit_failed").await.len(), 1);
    let u = get_json(&client(), &m.s, &m.oleg, &format!("/api/v1/uplinks/{id}")).await;
    assert_eq!(
        (u["state"].as_str(), u["downloadable"].as_bool()),
        (Some("approved"), Some(true))
    );
    // The same database served without --tnc: 503 saying how to configure one.
    let (db, oleg) = (m.s.db.clone(), m.oleg.clone());
    drop(m);
    let s = Server::in_process(&db, None);
    let r = client()
        .post(s.url(&format!("/api/v1/uplinks/{id}/transmit")))
        .bearer_auth(&oleg)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 503);
    assert!(r.headers()["content-type"]
        .to_str()
        .unwrap()
        .starts_with("application/problem+json"));
    let body: Value = r.json().await.unwrap();
    assert!(
        body["detail"]
            .as_str()
            .unwrap()
            .contains("--tnc kiss+tcp://"),
        "{body}"
    );
}

/// `--tnc` is checked when the service starts: a bad URL stops it with a clear error.
#[test]
fn a_bad_tnc_url_stops_the_service_at_startup() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("bad.db");
    for (bad, says) in [
        ("tcp://localhost:8001", "kiss+tcp://HOST:PORT"),
        ("kiss+tcp://localhost:0", "1–65535"),
        ("kiss+tcp://localhost:8001/tnc", "no user, path"),
    ] {
        let out = std::process::Command::new(BIN)
            .args(["serve", "--addr", "127.0.0.1:0", "--no-demo", "--db"])
            .arg(db_arg(&db))
            .args(["--tnc", bad])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad} was taken");
        assert!(err.contains("--tnc") && err.contains(says), "{bad}: {err}");
    }
    // The same through MAGOPS_TNC.
    let out = std::process::Command::new(BIN)
        .args(["serve", "--addr", "127.0.0.1:0", "--no-demo", "--db"])
        .arg(db_arg(&db))
        .env("MAGOPS_TNC", "kiss+tcp://[::1")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("ends with `]`"));
}
