//! `magops bench queue`: reconstruction runs per minute with one and with two `magops worker`
//! processes sharing one queue, on SQLite and (with `--pg`) on PostgreSQL, and the requests per
//! second of a pass page (`GET /passes/{id}` and `GET /runs/{id}`) on an API-only instance.
//! Each measurement has a fresh database: a temporary SQLite file, or a new schema of the
//! PostgreSQL database. The runs are queued first (uploads with no worker running), then the
//! workers start and the clock runs until the queue is empty; every run must succeed once.
use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::Value;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Args, Debug, Clone)]
pub struct QueueArgs {
    /// Runs queued per measurement.
    #[arg(long, default_value_t = 24)]
    pub runs: usize,
    /// Length of each uploaded simulated pass [s, 1 Hz].
    #[arg(long, default_value_t = 900.0)]
    pub pass_seconds: f64,
    /// Also measure on this PostgreSQL database (a schema of its own per measurement).
    #[arg(long, env = "MAGOPS_BENCH_PG")]
    pub pg: Option<String>,
    /// Seconds of pass-page requests per backend.
    #[arg(long, default_value_t = 10)]
    pub page_seconds: u64,
    /// Concurrent clients of the pass page.
    #[arg(long, default_value_t = 20)]
    pub clients: usize,
}

/// A child `magops` process, killed when dropped.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `magops ARGS` and waits for its line starting with `ready`; gives what follows it.
fn spawn(args: &[&str]) -> Result<(Child, String)> {
    let (child, ready) = super::start_ready(args)?;
    Ok((Child(child), ready))
}

/// A fresh database for one measurement: a SQLite file in `dir`, or a new schema of `pg`.
async fn fresh_db(dir: &std::path::Path, pg: Option<&str>, name: &str) -> Result<String> {
    let Some(base) = pg else {
        return Ok(dir
            .join(format!("{name}.db"))
            .to_string_lossy()
            .into_owned());
    };
    let schema = format!(
        "bench_{}_{}_{name}",
        std::process::id(),
        chrono::Utc::now().timestamp_millis()
    );
    let pool = crate::db::open(base).await?;
    sqlx::query(&format!("CREATE SCHEMA {schema}"))
        .execute(&pool)
        .await?;
    pool.close().await;
    let sep = if base.contains('?') { '&' } else { '?' };
    Ok(format!("{base}{sep}options=-c%20search_path%3D{schema}"))
}

/// One backend's figures.
struct Figures {
    backend: &'static str,
    /// (worker processes, runs, seconds).
    queue: Vec<(usize, usize, f64)>,
    page_requests: u64,
    page_seconds: f64,
}

/// Queues `a.runs` runs through an API-only instance, then starts `workers` worker processes
/// and times them until the queue is empty. Returns the seconds and the API's address and the
/// admin token (for the pass page), with the API process.
async fn measure_queue(
    db: &str,
    workers: usize,
    a: &QueueArgs,
    csv: &str,
) -> Result<(f64, Child, String, String, i64, i64)> {
    let pool = crate::db::open(db).await?;
    let (_, token) = crate::db::create_token(&pool, "bench", crate::db::Role::Admin, 1).await?;
    let (api, addr) = spawn(&[
        "serve",
        "--addr",
        "127.0.0.1:0",
        "--no-demo",
        "--workers",
        "0",
        "--max-queued-runs",
        "100000",
        "--db",
        db,
    ])?;
    let addr = format!("http://{addr}");
    let http = reqwest::Client::new();
    let url = |p: &str| format!("{addr}/api/v1{p}");
    let sat: Value = http
        .post(url("/satellites/presets/siriussat-1"))
        .bearer_auth(&token)
        .send()
        .await?
        .json()
        .await?;
    let sat = sat["id"].as_i64().context("no satellite")?;
    let (mut pass, mut run) = (0, 0);
    for _ in 0..a.runs {
        let up: Value = http
            .post(url(&format!("/satellites/{sat}/passes?duplicate=allow")))
            .bearer_auth(&token)
            .header("content-type", "text/csv")
            .body(csv.to_string())
            .send()
            .await?
            .json()
            .await?;
        pass = up["id"].as_i64().context("upload refused")?;
        run = up["run_id"].as_i64().context("no run queued")?;
    }
    let started = Instant::now();
    let mut procs = Vec::new();
    for _ in 0..workers {
        procs.push(spawn(&["worker", "--workers", "1", "--db", db])?.0);
    }
    let deadline = started + Duration::from_secs(3600);
    loop {
        let open: i64 =
            sqlx::query_scalar("SELECT count(*) FROM runs WHERE status IN ('queued', 'running')")
                .fetch_one(&pool)
                .await?;
        if open == 0 {
            break;
        }
        if Instant::now() > deadline {
            bail!("{open} runs still open after an hour");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let seconds = started.elapsed().as_secs_f64();
    let (ok, once): (i64, i64) = sqlx::query_as("SELECT (SELECT count(*) FROM runs WHERE status = 'succeeded'), (SELECT count(DISTINCT object) FROM audit WHERE action = 'run.succeeded')")
        .fetch_one(&pool)
        .await?;
    if ok != a.runs as i64 || once != ok {
        bail!("{ok} of {} runs succeeded ({once} success entries)", a.runs);
    }
    drop(procs);
    pool.close().await;
    Ok((seconds, api, addr, token, pass, run))
}

/// Pass-page requests (`GET /passes/{id}`, then `GET /runs/{id}`) from `clients` for `secs`.
async fn pass_page(
    addr: &str,
    token: &str,
    pass: i64,
    run: i64,
    a: &QueueArgs,
) -> Result<(u64, f64)> {
    let http = reqwest::Client::new();
    let done = Arc::new(AtomicU64::new(0));
    let failed = Arc::new(AtomicU64::new(0));
    let until = Instant::now() + Duration::from_secs(a.page_seconds);
    let started = Instant::now();
    let tasks: Vec<_> = (0..a.clients)
        .map(|_| {
            let (http, done, failed) = (http.clone(), done.clone(), failed.clone());
            let urls = [
                format!("{addr}/api/v1/passes/{pass}"),
                format!("{addr}/api/v1/runs/{run}"),
            ];
            let token = token.to_string();
            tokio::spawn(async move {
                let mut i = 0;
                while Instant::now() < until {
                    let r = http
                        .get(&urls[i % 2])
                        .bearer_auth(&token)
                        .header("accept-encoding", "identity")
                        .send()
                        .await;
                    let ok = match r {
                        Ok(r) => r.status().is_success() && r.bytes().await.is_ok(),
                        Err(_) => false,
                    };
                    let counter = if ok { &done } else { &failed };
                    counter.fetch_add(1, Ordering::Relaxed);
                    i += 1;
                }
            })
        })
        .collect();
    for t in tasks {
        t.await?;
    }
    let failed = failed.load(Ordering::Relaxed);
    if failed > 0 {
        bail!("{failed} pass-page requests failed");
    }
    Ok((
        done.load(Ordering::Relaxed),
        started.elapsed().as_secs_f64(),
    ))
}

/// `magops bench queue`.
pub fn queue(a: &QueueArgs) -> Result<()> {
    let dir = crate::tools::load::scratch_dir("queue")?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let result = rt.block_on(async {
        let mut sc: estimator::sim::Scenario =
            serde_json::from_str(include_str!("../../../examples/tumble.json"))?;
        sc.duration_s = a.pass_seconds;
        let csv = estimator::sim::simulate(&sc)?.telemetry.to_csv();
        let mut backends = vec![("SQLite", None)];
        if let Some(pg) = &a.pg {
            backends.push(("PostgreSQL", Some(pg.as_str())));
        }
        let mut all = Vec::new();
        for (backend, pg) in backends {
            let mut f = Figures {
                backend,
                queue: Vec::new(),
                page_requests: 0,
                page_seconds: 0.0,
            };
            for workers in [1, 2] {
                let db = fresh_db(&dir, pg, &format!("w{workers}")).await?;
                let (secs, api, addr, token, pass, run) =
                    measure_queue(&db, workers, a, &csv).await?;
                eprintln!(
                    "{backend}, {workers} worker process(es): {} runs in {secs:.1} s",
                    a.runs
                );
                f.queue.push((workers, a.runs, secs));
                if workers == 2 {
                    let (n, s) = pass_page(&addr, &token, pass, run, a).await?;
                    f.page_requests = n;
                    f.page_seconds = s;
                }
                drop(api);
            }
            all.push(f);
        }
        anyhow::Ok(all)
    });
    let _ = std::fs::remove_dir_all(&dir);
    let all = result?;
    println!(
        "| backend | worker processes | runs | seconds | runs per minute | pass page req/s ({} clients) |",
        a.clients
    );
    println!("|---|---:|---:|---:|---:|---:|");
    for f in &all {
        for &(workers, runs, secs) in &f.queue {
            let page = if workers == 2 {
                format!("{:.0}", f.page_requests as f64 / f.page_seconds)
            } else {
                String::new()
            };
            println!(
                "| {} | {workers} | {runs} | {secs:.1} | {:.1} | {page} |",
                f.backend,
                runs as f64 * 60.0 / secs
            );
        }
    }
    Ok(())
}
