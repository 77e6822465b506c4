//! The handlers, one file per resource: each takes typed extractors, calls the domain, `db` or
//! `app`, and shapes the answer (typed DTOs where the shape is fixed).
pub mod alarms;
pub mod audit;
pub mod calibrations;
pub mod health;
pub mod housekeeping;
pub mod passes;
pub mod plots;
pub mod predictions;
pub mod problems;
pub mod runs;
pub mod satellites;
pub mod schedule;
pub mod session;
pub mod sids;
pub mod stations;
pub mod tle_source;
pub mod uplinks;
pub mod users;
pub mod webhook;

use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;

/// 201 with `Location` and the body.
pub fn created(location: String, body: impl Serialize) -> Response {
    (
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(body),
    )
        .into_response()
}

/// A stored JSON column as a value (`null` when absent or unreadable).
pub fn json_column(text: Option<&str>) -> serde_json::Value {
    text.and_then(|t| serde_json::from_str(t).ok())
        .unwrap_or(serde_json::Value::Null)
}
