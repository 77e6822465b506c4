//! Housekeeping: every decoded beacon field of a satellite by frame time, across its passes
//! (`docs/housekeeping.md`).
use crate::db::{self, alarms::HousekeepingKey};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Require, Viewer};
use crate::http::page::{cursor_param, limit_param, next_link, time_param, CursorKey};
use crate::http::AppState;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, Uri};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use utoipa::{IntoParams, ToSchema};

/// Frames a page gives by default, and at most (about 2 MB of JSON for every field of the
/// beacon at the most).
const DEFAULT_ROWS: i64 = 5_000;
const MAX_ROWS: i64 = 20_000;
/// Fields one request may name.
const MAX_FIELDS: usize = 64;

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct HousekeepingQuery {
    /// Frames at or after this time (RFC 3339).
    #[param(format = DateTime)]
    pub from: Option<String>,
    /// Frames before this time (RFC 3339).
    #[param(format = DateTime)]
    pub to: Option<String>,
    /// Comma-separated decoded field names (`battery_voltage_mV,uab_crit`); every numeric
    /// field the frames carry by default. Frames carrying none of them are left out.
    pub fields: Option<String>,
    /// Frames in the page, 1–20 000 (5 000 by default).
    #[param(value_type = Option<i64>, minimum = 1, maximum = 20000)]
    pub limit: Option<String>,
    /// The cursor from `next` (opaque).
    pub cursor: Option<String>,
    /// `csv` for CSV, as `Accept: text/csv`.
    #[param(pattern = "^(csv|json)$")]
    pub format: Option<String>,
}

/// Housekeeping as columns: `time_utc[i]`, `pass_id[i]`, `frame[i]`, `kind[i]` and
/// `columns[field][i]` are frame i (null where the frame does not carry the field).
#[derive(Serialize, ToSchema)]
pub struct HousekeepingOut {
    pub satellite_id: i64,
    pub fields: Vec<String>,
    pub time_utc: Vec<String>,
    pub pass_id: Vec<i64>,
    pub frame: Vec<i64>,
    /// `beacon`, `extended_beacon` or `all_zero_sensors`.
    pub kind: Vec<String>,
    #[schema(value_type = Object)]
    pub columns: BTreeMap<String, Vec<Option<f64>>>,
    /// The next page (this request with its cursor), or null on the last.
    pub next: Option<String>,
}

impl CursorKey for HousekeepingKey {
    fn to_text(&self) -> String {
        format!("{}|{}|{}", self.0, self.1, self.2)
    }
    fn from_text(text: &str) -> Option<Self> {
        let mut parts = text.split('|');
        let at = parts.next()?;
        estimator::time::parse_utc(at).ok()?;
        let pass = parts.next()?.parse().ok()?;
        let idx = parts.next()?.parse().ok()?;
        parts.next().is_none().then(|| (at.to_string(), pass, idx))
    }
}

/// The satellite's decoded beacon fields by frame time (its reception time, else its on-board
/// time corrected by the pass's clock offset), across all its passes and stations, in time
/// order: JSON columns, or CSV (`time_utc,pass_id,frame,kind,<fields>`) with `Accept:
/// text/csv` or `format=csv`. Paged by `limit`/`cursor` (`next`, and `Link` for CSV).
#[utoipa::path(get, path = "/api/v1/satellites/{id}/housekeeping", params(("id" = i64, Path), HousekeepingQuery), responses((status = 200, description = "the fields as JSON columns, or CSV", content((HousekeepingOut = "application/json"), (String = "text/csv"))), (status = 404, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn housekeeping(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Path(id): Path<i64>,
    Query(q): Query<HousekeepingQuery>,
    headers: HeaderMap,
    uri: Uri,
) -> ApiResult<Response> {
    let csv = match q.format.as_deref() {
        Some("csv") => true,
        Some("json") => false,
        Some(other) => {
            return Err(ApiError::unprocessable(format!(
                "`format` must be csv or json, not `{other}`"
            ))
            .field("format"))
        }
        None => headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|a| a.contains("text/csv")),
    };
    let limit = limit_param(q.limit.as_deref(), DEFAULT_ROWS, MAX_ROWS)?;
    let after = cursor_param::<HousekeepingKey>(q.cursor.as_deref())?;
    let wanted = fields_param(q.fields.as_deref())?;
    let from = time_param(q.from.as_deref(), "from")?;
    let to = time_param(q.to.as_deref(), "to")?;
    if !db::satellites::exists(&s.pool, id).await? {
        return Err(ApiError::not_found(&format!("satellite {id}")));
    }
    // One more than the page, to know whether there is a next one.
    let rows = db::alarms::housekeeping(
        &s.pool,
        id,
        from.as_deref(),
        to.as_deref(),
        after.as_ref(),
        limit + 1,
    )
    .await?;
    let more = rows.len() as i64 > limit;
    let rows = &rows[..rows.len().min(limit as usize)];
    let next = more
        .then(|| rows.last())
        .flatten()
        .map(|r| next_link(&uri, &(r.time_utc.clone(), r.pass_id, r.idx).to_text()));
    let out = columns(id, rows, wanted.as_deref(), next.clone());
    if csv {
        let link = next.map(|n| [(header::LINK, format!("<{n}>; rel=\"next\""))]);
        let csv_type = [(header::CONTENT_TYPE, "text/csv; charset=utf-8")];
        return Ok((csv_type, link, to_csv(&out)).into_response());
    }
    Ok(Json(out).into_response())
}

/// The `fields` parameter: decoder field names, or 422 naming `fields`.
fn fields_param(text: Option<&str>) -> ApiResult<Option<Vec<String>>> {
    let Some(text) = text else { return Ok(None) };
    let names: Vec<String> = text
        .split(',')
        .map(str::trim)
        .filter(|n| !n.is_empty())
        .map(String::from)
        .collect();
    if names.is_empty() || names.len() > MAX_FIELDS {
        return Err(ApiError::unprocessable(format!(
            "`fields` names 1–{MAX_FIELDS} decoded fields, comma-separated"
        ))
        .field("fields"));
    }
    if let Some(bad) = names
        .iter()
        .find(|n| !crate::app::alarms::is_decoded_field(n))
    {
        return Err(ApiError::unprocessable(format!(
            "`fields`: `{}` is not a decoded beacon field (docs/siriussat-beacons.md)",
            bad.escape_debug()
        ))
        .field("fields"));
    }
    Ok(Some(names))
}

/// The rows as columns: the wanted fields, or every numeric field any row carries (in the
/// decoder's order).
fn columns(
    satellite_id: i64,
    rows: &[db::alarms::HousekeepingRow],
    wanted: Option<&[String]>,
    next: Option<String>,
) -> HousekeepingOut {
    let parsed: Vec<Map<String, Value>> = rows
        .iter()
        .map(|r| {
            serde_json::from_str::<Value>(&r.decoded)
                .ok()
                .and_then(|d| d.get("fields").and_then(Value::as_object).cloned())
                .unwrap_or_default()
        })
        .collect();
    let fields: Vec<String> = match wanted {
        Some(w) => w.to_vec(),
        None => crate::beacons::field_names()
            .filter(|n| {
                parsed
                    .iter()
                    .any(|p| p.get(*n).is_some_and(Value::is_number))
            })
            .map(String::from)
            .collect(),
    };
    let mut out = HousekeepingOut {
        satellite_id,
        fields: fields.clone(),
        time_utc: Vec::new(),
        pass_id: Vec::new(),
        frame: Vec::new(),
        kind: Vec::new(),
        columns: fields.iter().map(|f| (f.clone(), Vec::new())).collect(),
        next,
    };
    for (r, p) in rows.iter().zip(&parsed) {
        if !fields
            .iter()
            .any(|f| p.get(f).is_some_and(Value::is_number))
        {
            continue;
        }
        out.time_utc.push(r.time_utc.clone());
        out.pass_id.push(r.pass_id);
        out.frame.push(r.idx);
        out.kind.push(r.kind.clone());
        for f in &fields {
            if let Some(col) = out.columns.get_mut(f) {
                col.push(p.get(f).and_then(Value::as_f64));
            }
        }
    }
    out
}

fn to_csv(h: &HousekeepingOut) -> String {
    let mut s = String::from("time_utc,pass_id,frame,kind");
    for f in &h.fields {
        s.push(',');
        s.push_str(f);
    }
    s.push('\n');
    for i in 0..h.time_utc.len() {
        s.push_str(&format!(
            "{},{},{},{}",
            h.time_utc[i], h.pass_id[i], h.frame[i], h.kind[i]
        ));
        for f in &h.fields {
            s.push(',');
            if let Some(Some(v)) = h.columns.get(f).and_then(|c| c.get(i)) {
                s.push_str(&v.to_string());
            }
        }
        s.push('\n');
    }
    s
}
