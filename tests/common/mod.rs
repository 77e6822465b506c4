//! A real `magops serve` child process on port 0 with its own database, for end-to-end tests.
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

pub const BIN: &str = env!("CARGO_BIN_EXE_magops");

pub struct Server {
    pub child: Child,
    pub base: String,
    pub db: std::path::PathBuf,
}

impl Server {
    /// Starts the service on an existing or new database file.
    pub fn start(db: &std::path::Path, extra: &[&str]) -> Server {
        let mut child = Command::new(BIN)
            .args([
                "serve",
                "--addr",
                "127.0.0.1:0",
                "--db",
                db.to_str().unwrap(),
            ])
            .args(extra)
            .env("MAGOPS_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start magops serve");
        let stdout = child.stdout.take().unwrap();
        let mut lines = BufReader::new(stdout).lines();
        let deadline = Instant::now() + Duration::from_secs(60);
        let base = loop {
            assert!(Instant::now() < deadline, "server did not start");
            let line = lines.next().expect("server output").expect("utf-8");
            if let Some(addr) = line.strip_prefix("MagOps on ") {
                break addr.trim().to_string();
            }
        };
        // Keep draining stdout so the child never blocks on a full pipe.
        std::thread::spawn(move || for _ in lines {});
        Server {
            child,
            base,
            db: db.to_path_buf(),
        }
    }

    /// Starts on a new database with the demo seed; returns the admin token it prints.
    pub fn start_demo(db: &std::path::Path) -> (Server, String) {
        let mut child = Command::new(BIN)
            .args([
                "serve",
                "--addr",
                "127.0.0.1:0",
                "--db",
                db.to_str().unwrap(),
            ])
            .env("MAGOPS_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start magops serve");
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let (mut base, mut token) = (None, None);
        while base.is_none() || token.is_none() {
            let line = lines.next().expect("server output").expect("utf-8");
            if let Some(addr) = line.strip_prefix("MagOps on ") {
                base = Some(addr.trim().to_string());
            }
            if let Some(t) = line.split("admin token (shown once): ").nth(1) {
                token = Some(t.trim().to_string());
            }
        }
        std::thread::spawn(move || for _ in lines {});
        (
            Server {
                child,
                base: base.unwrap(),
                db: db.to_path_buf(),
            },
            token.unwrap(),
        )
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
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
            db.to_str().unwrap(),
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

/// Polls a run until it is finished, with a deadline.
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

pub async fn wait_run(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    run: i64,
    secs: u64,
) -> serde_json::Value {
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

pub fn attitude_rms_deg(result: &serde_json::Value, truth: &[estimator::sim::TruthSample]) -> f64 {
    let q = result["series"]["batch_q"].as_array().unwrap();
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
