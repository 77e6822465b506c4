//! Starting and stopping the service: open the database, seed the demo, start the workers, serve
//! until shutdown, then let the workers finish. (Runs a dead instance left running come back
//! through their expired leases, not at start-up: another instance may still be working.)
use crate::config::Config;
use crate::http::{app, AppState};
use crate::{db, demo, jobs};
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::TcpListener;
use tokio::sync::{watch, Notify};

/// How long the shutdown waits for the workers.
const WORKER_STOP: std::time::Duration = std::time::Duration::from_secs(5);

/// Opens the database, seeds the demo, starts the workers and serves
/// until `shutdown` resolves; then stops taking requests, lets the workers finish the run in
/// hand, and returns.
pub async fn run(
    config: Config,
    listener: TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let pool = db::open(&config.db_path).await?;
    let notify = Arc::new(Notify::new());
    if config.demo {
        if let Some(token) = demo::seed(&pool, config.token_days).await? {
            println!("demo: seeded SiriusSat-1, a ground station and a simulated pass");
            let path = admin_token_path(&config);
            write_secret(&path, &token)?;
            println!("demo: admin token written to {path} (readable by its owner only)");
            // Only a person at a terminal sees it; a log (a container's, a pipe) never does.
            if std::io::IsTerminal::is_terminal(&std::io::stdout()) {
                println!("demo: admin token: {token}");
            }
        }
    }
    let (stop_tx, stop_rx) = watch::channel(false);
    let stop_rx_hooks = stop_rx.clone();
    let metrics = Arc::new(crate::metrics::Metrics::default());
    let limits = jobs::WorkerSetup {
        run_timeout: config.run_timeout,
        shutdown: Some(stop_rx),
        metrics: Some(metrics.clone()),
        lease: config.run_lease,
        owner: jobs::setup::new_owner().into(),
    };
    let workers = jobs::spawn(pool.clone(), config.workers, notify.clone(), limits);
    let hooks = config
        .webhooks
        .then(|| crate::jobs::scheduler::spawn(pool.clone(), stop_rx_hooks, &config));
    // Ends by itself at the shutdown signal; a fetch cut short is fetched again next time.
    let _tle_feed = jobs::tle_fetch::spawn(
        pool.clone(),
        stop_tx.subscribe(),
        config.tle_fetch_hours,
        config.allow_private_targets,
        Some(metrics.clone()),
    );
    let design_permits = Arc::new(tokio::sync::Semaphore::new(config.design_permits));
    let plots = crate::http::plot_cache::PlotCache::new(
        crate::http::plot_cache::DEFAULT_MAX_BYTES,
        config.render_permits,
    );
    let edge = crate::http::conn::ConnLimits {
        header_timeout: config.header_timeout,
        idle_timeout: config.idle_timeout,
        max_connections: config.max_connections,
    };
    let state = AppState {
        pool: pool.clone(),
        notify,
        config: Arc::new(config),
        metrics: metrics.clone(),
        plots,
        bodies: Default::default(),
        design_permits,
    };
    let addr: SocketAddr = listener.local_addr()?;
    tracing::info!("MagOps listening on http://{addr}");
    // Header-read and idle timeouts and a connection cap (slowloris), with the graceful
    // shutdown of `axum::serve`.
    crate::http::conn::serve(listener, app(state), edge, metrics, shutdown).await;
    // The workers put the runs in hand back in the queue and stop at once; a worker still
    // storing a result gets a few seconds.
    stop_workers(&stop_tx, workers, hooks).await;
    pool.close().await;
    Ok(())
}

/// `magops worker`: the reconstruction workers, the webhook deliveries and the closing of live
/// passes on the database, without the API, until `shutdown` resolves. Several of these and
/// API-only instances (`magops serve --workers 0`) share one PostgreSQL database.
pub async fn work(
    config: Config,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let pool = db::open(&config.db_path).await?;
    let (stop_tx, stop_rx) = watch::channel(false);
    let limits = jobs::WorkerSetup {
        run_timeout: config.run_timeout,
        shutdown: Some(stop_rx.clone()),
        metrics: None,
        lease: config.run_lease,
        owner: jobs::setup::new_owner().into(),
    };
    let workers = jobs::spawn(
        pool.clone(),
        config.workers.max(1),
        Arc::new(Notify::new()),
        limits,
    );
    let hooks = config
        .webhooks
        .then(|| crate::jobs::scheduler::spawn(pool.clone(), stop_rx, &config));
    let _tle_feed = jobs::tle_fetch::spawn(
        pool.clone(),
        stop_tx.subscribe(),
        config.tle_fetch_hours,
        config.allow_private_targets,
        None,
    );
    tracing::info!("MagOps worker: {} worker(s)", config.workers.max(1));
    shutdown.await;
    stop_workers(&stop_tx, workers, hooks).await;
    pool.close().await;
    Ok(())
}

/// Writes a secret to a new file only its owner may read or write (mode 0600 from the start,
/// so that it is never readable by others, not even for a moment).
/// The file the demo seed writes the first admin token to: next to a SQLite file, or
/// `magops.admin-token` in the working folder for PostgreSQL.
fn admin_token_path(config: &Config) -> String {
    config.admin_token_file.clone().unwrap_or_else(|| {
        match crate::db::sqlite_path(&config.db_path) {
            Some(path) => format!("{path}.admin-token"),
            None => "magops.admin-token".into(),
        }
    })
}

fn write_secret(path: &str, secret: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut file = options
        .open(path)
        .map_err(|e| anyhow::anyhow!("cannot write the admin token to {path}: {e}"))?;
    #[cfg(unix)]
    std::fs::set_permissions(path, std::os::unix::fs::PermissionsExt::from_mode(0o600))?;
    writeln!(file, "{secret}")?;
    file.sync_all()?;
    Ok(())
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
    tracing::info!("shutting down: finishing the run in hand");
}

/// Tells the workers and the webhook loop to stop, and gives them [`WORKER_STOP`] to.
async fn stop_workers(
    stop_tx: &watch::Sender<bool>,
    workers: Vec<tokio::task::JoinHandle<()>>,
    hooks: Option<tokio::task::JoinHandle<()>>,
) {
    let _ = stop_tx.send(true);
    let joined = tokio::time::timeout(WORKER_STOP, async {
        for w in workers {
            let _ = w.await;
        }
        if let Some(h) = hooks {
            let _ = h.await;
        }
    })
    .await;
    if joined.is_err() {
        tracing::warn!(
            "workers did not stop within {} s; their runs are requeued when their leases expire",
            WORKER_STOP.as_secs()
        );
    }
}
