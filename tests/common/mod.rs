//! The service for end-to-end tests, on port 0 with its own database: in-process through
//! `magops::run` (most tests), or a real `magops serve` child process where the process matters
//! (SIGKILL and resume, SIGTERM, the demo seed, the browser).
#![allow(dead_code)]
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The tail of every request in these tests: send, and take the status or the JSON body.
pub trait Fetch {
    fn status_code(self) -> impl std::future::Future<Output = u16>;
    fn json_value(self) -> impl std::future::Future<Output = serde_json::Value>;
}

impl Fetch for reqwest::RequestBuilder {
    async fn status_code(self) -> u16 {
        self.send().await.expect("request").status().as_u16()
    }
    async fn json_value(self) -> serde_json::Value {
        self.send()
            .await
            .expect("request")
            .json()
            .await
            .expect("a JSON body")
    }
}

mod world;
#[allow(unused_imports)]
pub use world::*;

pub const BIN: &str = env!("CARGO_BIN_EXE_magops");

/// The PostgreSQL database the suite runs against instead of SQLite files, when set (a
/// `postgres://` URL; `.ci/run` starts a throw-away cluster and runs the suite a second time).
pub const TEST_PG: &str = "MAGOPS_TEST_PG";

/// Whether the suite runs on PostgreSQL.
pub fn on_postgres() -> bool {
    std::env::var(TEST_PG).is_ok_and(|u| !u.is_empty())
}

/// The `--db` of a test's database. A test names a file in its temporary folder; on
/// PostgreSQL that name stands for a schema of its own (created here once, named after the
/// path's hash), selected through the connection's `search_path`, so that tests stay apart.
pub fn db_arg(db: &std::path::Path) -> String {
    let Some(base) = std::env::var(TEST_PG).ok().filter(|u| !u.is_empty()) else {
        return db.to_str().unwrap().to_string();
    };
    use sha2::Digest;
    let hash = hex::encode(&sha2::Sha256::digest(db.to_string_lossy().as_bytes())[..8]);
    let schema = format!("t_{hash}");
    static CREATED: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let mut created = CREATED.lock().unwrap();
    if !created.contains(&schema) {
        // Its own thread and runtime: callers may be inside a runtime or not.
        let (url, name) = (base.clone(), schema.clone());
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async {
                use sqlx::Connection;
                let mut c = sqlx::PgConnection::connect(&url)
                    .await
                    .expect("MAGOPS_TEST_PG");
                sqlx::query(&format!("CREATE SCHEMA IF NOT EXISTS {name}"))
                    .execute(&mut c)
                    .await
                    .unwrap();
            })
        })
        .join()
        .unwrap();
        created.push(schema.clone());
    }
    let sep = if base.contains('?') { '&' } else { '?' };
    format!("{base}{sep}options=-c%20search_path%3D{schema}")
}

/// A pool on a test's database (the service's own opening, migrations included).
pub async fn pool(db: &std::path::Path) -> magops::db::Pool {
    magops::db::open(&db_arg(db)).await.unwrap()
}

pub struct Server {
    /// The `magops serve` process, for process-level tests.
    pub child: Option<Child>,
    pub base: String,
    pub db: std::path::PathBuf,
    /// Stops the in-process service.
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    /// The in-process service has no workers: the test does the queued runs itself through
    /// this pool on the same database ([`Server::drive`]), so no test waits on a worker.
    queue: Option<magops::db::Pool>,
}

impl Server {
    /// Starts the service on an existing or new database file.
    pub fn start(db: &std::path::Path, extra: &[&str]) -> Server {
        Self::start_with_env(db, extra, &[])
    }

    /// [`Server::start`] with extra environment variables.
    pub fn start_with_env(db: &std::path::Path, extra: &[&str], env: &[(&str, &str)]) -> Server {
        let ready = ready_file(db);
        let mut child = Command::new(BIN)
            .args(["serve", "--addr", "127.0.0.1:0", "--db", &db_arg(db)])
            .arg("--ready-file")
            .arg(&ready)
            .args(extra)
            .env("MAGOPS_LOG", "warn")
            // A killed instance's run is taken by the next one after a short lease.
            .env("MAGOPS_RUN_LEASE_S", "3")
            .envs(env.iter().copied())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start magops serve");
        let base = wait_ready(&mut child, &ready);
        Server {
            child: Some(child),
            base,
            db: db.to_path_buf(),
            stop: None,
            queue: None,
        }
    }

    /// Starts the service in this process (`magops::run` on its own runtime thread) on an
    /// existing or new database, without the demo and without workers (see [`Server::drive`]);
    /// `max_body_mib` as `--max-body-mib`.
    pub fn in_process(db: &std::path::Path, max_body_mib: Option<usize>) -> Server {
        let defaults = magops::Config::default();
        let max_body_bytes = max_body_mib.map_or(defaults.max_body_bytes, |m| m * 1024 * 1024);
        Self::in_process_with(db, |c| c.max_body_bytes = max_body_bytes)
    }

    /// [`Server::in_process`] with the configuration changed by `tune` first.
    pub fn in_process_with(db: &std::path::Path, tune: impl FnOnce(&mut magops::Config)) -> Server {
        let mut config = magops::Config {
            db_path: db_arg(db),
            demo: false,
            workers: 0,
            webhooks: false,
            ..magops::Config::default()
        };
        tune(&mut config);
        let (addr_tx, addr_rx) = std::sync::mpsc::channel();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()
                .unwrap();
            rt.block_on(async move {
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
                addr_tx.send(listener.local_addr().unwrap()).unwrap();
                let shutdown = async {
                    let _ = stopped.await;
                };
                magops::run(config, listener, shutdown).await.unwrap();
            });
        });
        let addr = addr_rx
            .recv_timeout(Duration::from_secs(60))
            .expect("the in-process service started");
        Server {
            child: None,
            base: format!("http://{addr}"),
            db: db.to_path_buf(),
            stop: Some(stop),
            queue: None,
        }
    }

    /// Does every queued run now, in this task, as a worker would (`magops::jobs::run_next`);
    /// `false` for a process, whose own workers do them.
    pub async fn drive(&mut self) -> bool {
        if self.child.is_some() {
            return false;
        }
        if self.queue.is_none() {
            self.queue = Some(pool(&self.db).await);
        }
        let pool = self.queue.as_ref().unwrap();
        while magops::jobs::run_next(pool).await.expect("run_next") {}
        true
    }

    /// Starts on a new database with the demo seed; returns the admin token it writes to
    /// `DB.admin-token` (which only its owner may read; the log never shows it).
    pub fn start_demo(db: &std::path::Path) -> (Server, String) {
        let ready = ready_file(db);
        let mut child = Command::new(BIN)
            .args([
                "serve",
                "--addr",
                "127.0.0.1:0",
                "--db",
                &db_arg(db),
                "--admin-token-file",
                &format!("{}.admin-token", db.display()),
                "--ready-file",
                &ready.display().to_string(),
            ])
            .env("MAGOPS_LOG", "warn")
            // A killed instance's run is taken by the next one after a short lease.
            .env("MAGOPS_RUN_LEASE_S", "3")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start magops serve");
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut written = false;
        while !written {
            let line = lines.next().expect("server output").expect("utf-8");
            assert!(!line.contains("mgo_"), "a token in the log: {line}");
            written |= line.contains("admin token written to");
        }
        let base = wait_ready(&mut child, &ready);
        let file = format!("{}.admin-token", db.display());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&file).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{file} is readable by others: {mode:o}");
        }
        let token = std::fs::read_to_string(&file).unwrap().trim().to_string();
        std::thread::spawn(move || for _ in lines {});
        (
            Server {
                child: Some(child),
                base,
                db: db.to_path_buf(),
                stop: None,
                queue: None,
            },
            token,
        )
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    /// SIGKILL for a process; for an in-process service, the shutdown (it finishes the run in
    /// hand on its own thread).
    pub fn kill(&mut self) {
        if let Some(child) = &mut self.child {
            let _ = child.kill();
            let _ = child.wait();
        }
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
    }
}

/// Where a test's `magops serve` on `db` writes its address (`--ready-file`), removed first so
/// that a previous instance's file is not taken for this one's.
pub fn ready_file(db: &std::path::Path) -> std::path::PathBuf {
    let mut name = db.as_os_str().to_owned();
    name.push(".ready");
    let path = std::path::PathBuf::from(name);
    let _ = std::fs::remove_file(&path);
    path
}

/// Waits (60 s at most) for `magops serve --ready-file FILE` to write its bound address, and
/// gives the base URL; fails at once if the process exits first.
pub fn wait_ready(child: &mut std::process::Child, file: &std::path::Path) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(addr) = std::fs::read_to_string(file) {
            return format!("http://{}", addr.trim());
        }
        if let Some(status) = child.try_wait().expect("the server's status") {
            panic!("magops serve exited before it was ready: {status}");
        }
        assert!(Instant::now() < deadline, "server did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.kill();
    }
}

/// `magops token create` on the database; returns the token.
pub fn token(db: &std::path::Path, name: &str, role: &str) -> String {
    let out = Command::new(BIN)
        .args([
            "token",
            "create",
            "--db",
            &db_arg(db),
            "--name",
            name,
            "--role",
            role,
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .trim()
        .lines()
        .last()
        .unwrap()
        .to_string()
}

pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap()
}

/// Polls run `id` until its status is `want`, within `secs`; the run.
pub async fn run_reaches(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    id: i64,
    want: &str,
    secs: u64,
) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let r = get_json(c, s, token, &format!("/api/v1/runs/{id}")).await;
        if r["status"] == want {
            return r;
        }
        assert!(Instant::now() < deadline, "run {id} never {want}: {r}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// GET `path` as JSON with the token.
pub async fn get_json(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    path: &str,
) -> serde_json::Value {
    c.get(s.url(path))
        .bearer_auth(token)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

/// A run once finished: an in-process service's queue is driven here ([`Server::drive`]); a
/// process's run is polled until it is done, with a deadline.
pub async fn wait_run(
    c: &reqwest::Client,
    s: &mut Server,
    token: &str,
    run: i64,
    secs: u64,
) -> serde_json::Value {
    if s.drive().await {
        let r = get_json(c, s, token, &format!("/api/v1/runs/{run}")).await;
        let status = r["status"].as_str().unwrap_or("");
        assert!(
            status == "succeeded" || status == "failed",
            "run {run} is {status} with the queue empty"
        );
        return r;
    }
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let r = get_json(c, s, token, &format!("/api/v1/runs/{run}")).await;
        let status = r["status"].as_str().unwrap_or("").to_string();
        if status == "succeeded" || status == "failed" {
            return r;
        }
        assert!(Instant::now() < deadline, "run {run} still {status}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// A simulated pass of `duration_s` seconds from the example scenario.
pub fn simulated(duration_s: f64) -> (estimator::sim::Scenario, estimator::sim::Simulation) {
    let mut sc: estimator::sim::Scenario =
        serde_json::from_str(include_str!("../../examples/tumble.json")).unwrap();
    sc.duration_s = duration_s;
    let sim = estimator::sim::simulate(&sc).unwrap();
    (sc, sim)
}

/// RMS attitude error of a run's batch quaternions (from `GET /api/v1/runs/{id}/series`)
/// against the truth.
pub async fn attitude_rms_deg(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    run: &serde_json::Value,
    truth: &[estimator::sim::TruthSample],
) -> f64 {
    let series = get_json(c, s, token, &format!("/api/v1/runs/{}/series", run["id"])).await;
    let q = series["batch_q"].as_array().unwrap();
    let e: Vec<f64> = q
        .iter()
        .zip(truth)
        .map(|(q, t)| {
            let q: Vec<f64> = q
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let dot: f64 = q.iter().zip(&t.q).map(|(a, b)| a * b).sum();
            2.0 * dot.abs().min(1.0).acos().to_degrees()
        })
        .collect();
    (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
}

/// SiriusSat-1 from its preset (with its TLE), created by `token`; its id.
pub async fn preset(c: &reqwest::Client, s: &Server, token: &str) -> i64 {
    let r = c
        .post(s.url("/api/v1/satellites/presets/siriussat-1"))
        .bearer_auth(token)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    r.json::<serde_json::Value>().await.unwrap()["id"]
        .as_i64()
        .unwrap()
}

/// A log line without its ANSI colours.
pub fn plain(line: &str) -> String {
    let mut out = String::new();
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\x1b' {
            // An escape sequence ends with its letter (`ESC [ 1 ; 2 m`).
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// A child process killed when the test ends, passed or not.
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// When the closer closes a live pass whose last frame arrived by now, whenever it was heard:
/// 10 minutes after the later of its reception and its arrival ([`magops::app::live::PASS_GAP`]),
/// and a minute more.
pub fn after_the_gap() -> chrono::DateTime<chrono::Utc> {
    chrono::Utc::now() + magops::app::live::PASS_GAP + chrono::Duration::minutes(1)
}
