//! Plots of a run as SVG.
use crate::domain::runs::stored_report;
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Require, Viewer};
use crate::http::routes::runs::run;
use crate::http::AppState;
use crate::ingest;
use crate::plots::{self, PlotName};
use axum::extract::{Path, Query, State};
use axum::http::header;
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
/// `/api/v1/runs/2/plots/ekf_bias.svg?from_s=600&to_s=1200`.
#[utoipa::path(get, path = "/api/v1/runs/{id}/plots/{file}", params(("id" = i64, Path), ("file" = String, Path, description = "NAME.svg"), PlotQuery), responses((status = 200, description = "the plot", body = String, content_type = "image/svg+xml"), (status = 404, body = Problem), (status = 409, body = Problem)))]
pub async fn run_plot(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path((id, file)): Path<(i64, String)>,
    Query(q): Query<PlotQuery>,
) -> ApiResult<Response> {
    let name = plot_of(&file)?;
    let run = run(&s, id).await?;
    let result = run.result.ok_or_else(|| {
        ApiError::conflict(format!("run {id} is {}: no result to plot", run.status))
    })?;
    let result = stored_report(id, &result)?;
    let telemetry = ingest::load_telemetry(&s.pool, run.pass_id).await?;
    let size = (
        q.width.unwrap_or(DEFAULT_SIZE.0).clamp(WIDTH.0, WIDTH.1),
        q.height.unwrap_or(DEFAULT_SIZE.1).clamp(HEIGHT.0, HEIGHT.1),
    );
    let window = (q.from_s, q.to_s);
    let svg =
        tokio::task::spawn_blocking(move || plots::render(name, &result, &telemetry, window, size))
            .await
            .map_err(ApiError::internal)?
            .ok_or_else(|| ApiError::internal("plot rendering failed"))?;
    let headers = [
        (header::CONTENT_TYPE, "image/svg+xml"),
        (header::CACHE_CONTROL, "private, max-age=60"),
    ];
    Ok((headers, svg).into_response())
}
