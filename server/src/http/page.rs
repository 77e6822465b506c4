//! Lists by cursor, one shape for every list: `?limit=` (1–500, 50 by default) `&cursor=` (the
//! `next` of the page before, opaque) `&from=&to=` (RFC 3339, on the list's natural time
//! column; `from` inclusive, `to` exclusive), newest first; the answer is
//! `{"items": [...], "next": "/api/v1/...?...&cursor=..." | null}` with the same `next` in a
//! `Link: <…>; rel="next"` header when there is a next page. Bad values are 422 naming the
//! parameter.
pub use crate::db::Page;
use crate::http::error::{ApiError, ApiResult};
use axum::http::{header, Uri};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Items a page gives by default, and at most.
pub const DEFAULT_LIMIT: i64 = 50;
pub const MAX_LIMIT: i64 = 500;

/// The paging and time-range parameters every list takes (text here, so that a bad value is a
/// 422 naming the parameter, not a bare extractor rejection).
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageQuery {
    /// Items in the page, 1–500 (50 by default).
    #[param(value_type = Option<i64>, minimum = 1, maximum = 500)]
    pub limit: Option<String>,
    /// The cursor from the `next` link of the page before (opaque, hex).
    #[param(pattern = "^([0-9a-fA-F]{2})+$")]
    pub cursor: Option<String>,
    /// Only items at or after this time (RFC 3339).
    #[param(format = DateTime)]
    pub from: Option<String>,
    /// Only items before this time (RFC 3339).
    #[param(format = DateTime)]
    pub to: Option<String>,
}

/// A list's position: what the cursor encodes (the last item's sort key).
pub trait CursorKey: Sized {
    fn to_text(&self) -> String;
    fn from_text(text: &str) -> Option<Self>;
}

impl CursorKey for i64 {
    fn to_text(&self) -> String {
        self.to_string()
    }
    fn from_text(text: &str) -> Option<Self> {
        text.parse().ok().filter(|id| *id > 0)
    }
}

/// A time and an id (lists sorted by a time column, ties by id).
impl CursorKey for (String, i64) {
    fn to_text(&self) -> String {
        format!("{}|{}", self.0, self.1)
    }
    fn from_text(text: &str) -> Option<Self> {
        let (at, id) = text.split_once('|')?;
        estimator::time::parse_utc(at).ok()?;
        Some((at.to_string(), id.parse().ok()?))
    }
}

/// A time parameter in the stored form, or 422 naming it.
pub fn time_param(value: Option<&str>, name: &str) -> ApiResult<Option<String>> {
    value
        .map(|v| {
            estimator::time::parse_utc(v)
                .map(|t| estimator::time::format_utc(&t))
                .map_err(|_| {
                    ApiError::unprocessable(format!(
                        "`{name}` must be an RFC 3339 time such as 2026-01-01T00:00:00Z, not `{v}`"
                    ))
                    .field(name)
                })
        })
        .transpose()
}

/// An enumerated filter (`status`, `state`) as its type, or 422 naming it and the values.
pub fn enum_param<T: DeserializeOwned>(
    value: Option<&str>,
    name: &str,
    allowed: &str,
) -> ApiResult<Option<T>> {
    value
        .map(|v| {
            serde_json::from_value(serde_json::Value::String(v.to_string())).map_err(|_| {
                ApiError::unprocessable(format!("`{name}` must be one of {allowed}, not `{v}`"))
                    .field(name)
            })
        })
        .transpose()
}

/// An id filter (`station`), or 422 naming it.
pub fn id_param(value: Option<&str>, name: &str) -> ApiResult<Option<i64>> {
    value
        .map(|v| {
            v.parse::<i64>().map_err(|_| {
                ApiError::unprocessable(format!("`{name}` must be an id, not `{v}`")).field(name)
            })
        })
        .transpose()
}

/// An id parameter by its name, or its older alias (one release, docs/api.md): 422 naming
/// `name` when the two are given and differ.
pub fn id_param_or_alias(
    value: Option<&str>,
    name: &str,
    alias: Option<&str>,
    alias_name: &str,
) -> ApiResult<Option<i64>> {
    let a = id_param(value, name)?;
    let b = id_param(alias, alias_name)?;
    match (a, b) {
        (Some(x), Some(y)) if x != y => Err(ApiError::unprocessable(format!(
            "`{name}` {x} and its alias `{alias_name}` {y} differ: give `{name}` only"
        ))
        .field(name)),
        (a, b) => Ok(a.or(b)),
    }
}

impl PageQuery {
    /// The page, or 422 naming the parameter at fault.
    pub fn checked<K: CursorKey>(&self) -> ApiResult<Page<K>> {
        Ok(Page {
            limit: limit_param(self.limit.as_deref(), DEFAULT_LIMIT, MAX_LIMIT)?,
            after: cursor_param(self.cursor.as_deref())?,
            from: time_param(self.from.as_deref(), "from")?,
            to: time_param(self.to.as_deref(), "to")?,
        })
    }
}

/// `limit`: 1–`max`, `default` when absent, or 422 naming it.
pub fn limit_param(value: Option<&str>, default: i64, max: i64) -> ApiResult<i64> {
    let Some(v) = value else { return Ok(default) };
    v.parse::<i64>()
        .ok()
        .filter(|n| (1..=max).contains(n))
        .ok_or_else(|| {
            ApiError::unprocessable(format!(
                "`limit` must be a whole number from 1 to {max}, not `{v}`"
            ))
            .field("limit")
        })
}

/// `cursor`: the hex of a key this list gave, or 422 naming it.
pub fn cursor_param<K: CursorKey>(value: Option<&str>) -> ApiResult<Option<K>> {
    value
        .map(|c| {
            hex::decode(c)
                .ok()
                .and_then(|b| String::from_utf8(b).ok())
                .and_then(|t| K::from_text(&t))
                .ok_or_else(|| {
                    ApiError::unprocessable(
                        "`cursor` is not a cursor this list gave (take it from `next`)",
                    )
                    .field("cursor")
                })
        })
        .transpose()
}

/// One page of a list.
#[derive(Serialize, ToSchema)]
pub struct List<T> {
    pub items: Vec<T>,
    /// The next page (this request with its cursor), or `null` on the last page.
    pub next: Option<String>,
}

/// The request's URI with `cursor` set to `key`, the rest of its query as sent.
pub fn next_link(uri: &Uri, key: &str) -> String {
    let mut query: Vec<&str> = uri
        .query()
        .unwrap_or("")
        .split('&')
        .filter(|p| !p.is_empty() && !p.starts_with("cursor="))
        .collect();
    let cursor = format!("cursor={}", hex::encode(key));
    query.push(&cursor);
    format!("{}?{}", uri.path(), query.join("&"))
}

/// The answer for `rows` fetched with [`Page::fetch`]: at most `limit` items, the `next` link
/// (from the last item's key) in the body and in `Link` when more rows were there.
pub fn respond<T: Serialize, K: CursorKey>(
    uri: &Uri,
    page: &Page<K>,
    mut rows: Vec<T>,
    key: impl Fn(&T) -> K,
) -> Response {
    let more = rows.len() as i64 > page.limit;
    rows.truncate(page.limit as usize);
    let next = more
        .then(|| rows.last().map(|r| next_link(uri, &key(r).to_text())))
        .flatten();
    let link = next
        .as_ref()
        .map(|n| [(header::LINK, format!("<{n}>; rel=\"next\""))]);
    (link, Json(List { items: rows, next })).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(limit: Option<&str>, cursor: Option<&str>) -> PageQuery {
        PageQuery {
            limit: limit.map(Into::into),
            cursor: cursor.map(Into::into),
            from: None,
            to: None,
        }
    }

    #[test]
    fn limits_and_cursors_are_checked() {
        assert_eq!(q(None, None).checked::<i64>().unwrap().limit, 50);
        assert_eq!(q(Some("500"), None).checked::<i64>().unwrap().limit, 500);
        for bad in ["0", "501", "-1", "x", ""] {
            let e = q(Some(bad), None).checked::<i64>().unwrap_err();
            assert_eq!(e.field.as_deref(), Some("limit"), "{bad}");
        }
        let c = hex::encode("17");
        assert_eq!(q(None, Some(&c)).checked::<i64>().unwrap().after, Some(17));
        for bad in ["zz", "31x", &hex::encode("abc"), &hex::encode("-3")] {
            let e = q(None, Some(bad)).checked::<i64>().unwrap_err();
            assert_eq!(e.field.as_deref(), Some("cursor"), "{bad}");
        }
        let k = ("2019-10-24T18:30:00.000Z".to_string(), 4);
        let c = hex::encode(k.to_text());
        let p = q(None, Some(&c)).checked::<(String, i64)>().unwrap();
        assert_eq!(p.after, Some(k));
    }

    #[test]
    fn the_next_link_keeps_the_query_and_replaces_the_cursor() {
        let uri: Uri = "/api/v1/audit?limit=2&action=run.create&cursor=3132"
            .parse()
            .unwrap();
        assert_eq!(
            next_link(&uri, "9"),
            "/api/v1/audit?limit=2&action=run.create&cursor=39"
        );
        let uri: Uri = "/api/v1/stations".parse().unwrap();
        assert_eq!(next_link(&uri, "10"), "/api/v1/stations?cursor=3130");
    }
}
