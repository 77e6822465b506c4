//! `magops bench load`: a mixed load against one `magops serve` with its own database. Clients
//! upload CSV passes, queue reruns, read runs, plots and series, draft uplinks (operator), approve them
//! (approver) and read the audit log, as fast as the service answers, for `--seconds`. Then it
//! waits (with a deadline) for every accepted run to finish and checks the database against
//! what was accepted. It fails on any 5xx or transport error, an unfinished run, a repeated
//! uplink sequence number or a table count that differs from the accepted requests, and prints
//! requests per second and p50/p99 per route.
use anyhow::{bail, Context, Result};
use clap::Args;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Args, Debug, Clone)]
pub struct LoadArgs {
    /// Seconds of load.
    #[arg(long, default_value_t = 60)]
    pub seconds: u64,
    /// Concurrent clients.
    #[arg(long, default_value_t = 50)]
    pub clients: usize,
    /// Reconstruction workers of the service under test (`magops serve --workers`).
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Length of each uploaded simulated pass [s, 1 Hz].
    #[arg(long, default_value_t = 120.0)]
    pub pass_seconds: f64,
    /// Most accepted runs not yet seen finished; beyond it clients poll runs instead of queueing
    /// more, so that two workers can keep up and the drain stays short.
    #[arg(long, default_value_t = 20)]
    pub max_pending_runs: usize,
    /// Deadline for the accepted runs to finish once the load stops [s].
    #[arg(long, default_value_t = 300)]
    pub drain_seconds: u64,
    /// Write the figures as JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The routes measured, in report order.
const ROUTES: [&str; 8] = [
    "POST /satellites/{id}/passes",
    "POST /passes/{id}/runs",
    "GET /runs/{id}",
    "GET /runs/{id}/plots/{file}",
    "POST /satellites/{id}/uplinks",
    "POST /uplinks/{id}/approve",
    "GET /audit",
    "GET /runs/{id}/series",
];
const UPLOAD: usize = 0;
const RERUN: usize = 1;
const RUN: usize = 2;
const PLOT: usize = 3;
const DRAFT: usize = 4;
const APPROVE: usize = 5;
const AUDIT: usize = 6;
const SERIES: usize = 7;

#[derive(Default)]
struct RouteStats {
    latencies_us: Vec<u64>,
    ok: u64,
    refused: u64,
}

fn fresh_stats() -> Vec<RouteStats> {
    (0..ROUTES.len()).map(|_| RouteStats::default()).collect()
}

#[derive(Default)]
struct Book {
    /// Accepted runs not yet seen finished.
    pending: Vec<i64>,
    succeeded: Vec<i64>,
    failed: Vec<i64>,
    passes: Vec<i64>,
    drafts: Vec<i64>,
    sequences: Vec<i64>,
    uploads: u64,
    upload_runs: u64,
    reruns: u64,
    uplinks: u64,
    approvals: u64,
}

struct Shared {
    http: reqwest::Client,
    base: String,
    operator: String,
    approver: String,
    satellite: i64,
    /// The setup run (a long pass) the uplinks are drafted from.
    uplink_run: i64,
    csv: Vec<String>,
    max_pending: usize,
    book: Mutex<Book>,
    stats: Mutex<Vec<RouteStats>>,
    failures: Mutex<Vec<String>>,
    /// The `next` link of the audit page read last.
    audit_next: std::sync::Mutex<Option<String>>,
}

impl Shared {
    fn url(&self, path: &str) -> String {
        format!("{}/api/v1{path}", self.base)
    }

    /// Sends, records the latency, and returns the status and JSON body (Null if none). A 5xx or
    /// a transport error is a failure: recorded, and `None`.
    async fn call(&self, route: usize, req: reqwest::RequestBuilder) -> Option<(u16, Value)> {
        let t = Instant::now();
        let result = async {
            let r = req.send().await?;
            let status = r.status().as_u16();
            let bytes = r.bytes().await?.to_vec();
            Ok::<_, reqwest::Error>((status, bytes))
        }
        .await;
        let us = t.elapsed().as_micros() as u64;
        let mut fail = None;
        let out = match result {
            Ok((status, bytes)) => {
                let body = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
                if status >= 500 {
                    fail = Some(format!(
                        "{} answered {status}: {}",
                        ROUTES[route],
                        String::from_utf8_lossy(&bytes)
                    ));
                    None
                } else {
                    Some((status, body))
                }
            }
            Err(e) => {
                fail = Some(format!("{}: {e}", ROUTES[route]));
                None
            }
        };
        {
            let mut stats = self.stats.lock().unwrap();
            let s = &mut stats[route];
            s.latencies_us.push(us);
            match &out {
                Some((status, _)) if *status < 300 => s.ok += 1,
                Some(_) => s.refused += 1,
                None => {}
            }
        }
        if let Some(f) = fail {
            self.failures.lock().unwrap().push(f);
        }
        out
    }

    fn unexpected(&self, what: String) {
        self.failures.lock().unwrap().push(what);
    }

    async fn upload(&self, rng: &mut ChaCha8Rng) {
        let body = self.csv[rng.random_range(0..self.csv.len())].clone();
        let req = self
            .http
            // Four bodies, uploaded again and again: duplicates are meant here.
            .post(self.url(&format!(
                "/satellites/{}/passes?duplicate=allow",
                self.satellite
            )))
            .bearer_auth(&self.operator)
            .header("content-type", "text/csv")
            .body(body);
        match self.call(UPLOAD, req).await {
            Some((201, v)) => {
                let mut b = self.book.lock().unwrap();
                b.uploads += 1;
                if let Some(id) = v["id"].as_i64() {
                    b.passes.push(id);
                }
                if let Some(run) = v["run_id"].as_i64() {
                    b.upload_runs += 1;
                    b.pending.push(run);
                }
            }
            Some((s, v)) => self.unexpected(format!("upload answered {s}: {v}")),
            None => {}
        }
    }

    async fn rerun(&self, rng: &mut ChaCha8Rng) {
        let pass = {
            let b = self.book.lock().unwrap();
            b.passes[rng.random_range(0..b.passes.len())]
        };
        let req = self
            .http
            .post(self.url(&format!("/passes/{pass}/runs")))
            .bearer_auth(&self.operator);
        match self.call(RERUN, req).await {
            Some((202, v)) => {
                let mut b = self.book.lock().unwrap();
                b.reruns += 1;
                if let Some(run) = v["id"].as_i64() {
                    b.pending.push(run);
                }
            }
            Some((s, v)) => self.unexpected(format!("rerun of pass {pass} answered {s}: {v}")),
            None => {}
        }
    }

    /// Reads a run: a pending one if there is any (and books it when finished), else a done one.
    async fn read_run(&self, rng: &mut ChaCha8Rng) {
        let id = {
            let b = self.book.lock().unwrap();
            if !b.pending.is_empty() {
                b.pending[rng.random_range(0..b.pending.len())]
            } else {
                b.succeeded[rng.random_range(0..b.succeeded.len())]
            }
        };
        let req = self
            .http
            .get(self.url(&format!("/runs/{id}")))
            .bearer_auth(&self.operator);
        match self.call(RUN, req).await {
            Some((200, v)) => self.book_run(id, &v),
            Some((s, v)) => self.unexpected(format!("run {id} answered {s}: {v}")),
            None => {}
        }
    }

    fn book_run(&self, id: i64, v: &Value) {
        let status = v["status"].as_str().unwrap_or("");
        if status == "succeeded" || status == "failed" {
            let mut b = self.book.lock().unwrap();
            if let Some(i) = b.pending.iter().position(|&r| r == id) {
                b.pending.swap_remove(i);
                if status == "succeeded" {
                    b.succeeded.push(id);
                } else {
                    b.failed.push(id);
                }
            }
        }
    }

    async fn plot(&self, rng: &mut ChaCha8Rng) {
        let id = {
            let b = self.book.lock().unwrap();
            b.succeeded[rng.random_range(0..b.succeeded.len())]
        };
        let name =
            ["field_magnitude", "residuals", "quaternion", "ekf_bias"][rng.random_range(0..4)];
        let req = self
            .http
            .get(self.url(&format!("/runs/{id}/plots/{name}.svg")))
            .bearer_auth(&self.operator);
        match self.call(PLOT, req).await {
            Some((200, _)) | None => {}
            Some((s, v)) => self.unexpected(format!("plot {name} of run {id} answered {s}: {v}")),
        }
    }

    /// The series a pass page plots, as the dashboard asks for it (`digits=6`, gzip): its
    /// bytes are kept compressed once the run finished, so only the transfer is measured.
    async fn series(&self, rng: &mut ChaCha8Rng) {
        let id = {
            let b = self.book.lock().unwrap();
            b.succeeded[rng.random_range(0..b.succeeded.len())]
        };
        let req = self
            .http
            .get(self.url(&format!("/runs/{id}/series?digits=6")))
            .header(reqwest::header::ACCEPT_ENCODING, "gzip")
            .bearer_auth(&self.operator);
        match self.call(SERIES, req).await {
            Some((200, _)) | None => {}
            Some((s, v)) => self.unexpected(format!("series of run {id} answered {s}: {v}")),
        }
    }

    async fn draft(&self) {
        let req = self
            .http
            .post(self.url(&format!("/satellites/{}/uplinks", self.satellite)))
            .bearer_auth(&self.operator)
            .json(&json!({"run_id": self.uplink_run, "k_omega": 2e4, "k_a": 10.0}));
        // 4xx (422: limits, 409: state) is a legitimate refusal, counted by `call`.
        if let Some((201, v)) = self.call(DRAFT, req).await {
            let mut b = self.book.lock().unwrap();
            b.uplinks += 1;
            if let (Some(id), Some(seq)) = (v["id"].as_i64(), v["sequence"].as_i64()) {
                b.drafts.push(id);
                b.sequences.push(seq);
            }
        }
    }

    async fn approve(&self, rng: &mut ChaCha8Rng) {
        let id = {
            let mut b = self.book.lock().unwrap();
            if b.drafts.is_empty() {
                None
            } else {
                let i = rng.random_range(0..b.drafts.len());
                Some(b.drafts.swap_remove(i))
            }
        };
        let Some(id) = id else {
            return self.audit(rng).await;
        };
        let req = self
            .http
            .post(self.url(&format!("/uplinks/{id}/approve")))
            .bearer_auth(&self.approver);
        match self.call(APPROVE, req).await {
            Some((200, _)) => self.book.lock().unwrap().approvals += 1,
            Some((s, v)) if s >= 300 => {
                self.unexpected(format!("approval of draft {id} answered {s}: {v}"))
            }
            _ => {}
        }
    }

    /// The newest 100 entries, or (half the time) the page after the one read last.
    async fn audit(&self, rng: &mut ChaCha8Rng) {
        let next = self.audit_next.lock().unwrap().clone();
        let path = match next {
            Some(n) if rng.random_bool(0.5) => n,
            _ => "/api/v1/audit?limit=100".to_string(),
        };
        let req = self
            .http
            .get(format!("{}{path}", self.base))
            .bearer_auth(&self.operator);
        match self.call(AUDIT, req).await {
            Some((200, v)) => {
                *self.audit_next.lock().unwrap() = v["next"].as_str().map(str::to_string);
            }
            Some((s, v)) => self.unexpected(format!("audit answered {s}: {v}")),
            None => {}
        }
    }

    /// One client: picks operations by weight until the deadline.
    async fn client(self: Arc<Self>, seed: u64, until: Instant) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        while Instant::now() < until {
            let full = self.book.lock().unwrap().pending.len() >= self.max_pending;
            match rng.random_range(0..100) {
                0..10 if !full => self.upload(&mut rng).await,
                10..25 if !full => self.rerun(&mut rng).await,
                0..40 => self.read_run(&mut rng).await,
                40..50 => self.plot(&mut rng).await,
                50..55 => self.series(&mut rng).await,
                55..70 => self.draft().await,
                70..82 => self.approve(&mut rng).await,
                _ => self.audit(&mut rng).await,
            }
        }
    }
}

#[derive(Serialize)]
struct RouteFigures {
    route: &'static str,
    requests: usize,
    ok: u64,
    refused_4xx: u64,
    per_second: f64,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
}

#[derive(Serialize)]
struct Figures {
    seconds: f64,
    clients: usize,
    workers: usize,
    pass_seconds: f64,
    requests: usize,
    per_second: f64,
    routes: Vec<RouteFigures>,
    accepted: BTreeMap<&'static str, u64>,
    runs_succeeded: usize,
    runs_failed: usize,
    drain_seconds: f64,
    failures: Vec<String>,
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i] as f64 / 1000.0
}

/// The service under test: this binary's `serve` on port 0 with a fresh database.
struct Service {
    child: std::process::Child,
    base: String,
}

impl Service {
    fn start(db: &std::path::Path, workers: usize) -> Result<Service> {
        let workers = workers.to_string();
        let db = db.to_string_lossy();
        let (child, addr) = super::start_ready(&[
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--no-demo",
            "--db",
            &db,
            "--workers",
            &workers,
            // The load is one operator's: its queue cap is the clients' max_pending instead.
            "--max-queued-runs",
            "100000",
        ])?;
        let base = format!("http://{addr}");
        Ok(Service { child, base })
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn simulated_csv(seconds: f64, seed: u64) -> Result<String> {
    let mut sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../../../examples/tumble.json"))?;
    sc.duration_s = seconds;
    sc.seed = seed;
    Ok(estimator::sim::simulate(&sc)?.telemetry.to_csv())
}

/// Polls a run until it has finished, with a deadline.
async fn wait_run(s: &Shared, id: i64, deadline: Instant) -> Result<Value> {
    loop {
        let r = s
            .call(
                RUN,
                s.http
                    .get(s.url(&format!("/runs/{id}")))
                    .bearer_auth(&s.operator),
            )
            .await;
        if let Some((200, v)) = &r {
            if matches!(v["status"].as_str(), Some("succeeded" | "failed")) {
                return Ok(v.clone());
            }
        }
        if Instant::now() > deadline {
            bail!("run {id} did not finish in time (last answer {r:?})");
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// A new scratch folder of a benchmark, `magops-{what}-{pid}-{ms}` in the temp folder.
pub fn scratch_dir(what: &str) -> std::io::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!(
        "magops-{what}-{}-{}",
        std::process::id(),
        chrono::Utc::now().timestamp_millis()
    ));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// `magops bench load`.
pub fn load(a: &LoadArgs) -> Result<()> {
    let dir = scratch_dir("load")?;
    let result = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(load_in(a, &dir));
    let _ = std::fs::remove_dir_all(&dir);
    result
}

async fn load_in(a: &LoadArgs, dir: &std::path::Path) -> Result<()> {
    let db = dir.join("load.db");
    let db_str = db.to_str().context("temp path is not UTF-8")?.to_string();
    let pool = crate::db::open(&db_str).await?;
    let (admin, operator, approver) = tokens(&pool).await?;
    pool.close().await;
    let service = Service::start(&db, a.workers)?;
    let http = reqwest::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()?;
    let api = |p: &str| format!("{}/api/v1{p}", service.base);

    let (sat, setup_pass, setup_run, csv) = setup(&http, &api, &admin, &operator, a).await?;
    let shared = Arc::new(Shared {
        http,
        base: service.base.clone(),
        operator,
        approver,
        satellite: sat,
        uplink_run: setup_run,
        csv,
        max_pending: a.max_pending_runs.max(1),
        book: Mutex::new(Book::default()),
        stats: Mutex::new(fresh_stats()),
        failures: Mutex::new(Vec::new()),
        audit_next: std::sync::Mutex::new(None),
    });
    let v = wait_run(
        &shared,
        setup_run,
        Instant::now() + Duration::from_secs(600),
    )
    .await?;
    if v["status"] != "succeeded" {
        bail!("the setup run failed: {}", v["error"]);
    }
    {
        let mut b = shared.book.lock().unwrap();
        b.passes.push(setup_pass);
        b.succeeded.push(setup_run);
    }
    *shared.stats.lock().unwrap() = fresh_stats();

    // The load.
    eprintln!(
        "load: {} clients for {} s against {} ({} workers)",
        a.clients, a.seconds, service.base, a.workers
    );
    let start = Instant::now();
    let until = start + Duration::from_secs(a.seconds);
    let clients: Vec<_> = (0..a.clients)
        .map(|i| tokio::spawn(shared.clone().client(a.seed * 1000 + i as u64, until)))
        .collect();
    for c in clients {
        c.await?;
    }
    let elapsed = start.elapsed().as_secs_f64();
    // The figures are of the load alone, not of the drain's polling.
    let stats = std::mem::replace(&mut *shared.stats.lock().unwrap(), fresh_stats());

    // Every accepted run finishes.
    let drain = Instant::now();
    let deadline = drain + Duration::from_secs(a.drain_seconds);
    let pending = shared.book.lock().unwrap().pending.clone();
    for id in pending {
        let v = wait_run(&shared, id, deadline).await?;
        shared.book_run(id, &v);
    }
    let drain_s = drain.elapsed().as_secs_f64();

    // The database holds exactly what was accepted.
    let pool = crate::db::open(&db_str).await?;
    let count = |sql: &'static str| {
        let pool = pool.clone();
        async move { sqlx::query_scalar::<_, i64>(sql).fetch_one(&pool).await }
    };
    let b = std::mem::take(&mut *shared.book.lock().unwrap());
    let mut problems: Vec<String> = shared.failures.lock().unwrap().clone();
    problems.extend(check_counts(&count, &b).await?);
    pool.close().await;
    drop(service);

    let (routes, total) = route_figures(stats, elapsed);
    let figures = Figures {
        seconds: elapsed,
        clients: a.clients,
        workers: a.workers,
        pass_seconds: a.pass_seconds,
        requests: total,
        per_second: total as f64 / elapsed,
        routes,
        accepted: BTreeMap::from([
            ("uploads", b.uploads),
            ("reruns", b.reruns),
            ("uplink_drafts", b.uplinks),
            ("approvals", b.approvals),
        ]),
        runs_succeeded: b.succeeded.len(),
        runs_failed: b.failed.len(),
        drain_seconds: drain_s,
        failures: problems.clone(),
    };
    print_figures(a, &figures, &b);
    if let Some(path) = &a.out {
        std::fs::write(path, serde_json::to_string_pretty(&figures)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if !problems.is_empty() {
        println!();
        println!("{} problems:", problems.len());
        for p in problems.iter().take(50) {
            println!("- {p}");
        }
        bail!("the load test failed: {}", problems[0]);
    }
    Ok(())
}

/// The load's three users (admin, operator, approver) and their tokens, made on the database
/// before the service starts.
async fn tokens(pool: &crate::db::Pool) -> Result<(String, String, String)> {
    let (_, admin) = crate::db::create_token(
        pool,
        "load-admin",
        crate::db::Role::Admin,
        crate::config::DEFAULT_TOKEN_DAYS,
    )
    .await?;
    let (_, operator) = crate::db::create_token(
        pool,
        "load-operator",
        crate::db::Role::Operator,
        crate::config::DEFAULT_TOKEN_DAYS,
    )
    .await?;
    let (_, approver) = crate::db::create_token(
        pool,
        "load-approver",
        crate::db::Role::Approver,
        crate::config::DEFAULT_TOKEN_DAYS,
    )
    .await?;
    Ok((admin, operator, approver))
}

/// The setup: the satellite, a station with a callsign, and one long pass whose run the
/// uplinks are drafted from; the satellite, that pass and run, and the CSV passes the clients
/// upload.
async fn setup(
    http: &reqwest::Client,
    api: &impl Fn(&str) -> String,
    admin: &str,
    operator: &str,
    a: &LoadArgs,
) -> Result<(i64, i64, i64, Vec<String>)> {
    let sat = http
        .post(api("/satellites/presets/siriussat-1"))
        .bearer_auth(admin)
        .send()
        .await?
        .error_for_status()?
        .json::<Value>()
        .await?["id"]
        .as_i64()
        .context("satellite id")?;
    http.post(api("/stations")).bearer_auth(admin).json(&json!({"name": "Sirius", "lat_deg": 43.41, "lon_deg": 39.95, "alt_m": 30.0, "min_elevation_deg": 5.0, "callsign": "R2ANF"})).send().await?.error_for_status()?;
    let (seed, pass_s) = (a.seed, a.pass_seconds);
    let (setup_csv, csv) = tokio::task::spawn_blocking(move || {
        let setup = simulated_csv(900.0, seed)?;
        let csv = (0..4)
            .map(|i| simulated_csv(pass_s, seed * 100 + i))
            .collect::<Result<Vec<_>>>()?;
        anyhow::Ok((setup, csv))
    })
    .await??;
    let up: Value = http
        .post(api(&format!("/satellites/{sat}/passes")))
        .bearer_auth(operator)
        .header("content-type", "text/csv")
        .body(setup_csv)
        .send()
        .await?
        .error_for_status()?
        .json()
        .await?;
    let setup_pass = up["id"].as_i64().context("pass id")?;
    let setup_run = up["run_id"].as_i64().context("run id")?;
    Ok((sat, setup_pass, setup_run, csv))
}

/// What the database holds against what was accepted: each count that differs, said.
async fn check_counts<F, Fut>(count: &F, b: &Book) -> Result<Vec<String>>
where
    F: Fn(&'static str) -> Fut,
    Fut: std::future::Future<Output = Result<i64, sqlx::Error>>,
{
    let mut problems = Vec::new();
    let runs_total = 1 + b.upload_runs + b.reruns;
    let checks: [(&str, &'static str, u64); 9] = [
        ("passes", "SELECT count(*) FROM passes", 1 + b.uploads),
        ("runs", "SELECT count(*) FROM runs", runs_total),
        (
            "finished runs",
            "SELECT count(*) FROM runs WHERE status IN ('succeeded', 'failed')",
            runs_total,
        ),
        (
            "run.queue audit entries",
            "SELECT count(*) FROM audit WHERE action = 'run.queue'",
            runs_total,
        ),
        (
            "run.succeeded/failed audit entries",
            "SELECT count(*) FROM audit WHERE action IN ('run.succeeded', 'run.failed')",
            runs_total,
        ),
        ("uplinks", "SELECT count(*) FROM uplinks", b.uplinks),
        (
            "distinct uplink sequence numbers",
            "SELECT count(DISTINCT satellite_id || '/' || sequence) FROM uplinks",
            b.uplinks,
        ),
        (
            "approved uplinks",
            "SELECT count(*) FROM uplinks WHERE state = 'approved'",
            b.approvals,
        ),
        (
            "uplink.approve audit entries",
            "SELECT count(*) FROM audit WHERE action = 'uplink.approve'",
            b.approvals,
        ),
    ];
    for (what, sql, expected) in checks {
        let n = count(sql).await? as u64;
        if n != expected {
            problems.push(format!("{what}: {n} in the database, {expected} accepted"));
        }
    }
    let distinct: HashSet<i64> = b.sequences.iter().copied().collect();
    if distinct.len() != b.sequences.len() {
        problems.push(format!(
            "{} uplink sequence numbers handed out, {} distinct",
            b.sequences.len(),
            distinct.len()
        ));
    }
    Ok(problems)
}

/// Each route's figures over the load's `elapsed` seconds, and the requests in all.
fn route_figures(stats: Vec<RouteStats>, elapsed: f64) -> (Vec<RouteFigures>, usize) {
    let mut routes = Vec::new();
    let mut total = 0;
    for (route, mut s) in ROUTES.iter().zip(stats) {
        s.latencies_us.sort_unstable();
        total += s.latencies_us.len();
        routes.push(RouteFigures {
            route,
            requests: s.latencies_us.len(),
            ok: s.ok,
            refused_4xx: s.refused,
            per_second: s.latencies_us.len() as f64 / elapsed,
            p50_ms: percentile(&s.latencies_us, 0.5),
            p99_ms: percentile(&s.latencies_us, 0.99),
            max_ms: percentile(&s.latencies_us, 1.0),
        });
    }
    (routes, total)
}

/// The figures as the Markdown table of docs/load.md.
fn print_figures(a: &LoadArgs, figures: &Figures, b: &Book) {
    let (total, elapsed, drain_s) = (figures.requests, figures.seconds, figures.drain_seconds);
    println!(
        "# MagOps mixed load: {} clients, {:.0} s, {} workers, {} s passes",
        a.clients, elapsed, a.workers, a.pass_seconds
    );
    println!();
    println!(
        "{} requests, {:.1} per second; accepted: {} uploads, {} reruns, {} uplink drafts, {} approvals; {} runs succeeded, {} failed; drained in {:.1} s",
        total,
        figures.per_second,
        b.uploads,
        b.reruns,
        b.uplinks,
        b.approvals,
        b.succeeded.len(),
        b.failed.len(),
        drain_s
    );
    println!();
    println!("| route | requests | 2xx | 4xx | req/s | p50 ms | p99 ms | max ms |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for r in &figures.routes {
        println!(
            "| `{}` | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
            r.route, r.requests, r.ok, r.refused_4xx, r.per_second, r.p50_ms, r.p99_ms, r.max_ms
        );
    }
}
