//! The page behind each problem `type` (`/problems/{slug}`): what the kind means and what to do,
//! for a person who followed the URI from an answer. No authentication, like the API's
//! description.
use crate::http::error::{ApiError, ApiResult};
use crate::http::problems;
use axum::extract::Path;
use axum::http::header;
use axum::response::{IntoResponse, Response};

/// The kind of problem a `type` URI names, as a short HTML page (every kind: docs/api.md).
#[utoipa::path(get, path = "/problems/{slug}", security(()), params(("slug" = String, Path, description = "the last segment of a problem's `type`")), responses((status = 200, description = "the kind's title, status and meaning", content_type = "text/html"), (status = 404, body = crate::http::error::Problem)), extensions(("x-min-role" = json!("none"))))]
pub async fn get_problem(Path(slug): Path<String>) -> ApiResult<Response> {
    // Only a known slug is echoed, so nothing from the request reaches the page.
    let kind =
        problems::by_slug(&slug).ok_or_else(|| ApiError::not_found("this kind of problem"))?;
    let page = format!(
        "<!doctype html><html lang=\"en\"><meta charset=\"utf-8\"><title>{title}: MagOps problem</title>\
         <body style=\"font:16px/1.5 system-ui,sans-serif;max-width:42em;margin:2em auto;padding:0 1em\">\
         <h1>{title}</h1><p>HTTP {status} · <code>type: {uri}</code></p><p>{about}</p>\
         <p>The answer's <code>detail</code> says what exactly was wrong; <code>field</code>, <code>row</code>, \
         <code>frame</code> or <code>byte</code> locate it when they apply.</p></body></html>",
        title = kind.title,
        status = kind.status.as_u16(),
        uri = kind.type_uri(),
        about = kind.about.replace('`', ""),
    );
    Ok((
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "public, max-age=86400"),
        ],
        page,
    )
        .into_response())
}
