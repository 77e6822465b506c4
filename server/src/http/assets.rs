//! The operators' dashboard: three static files from `web/`, compiled into the binary so that
//! the service needs no front-end build and loads nothing from elsewhere.
use axum::http::header;
use axum::response::IntoResponse;

const INDEX: &str = include_str!("../../../web/index.html");
const APP: &str = include_str!("../../../web/app.js");
const STYLE: &str = include_str!("../../../web/style.css");
pub async fn index() -> impl IntoResponse {
    (
        // Its Content-Security-Policy is set with every other response's, in `limits`.
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        INDEX,
    )
}

pub async fn app_js() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        APP,
    )
}

pub async fn style_css() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE)
}
