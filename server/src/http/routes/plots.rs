//! Plots of a run as SVG.
use crate::db;
use crate::domain::runs::stored_report;
use crate::domain::runs::RunStatus;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::etag;
use crate::http::extract::{Require, Viewer};
use crate::http::plot_cache as cache;
use crate::http::routes::runs::run;
use crate::http::AppState;
use crate::plots::{self, PlotName};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::IntoParams;

/// Default and bounds of the plot size [px].
const DEFAULT_SIZE: (u32, u32) = (900, 420);
const WIDTH: (u32, u32) = (200, 4000);
const HEIGHT: (u32, u32) = (150, 3000);

#[derive(Deserialize, IntoParams)]
pub struct PlotQuery {
    /// Window start [s from the pass start].
    pub from_s: Option<f64>,
    /// Window end [s from the pass start].
    pub to_s: Option<f64>,
    pub width: Option<u32>,
    pub height: Option<u32>,
}

/// The plot a `NAME.svg` path segment names, or 404 listing the names.
fn plot_of(file: &str) -> ApiResult<PlotName> {
    let name = file
        .strip_suffix(".svg")
        .ok_or_else(|| ApiError::not_found(&format!("plot `{file}` (NAME.svg)")))?;
    PlotName::parse(name)
        .ok_or_else(|| ApiError::not_found(&format!("plot `{name}` ({})", PlotName::list())))
}

/// A plot of a succeeded run as SVG: `field_magnitude`, `field_components`, `unit_vectors`, `residuals`,
/// `quaternion`, `angular_velocity`, `ekf_bias` (±3σ) or `attitude_sigma`, e.g.
/// `/api/v1/runs/2/plots/ekf_bias.svg?from_s=600&to_s=1200`. Drawn once per run, window and
/// size (kept in memory, `http::plot_cache`; a few at once, the next wait their turn); strong
/// `ETag`, 304 on `If-None-Match`.
#[utoipa::path(get, path = "/api/v1/runs/{id}/plots/{file}", params(("id" = i64, Path), ("file" = String, Path, description = "NAME.svg"), PlotQuery), responses((status = 200, description = "the plot", body = String, content_type = "image/svg+xml"), (status = 304, description = "not modified"), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn run_plot(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path((id, file)): Path<(i64, String)>,
    Query(q): Query<PlotQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let name = plot_of(&file)?;
    let size = (
        q.width.unwrap_or(DEFAULT_SIZE.0).clamp(WIDTH.0, WIDTH.1),
        q.height.unwrap_or(DEFAULT_SIZE.1).clamp(HEIGHT.0, HEIGHT.1),
    );
    let window = (q.from_s, q.to_s);
    // A plot is drawn only for a succeeded run, which never changes: tag it before anything
    // is loaded, and draw it once.
    let (status, finished_at) = db::runs::state(&s.pool, id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("run {id}")))?;
    if status != RunStatus::Succeeded {
        return Err(ApiError::conflict(format!(
            "run {id} is {status}: no result to plot"
        )));
    }
    let finished_at = finished_at.unwrap_or_default();
    let key = cache::Key::new(id, &finished_at, name, window, size);
    let variant = format!(
        "plot {} {:?} {:?} {}x{}",
        name.as_str(),
        key.from_s,
        key.to_s,
        size.0,
        size.1
    );
    let tag = etag::finished_run(id, &finished_at, &variant);
    let headers_out = |tag: &str| {
        [
            (header::CONTENT_TYPE, "image/svg+xml".to_string()),
            (header::CACHE_CONTROL, "private, max-age=60".to_string()),
            (header::ETAG, tag.to_string()),
        ]
    };
    if etag::matches(&headers, &tag) {
        return Ok(etag::not_modified(&tag));
    }
    // Drawn at most `--render-permits` at once, and once per key at a time: the requests for a
    // plot being drawn wait for that render (`http::plot_cache`).
    let render = {
        let s = s.clone();
        async move {
            let run = run(&s, id).await?;
            let result = run.result.ok_or_else(|| {
                ApiError::conflict(format!("run {id} is {}: no result to plot", run.status))
            })?;
            let result = stored_report(id, &result)?;
            let telemetry = crate::app::passes::load_telemetry(&s.pool, run.pass_id).await?;
            s.metrics.plot_rendered();
            let svg = tokio::task::spawn_blocking(move || {
                plots::render(name, &result, &telemetry, window, size)
            })
            .await
            .map_err(ApiError::internal)?
            .ok_or_else(|| ApiError::internal("plot rendering failed"))?;
            Ok(std::sync::Arc::new(svg))
        }
    };
    let svg = s.plots.get_or_render(key, render).await?;
    Ok((headers_out(&tag), svg.as_str().to_owned()).into_response())
}
