//! The HTTP surface: the one route table, the OpenAPI document (`/api/v1/openapi.json`, Swagger
//! UI at `/api/v1/docs`), the layers, and the state every handler shares.
pub mod assets;
pub mod error;
pub mod extract;
pub mod routes;

use crate::config::Config;
use crate::error::{ApiError, Problem};
use axum::extract::{DefaultBodyLimit, MatchedPath, Request};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::Response;
use axum::routing::{get, post};
use axum::Router;
use routes::{
    audit, health, passes, plots, predictions, runs, satellites, session, stations, uplinks, users,
};
use sqlx::SqlitePool;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Notify;
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use tracing::Span;
use utoipa::OpenApi;

/// Shared by every request.
#[derive(Clone)]
pub struct AppState {
    pub pool: SqlitePool,
    /// Wakes the workers when a run is queued.
    pub notify: Arc<Notify>,
    pub config: Arc<Config>,
}

/// The `/api/v1` routes: the one table.
pub fn routes() -> Router<AppState> {
    Router::new()
        .route("/login", post(session::login))
        .route("/logout", post(session::logout))
        .route("/me", get(session::me))
        .route("/meta", get(session::meta))
        .route("/users", post(users::create_user).get(users::list_users))
        .route(
            "/satellites",
            post(satellites::create_satellite).get(satellites::list_satellites),
        )
        .route(
            "/satellites/presets/{preset}",
            post(satellites::create_preset),
        )
        .route("/satellites/{id}", get(satellites::get_satellite))
        .route(
            "/satellites/{id}/tles",
            post(satellites::upload_tles).get(satellites::list_tles),
        )
        .route(
            "/satellites/{id}/passes",
            post(passes::upload_pass).get(passes::list_passes),
        )
        .route(
            "/satellites/{id}/uplinks",
            post(uplinks::create_uplink).get(uplinks::list_uplinks),
        )
        .route("/satellites/{id}/gains/proposal", get(uplinks::proposal))
        .route(
            "/satellites/{id}/predicted-passes",
            get(predictions::predicted_passes),
        )
        .route(
            "/stations",
            post(stations::create_station).get(stations::list_stations),
        )
        .route("/passes/{id}", get(passes::get_pass))
        .route("/passes/{id}/telemetry", get(passes::get_telemetry))
        .route("/passes/{id}/frames", get(passes::get_frames))
        .route("/passes/{id}/raw", get(passes::get_raw))
        .route(
            "/passes/{id}/runs",
            post(runs::create_run).get(runs::list_runs),
        )
        .route("/runs/{id}", get(runs::get_run))
        .route("/runs/compare", get(runs::compare_runs))
        .route("/runs/{id}/plots/{file}", get(plots::run_plot))
        .route("/audit", get(audit::list_audit))
        .route("/uplinks/decode", post(uplinks::decode))
        .route("/uplinks/{id}", get(uplinks::get_uplink))
        .route("/uplinks/{id}/approve", post(uplinks::approve))
        .route("/uplinks/{id}/sent", post(uplinks::mark_sent))
        .route("/uplinks/{id}/cancel", post(uplinks::cancel))
        .route("/uplinks/{id}/download", get(uplinks::download))
}

#[derive(OpenApi)]
#[openapi(
    info(title = "MagOps API", description = "Mission control for magnetically controlled satellites: satellites, TLEs, ground stations, pass telemetry, reconstruction runs. Every call but /healthz needs `Authorization: Bearer TOKEN` (or the dashboard's session cookie). Errors are application/problem+json."),
    paths(health::healthz, session::login, session::logout, session::me, session::meta, users::create_user, users::list_users,
        satellites::create_satellite, satellites::create_preset, satellites::list_satellites, satellites::get_satellite, satellites::upload_tles, satellites::list_tles,
        passes::upload_pass, passes::list_passes, stations::create_station, stations::list_stations, passes::get_pass, passes::get_telemetry, passes::get_frames, passes::get_raw,
        runs::create_run, runs::list_runs, runs::get_run, runs::compare_runs, plots::run_plot, audit::list_audit,
        uplinks::create_uplink, uplinks::list_uplinks, uplinks::get_uplink, uplinks::approve, uplinks::mark_sent,
        uplinks::cancel, uplinks::download, uplinks::decode, uplinks::proposal, predictions::predicted_passes),
    components(schemas(Problem, crate::service::UplinkIn, crate::domain::uplinks::Limits, crate::domain::satellites::SatelliteIn, satellites::SatelliteOut,
        crate::domain::stations::StationIn, crate::db::stations::StationRow, crate::db::tles::TleRow, passes::UploadOut, crate::ingest::FrameReport, runs::RunIn, runs::RunOut,
        users::UserIn, session::LoginIn, crate::db::User, crate::db::Role)),
    modifiers(&BearerAuth)
)]
pub struct ApiDoc;

struct BearerAuth;
impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
        openapi.security = Some(vec![utoipa::openapi::security::SecurityRequirement::new(
            "bearer",
            Vec::<String>::new(),
        )]);
    }
}

/// The request's span: method, the matched route (`/api/v1/runs/{id}`, so that logs group by
/// route, not by id) and, once answered, the status.
fn request_span(req: &Request) -> Span {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or("(unmatched)", MatchedPath::as_str);
    tracing::info_span!("request", method = %req.method(), route, status = tracing::field::Empty)
}

/// One line per answered request, with its status and latency.
fn log_response(res: &Response, latency: Duration, span: &Span) {
    let status = res.status().as_u16();
    span.record("status", status);
    tracing::info!(status, latency_ms = latency.as_secs_f64() * 1e3, "answered");
}

/// The whole HTTP surface, with its layers: request tracing, a request timeout (408), the body
/// limit, `X-Content-Type-Options: nosniff` on every response, and the 503 log.
pub fn app(state: AppState) -> Router {
    let limit = state.config.max_body_bytes;
    let timeout = state.config.request_timeout;
    let trace = TraceLayer::new_for_http()
        .make_span_with(request_span)
        .on_response(log_response);
    Router::new()
        .route("/healthz", get(health::healthz))
        .route("/", get(assets::index))
        .route("/app.js", get(assets::app_js))
        .route("/style.css", get(assets::style_css))
        .nest("/api/v1", routes())
        .merge(
            utoipa_swagger_ui::SwaggerUi::new("/api/v1/docs")
                .url("/api/v1/openapi.json", ApiDoc::openapi()),
        )
        .fallback(|| async { ApiError::not_found("this path") })
        .layer(axum::middleware::from_fn(error::log_unavailable))
        .layer(DefaultBodyLimit::max(limit))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            timeout,
        ))
        .layer(axum::middleware::from_fn(error::timeout_problem))
        .layer(SetResponseHeaderLayer::overriding(
            header::X_CONTENT_TYPE_OPTIONS,
            HeaderValue::from_static("nosniff"),
        ))
        .layer(trace)
        .with_state(state)
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    /// In-process, through `run()` on port 0: every answer carries `nosniff`, whatever route
    /// (or none) it came from, and problems stay problem+json.
    #[tokio::test]
    async fn every_response_says_nosniff() {
        let dir = tempfile::tempdir().unwrap();
        let config = Config {
            db_path: dir.path().join("t.db").to_str().unwrap().into(),
            demo: false,
            ..Config::default()
        };
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(crate::run(config, listener, async {
            let _ = stopped.await;
        }));
        let client = reqwest::Client::new();
        for (path, status) in [
            ("/healthz", 200),
            ("/", 200),
            ("/app.js", 200),
            ("/api/v1/meta", 401),
            ("/api/v1/runs/1", 401),
            ("/no/such/path", 404),
        ] {
            let r = client.get(format!("{base}{path}")).send().await.unwrap();
            assert_eq!(r.status().as_u16(), status, "{path}");
            assert_eq!(r.headers()["x-content-type-options"], "nosniff", "{path}");
            if status >= 400 {
                assert_eq!(r.headers()["content-type"], "application/problem+json");
            }
        }
        stop.send(()).unwrap();
        server.await.unwrap().unwrap();
    }

    /// A request past the timeout is answered 408 as a problem document.
    #[tokio::test]
    async fn a_slow_request_is_a_408_problem() {
        use axum::http::StatusCode;
        use std::time::Duration;
        let slow = axum::Router::new()
            .route(
                "/slow",
                axum::routing::get(|| async {
                    tokio::time::sleep(Duration::from_secs(5)).await;
                    "late"
                }),
            )
            .layer(super::TimeoutLayer::with_status_code(
                StatusCode::REQUEST_TIMEOUT,
                Duration::from_millis(50),
            ))
            .layer(axum::middleware::from_fn(super::error::timeout_problem));
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let url = format!("http://{}/slow", listener.local_addr().unwrap());
        tokio::spawn(async move { axum::serve(listener, slow).await });
        let r = reqwest::get(url).await.unwrap();
        assert_eq!(r.status(), 408);
        assert_eq!(r.headers()["content-type"], "application/problem+json");
        let body: serde_json::Value = r.json().await.unwrap();
        assert_eq!(body["status"], 408);
    }
}
