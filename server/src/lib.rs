//! MagOps: the mission-control service and the command-line tool around the estimator.
//!
//! `app(state)` builds the router and `run(config, listener, shutdown)` serves it with the
//! reconstruction workers, so that tests can start the whole service on port 0.
pub mod api;
pub mod auth;
pub mod bench;
pub mod cli;
pub mod db;
pub mod demo;
pub mod error;
pub mod frames;
pub mod ingest;
pub mod load;
pub mod plots;
pub mod uplink;
pub mod uplinks_api;
pub mod web;
pub mod worker;

use axum::extract::DefaultBodyLimit;
use axum::routing::get;
use axum::Router;
use sqlx::SqlitePool;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::TcpListener;
use tokio::sync::{watch, Notify};
use utoipa::OpenApi;

/// Service configuration (flags and `MAGOPS_*` variables of `magops serve`).
#[derive(Debug, Clone)]
pub struct Config {
    pub db_path: String,
    /// Reconstruction workers (each runs one pass at a time on a blocking thread).
    pub workers: usize,
    /// Largest request body [bytes].
    pub max_body_bytes: usize,
    /// Seed SiriusSat-1, a station and a simulated pass on an empty database.
    pub demo: bool,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            db_path: "magops.db".into(),
            workers: 1,
            max_body_bytes: 32 * 1024 * 1024,
            demo: true,
        }
    }
}

/// Shared by every request.
#[derive(Clone)]
pub struct AppState {
    pub pool: SqlitePool,
    /// Wakes the workers when a run is queued.
    pub notify: Arc<Notify>,
    pub config: Arc<Config>,
}

/// The whole HTTP surface.
pub fn app(state: AppState) -> Router {
    let limit = state.config.max_body_bytes;
    Router::new()
        .route("/healthz", get(api::healthz))
        .route("/", get(web::index))
        .route("/app.js", get(web::app_js))
        .route("/style.css", get(web::style_css))
        .nest("/api/v1", api::routes())
        .merge(
            utoipa_swagger_ui::SwaggerUi::new("/api/v1/docs")
                .url("/api/v1/openapi.json", api::ApiDoc::openapi()),
        )
        .fallback(|| async { error::ApiError::not_found("this path") })
        .layer(axum::middleware::from_fn(error::log_unavailable))
        .layer(DefaultBodyLimit::max(limit))
        .with_state(state)
}

/// Opens the database, requeues interrupted runs, seeds the demo, starts the workers and serves
/// until `shutdown` resolves; then stops taking requests, lets the workers finish the run in
/// hand, and returns.
pub async fn run(
    config: Config,
    listener: TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let pool = db::open(&config.db_path).await?;
    let requeued = worker::requeue_interrupted(&pool).await?;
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
    let workers = worker::spawn(pool.clone(), config.workers, notify.clone(), stop_rx);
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
