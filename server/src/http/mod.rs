//! The HTTP surface: the one route table, the OpenAPI document (`/api/v1/openapi.json`, Swagger
//! UI at `/api/v1/docs`), the layers, and the state every handler shares.
pub mod assets;
pub mod body_cache;
pub mod conn;
pub mod dto;
pub mod error;
pub mod etag;
pub mod extract;
pub mod limits;
pub mod page;
pub mod plot_cache;
pub mod problems;
pub mod routes;

use crate::config::Config;
use crate::db::Pool;
use crate::http::error::{ApiError, Problem};
use axum::extract::{DefaultBodyLimit, MatchedPath, Request};
use axum::http::StatusCode;
use axum::response::Response;
use axum::Router;
use routes::{
    alarms, audit, calibrations, health, housekeeping, passes, plots, predictions, runs,
    satellites, schedule, session, sids, stations, uplinks, users, webhook,
};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Notify;
use tower_http::compression::{CompressionLayer, CompressionLevel};
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;
use tracing::Span;
use utoipa::OpenApi;
use utoipa_axum::{router::OpenApiRouter, routes};

/// Shared by every request.
#[derive(Clone)]
pub struct AppState {
    pub pool: Pool,
    /// Wakes the workers when a run is queued.
    pub notify: Arc<Notify>,
    pub config: Arc<Config>,
    pub metrics: Arc<crate::metrics::Metrics>,
    /// Rendered plots of finished runs (bounded, least recently used out).
    pub plots: crate::http::plot_cache::PlotCache,
    /// Finished runs' series, serialised and compressed, under their ETags.
    pub bodies: body_cache::BodyCache,
    /// Gain designs that may run at once (`Config::design_permits`): the rest get 503.
    pub design_permits: Arc<tokio::sync::Semaphore>,
}

/// The one route table: every endpoint with its OpenAPI operation, generated together from the
/// handlers' `#[utoipa::path]` (so the document cannot miss or misplace a route). Handlers of
/// one path share a `routes!`.
pub fn api(upload_limit: usize) -> OpenApiRouter<AppState> {
    // Uploads may be as large as configured; every other body is small, cut off by the layer
    // before a handler reads it.
    let upload = |(schemas, paths, router): utoipa_axum::router::UtoipaMethodRouter<AppState>| {
        (
            schemas,
            paths,
            router.layer(DefaultBodyLimit::max(upload_limit)),
        )
    };
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(health::healthz))
        .routes(routes!(health::readyz))
        .routes(routes!(health::metrics))
        .routes(routes!(routes::problems::get_problem))
        .routes(routes!(session::login))
        .routes(routes!(session::logout))
        .routes(routes!(session::me))
        .routes(routes!(session::meta))
        .routes(routes!(users::create_user, users::list_users))
        .routes(routes!(users::patch_user))
        .routes(routes!(users::list_tokens))
        .routes(routes!(users::revoke_token))
        .routes(routes!(users::enrol))
        .routes(routes!(
            satellites::create_satellite,
            satellites::list_satellites
        ))
        .routes(routes!(satellites::create_preset))
        .routes(routes!(
            satellites::get_satellite,
            satellites::patch_satellite,
            satellites::delete_satellite
        ))
        .routes(routes!(satellites::delete_tle))
        .routes(routes!(satellites::onboard))
        .routes(upload(routes!(
            satellites::upload_tles,
            satellites::list_tles
        )))
        .routes(upload(routes!(passes::upload_pass, passes::list_passes)))
        .routes(routes!(uplinks::create_uplink, uplinks::list_uplinks))
        .routes(routes!(uplinks::proposal))
        .routes(routes!(predictions::predicted_passes))
        .routes(routes!(schedule::schedule))
        .routes(routes!(stations::create_station, stations::list_stations))
        .routes(routes!(
            stations::get_station,
            stations::patch_station,
            stations::delete_station
        ))
        .routes(routes!(stations::create_station_token))
        .routes(routes!(passes::get_pass))
        .routes(routes!(passes::get_telemetry))
        .routes(routes!(passes::get_frames))
        .routes(routes!(passes::get_receptions))
        .routes(routes!(passes::get_raw))
        .routes(routes!(runs::create_run, runs::list_runs))
        .routes(routes!(runs::get_run))
        .routes(routes!(runs::get_series))
        .routes(routes!(runs::get_result_file))
        .routes(routes!(runs::get_attitude_aem))
        .routes(routes!(runs::compare_runs))
        .routes(routes!(runs::cancel_run))
        .routes(routes!(plots::run_plot))
        .routes(routes!(
            calibrations::create_calibration,
            calibrations::list_calibrations
        ))
        .routes(routes!(calibrations::get_calibration))
        .routes(routes!(audit::list_audit))
        .routes(routes!(housekeeping::housekeeping))
        .routes(routes!(alarms::get_alarm_limits, alarms::put_alarm_limits))
        .routes(routes!(alarms::list_alarms))
        .routes(routes!(alarms::get_alarm))
        .routes(routes!(alarms::ack_alarm))
        .routes(routes!(webhook::get_webhook, webhook::put_webhook))
        .routes(routes!(webhook::test_webhook))
        .routes(routes!(
            routes::tle_source::get_tle_source,
            routes::tle_source::put_tle_source
        ))
        .routes(routes!(routes::tle_source::fetch_tle_source))
        .routes(routes!(sids::telemetry))
        .routes(routes!(sids::telemetry_by_path))
        .routes(upload(routes!(uplinks::decode)))
        .routes(routes!(uplinks::get_uplink))
        .routes(routes!(uplinks::approve))
        .routes(routes!(uplinks::mark_sent))
        .routes(routes!(uplinks::cancel))
        .routes(routes!(uplinks::download))
        .routes(routes!(uplinks::transmit))
}

#[derive(OpenApi)]
#[openapi(
    info(title = "MagOps API", description = "Mission control for magnetically controlled satellites: satellites, TLEs, ground stations, pass telemetry, reconstruction runs. Every call but /healthz needs `Authorization: Bearer TOKEN` (or the dashboard's session cookie). Errors are application/problem+json. Each operation's `x-min-role` extension names the least role that may call it: `none` (no credentials), `viewer`, `operator`, `approver` or `admin`."),
    components(schemas(Problem, dto::UplinkIn, dto::Limits, dto::SatelliteIn, satellites::SatelliteOut,
        dto::StationIn, dto::StationRow, stations::StationTokenIn, stations::StationTokenOut, dto::TleRow, passes::UploadOut, dto::FrameReport, runs::RunIn, runs::RunOut, calibrations::CalibrationIn, calibrations::CalibrationOut,
        users::UserIn, session::LoginIn, dto::User, dto::Role)),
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

/// The merge-patch bodies (`PATCH /stations/{id}`, `/satellites/{id}`) are their create schema
/// with nothing required (RFC 7396: a member sent replaces, `null` removes an optional one), so
/// that the document states the same members and bounds as the create, and no others.
fn patch_bodies(openapi: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::schema::Schema;
    use utoipa::openapi::{Ref, RefOr};
    for (path, base, name) in [
        ("/api/v1/stations/{id}", "StationIn", "StationPatch"),
        ("/api/v1/satellites/{id}", "SatelliteIn", "SatellitePatch"),
    ] {
        let Some(components) = openapi.components.as_mut() else {
            return;
        };
        let Some(RefOr::T(Schema::Object(mut patch))) = components.schemas.get(base).cloned()
        else {
            continue;
        };
        patch.required.clear();
        patch.description = Some(format!(
            "A JSON merge patch (RFC 7396) of `{base}`: members sent replace, `null` removes an \
             optional one; the result must be a valid `{base}`."
        ));
        components
            .schemas
            .insert(name.to_string(), RefOr::T(Schema::Object(patch)));
        let body = openapi
            .paths
            .paths
            .get_mut(path)
            .and_then(|p| p.patch.as_mut())
            .and_then(|op| op.request_body.as_mut());
        for content in body.into_iter().flat_map(|b| b.content.values_mut()) {
            content.schema = Some(RefOr::Ref(Ref::from_schema_name(name)));
        }
    }
}

/// Each path's OpenAPI tag: the last literal segment of it that names a resource
/// (`/satellites/{id}/passes` is `passes`), so that the document groups operations the way the
/// API reference does.
fn tag_of(path: &str) -> &'static str {
    const RESOURCES: &[(&str, &str)] = &[
        ("alarm-limits", "alarms"),
        ("alarms", "alarms"),
        ("housekeeping", "housekeeping"),
        ("predicted-passes", "schedule"),
        ("schedule", "schedule"),
        ("calibrations", "calibrations"),
        ("gains", "uplinks"),
        ("onboard", "uplinks"),
        ("uplinks", "uplinks"),
        ("runs", "runs"),
        ("passes", "passes"),
        ("tle-source", "tles"),
        ("tles", "tles"),
        ("stations", "stations"),
        ("satellites", "satellites"),
        ("tokens", "users"),
        ("users", "users"),
        ("enrol", "session"),
        ("login", "session"),
        ("logout", "session"),
        ("me", "session"),
        ("meta", "session"),
        ("audit", "audit"),
        ("webhook", "webhook"),
        ("sids", "sids"),
        ("healthz", "health"),
        ("readyz", "health"),
        ("metrics", "health"),
        ("problems", "health"),
    ];
    path.split('/')
        .rev()
        .find_map(|seg| RESOURCES.iter().find(|(s, _)| *s == seg).map(|(_, t)| *t))
        .unwrap_or("other")
}

/// Tags every operation by its resource, and documents every problem answer (an error
/// status whose body is a `Problem`) as `application/problem+json`, the type it is sent with.
fn tags_and_problems(openapi: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::RefOr;
    let mut tags = std::collections::BTreeSet::new();
    for (path, item) in openapi.paths.paths.iter_mut() {
        let tag = tag_of(path);
        tags.insert(tag);
        for op in [
            &mut item.get,
            &mut item.post,
            &mut item.put,
            &mut item.patch,
            &mut item.delete,
        ]
        .into_iter()
        .flatten()
        {
            op.tags = Some(vec![tag.to_string()]);
            for (code, r) in op.responses.responses.iter_mut() {
                let RefOr::T(r) = r else { continue };
                if code.starts_with('2') || code.starts_with('3') {
                    continue;
                }
                if let Some(content) = r.content.shift_remove("application/json") {
                    r.content
                        .insert("application/problem+json".to_string(), content);
                }
            }
        }
    }
    openapi.tags = Some(
        tags.into_iter()
            .map(|t| utoipa::openapi::tag::TagBuilder::new().name(t).build())
            .collect(),
    );
}

/// The request's span: its id ([`RequestId`]), method (standard ones by name, any other
/// `other`, so that a client cannot write what it likes into the log), the matched route
/// (`/api/v1/runs/{id}`, so that logs group by route, not by id), the user once authenticated
/// ([`note_user`]), and, once answered, the status and a problem's `detail`.
fn request_span(req: &Request) -> Span {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or("(unmatched)", MatchedPath::as_str);
    let method = crate::metrics::method_label(req.method());
    let request_id = req
        .extensions()
        .get::<RequestId>()
        .map_or("", |id| id.0.as_str());
    tracing::info_span!(
        "request",
        request_id,
        method,
        route,
        user = tracing::field::Empty,
        status = tracing::field::Empty,
        detail = tracing::field::Empty
    )
}

/// The caller's name into the request's span (called where a credential is accepted).
pub(crate) fn note_user(name: &str) {
    Span::current().record("user", name);
}

/// A request's id: the client's `X-Request-Id` when it is a plausible one, else a fresh one.
#[derive(Clone, Debug)]
pub struct RequestId(pub String);

/// The header the id comes in and goes out in.
pub const REQUEST_ID: &str = "x-request-id";

impl RequestId {
    /// The client's id when it is 1 to 64 of `[A-Za-z0-9._-]` (what proxies and tracing
    /// systems send: uuids, hex, dotted ids), so that it cannot forge log lines or headers or
    /// grow the log; otherwise 32 random hex digits (128 bits, as a uuid's entropy).
    pub fn from_client(given: Option<&[u8]>) -> Self {
        let ok = |v: &&[u8]| {
            (1..=64).contains(&v.len())
                && v.iter()
                    .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
        };
        match given.filter(ok) {
            // Only ASCII passed the filter.
            Some(v) => RequestId(String::from_utf8_lossy(v).into_owned()),
            None => {
                let mut bytes = [0u8; 16];
                // Without the OS's randomness the time still keeps ids apart.
                if getrandom::fill(&mut bytes).is_err() {
                    let t = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0, |d| d.as_nanos());
                    bytes = t.to_le_bytes();
                }
                RequestId(hex::encode(bytes))
            }
        }
    }
}

/// Gives every request its [`RequestId`] (for the span, made inside this layer) and every
/// answer its `X-Request-Id`.
async fn request_id(mut req: Request, next: axum::middleware::Next) -> Response {
    let id = RequestId::from_client(req.headers().get(REQUEST_ID).map(|v| v.as_bytes()));
    let value = axum::http::HeaderValue::from_str(&id.0);
    req.extensions_mut().insert(id);
    let mut res = next.run(req).await;
    if let Ok(v) = value {
        res.headers_mut().insert(REQUEST_ID, v);
    }
    res
}

/// Counts every answer in the metrics, by matched route and method label.
async fn count_request(
    axum::extract::State(s): axum::extract::State<AppState>,
    req: Request,
    next: axum::middleware::Next,
) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or("(unmatched)", MatchedPath::as_str)
        .to_string();
    let method = crate::metrics::method_label(req.method());
    let started = std::time::Instant::now();
    let res = next.run(req).await;
    let seconds = started.elapsed().as_secs_f64();
    s.metrics
        .request(&route, method, res.status().as_u16(), seconds);
    res
}

/// One line per answered request, with its status and latency.
fn log_response(res: &Response, latency: Duration, span: &Span) {
    let status = res.status().as_u16();
    span.record("status", status);
    tracing::info!(status, latency_ms = latency.as_secs_f64() * 1e3, "answered");
}

/// The whole HTTP surface, with its layers: request tracing, a request timeout (408), the body
/// limits (small everywhere, the configured size on uploads), the security headers
/// (`nosniff`, a Content-Security-Policy under which an API answer runs nothing), compression
/// (gzip or br, as the client accepts; the headers above stay on compressed answers), and the
/// 503 log.
pub fn app(state: AppState) -> Router {
    let (api, mut openapi) = api(state.config.max_body_bytes).split_for_parts();
    patch_bodies(&mut openapi);
    tags_and_problems(&mut openapi);
    let timeout = state.config.request_timeout;
    let trace = TraceLayer::new_for_http()
        .make_span_with(request_span)
        .on_response(log_response);
    Router::new()
        .merge(api)
        .merge(assets::routes())
        .merge(
            utoipa_swagger_ui::SwaggerUi::new("/api/v1/docs").url("/api/v1/openapi.json", openapi),
        )
        .fallback(|| async { ApiError::not_found("this path") })
        .layer(axum::middleware::from_fn(error::log_unavailable))
        .layer(DefaultBodyLimit::max(extract::SMALL_BODY))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            timeout,
        ))
        .layer(axum::middleware::from_fn(error::timeout_problem))
        // The fastest level: at the default one, gzip of a 2.6 MB run document took the
        // endpoint from 128 to 5.5 requests/s (docs/load.md); level 1 keeps most of the ratio.
        .layer(
            CompressionLayer::new()
                .gzip(true)
                .br(true)
                .quality(CompressionLevel::Fastest),
        )
        .layer(axum::middleware::from_fn(limits::security_headers))
        .layer(axum::middleware::from_fn(error::every_error_a_problem))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            count_request,
        ))
        .layer(trace)
        .layer(axum::middleware::from_fn(request_id))
        .with_state(state)
}

#[cfg(test)]
mod tests {
    use crate::config::Config;

    type Stop = tokio::sync::oneshot::Sender<()>;
    type Served = tokio::task::JoinHandle<anyhow::Result<()>>;

    /// The whole service in-process through `run()` on port 0, without demo or workers.
    async fn serve(dir: &std::path::Path) -> (String, Stop, Served) {
        let config = Config {
            db_path: dir.join("t.db").to_str().unwrap().into(),
            demo: false,
            workers: 0,
            ..Config::default()
        };
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(crate::run(config, listener, async {
            let _ = stopped.await;
        }));
        (base, stop, server)
    }

    /// In-process, through `run()` on port 0: every answer carries `nosniff`, whatever route
    /// (or none) it came from, and problems stay problem+json.
    #[tokio::test]
    async fn every_response_says_nosniff() {
        let dir = tempfile::tempdir().unwrap();
        let (base, stop, server) = serve(dir.path()).await;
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

    /// The document and the routes come from one table: every operation in the document is
    /// served (an unauthenticated call is refused 401, or answered, never 404/405), each has a
    /// response and an id, and the count is the endpoints'.
    #[tokio::test]
    async fn every_documented_operation_is_routed() {
        let (_, doc) = super::api(1024).split_for_parts();
        let dir = tempfile::tempdir().unwrap();
        let (base, stop, server) = serve(dir.path()).await;
        let client = reqwest::Client::new();
        let mut operations = 0;
        for (path, item) in &doc.paths.paths {
            let concrete = path
                .replace("{id}", "1")
                .replace("{preset}", "siriussat-1")
                .replace("{file}", "field_magnitude.svg")
                .replace("{slug}", "not-found");
            for (method, op) in [
                (reqwest::Method::GET, &item.get),
                (reqwest::Method::POST, &item.post),
                (reqwest::Method::PATCH, &item.patch),
                (reqwest::Method::PUT, &item.put),
                (reqwest::Method::DELETE, &item.delete),
            ] {
                let Some(op) = op else { continue };
                operations += 1;
                assert!(
                    op.operation_id.is_some(),
                    "{method} {path}: no operation id"
                );
                let role = op
                    .extensions
                    .as_ref()
                    .and_then(|e| e.get("x-min-role"))
                    .and_then(|v| v.as_str());
                assert!(
                    matches!(
                        role,
                        Some("none" | "viewer" | "operator" | "approver" | "admin")
                    ),
                    "{method} {path}: no `x-min-role` (add `extensions((\"x-min-role\" = json!(\"ROLE\")))` to its #[utoipa::path]): {role:?}"
                );
                assert!(
                    !op.responses.responses.is_empty(),
                    "{method} {path}: no responses"
                );
                let status = client
                    .request(method.clone(), format!("{base}{concrete}"))
                    .send()
                    .await
                    .unwrap()
                    .status()
                    .as_u16();
                assert!(
                    status != 404 && status != 405,
                    "{method} {path} is documented but answers {status}"
                );
            }
        }
        assert_eq!(operations, 76, "endpoints in the route table");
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

#[cfg(test)]
mod schema_tests {
    /// Every operation has one tag, its resource's, and every problem answer is documented as
    /// `application/problem+json`, never as plain JSON.
    #[test]
    fn operations_are_tagged_and_problems_typed() {
        use utoipa::openapi::RefOr;
        let (_, mut doc) = super::api(1024).split_for_parts();
        super::tags_and_problems(&mut doc);
        let mut problems = 0;
        for (path, item) in &doc.paths.paths {
            for op in [&item.get, &item.post, &item.put, &item.patch, &item.delete]
                .into_iter()
                .flatten()
            {
                let tags = op.tags.clone().unwrap_or_default();
                assert_eq!(tags.len(), 1, "{path}: {tags:?}");
                assert_ne!(tags[0], "other", "{path} has no resource tag");
                for (code, r) in &op.responses.responses {
                    let RefOr::T(r) = r else { continue };
                    if code.starts_with('4') || code.starts_with('5') {
                        assert!(
                            !r.content.contains_key("application/json"),
                            "{path} {code}: a problem documented as application/json"
                        );
                        problems += r.content.contains_key("application/problem+json") as usize;
                    }
                }
            }
        }
        assert!(problems > 100, "{problems} problem answers");
        assert_eq!(super::tag_of("/api/v1/satellites/{id}/passes"), "passes");
        assert_eq!(
            super::tag_of("/api/v1/satellites/{id}/alarm-limits"),
            "alarms"
        );
        assert_eq!(super::tag_of("/api/v1/runs/{id}/plots/{file}"), "runs");
    }

    /// Every operation documents what its success answer holds: a JSON schema, or a named
    /// non-JSON content type (CSV, SVG, bytes, text), or no body (204).
    #[test]
    fn every_operation_has_a_response_schema() {
        use utoipa::openapi::RefOr;
        let (_, doc) = super::api(1024).split_for_parts();
        let mut missing = Vec::new();
        for (path, item) in &doc.paths.paths {
            for (method, op) in [
                ("GET", &item.get),
                ("POST", &item.post),
                ("PATCH", &item.patch),
                ("PUT", &item.put),
                ("DELETE", &item.delete),
            ] {
                let Some(op) = op else { continue };
                let ok = op.responses.responses.iter().any(|(code, r)| {
                    let RefOr::T(r) = r else { return true };
                    code.starts_with('2')
                        && (code == "204"
                            || r.content
                                .iter()
                                .any(|(ct, c)| c.schema.is_some() || !ct.contains("json")))
                });
                if !ok {
                    missing.push(format!("{method} {path}"));
                }
            }
        }
        assert!(missing.is_empty(), "no response schema: {missing:#?}");
    }

    /// The request schemas state what the handlers check: the inertia's two levels of three,
    /// the merge patches as their create schema with nothing required (and no other members),
    /// the SiDS form's required fields.
    #[test]
    fn request_schemas_state_shapes_patches_and_forms() {
        let (_, mut doc) = super::api(1024).split_for_parts();
        super::patch_bodies(&mut doc);
        let doc = serde_json::to_value(&doc).unwrap();
        let schemas = &doc["components"]["schemas"];
        let inertia = &schemas["SatelliteIn"]["properties"]["inertia_kgm2"];
        assert_eq!(inertia["minItems"], 3, "{inertia}");
        assert_eq!(inertia["maxItems"], 3, "{inertia}");
        assert_eq!(inertia["items"]["minItems"], 3, "{inertia}");
        assert_eq!(inertia["items"]["maxItems"], 3, "{inertia}");
        assert_eq!(inertia["items"]["items"]["type"], "number", "{inertia}");
        for (path, patch, base) in [
            ("/api/v1/stations/{id}", "StationPatch", "StationIn"),
            ("/api/v1/satellites/{id}", "SatellitePatch", "SatelliteIn"),
        ] {
            let body = &doc["paths"][path]["patch"]["requestBody"]["content"]["application/json"];
            assert_eq!(
                body["schema"]["$ref"],
                format!("#/components/schemas/{patch}"),
                "{path}"
            );
            let s = &schemas[patch];
            assert!(s.get("required").is_none(), "{patch}: {s}");
            assert_eq!(s["properties"], schemas[base]["properties"], "{patch}");
            assert_eq!(
                s["additionalProperties"], schemas[base]["additionalProperties"],
                "{patch}"
            );
        }
        assert_eq!(
            schemas["StationPatch"]["additionalProperties"], false,
            "StationIn refuses unknown members, so its patch says so"
        );
        let form = &doc["paths"]["/api/v1/sids/telemetry"]["post"]["requestBody"]["content"]
            ["application/x-www-form-urlencoded"]["schema"];
        let form = &schemas[form["$ref"].as_str().unwrap().rsplit('/').next().unwrap()];
        let mut required: Vec<&str> = form["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        required.sort_unstable();
        assert_eq!(
            required,
            ["frame", "noradID", "source", "timestamp"],
            "{form}"
        );
    }
}
