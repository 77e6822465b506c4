//! Concurrency: many writers at once get their turn (never a 500), and a short version of
//! `magops bench load` (the full one is `magops bench load --seconds 60 --clients 50`).
mod common;
use common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

/// Issue 10: 60 concurrent `POST /passes/{id}/runs` while the workers reconstruct. Each is a
/// transaction that reads the pass and then writes the run; as deferred transactions, every one
/// that lost the race to another's commit was refused at once with SQLITE_BUSY and answered 500.
#[tokio::test(flavor = "multi_thread")]
async fn concurrent_reruns_while_reconstructing_are_all_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("r.db");
    let admin = token(&db, "admin", "admin");
    let oleg = token(&db, "oleg", "operator");
    let mut s = Server::start(
        &db,
        &["--no-demo", "--workers", "2", "--max-queued-runs", "100"],
    );
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let upload = |seconds: f64| {
        let (c, url, oleg) = (
            c.clone(),
            s.url(&format!("/api/v1/satellites/{sat}/passes")),
            oleg.clone(),
        );
        async move {
            let (_, sim) = simulated(seconds);
            c.post(url)
                .bearer_auth(&oleg)
                .header("content-type", "text/csv")
                .body(sim.telemetry.to_csv())
                .json_value()
                .await
        }
    };
    let short = upload(60.0).await;
    let long = upload(600.0).await;
    let pass = short["id"].as_i64().unwrap();
    let long_run = long["run_id"].as_i64().unwrap();
    // Wait until the long pass is being reconstructed (its progress writes go on meanwhile).
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let r = c
            .get(s.url(&format!("/api/v1/runs/{long_run}")))
            .bearer_auth(&oleg)
            .json_value()
            .await;
        if r["status"] != "queued" {
            break;
        }
        assert!(Instant::now() < deadline, "the run never started");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let n = 60;
    let answers = futures_join(
        (0..n)
            .map(|_| {
                let (c, url, oleg) = (
                    c.clone(),
                    s.url(&format!("/api/v1/passes/{pass}/runs")),
                    oleg.clone(),
                );
                tokio::spawn(async move {
                    let r = c.post(url).bearer_auth(&oleg).send().await.unwrap();
                    let status = r.status().as_u16();
                    (status, r.json::<Value>().await.unwrap_or(Value::Null))
                })
            })
            .collect(),
    )
    .await;
    let failed: Vec<&(u16, Value)> = answers.iter().filter(|(st, _)| *st != 202).collect();
    assert!(
        failed.is_empty(),
        "{} of {n} reruns were not accepted: {failed:?}",
        failed.len()
    );
    let mut ids: Vec<i64> = answers
        .iter()
        .map(|(_, v)| v["id"].as_i64().unwrap())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), n);
    let runs = c
        .get(s.url(&format!("/api/v1/passes/{pass}/runs?limit=500")))
        .bearer_auth(&oleg)
        .json_value()
        .await;
    assert_eq!(runs["items"].as_array().unwrap().len(), n + 1);
    // And they all get done.
    for id in ids {
        let r = wait_run(&c, &mut s, &oleg, id, 600).await;
        assert_eq!(r["status"], "succeeded", "{r}");
    }
}

async fn futures_join<T>(handles: Vec<tokio::task::JoinHandle<T>>) -> Vec<T> {
    let mut out = Vec::with_capacity(handles.len());
    for h in handles {
        out.push(h.await.unwrap());
    }
    out
}

/// The mixed load for 12 s (CI-sized): 50 clients, two workers; the bench itself asserts no
/// 5xx, every accepted run finished, distinct uplink sequence numbers and table counts equal to
/// the accepted requests, and exits non-zero otherwise.
#[test]
fn mixed_load_for_a_few_seconds_has_no_5xx_and_counts_add_up() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("load.json");
    let run = std::process::Command::new(BIN)
        .args([
            "bench",
            "load",
            "--seconds",
            "12",
            "--clients",
            "50",
            "--workers",
            "2",
            "--pass-seconds",
            "60",
            "--out",
        ])
        .arg(&out)
        .env("MAGOPS_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    println!("{stdout}");
    let f: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(f["failures"], json!([]));
    for r in f["routes"].as_array().unwrap() {
        assert!(r["requests"].as_u64().unwrap() > 0, "route never hit: {r}");
    }
    for k in ["uploads", "reruns", "uplink_drafts", "approvals"] {
        assert!(
            f["accepted"][k].as_u64().unwrap() > 0,
            "no {k} accepted: {f}"
        );
    }
    assert_eq!(f["runs_failed"], 0);
}
