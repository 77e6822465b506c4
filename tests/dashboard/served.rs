//! The dashboard's files and the series as served (no browser).
use super::*;

#[tokio::test(flavor = "multi_thread")]
async fn pages_and_plots_are_served() {
    let dir = tempfile::tempdir().unwrap();
    let (mut s, token) = Server::start_demo(&dir.path().join("d.db"));
    let c = client();
    let html = c.get(s.url("/")).send().await.unwrap();
    assert!(html.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .contains("script-src 'self'; style-src 'self'"));
    let html = html.text().await.unwrap();
    assert!(
        html.contains("/app.js")
            && html.contains("/style.css")
            && !html.contains("http://")
            && !html.contains("https://")
    );
    // The page's files, uPlot among them, are served here with their types, and revalidated
    // by their tags (304).
    for (f, ty) in [
        ("/app.js", "text/javascript"),
        ("/style.css", "text/css"),
        ("/plots.js", "text/javascript"),
        ("/vendor/uplot/uPlot.esm.js", "text/javascript"),
        ("/vendor/uplot/uPlot.min.css", "text/css"),
    ] {
        assert!(
            html.contains(&format!("\"{f}\"")) || f.ends_with(".esm.js"),
            "{f}"
        );
        let r = c.get(s.url(f)).send().await.unwrap();
        assert_eq!(r.status(), 200, "{f}");
        assert!(
            r.headers()["content-type"]
                .to_str()
                .unwrap()
                .starts_with(ty),
            "{f}"
        );
        assert_eq!(r.headers()["cache-control"], "no-cache", "{f}");
        let tag = r.headers()["etag"].to_str().unwrap().to_string();
        let again = c
            .get(s.url(f))
            .header("if-none-match", &tag)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), 304, "{f}");
    }
    let plots_js = c
        .get(s.url("/plots.js"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(plots_js.contains("from \"/vendor/uplot/uPlot.esm.js\""));
    let run = wait_run(&c, &mut s, &token, 1, 120).await;
    assert_eq!(run["status"], "succeeded");
    // The dashboard's lists come from the server.
    let meta = get_json(&c, &s, &token, "/api/v1/meta").await;
    let plots: Vec<&str> = meta["plots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    let names: Vec<&str> = magops::plots::PlotName::ALL
        .iter()
        .map(|p| p.as_str())
        .collect();
    assert_eq!(plots, names);
    assert!(plots.contains(&"unit_vectors"));
    assert_eq!(meta["me"]["role"], "admin");
    assert_eq!(meta["permissions"]["administer"], true);
    assert_eq!(
        meta["acts_as"],
        serde_json::json!(["viewer", "operator", "approver", "admin"])
    );
    for plot in magops::plots::PlotName::ALL {
        svg_plot_is_well_formed(&c, &s, &token, plot).await;
    }
    series_kept_compressed(&c, &s, &token).await;
    let whole = c
        .get(s.url("/api/v1/runs/1/plots/residuals.svg"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let zoom = c
        .get(s.url("/api/v1/runs/1/plots/residuals.svg?from_s=600&to_s=900"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    // The zoom's time axis is the window's: its tick labels (centred under the axis, where the
    // y axis's are right-aligned) lie in 600–900 s, the whole pass's reach past 3 000 s (an
    // `assert_ne!` of the two documents passed on any change at all).
    let x_ticks = |svg: &str| -> Vec<f64> {
        let doc = roxmltree::Document::parse(svg).unwrap();
        doc.descendants()
            .filter(|n| n.has_tag_name("text") && n.attribute("text-anchor") == Some("middle"))
            .filter_map(|n| n.text()?.trim().parse::<f64>().ok())
            .collect()
    };
    let (whole_x, zoom_x) = (x_ticks(&whole), x_ticks(&zoom));
    assert!(whole_x.iter().any(|&t| t >= 3000.0), "{whole_x:?}");
    assert!(zoom_x.len() >= 3, "zoom ticks {zoom_x:?}");
    assert!(
        zoom_x.iter().all(|t| (600.0..=900.0).contains(t)),
        "zoom ticks {zoom_x:?}"
    );
    assert_eq!(
        c.get(s.url("/api/v1/runs/1/plots/nonsense.svg"))
            .bearer_auth(&token)
            .status_code()
            .await,
        404
    );
    assert_eq!(
        c.get(s.url("/api/v1/runs/1/plots/residuals.svg"))
            .status_code()
            .await,
        401
    );
}

/// One plot as the standalone SVG a report embeds: well-formed XML with one `viewBox`, the gyro
/// traces one colour per axis, dashed and dotted, the bias one panel (scale) per axis with its
/// ±3σ bands, and lines with data.
async fn svg_plot_is_well_formed(
    c: &reqwest::Client,
    s: &Server,
    token: &str,
    plot: magops::plots::PlotName,
) {
    let name = plot.as_str();
    let r = c
        .get(s.url(&format!("/api/v1/runs/1/plots/{name}.svg")))
        .bearer_auth(token)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200, "{name}");
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let svg = r.text().await.unwrap();
    // Well-formed XML, as a report or a browser opening the URL reads it: `viewBox` was
    // written twice (a duplicate attribute), which this parse refused on the old code.
    let doc = roxmltree::Document::parse(&svg)
        .unwrap_or_else(|e| panic!("{name}.svg is not well-formed XML: {e}"));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg", "{name}");
    assert_eq!(root.attribute("viewBox"), Some("0 0 900 420"), "{name}");
    let texts: Vec<&str> = doc
        .descendants()
        .filter_map(|n| n.text())
        .map(str::trim)
        .collect();
    // Dash segments (two-point polylines) by stroke colour.
    let mut dashes = std::collections::HashMap::<&str, usize>::new();
    for n in doc.descendants().filter(|n| n.has_tag_name("polyline")) {
        if n.attribute("points")
            .unwrap_or("")
            .split_whitespace()
            .count()
            == 2
        {
            *dashes
                .entry(n.attribute("stroke").unwrap_or(""))
                .or_default() += 1;
        }
    }
    match plot {
        // The gyro traces: one colour per axis, dashed raw and dotted corrected (all three
        // were one white dash on the old code: one colour only).
        magops::plots::PlotName::AngularVelocity => {
            let styled = dashes.values().filter(|n| **n >= 50).count();
            assert!(styled >= 3, "{name}: dashed strokes by colour {dashes:?}");
        }
        // The bias: a panel with its own scale per axis (one ±6000 nT scale on the old code).
        magops::plots::PlotName::EkfBias => {
            for axis in ["ΔBx [nT]", "ΔBy [nT]", "ΔBz [nT]"] {
                assert!(texts.contains(&axis), "{name}: no panel {axis}: {texts:?}");
            }
            let bands = doc
                .descendants()
                .filter(|n| n.has_tag_name("polygon"))
                .count();
            assert!(bands >= 3, "{name}: {bands} ±3σ bands");
        }
        _ => {}
    }
    // Lines with data: a polyline with many points.
    let longest = svg
        .split("points=\"")
        .skip(1)
        .map(|p| p.split('"').next().unwrap().split(' ').count())
        .max()
        .unwrap_or(0);
    assert!(longest > 100, "{name}: longest line has {longest} points");
}

/// The series of a finished run is kept as built and compressed under its tag: each encoding
/// answers the same bytes every time with `Content-Encoding` and an exact `Content-Length`
/// (the compression layer streamed a fresh encoding on each request, without a length: this
/// fails on the old code), and decodes to the identity body; CSV likewise, as a download.
async fn series_kept_compressed(c: &reqwest::Client, s: &Server, token: &str) {
    use std::io::Read;
    let get = |accept: &'static str, csv: bool| {
        let url = s.url(&format!(
            "/api/v1/runs/1/series{}",
            if csv { "?format=csv" } else { "" }
        ));
        let (c, token) = (c.clone(), token.to_string());
        async move {
            let r = c
                .get(url)
                .bearer_auth(token)
                .header("accept-encoding", accept)
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 200);
            let h = r.headers().clone();
            (h, r.bytes().await.unwrap().to_vec())
        }
    };
    for csv in [false, true] {
        let (h0, plain) = get("identity", csv).await;
        assert!(h0.get("content-encoding").is_none());
        let tag = h0["etag"].to_str().unwrap().to_string();
        if csv {
            assert!(h0["content-type"].to_str().unwrap().starts_with("text/csv"));
            assert!(h0["content-disposition"]
                .to_str()
                .unwrap()
                .starts_with("attachment"));
            assert!(plain.starts_with(b"time_utc,"));
        } else {
            assert_eq!(h0["content-type"], "application/json");
            let v: Value = serde_json::from_slice(&plain).unwrap();
            assert!(v["time_utc"].as_array().unwrap().len() > 100);
        }
        for (accept, coding) in [("gzip", "gzip"), ("gzip, deflate, br", "br")] {
            let (h1, first) = get(accept, csv).await;
            let (h2, second) = get(accept, csv).await;
            for h in [&h1, &h2] {
                assert_eq!(h["content-encoding"], coding, "{accept}");
                assert_eq!(h["etag"].to_str().unwrap(), tag, "{accept}");
                assert_eq!(h["vary"], "accept-encoding", "{accept}");
            }
            assert_eq!(first, second, "{accept}: the kept bytes");
            assert_eq!(
                h1["content-length"].to_str().unwrap(),
                first.len().to_string(),
                "{accept}"
            );
            let mut decoded = Vec::new();
            if coding == "gzip" {
                flate2::read::GzDecoder::new(&first[..])
                    .read_to_end(&mut decoded)
                    .unwrap();
            } else {
                brotli::Decompressor::new(&first[..], 4096)
                    .read_to_end(&mut decoded)
                    .unwrap();
            }
            assert!(decoded == plain, "{accept}: decodes to the body");
            assert!(
                first.len() * 2 < plain.len(),
                "{accept}: {} of {}",
                first.len(),
                plain.len()
            );
        }
        // Revalidation still answers 304 before anything is loaded.
        let r = c
            .get(s.url(&format!(
                "/api/v1/runs/1/series{}",
                if csv { "?format=csv" } else { "" }
            )))
            .bearer_auth(token)
            .header("if-none-match", &tag)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 304);
    }
    // The plotting form: every number within half a unit of its 6th significant digit of the
    // exact one, the same shape, its own tag, and far fewer bytes (fails if `digits` is
    // ignored or rounds the wrong way).
    let exact = |r: reqwest::Response| async move {
        assert_eq!(r.status(), 200);
        let tag = r.headers()["etag"].to_str().unwrap().to_string();
        (tag, r.bytes().await.unwrap().to_vec())
    };
    let fetch = |q: &str| {
        c.get(s.url(&format!("/api/v1/runs/1/series{q}")))
            .bearer_auth(token)
            .send()
    };
    let (tag, full) = exact(fetch("").await.unwrap()).await;
    let (tag6, six) = exact(fetch("?digits=6").await.unwrap()).await;
    assert_ne!(tag, tag6);
    assert!(
        six.len() * 10 < full.len() * 6,
        "{} of {}",
        six.len(),
        full.len()
    );
    fn walk(a: &Value, b: &Value, path: &str, n: &mut usize) {
        match (a, b) {
            (Value::Array(x), Value::Array(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (i, (p, q)) in x.iter().zip(y).enumerate() {
                    walk(p, q, &format!("{path}[{i}]"), n);
                }
            }
            (Value::Object(x), Value::Object(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (k, p) in x {
                    walk(p, &y[k], &format!("{path}.{k}"), n);
                }
            }
            (Value::Number(p), Value::Number(q)) => {
                let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
                assert!(
                    (p - q).abs() <= 5e-6 * p.abs() + 1e-300,
                    "{path}: {p} vs {q}"
                );
                *n += 1;
            }
            _ => assert_eq!(a, b, "{path}"),
        }
    }
    let mut numbers = 0;
    walk(
        &serde_json::from_slice(&full).unwrap(),
        &serde_json::from_slice(&six).unwrap(),
        "series",
        &mut numbers,
    );
    assert!(numbers > 10_000, "{numbers} numbers compared");
    let st = fetch("?digits=2").await.unwrap();
    assert_eq!(st.status(), 422);
    let p: Value = st.json().await.unwrap();
    assert_eq!(p["field"], "digits", "{p}");
    let st = fetch("?digits=6&format=csv").await.unwrap();
    assert_eq!(st.status(), 400);
}
