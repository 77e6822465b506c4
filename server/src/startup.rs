//! Starting and stopping the service: open the database, requeue interrupted runs, seed the demo,
//! start the workers, serve until shutdown, then let the workers finish.
use crate::config::Config;
use crate::http::{app, AppState};
use crate::{db, demo, jobs};
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::TcpListener;
use tokio::sync::{watch, Notify};

/// Opens the database, requeues interrupted runs, seeds the demo, starts the workers and serves
/// until `shutdown` resolves; then stops taking requests, lets the workers finish the run in
/// hand, and returns.
pub async fn run(
    config: Config,
    listener: TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let pool = db::open(&config.db_path).await?;
    let requeued = jobs::requeue_interrupted(&pool).await?;
    if requeued > 0 {
        tracing::warn!("requeued {requeued} run(s) interrupted by the last shutdown");
    }
    let notify = Arc::new(Notify::new());
    if config.demo {
        if let Some(token) = demo::seed(&pool).await? {
            println!("demo: seeded SiriusSat-1, a ground station and a simulated pass");
            println!("demo: admin token (shown once): {token}");
        }
    }
    let (stop_tx, stop_rx) = watch::channel(false);
    let workers = jobs::spawn(pool.clone(), config.workers, notify.clone(), stop_rx);
    let state = AppState {
        pool: pool.clone(),
        notify,
        config: Arc::new(config),
    };
    let addr: SocketAddr = listener.local_addr()?;
    tracing::info!("MagOps listening on http://{addr}");
    axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await?;
    let _ = stop_tx.send(true);
    for w in workers {
        let _ = w.await;
    }
    pool.close().await;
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
