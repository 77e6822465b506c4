//! The operators' dashboard: its static files from `web/` (the page, its ES modules: the
//! entry `app.js`, the API client, the escaping `html.js`, one module per page and the plots,
//! the style sheet and the vendored uPlot), compiled into the binary so that the service needs
//! no front-end build and loads nothing from elsewhere.
//!
//! Each file answers with its content type, a strong `ETag` (SHA-256 of its bytes, worked out
//! once) and `Cache-Control: no-cache`: a browser keeps its copy and revalidates it, answered
//! 304, so that an upgraded binary's files are picked up at once (the URLs carry no version).
use crate::http::{etag, AppState};
use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use sha2::{Digest, Sha256};
use std::sync::LazyLock;

/// One file: where it is served, its type and its bytes.
struct Asset {
    path: &'static str,
    content_type: &'static str,
    body: &'static str,
}

const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

const ASSETS: [Asset; 22] = [
    Asset {
        path: "/",
        // Its Content-Security-Policy is set with every other response's, in `limits`.
        content_type: "text/html; charset=utf-8",
        body: include_str!("../../../web/index.html"),
    },
    Asset {
        path: "/app.js",
        content_type: JS,
        body: include_str!("../../../web/app.js"),
    },
    Asset {
        path: "/style.css",
        content_type: CSS,
        body: include_str!("../../../web/style.css"),
    },
    Asset {
        path: "/plots.js",
        content_type: JS,
        body: include_str!("../../../web/plots.js"),
    },
    // The modules app.js and plots.js import (by absolute path, as the browser asks for them).
    Asset {
        path: "/api.js",
        content_type: JS,
        body: include_str!("../../../web/api.js"),
    },
    Asset {
        path: "/html.js",
        content_type: JS,
        body: include_str!("../../../web/html.js"),
    },
    Asset {
        path: "/session.js",
        content_type: JS,
        body: include_str!("../../../web/session.js"),
    },
    Asset {
        path: "/ui.js",
        content_type: JS,
        body: include_str!("../../../web/ui.js"),
    },
    Asset {
        path: "/pages/alarms.js",
        content_type: JS,
        body: include_str!("../../../web/pages/alarms.js"),
    },
    Asset {
        path: "/pages/housekeeping.js",
        content_type: JS,
        body: include_str!("../../../web/pages/housekeeping.js"),
    },
    Asset {
        path: "/pages/audit.js",
        content_type: JS,
        body: include_str!("../../../web/pages/audit.js"),
    },
    Asset {
        path: "/pages/login.js",
        content_type: JS,
        body: include_str!("../../../web/pages/login.js"),
    },
    Asset {
        path: "/pages/mission.js",
        content_type: JS,
        body: include_str!("../../../web/pages/mission.js"),
    },
    Asset {
        path: "/pages/overview.js",
        content_type: JS,
        body: include_str!("../../../web/pages/overview.js"),
    },
    Asset {
        path: "/pages/pass.js",
        content_type: JS,
        body: include_str!("../../../web/pages/pass.js"),
    },
    Asset {
        path: "/pages/passes.js",
        content_type: JS,
        body: include_str!("../../../web/pages/passes.js"),
    },
    Asset {
        path: "/pages/satellite.js",
        content_type: JS,
        body: include_str!("../../../web/pages/satellite.js"),
    },
    Asset {
        path: "/pages/settings.js",
        content_type: JS,
        body: include_str!("../../../web/pages/settings.js"),
    },
    Asset {
        path: "/pages/uplinks.js",
        content_type: JS,
        body: include_str!("../../../web/pages/uplinks.js"),
    },
    Asset {
        path: "/pages/upload.js",
        content_type: JS,
        body: include_str!("../../../web/pages/upload.js"),
    },
    // uPlot 1.6.32, unmodified from its npm package (web/vendor/uplot/README.md).
    Asset {
        path: "/vendor/uplot/uPlot.esm.js",
        content_type: JS,
        body: include_str!("../../../web/vendor/uplot/uPlot.esm.js"),
    },
    Asset {
        path: "/vendor/uplot/uPlot.min.css",
        content_type: CSS,
        body: include_str!("../../../web/vendor/uplot/uPlot.min.css"),
    },
];

/// The strong tag of each asset, in `ASSETS` order.
static TAGS: LazyLock<Vec<String>> = LazyLock::new(|| {
    ASSETS
        .iter()
        .map(|a| format!("\"{}\"", hex::encode(&Sha256::digest(a.body)[..16])))
        .collect()
});

/// The answer for asset `i`: 304 when `If-None-Match` names its tag.
fn serve(i: usize, headers: &HeaderMap) -> Response {
    let (asset, tag) = (&ASSETS[i], &TAGS[i]);
    if etag::matches(headers, tag) {
        let mut res = etag::not_modified(tag);
        res.headers_mut()
            .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
        return res;
    }
    let res = (
        [
            (header::CONTENT_TYPE, asset.content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        asset.body,
    )
        .into_response();
    etag::with_tag(res, tag)
}

/// The dashboard's routes, one per file.
pub fn routes() -> Router<AppState> {
    ASSETS
        .iter()
        .enumerate()
        .fold(Router::new(), |router, (i, asset)| {
            router.route(
                asset.path,
                get(move |headers: HeaderMap| async move { serve(i, &headers) }),
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_loads_only_files_served_here() {
        let page = ASSETS[0].body;
        for src in [
            "/app.js",
            "/plots.js",
            "/style.css",
            "/vendor/uplot/uPlot.min.css",
        ] {
            assert!(page.contains(&format!("\"{src}\"")), "{src}");
            assert!(ASSETS.iter().any(|a| a.path == src), "{src} is not served");
        }
        // The plots module imports uPlot from here, nowhere else.
        let plots = ASSETS[3].body;
        assert!(plots.contains("from \"/vendor/uplot/uPlot.esm.js\""));
        for a in [&ASSETS[0], &ASSETS[2], &ASSETS[3]] {
            assert!(
                !a.body.contains("https://") && !a.body.contains("http://"),
                "{}",
                a.path
            );
        }
    }

    /// Every module a served script imports (`from "/…"`) is served too, so that adding a page
    /// module without listing it here fails at once rather than in the browser.
    #[test]
    fn every_imported_module_is_served() {
        let mut imports = 0;
        for a in ASSETS.iter().filter(|a| a.content_type == JS) {
            for part in a.body.split(" from \"").skip(1) {
                let path = &part[..part.find('"').unwrap()];
                assert!(
                    ASSETS.iter().any(|b| b.path == path),
                    "{} imports {path}, which is not served",
                    a.path
                );
                imports += 1;
            }
        }
        // Not vacuous: a parse that found no import at all would pass (app.js alone has 16).
        assert!(imports > 20, "{imports} imports");
    }
}
