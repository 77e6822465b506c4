//! The measuring tools behind `magops bench`: not part of the service, built with the `tools`
//! feature (on by default; `--no-default-features` leaves them out of the binary). Each drives
//! the service from outside, as a client or by starting `magops serve` processes, and reports.
pub mod accuracy;
pub mod load;
pub mod queue;

use anyhow::{bail, Context, Result};
use std::time::{Duration, Instant};

/// Starts `magops ARGS --ready-file FILE` (the binary running now) and waits, 60 s at most, for
/// the file: what `serve` writes there is its bound address, `worker` its process id. Gives the
/// child and that text.
pub fn start_ready(args: &[&str]) -> Result<(std::process::Child, String)> {
    let exe = std::env::current_exe().context("finding the magops binary")?;
    let ready = std::env::temp_dir().join(format!(
        "magops-ready-{}-{}",
        std::process::id(),
        READY_SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let _ = std::fs::remove_file(&ready);
    let mut child = std::process::Command::new(exe)
        .args(args)
        .arg("--ready-file")
        .arg(&ready)
        .env(
            "MAGOPS_LOG",
            std::env::var("MAGOPS_LOG").unwrap_or_else(|_| "warn".into()),
        )
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .context("starting magops")?;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(text) = std::fs::read_to_string(&ready) {
            let _ = std::fs::remove_file(&ready);
            return Ok((child, text.trim().to_string()));
        }
        if let Some(status) = child.try_wait()? {
            bail!("magops {} exited before it was ready: {status}", args[0]);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            bail!("magops {} was not ready within 60 s", args[0]);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

static READY_SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
