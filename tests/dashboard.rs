//! The dashboard: its files and plots over HTTP, then the real thing in Debian's Chromium
//! (headless, through chromedriver): log in, upload a pass, wait for its run, see the plots,
//! build and approve an uplink as two users, and no console error.
mod common;
use common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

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
        let name = plot.as_str();
        let r = c
            .get(s.url(&format!("/api/v1/runs/1/plots/{name}.svg")))
            .bearer_auth(&token)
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
    assert_ne!(whole, zoom);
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

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// chromedriver on a free port and a headless Chromium of `size` through it, with its profile
/// in `dir`.
async fn chromium(
    dir: &std::path::Path,
    size: (u32, u32),
) -> (fantoccini::Client, std::process::Child) {
    let port = free_port();
    let driver = std::process::Command::new(
        std::env::var("CHROMEDRIVER").unwrap_or_else(|_| "chromedriver".into()),
    )
    .arg(format!("--port={port}"))
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::null())
    .spawn()
    .expect("chromedriver (apt-get install chromium chromium-driver)");
    let profile = dir.join("chrome-profile");
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({"binary": std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()), "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync", format!("--window-size={},{}", size.0, size.1), format!("--user-data-dir={}", profile.display())]}),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let b = loop {
        match fantoccini::ClientBuilder::new(
            hyper_util::client::legacy::connect::HttpConnector::new(),
        )
        .capabilities(caps.clone())
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        {
            Ok(b) => break b,
            Err(e) => {
                assert!(Instant::now() < deadline, "chromedriver: {e}");
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        }
    };
    (b, driver)
}

/// Runs `script` until it returns something truthy (not null, false, 0 or ""), and returns
/// that; fails after `secs` with `what`.
async fn poll_js(b: &fantoccini::Client, script: &str, secs: u64, what: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let v = b
            .execute(
                &format!("try {{ {script} }} catch (e) {{ return null; }}"),
                vec![],
            )
            .await
            .unwrap_or(Value::Null);
        let truthy = match &v {
            Value::Null | Value::Bool(false) => false,
            Value::Number(n) => n.as_f64() != Some(0.0),
            Value::String(t) => !t.is_empty(),
            _ => true,
        };
        if truthy {
            return v;
        }
        if Instant::now() >= deadline {
            // What the reader saw, and what the page reported, for the failure's message.
            let seen = b
                .execute(
                    "return [location.hash, (document.getElementById('main') || document.body).innerText.slice(0, 600), window.__errors]",
                    vec![],
                )
                .await
                .unwrap_or(Value::Null);
            panic!("{what} (last: {v}); the page: {seen}");
        }
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
}

async fn wait_for(
    client: &fantoccini::Client,
    css: &str,
    secs: u64,
) -> fantoccini::elements::Element {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Ok(e) = client.find(fantoccini::Locator::Css(css)).await {
            return e;
        }
        assert!(Instant::now() < deadline, "`{css}` did not appear");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn wait_text(client: &fantoccini::Client, css: &str, text: &str, secs: u64) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Ok(e) = client.find(fantoccini::Locator::Css(css)).await {
            if e.text().await.unwrap_or_default().contains(text) {
                return;
            }
        }
        assert!(Instant::now() < deadline, "`{css}` never showed `{text}`");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn login(b: &fantoccini::Client, base: &str, token: &str) {
    b.goto(&format!("{base}/#/")).await.unwrap();
    if let Ok(out) = b.find(fantoccini::Locator::Id("logout")).await {
        out.click().await.unwrap();
    }
    let field = wait_for(b, "#token", 20).await;
    field.send_keys(token).await.unwrap();
    b.find(fantoccini::Locator::Css("#login button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_for(b, "#logout", 20).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn browser_walkthrough_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("b.db");
    let (mut s, admin) = Server::start_demo(&db);
    let oleg = token(&db, "oleg", "operator");
    let boris = token(&db, "boris", "approver");
    let c = client();
    assert_eq!(c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Moscow", "lat_deg": 55.75, "lon_deg": 37.62, "alt_m": 150.0, "min_elevation_deg": 10.0, "callsign": "R2ANF"})).status_code().await, 201);

    let (b, mut driver) = chromium(dir.path(), (1600, 2200)).await;
    let base = s.base.clone();

    // The operator logs in, uploads a pass from a file, and waits for its run and its plots.
    assert_eq!(
        wait_run(&c, &mut s, &admin, 1, 120).await["status"],
        "succeeded"
    );
    login(&b, &base, &oleg).await;
    if let Err(e) = tokio::time::timeout(
        Duration::from_secs(60),
        wait_text(&b, "#runs", "succeeded", 60),
    )
    .await
    {
        let shot = b.screenshot().await.unwrap();
        std::fs::write(dir.path().join("fail.png"), shot).unwrap();
        panic!("overview: {e}; page: {}", b.source().await.unwrap());
    }
    // The demo's next passes are there at once (its TLE is today's).
    wait_for(&b, "#next td[data-aos]", 60).await;
    // The operator adds a station from the Mission page and edits its mask.
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    let fill = |css: &'static str, text: &'static str| {
        let b = b.clone();
        async move {
            let e = wait_for(&b, css, 20).await;
            e.clear().await.unwrap();
            e.send_keys(text).await.unwrap();
        }
    };
    fill("#nst-name", "Kaliningrad").await;
    fill("#nst-lat", "54.71").await;
    fill("#nst-lon", "20.51").await;
    fill("#nst-mask", "10").await;
    fill("#nst-call", "ua2abc").await;
    b.find(fantoccini::Locator::Css("#new-st button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_for(&b, "#stations input[value='Kaliningrad']", 20).await;
    // ... and pastes the TLE of the pass it will upload (the demo has only today's) on the
    // satellite's page.
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    fill("#tle-text", "SIRIUSSAT-1\n1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869").await;
    b.find(fantoccini::Locator::Css("#tle-add button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&b, "#tle-out", "1 new of 1", 20).await;
    wait_text(&b, "#tles", "2019-10-24T18:18", 20).await;
    let (_, sim) = simulated(900.0);
    let csv_path = dir.path().join("pass.csv");
    std::fs::write(&csv_path, sim.telemetry.to_csv()).unwrap();
    // From the satellite's page: the upload form has it chosen.
    click(&b, "#sat-upload").await;
    wait_for(&b, "#sat option[value='1']:checked", 20).await;
    wait_for(&b, "#file", 20)
        .await
        .send_keys(csv_path.to_str().unwrap())
        .await
        .unwrap();
    b.find(fantoccini::Locator::Css("#up button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&b, "#up-out", "samples", 30).await;
    let link = wait_for(&b, "#up-out a", 10).await;
    let pass_href = link.attr("href").await.unwrap().unwrap();
    b.goto(&format!("{base}/{pass_href}")).await.unwrap();
    // Its run's plots are drawn in the browser (uPlot canvases), with every point.
    let n = poll_js(
        &b,
        "return document.querySelectorAll('#plots .uplot canvas').length",
        180,
        "the run's plots never drew",
    )
    .await;
    assert!(n.as_u64().unwrap() >= 9, "{n}");
    let points: Value = b
        .execute(
            "return window.__magopsPlots.charts.find(c => c.id === 'field_components' && c.el.isConnected).u.data[0].length",
            vec![],
        )
        .await
        .unwrap();
    assert!(points.as_u64().unwrap() > 100, "{points}");
    // The demo pass's page for the screenshot.
    b.goto(&format!("{base}/#/pass/1")).await.unwrap();
    wait_text(&b, "#run", "Run 1", 60).await;
    // The run summary says whether the bias estimates agree and what an uplink would carry.
    wait_text(&b, "#consistency", "Consistency: consistent", 60).await;
    wait_text(
        &b,
        "#consistency",
        "An uplink may be built from this run.",
        10,
    )
    .await;
    wait_text(&b, "#consistency", "from batch", 10).await;
    // Every plot the server names draws in the browser, as a uPlot chart (not an SVG): no
    // error box.
    let names: Vec<&str> = magops::plots::PlotName::ALL
        .iter()
        .map(|p| p.as_str())
        .filter(|p| *p != "ekf_bias")
        .chain(["ekf_bias_x", "ekf_bias_y", "ekf_bias_z"])
        .collect();
    let want = json!(names);
    poll_js(
        &b,
        &format!("const want = {want}; return want.every(id => document.querySelector(`#plot-${{id}} .uplot canvas`))"),
        60,
        "a plot is missing from the pass page",
    )
    .await;
    let errors: Value = b
        .execute(
            "return [...document.querySelectorAll('#plots .error')].map(e => e.textContent).concat(window.__errors)",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        errors,
        serde_json::json!([]),
        "plot errors on the pass page"
    );
    let svgs: Value = b
        .execute(
            "return document.querySelectorAll('#plots svg').length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(svgs, json!(0), "the pass page draws SVG plots");
    // The run's exports are linked: series CSV, CCSDS AEM, result JSON.
    let links: Value = b
        .execute(
            "return [...document.querySelectorAll('#exports a')].map(a => a.getAttribute('href'))",
            vec![],
        )
        .await
        .unwrap();
    let links: Vec<&str> = links
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for tail in ["/series?format=csv", "/attitude.aem", "/result.json"] {
        assert!(
            links.iter().any(|l| l.ends_with(tail)),
            "no {tail} link: {links:?}"
        );
    }
    // ... and they download with the browser's session: a CCSDS AEM and a CSV of the series.
    let fetched: Value = b
        .execute_async(
            "const done = arguments[arguments.length - 1];
             const get = (tail) => fetch([...document.querySelectorAll('#exports a')]
                 .map(a => a.getAttribute('href')).find(h => h.endsWith(tail)))
                 .then(r => r.text().then(t => [r.status, t.slice(0, 200)]));
             Promise.all([get('/attitude.aem'), get('/series?format=csv')]).then(done, e => done(String(e)));",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(fetched[0][0], 200, "{fetched}");
    assert!(
        fetched[0][1]
            .as_str()
            .unwrap()
            .starts_with("CCSDS_AEM_VERS"),
        "{fetched}"
    );
    assert_eq!(fetched[1][0], 200, "{fetched}");
    assert!(
        fetched[1][1].as_str().unwrap().starts_with("time_utc,"),
        "{fetched}"
    );
    let shots = std::env::var("MAGOPS_SCREENSHOTS").is_ok();
    if shots {
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/pass-page.png"),
            b.screenshot().await.unwrap(),
        )
        .unwrap();
    }

    // The operator builds a draft with edited gains; an approver (another user) approves it.
    b.goto(&format!("{base}/#/uplinks?satellite=1"))
        .await
        .unwrap();
    // The run is picked from the satellite's succeeded runs.
    wait_for(&b, "#urun option[value='1']", 20)
        .await
        .click()
        .await
        .unwrap();
    b.find(fantoccini::Locator::Id("ukw"))
        .await
        .unwrap()
        .send_keys("23000")
        .await
        .unwrap();
    b.find(fantoccini::Locator::Id("uka"))
        .await
        .unwrap()
        .send_keys("13")
        .await
        .unwrap();
    b.find(fantoccini::Locator::Css("#mk button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&b, "#state", "draft", 30).await;
    assert!(
        b.find(fantoccini::Locator::Id("approve")).await.is_err(),
        "the author is offered approval"
    );
    let uplink_hash: String = b
        .execute("return location.hash", vec![])
        .await
        .unwrap()
        .as_str()
        .unwrap()
        .to_string();
    login(&b, &base, &boris).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    // What the approver signs: each value beside the one on board, the run's verdict, the pass.
    wait_text(&b, "#review-table", "On board", 30).await;
    wait_text(&b, "#review-table", "ΔBx", 5).await;
    wait_for(&b, "#meant-for", 30).await;
    wait_for(&b, "#approve", 20).await.click().await.unwrap();
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#state", "approved", 20).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_text(&b, "#state", "approved", 20).await;
    // Approved: the audited downloads appear (never bytes on the page).
    wait_text(&b, "#bytes", "Approved", 10).await;
    wait_for(&b, "#actions a[href*='download?format=kiss']", 10).await;
    wait_text(&b, "#trail", "uplink.approve", 20).await;
    if shots {
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/uplink-page.png"),
            b.screenshot().await.unwrap(),
        )
        .unwrap();
    }
    // The operator marks it sent: its gains are on board now, on the satellite's page.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_for(&b, "#sent", 20).await.click().await.unwrap();
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#state", "sent", 20).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_text(&b, "#state", "sent", 20).await;
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    wait_text(&b, "#onboard", "23000.0", 20).await;
    wait_text(&b, "#onboard", "oleg", 5).await;
    // An operator adds a satellite from the Mission page, whose page then opens.
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    fill("#ns-name", "TESTSAT-3").await;
    fill("#ns-norad", "99003").await;
    fill("#ns-call", "TS3").await;
    b.find(fantoccini::Locator::Css("#new-sat button[type='submit']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&b, "h2", "TESTSAT-3", 20).await;
    let listed = get_json(&c, &s, &admin, "/api/v1/satellites").await;
    assert!(listed.to_string().contains("TESTSAT-3"), "{listed}");
    // The audit page, newest first, filtered and paged ("More" follows `next`).
    b.goto(&format!("{base}/#/audit?action=uplink.approve"))
        .await
        .unwrap();
    wait_text(&b, "#alist", "boris", 20).await;
    b.goto(&format!("{base}/#/audit?limit=2")).await.unwrap();
    wait_text(&b, "#acount", "2 shown, older", 20).await;
    wait_for(&b, "#amore", 10).await.click().await.unwrap();
    wait_text(&b, "#acount", "4 shown", 20).await;
    // A satellite's passes, from the overview's satellite link.
    b.goto(&format!("{base}/#/passes/1")).await.unwrap();
    wait_for(&b, "#plist a[href^='#/pass/']", 20).await;
    // An admin gives the new station's receiver its own token from the Mission page: scoped
    // (another route answers 403) until revoked there (then 401).
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    let row = "#stations tr:has(input[value='Kaliningrad'])";
    wait_for(&b, &format!("{row} .st-token"), 20)
        .await
        .click()
        .await
        .unwrap();
    let secret = wait_for(&b, "#station-token", 20)
        .await
        .text()
        .await
        .unwrap();
    assert!(secret.starts_with("mgs_"), "{secret}");
    wait_text(&b, "#st-tokens", "receiver at Kaliningrad", 20).await;
    let as_receiver = |secret: String| {
        let (c, url) = (c.clone(), s.url("/api/v1/satellites"));
        async move {
            let r = c.get(url).bearer_auth(secret).send().await.unwrap();
            r.status().as_u16()
        }
    };
    assert_eq!(
        as_receiver(secret.clone()).await,
        403,
        "a station token, scoped"
    );
    wait_for(&b, "#st-tokens .tok-revoke", 20)
        .await
        .click()
        .await
        .unwrap();
    wait_text(&b, "#st-out", "revoked", 20).await;
    assert_eq!(as_receiver(secret).await, 401, "revoked from the page");
    login(&b, &base, &oleg).await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");

    // A stored script, opened by a logged-in approver, runs nothing. The operator uploads a
    // CSV under a content type that smuggles text/html, with a script in an extra column that
    // would approve the operator's own draft with the approver's session.
    let sat = 1;
    let draft: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/uplinks")))
        .bearer_auth(&oleg)
        .json(&json!({"run_id": 1, "k_omega": 2e4, "k_a": 10.0}))
        .json_value()
        .await;
    let draft_id = draft["id"].as_i64().expect("a draft");
    let script = format!("<script>document.title='pwned';fetch('/api/v1/uplinks/{draft_id}/approve',{{method:'POST'}})</script>");
    let (_, sim) = simulated(120.0);
    let csv = sim.telemetry.to_csv();
    let mut lines = csv.lines();
    let mut hostile = format!("{},note\n", lines.next().unwrap());
    for l in lines {
        hostile.push_str(&format!("{l},\"{script}\"\n"));
    }
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&oleg)
        .header("content-type", "text/csv;x=1, text/html")
        .body(hostile)
        .send()
        .await
        .unwrap();
    assert_eq!(up.status(), 201);
    let pass = up.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let raw = c
        .get(s.url(&format!("/api/v1/passes/{pass}/raw")))
        .bearer_auth(&boris)
        .send()
        .await
        .unwrap();
    assert_eq!(raw.headers()["content-type"], "application/octet-stream");
    assert!(raw.headers()["content-disposition"]
        .to_str()
        .unwrap()
        .starts_with("attachment"));
    assert!(raw.headers()["content-security-policy"]
        .to_str()
        .unwrap()
        .contains("default-src 'none'"));
    b.goto(&format!("{base}/#/")).await.unwrap();
    wait_for(&b, "#logout", 20).await;
    let _ = b.goto(&format!("{base}/api/v1/passes/{pass}/raw")).await;
    // Whatever the browser did with it (a download), for three seconds nothing runs.
    let watch_until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < watch_until {
        let title = b.title().await.unwrap_or_default();
        assert_ne!(title, "pwned", "the uploaded script ran");
        let state = get_json(&c, &s, &admin, &format!("/api/v1/uplinks/{draft_id}")).await;
        assert_eq!(
            state["state"], "draft",
            "the uploaded script approved the draft"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// The x scale of chart `id` on the page and its data's first and last time:
/// `[min, max, first, last, width in css px, holder width]`.
async fn x_scale(b: &fantoccini::Client, id: &str) -> Vec<f64> {
    let v = poll_js(
        b,
        &format!("const c = window.__magopsPlots.charts.find(c => c.id === '{id}' && c.el.isConnected); const x = c.u.data[0]; return [c.u.scales.x.min, c.u.scales.x.max, x[0], x[x.length - 1], c.u.width, c.holder.clientWidth]"),
        30,
        &format!("no chart {id}"),
    )
    .await;
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// The legend values of chart `id` (the time first, then each line's value at the cursor).
async fn legend(b: &fantoccini::Client, id: &str) -> Vec<String> {
    let v: Value = b
        .execute(
            &format!("return [...document.querySelectorAll('#plot-{id} .u-legend .u-value')].map(e => e.textContent)"),
            vec![],
        )
        .await
        .unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap_or("").to_string())
        .collect()
}

/// The plotting area of chart `id`, scrolled into the middle of the window.
async fn plot_area(b: &fantoccini::Client, id: &str) -> (fantoccini::elements::Element, f64) {
    let css = format!("#plot-{id} .u-over");
    b.execute(
        "document.querySelector(arguments[0]).scrollIntoView({block: 'center'})",
        vec![json!(css)],
    )
    .await
    .unwrap();
    let el = wait_for(b, &css, 20).await;
    let (_, _, w, _) = el.rectangle().await.unwrap();
    (el, w)
}

/// The run page's plots in Chromium, drawn by uPlot in the browser: canvases (no SVG), a
/// hover readout shared by every chart at one instant, a drag that zooms every chart, a
/// double-click that resets them, the UTC axis and its seconds-from-start toggle, widths that
/// follow the window; and the raw telemetry of a pass that has no run.
#[tokio::test(flavor = "multi_thread")]
async fn plots_in_chromium() {
    use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("p.db");
    let (mut s, admin) = Server::start_demo(&db);
    let c = client();
    // A pass without a run: its satellite has no TLE, so none is queued.
    let sat = c
        .post(s.url("/api/v1/satellites"))
        .bearer_auth(&admin)
        .json(&json!({"name": "NO-TLE", "inertia_kgm2": [[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.002]], "dipole_max_Am2": 0.1}))
        .json_value()
        .await["id"]
        .as_i64()
        .unwrap();
    let (_, sim) = simulated(300.0);
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    assert!(up["run_id"].is_null(), "{up}");
    let bare = up["id"].as_i64().expect("a pass");
    let samples = up["samples"].as_u64().unwrap();
    assert_eq!(
        wait_run(&c, &mut s, &admin, 1, 120).await["status"],
        "succeeded"
    );
    let (b, mut driver) = chromium(dir.path(), (1600, 1400)).await;
    let base = s.base.clone();
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/pass/1")).await.unwrap();
    let n = poll_js(
        &b,
        "const n = document.querySelectorAll('#plots .uplot canvas').length; return n >= 10 ? n : 0",
        90,
        "the run's plots never drew",
    )
    .await;
    assert!(n.as_u64().unwrap() >= 10, "{n}");
    let svgs: Value = b
        .execute(
            "return document.querySelectorAll('#plots svg').length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(svgs, json!(0));
    // The bias: one chart and one y scale per axis, each with its band.
    let bias: Value = b.execute("return ['x', 'y', 'z'].map(a => window.__magopsPlots.charts.find(c => c.id === 'ekf_bias_' + a && c.el.isConnected)).map(c => [c.u.scales.y.min, c.u.scales.y.max, c.u.bands.length])", vec![]).await.unwrap();
    let spans: Vec<f64> = (0..3)
        .map(|i| bias[i][1].as_f64().unwrap() - bias[i][0].as_f64().unwrap())
        .collect();
    assert!(bias.as_array().unwrap().iter().all(|a| a[2] == 1), "{bias}");
    assert!(spans.iter().all(|s| *s > 0.0 && *s < 12_000.0), "{bias}");

    // Hovering a chart shows the values at that instant, in its legend and every other's.
    let whole = x_scale(&b, "field_components").await;
    let (over, w) = plot_area(&b, "field_components").await;
    b.perform_actions(
        MouseActions::new("mouse".into()).then(PointerAction::MoveToElement {
            element: over.clone(),
            duration: Some(Duration::from_millis(100)),
            x: 0.0,
            y: 0.0,
        }),
    )
    .await
    .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let (here, there) = loop {
        let (here, there) = (
            legend(&b, "field_components").await,
            legend(&b, "quaternion").await,
        );
        let numeric = |v: &str| v.split(' ').next().unwrap_or("").parse::<f64>().is_ok();
        if here.len() > 1 && there.len() > 1 && numeric(&here[1]) && numeric(&there[1]) {
            break (here, there);
        }
        assert!(
            Instant::now() < deadline,
            "no readout on hover: {here:?} {there:?}"
        );
        tokio::time::sleep(Duration::from_millis(150)).await;
    };
    assert!(here[1].ends_with(" nT"), "{here:?}");
    // The time is read in UTC (hh:mm:ss.mmm), the same instant in both charts.
    assert_eq!(here[0].len(), 12, "{here:?}");
    assert_eq!(here[0], there[0], "one time cursor: {here:?} {there:?}");

    // A drag across the middle zooms this chart and every other to the same window.
    b.perform_actions(
        MouseActions::new("mouse".into())
            .then(PointerAction::MoveToElement {
                element: over.clone(),
                duration: None,
                x: -0.3 * w,
                y: 0.0,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::MoveBy {
                duration: Some(Duration::from_millis(300)),
                x: 0.4 * w,
                y: 5.0,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            }),
    )
    .await
    .unwrap();
    let span = whole[3] - whole[2];
    let deadline = Instant::now() + Duration::from_secs(20);
    let zoomed = loop {
        let z = x_scale(&b, "field_components").await;
        if z[0] > whole[2] + 0.1 * span && z[1] < whole[3] - 0.1 * span {
            break z;
        }
        assert!(
            Instant::now() < deadline,
            "the drag did not zoom: {z:?} of {whole:?}"
        );
        tokio::time::sleep(Duration::from_millis(150)).await;
    };
    assert!(zoomed[1] - zoomed[0] < 0.6 * span, "{zoomed:?}");
    let other = x_scale(&b, "angular_velocity").await;
    assert!(
        (other[0] - zoomed[0]).abs() < 0.01 * span && (other[1] - zoomed[1]).abs() < 0.01 * span,
        "the zoom is not shared: {other:?} vs {zoomed:?}"
    );

    // Seconds from the pass start on request: the same window, on the other axis.
    wait_for(&b, "#t-rel", 10).await.click().await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let r = x_scale(&b, "field_components").await;
        if r[2].abs() < 1.0 && (r[0] - (zoomed[0] - whole[2])).abs() < 1.0 {
            break;
        }
        assert!(Instant::now() < deadline, "no seconds axis: {r:?}");
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
    wait_for(&b, "#t-utc", 10).await.click().await.unwrap();

    // A double-click resets every chart to the whole pass.
    let (over, _) = plot_area(&b, "field_components").await;
    b.perform_actions(
        MouseActions::new("mouse".into())
            .then(PointerAction::MoveToElement {
                element: over,
                duration: None,
                x: 0.0,
                y: 0.0,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            }),
    )
    .await
    .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    for id in ["field_components", "angular_velocity"] {
        loop {
            let r = x_scale(&b, id).await;
            if (r[0] - r[2]).abs() < 1e-3 && (r[1] - r[3]).abs() < 1e-3 && r[2] > 1e9 {
                break;
            }
            assert!(Instant::now() < deadline, "{id}: not reset: {r:?}");
            tokio::time::sleep(Duration::from_millis(150)).await;
        }
    }
    let shots = std::env::var("MAGOPS_SCREENSHOTS").is_ok();
    let shot = |name: &'static str| {
        let b = b.clone();
        async move {
            if shots {
                let png = b.screenshot().await.unwrap();
                std::fs::write(
                    format!("{}/../docs/{name}", env!("CARGO_MANIFEST_DIR")),
                    png,
                )
                .unwrap();
            }
        }
    };

    // Narrower windows: every chart follows its column and fits it.
    let wide = x_scale(&b, "field_components").await[4];
    for (width, name) in [(1280, "plots-1280.png"), (800, "plots-0800.png")] {
        b.set_window_size(width, 1400).await.unwrap();
        let fits = poll_js(
            &b,
            "const cs = window.__magopsPlots.charts.filter(c => c.el.isConnected); return cs.length >= 10 && cs.every(c => c.u.width > 250 && c.u.width <= c.holder.clientWidth + 1) && document.getElementById('plots').scrollWidth <= document.getElementById('plots').clientWidth + 1 ? cs.map(c => c.u.width) : null",
            20,
            &format!("the charts do not fit at {width} px"),
        )
        .await;
        let widths: Vec<f64> = fits
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(widths.iter().all(|w| *w > 0.0), "{widths:?}");
        b.execute("document.getElementById('plots').scrollIntoView()", vec![])
            .await
            .unwrap();
        shot(name).await;
    }
    let narrow = x_scale(&b, "field_components").await[4];
    assert!(narrow < wide, "{narrow} vs {wide}");
    b.set_window_size(1600, 1400).await.unwrap();

    // A pass without a run: its telemetry as received, drawn at once.
    b.goto(&format!("{base}/#/pass/{bare}")).await.unwrap();
    poll_js(
        &b,
        "return document.querySelector('#raw[open] #plot-raw_field_magnitude .uplot canvas') && document.querySelector('#plot-raw_field_components .uplot canvas') && document.querySelector('#plot-raw_gyro .uplot canvas')",
        30,
        "no raw telemetry plot for a pass without a run",
    )
    .await;
    let raw = x_scale(&b, "raw_field_magnitude").await;
    let n: Value = b
        .execute(
            "return window.__magopsPlots.charts.find(c => c.id === 'raw_field_magnitude' && c.el.isConnected).u.data[1].filter(v => v > 0).length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(n.as_u64(), Some(samples), "every sample's |B|");
    assert!(raw[3] - raw[2] > 250.0, "{raw:?}");
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// A local TLE feed on 127.0.0.1 (port 0) that answers every request, as CelesTrak GP does,
/// with `body` as OMM JSON; one request per connection.
async fn omm_feed(body: String) -> u16 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        while let Ok((mut conn, _)) = listener.accept().await {
            let body = body.clone();
            tokio::spawn(async move {
                let (mut buf, mut chunk) = (Vec::new(), [0u8; 1024]);
                while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
                    match conn.read(&mut chunk).await {
                        Ok(0) | Err(_) => return,
                        Ok(n) => buf.extend_from_slice(&chunk[..n]),
                    }
                }
                let reply = format!("HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}", body.len());
                let _ = conn.write_all(reply.as_bytes()).await;
                let _ = conn.shutdown().await;
            });
        }
    });
    port
}

/// Clears the field at `css` and types `text` into it.
async fn fill_in(b: &fantoccini::Client, css: &str, text: &str) {
    let e = wait_for(b, css, 20).await;
    e.clear().await.unwrap();
    e.send_keys(text).await.unwrap();
}

async fn click(b: &fantoccini::Client, css: &str) {
    wait_for(b, css, 20).await.click().await.unwrap();
}

/// Issue 25's integrations in the dashboard, in Chromium. Every step fails on the old
/// dashboard, which had none of them: (1) a new station token is shown as the stock client's
/// URL with the token in its path, marked secret, with a copy button, and the server takes
/// that URL; (2) "Transmit to TNC" on an approved package, confirmed in a dialog, shows the
/// server's 503 detail when no TNC is configured; (3) the Settings page's TLE feed form
/// round-trips a URL (shown again after a reload), names `url` when it is refused, fetches now
/// from a local feed showing what was stored, and removes the feed after a confirmation.
#[tokio::test(flavor = "multi_thread")]
async fn integrations_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("i.db");
    let token_file = format!("{}.admin-token", db.display());
    // The demo seed on a new database; a feed on 127.0.0.1 is allowed for the local feed, and
    // no periodic fetch, so that "Fetch now" is the one that stores the feed's epoch.
    let mut s = Server::start(
        &db,
        &[
            "--admin-token-file",
            &token_file,
            "--allow-private-targets",
            "--tle-fetch-hours",
            "0",
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let admin = loop {
        let t = std::fs::read_to_string(&token_file).unwrap_or_default();
        if !t.trim().is_empty() {
            break t.trim().to_string();
        }
        assert!(Instant::now() < deadline, "no admin token in {token_file}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let oleg = token(&db, "oleg", "operator");
    let boris = token(&db, "boris", "approver");
    let c = client();
    assert_eq!(c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Samara", "lat_deg": 53.21, "lon_deg": 50.18, "alt_m": 140.0, "min_elevation_deg": 10.0, "callsign": "R2TST"})).status_code().await, 201);
    // An approved package: the operator's draft from the demo's run, approved by another user.
    assert_eq!(
        wait_run(&c, &mut s, &admin, 1, 120).await["status"],
        "succeeded"
    );
    let draft: Value = c
        .post(s.url("/api/v1/satellites/1/uplinks"))
        .bearer_auth(&oleg)
        .json(&json!({"run_id": 1, "k_omega": 2e4, "k_a": 10.0}))
        .json_value()
        .await;
    let uplink = draft["id"].as_i64().expect("a draft");
    assert_eq!(
        c.post(s.url(&format!("/api/v1/uplinks/{uplink}/approve")))
            .bearer_auth(&boris)
            .status_code()
            .await,
        200
    );

    let (b, mut driver) = chromium(dir.path(), (1600, 1400)).await;
    let base = s.base.clone();

    // (1) The admin makes the station's receiver token: the page gives the whole URL.
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    click(&b, "#stations tr:has(input[value='Samara']) .st-token").await;
    let url = wait_for(&b, "#station-url", 20).await.text().await.unwrap();
    let secret = wait_for(&b, "#station-token", 5)
        .await
        .text()
        .await
        .unwrap();
    assert!(secret.starts_with("mgs_"), "{secret}");
    assert_eq!(url, format!("{base}/api/v1/sids/{secret}/telemetry"));
    wait_text(&b, "#station-url-secret", "This URL is a secret", 5).await;
    click(&b, "#copy-station-url").await;
    poll_js(
        &b,
        "return document.getElementById('copy-out').textContent",
        10,
        "the copy button said nothing",
    )
    .await;
    // The server takes the URL as shown: its token is a station's (a frame without fields is
    // 422, not 401), where a made-up token is 401.
    let post_form = |url: String| {
        let c = c.clone();
        async move {
            c.post(url)
                .header("content-type", "application/x-www-form-urlencoded")
                .body("")
                .send()
                .await
                .unwrap()
                .status()
                .as_u16()
        }
    };
    assert_eq!(post_form(url.clone()).await, 422, "the shown URL: {url}");
    assert_eq!(
        post_form(url.replace(&secret, "mgs_not-a-token")).await,
        401
    );

    // (2) The operator transmits the approved package: confirmed, then the 503 detail.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/#/uplinks/{uplink}")).await.unwrap();
    wait_text(&b, "#state", "approved", 30).await;
    click(&b, "#transmit").await;
    wait_text(&b, "#confirm-q", &format!("Transmit uplink {uplink}"), 10).await;
    // Cancelled: nothing is sent.
    click(&b, "#confirm-no").await;
    poll_js(
        &b,
        "return !document.getElementById('confirm') && document.getElementById('act-out').textContent === ''",
        10,
        "the cancelled dialog did something",
    )
    .await;
    click(&b, "#transmit").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#act-out .error", "no TNC is configured", 20).await;

    // (3) The admin sets the TLE feed on the Settings page.
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#tle-src-current", "No feed is set", 20).await;
    fill_in(&b, "#tle-src-url", "https://example.org/gp.php?CATNR=1").await;
    click(&b, "#tle-src-form button[type='submit']").await;
    wait_text(&b, "#tle-src-out .error", "[url]", 20).await;
    let sat = get_json(&c, &s, &admin, "/api/v1/satellites/1").await;
    let norad = sat["norad_id"].as_u64().expect("the demo's NORAD id");
    let (_, preset) = magops::domain::satellites::preset("siriussat-1").unwrap();
    let mut elements = estimator::orbit::Tle::parse(preset)
        .unwrap()
        .elements
        .clone();
    elements.norad_id = norad;
    let mut omm = serde_json::to_value(&elements).unwrap();
    omm["EPOCH"] = json!("2019-10-26T06:00:00.000000");
    let port = omm_feed(json!([omm]).to_string()).await;
    let feed = format!("http://127.0.0.1:{port}/gp.php?CATNR={{norad}}&FORMAT=json");
    fill_in(&b, "#tle-src-url", &feed).await;
    click(&b, "#tle-src-form button[type='submit']").await;
    wait_text(&b, "#tle-src-out", "Feed saved", 20).await;
    // Round-trip: shown again from GET /tle-source after a reload, and stored as typed.
    b.goto(&format!("{base}/#/")).await.unwrap();
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#tle-src-current", &feed, 20).await;
    let stored = get_json(&c, &s, &admin, "/api/v1/tle-source").await;
    assert_eq!(stored["url"], json!(feed), "{stored}");
    // Fetch now: the report names what was stored.
    click(&b, "#tle-fetch").await;
    wait_text(
        &b,
        "#tle-fetch-summary",
        "1 element set stored, 0 satellites failed",
        30,
    )
    .await;
    wait_text(&b, "#tle-fetch-table", "2019-10-26", 5).await;
    let tles = get_json(&c, &s, &admin, "/api/v1/satellites/1/tles").await;
    assert!(tles.to_string().contains("2019-10-26"), "{tles}");
    // Removed after a confirmation.
    click(&b, "#tle-src-remove").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#tle-src-current", "No feed is set", 20).await;
    assert_eq!(
        get_json(&c, &s, &admin, "/api/v1/tle-source").await,
        Value::Null
    );
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// What a webhook receiver got: each request's headers and body.
type Received = std::sync::Arc<std::sync::Mutex<Vec<(axum::http::HeaderMap, Vec<u8>)>>>;

/// A webhook receiver on 127.0.0.1 (port 0) that answers 204 to everything; what it got.
async fn hook_receiver() -> (u16, Received) {
    let seen = Received::default();
    let log = seen.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let app = axum::Router::new().fallback(
        move |headers: axum::http::HeaderMap, body: axum::body::Bytes| {
            let log = log.clone();
            async move {
                log.lock().unwrap().push((headers, body.to_vec()));
                axum::http::StatusCode::NO_CONTENT
            }
        },
    );
    tokio::spawn(async move { axum::serve(listener, app).await });
    (port, seen)
}

/// The Settings page's webhook section (issue 25 item 4, issue 24 item 5), in Chromium. Fails
/// on the old dashboard, which had no webhook section (no `#wh-*` element): "Send test event"
/// without a webhook shows the 409 detail; a refused URL shows the detail naming `url` and
/// marks that input; a local receiver is set, its generated secret shown once (with a copy
/// button and the warning) and gone after a reload, while the URL is shown again; the test
/// event is "queued" and reaches the receiver signed with exactly the secret shown; the
/// webhook is removed after a confirmation; an operator is told it is an admin's.
#[tokio::test(flavor = "multi_thread")]
async fn webhook_settings_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("w.db");
    // The receiver is on 127.0.0.1, which only `--allow-private-targets` lets a webhook reach.
    let admin = token(&db, "ada", "admin");
    let oleg = token(&db, "oleg", "operator");
    let s = Server::start(&db, &["--no-demo", "--allow-private-targets"]);
    let c = client();
    let (port, seen) = hook_receiver().await;
    let (b, mut driver) = chromium(dir.path(), (1600, 1400)).await;
    let base = s.base.clone();

    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#wh-current", "No webhook is set", 20).await;
    click(&b, "#wh-test").await;
    wait_text(&b, "#wh-test-out .error", "no webhook is set", 20).await;
    // Refused by the server (not an http URL): its detail, the field, the input marked.
    fill_in(&b, "#wh-url", "ftp://127.0.0.1/hook").await;
    click(&b, "#wh-form button[type='submit']").await;
    wait_text(&b, "#wh-out .error", "[url]", 20).await;
    wait_text(&b, "#wh-out .error", "is not an http:// or https:// URL", 5).await;
    assert_eq!(
        b.execute(
            "return document.getElementById('wh-url').getAttribute('aria-invalid')",
            vec![]
        )
        .await
        .unwrap(),
        json!("true")
    );
    assert_eq!(
        get_json(&c, &s, &admin, "/api/v1/webhook").await,
        Value::Null
    );

    let hook = format!("http://127.0.0.1:{port}/hooks/magops");
    fill_in(&b, "#wh-url", &hook).await;
    click(&b, "#wh-form button[type='submit']").await;
    wait_text(&b, "#wh-secret-once", "will not be shown again", 20).await;
    let secret = wait_for(&b, "#wh-secret-value", 5)
        .await
        .text()
        .await
        .unwrap();
    assert!(secret.starts_with("mgw_"), "{secret}");
    wait_for(&b, "#wh-copy", 5).await;
    wait_text(&b, "#wh-current-url", &hook, 5).await;
    // Once: after a reload the URL is shown again from GET, the secret nowhere.
    b.goto(&format!("{base}/#/")).await.unwrap();
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#wh-current-url", &hook, 20).await;
    let page = b.source().await.unwrap();
    assert!(!page.contains(&secret), "the secret is shown again");
    let stored = get_json(&c, &s, &admin, "/api/v1/webhook").await;
    assert_eq!(stored["url"], json!(hook), "{stored}");

    click(&b, "#wh-test").await;
    wait_text(&b, "#wh-test-queued", "queued", 20).await;
    // The receiver gets the test event, signed with the secret the page showed.
    let deadline = Instant::now() + Duration::from_secs(30);
    let (headers, body) = loop {
        let got = seen
            .lock()
            .unwrap()
            .iter()
            .find(|(h, _)| h.get("x-magops-event").is_some_and(|v| v == "test"))
            .cloned();
        if let Some(got) = got {
            break got;
        }
        assert!(
            Instant::now() < deadline,
            "the test event never reached the receiver"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let signature = headers["x-magops-signature"].to_str().unwrap().to_string();
    let (t, v1) = signature
        .split_once(',')
        .and_then(|(t, v)| Some((t.strip_prefix("t=")?, v.strip_prefix("v1=")?)))
        .unwrap_or_else(|| panic!("{signature}"));
    use hmac::{Hmac, Mac};
    let mut mac = Hmac::<sha2::Sha256>::new_from_slice(secret.as_bytes()).unwrap();
    mac.update(format!("{t}.").as_bytes());
    mac.update(&body);
    assert!(
        mac.verify_slice(&hex::decode(v1).unwrap()).is_ok(),
        "not signed with the shown secret: {signature}"
    );

    // Removed only after the confirmation.
    click(&b, "#wh-remove").await;
    click(&b, "#confirm-no").await;
    wait_text(&b, "#wh-current-url", &hook, 5).await;
    click(&b, "#wh-remove").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#wh-current", "No webhook is set", 20).await;
    assert_eq!(
        get_json(&c, &s, &admin, "/api/v1/webhook").await,
        Value::Null
    );
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");

    // An operator sees the Settings page, and that the webhook is an admin's.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/#/settings")).await.unwrap();
    wait_text(&b, "#wh-current", "Only an admin", 20).await;
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Names are data, never markup: a satellite and a station named like an injected image show
/// as that text on every page that names them (html.js escapes each value), and no element
/// comes of them. A page that built the markup unescaped makes an `img` here (and its onerror
/// would run).
#[tokio::test(flavor = "multi_thread")]
async fn hostile_names_are_shown_as_text() {
    const NAME: &str = "<img src=x onerror=alert(1)>";
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("x.db");
    let admin = token(&db, "ada", "admin");
    let s = Server::start(&db, &["--no-demo"]);
    let c = client();
    // The escaping module is this binary's (the pages import it).
    assert_eq!(c.get(s.url("/html.js")).status_code().await, 200);
    let sat = c
        .post(s.url("/api/v1/satellites"))
        .bearer_auth(&admin)
        .json(&json!({"name": NAME, "inertia_kgm2": [[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.002]], "dipole_max_Am2": 0.1}))
        .json_value()
        .await["id"]
        .as_i64()
        .unwrap();
    let station = json!({"name": NAME, "lat_deg": 55.75, "lon_deg": 37.62, "alt_m": 150.0, "min_elevation_deg": 10.0});
    let r = c.post(s.url("/api/v1/stations")).bearer_auth(&admin);
    assert_eq!(r.json(&station).status_code().await, 201);
    let (b, mut driver) = chromium(dir.path(), (1400, 1000)).await;
    let base = s.base.clone();
    login(&b, &base, &admin).await;
    // Each page, and what on it must carry the name as text: the overview's table and its
    // "no TLE" reason, the mission's link and station input, the satellite's heading and
    // name input, the pass list's title and station choice, the upload's satellite choice.
    for (page, shown) in [
        ("#/", "document.querySelector('#main table a').textContent === N && document.getElementById('next-why').textContent.startsWith(N)"),
        ("#/mission", "document.querySelector('#sats a').textContent === N && document.querySelector('#stations .st-name').value === N"),
        (&format!("#/satellite/{sat}"), "document.querySelector('#main h2').textContent === N && document.getElementById('se-name').value === N"),
        (&format!("#/passes/{sat}"), "document.querySelector('#main h2').textContent === 'Passes of ' + N && document.querySelector('#pf-station option:last-child').textContent === N"),
        ("#/upload", &format!("document.querySelector(\"#sat option[value='{sat}']\").textContent.startsWith(N)")),
    ] {
        b.goto(&format!("{base}/{page}")).await.unwrap();
        let script = format!("const N = {}; return {shown};", json!(NAME));
        poll_js(&b, &script, 20, &format!("{page} shows the name as text")).await;
        let made: Value = b
            .execute("return document.querySelectorAll('img').length", vec![])
            .await
            .unwrap();
        assert_eq!(made, json!(0), "{page} made an element of the name");
    }
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Whether the dialog is gone and `script` (a JS expression) holds, polled.
async fn after_dialog(b: &fantoccini::Client, script: &str, what: &str) {
    poll_js(
        b,
        &format!("return !document.getElementById('confirm') && ({script})"),
        20,
        what,
    )
    .await;
}

/// Issue 24 item 4, fewer ways to err, in Chromium. Fails on the old dashboard at each step:
/// (1) the Upload and Uplink forms chose the newest satellite on their own; now they choose
/// none ("choose a satellite", and the form refuses to go without one) unless the caller came
/// from a satellite (its page's links carry `?satellite=ID`, a package's page its own); (2) the
/// upload's confirmation names the satellite (name and NORAD id) and links the new pass; (3)
/// Approve, Mark sent, Delete satellite and Delete station ask first, naming what they act on:
/// cancelled, nothing happens; confirmed, it is done; (4) a duplicate NORAD id from the
/// Mission page shows the server's detail naming the satellite that has it.
#[tokio::test(flavor = "multi_thread")]
async fn fewer_ways_to_err_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("f.db");
    let (mut s, admin) = Server::start_demo(&db);
    let oleg = token(&db, "oleg", "operator");
    let boris = token(&db, "boris", "approver");
    let c = client();
    // A newer satellite than the demo's SIRIUSSAT-1 (id 1): the one the old forms chose.
    let twin = c
        .post(s.url("/api/v1/satellites"))
        .bearer_auth(&admin)
        .json(&json!({"name": "TWIN", "norad_id": 99002, "inertia_kgm2": [[0.002, 0.0, 0.0], [0.0, 0.002, 0.0], [0.0, 0.0, 0.002]], "dipole_max_Am2": 0.1}))
        .json_value()
        .await["id"]
        .as_i64()
        .unwrap();
    assert_eq!(c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Spare", "lat_deg": 50.0, "lon_deg": 30.0, "alt_m": 0.0, "min_elevation_deg": 10.0})).status_code().await, 201);
    assert_eq!(
        wait_run(&c, &mut s, &admin, 1, 120).await["status"],
        "succeeded"
    );
    let passes_of = |sat: i64| {
        let (c, s, admin) = (c.clone(), &s, admin.clone());
        async move {
            get_json(&c, s, &admin, &format!("/api/v1/satellites/{sat}/passes")).await["items"]
                .as_array()
                .unwrap()
                .len()
        }
    };
    let before = (passes_of(1).await, passes_of(twin).await);
    let (_, sim) = simulated(300.0);
    let csv_path = dir.path().join("pass.csv");
    std::fs::write(&csv_path, sim.telemetry.to_csv()).unwrap();
    let (b, mut driver) = chromium(dir.path(), (1400, 1200)).await;
    let base = s.base.clone();

    // (1) Upload from the menu: no satellite chosen, and the form does not go without one.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/#/upload")).await.unwrap();
    wait_for(&b, "#file", 20)
        .await
        .send_keys(csv_path.to_str().unwrap())
        .await
        .unwrap();
    let chosen: Value = b
        .execute("return document.getElementById('sat').value", vec![])
        .await
        .unwrap();
    assert_eq!(chosen, json!(""), "a satellite was chosen for the caller");
    wait_text(&b, "#sat option:first-child", "choose a satellite", 5).await;
    click(&b, "#up button").await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let refused: Value = b
        .execute("return document.getElementById('sat').validity.valueMissing && document.getElementById('up-out').textContent === ''", vec![])
        .await
        .unwrap();
    assert_eq!(refused, json!(true), "the form went without a satellite");
    assert_eq!((passes_of(1).await, passes_of(twin).await), before);

    // From the satellite's page: that satellite, and the confirmation names it and the pass.
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    click(&b, "#sat-upload").await;
    wait_for(&b, "#sat option[value='1']:checked", 20).await;
    wait_for(&b, "#file", 20)
        .await
        .send_keys(csv_path.to_str().unwrap())
        .await
        .unwrap();
    click(&b, "#up button").await;
    wait_text(&b, "#up-done", "SIRIUSSAT-1 (NORAD 43595)", 30).await;
    let href = wait_for(&b, "#up-pass", 5)
        .await
        .attr("href")
        .await
        .unwrap()
        .unwrap();
    let pass: i64 = href.strip_prefix("#/pass/").unwrap().parse().unwrap();
    wait_text(&b, "#up-done", &format!("pass {pass}"), 5).await;
    let filed = get_json(&c, &s, &admin, &format!("/api/v1/passes/{pass}")).await;
    assert_eq!(filed["satellite_id"], 1, "{filed}");
    assert_eq!(
        (passes_of(1).await, passes_of(twin).await),
        (before.0 + 1, before.1)
    );

    // The Uplink page likewise: none from the menu, the satellite from its page.
    b.goto(&format!("{base}/#/uplinks")).await.unwrap();
    wait_text(&b, "#urun", "choose a satellite first", 20).await;
    let chosen: Value = b
        .execute("return document.getElementById('usat').value", vec![])
        .await
        .unwrap();
    assert_eq!(chosen, json!(""));
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    click(&b, "#sat-uplinks").await;
    wait_for(&b, "#usat option[value='1']:checked", 20).await;
    wait_for(&b, "#urun option[value='1']", 20).await;

    // (3) Approve asks first, naming the package and its satellite.
    let draft: Value = c
        .post(s.url("/api/v1/satellites/1/uplinks"))
        .bearer_auth(&oleg)
        .json(&json!({"run_id": 1, "k_omega": 2e4, "k_a": 10.0}))
        .json_value()
        .await;
    let uplink = draft["id"].as_i64().expect("a draft");
    let path = format!("/api/v1/uplinks/{uplink}");
    let state = || {
        let (c, s, admin, path) = (c.clone(), &s, admin.clone(), path.clone());
        async move {
            get_json(&c, s, &admin, &path).await["state"]
                .as_str()
                .unwrap()
                .to_string()
        }
    };
    login(&b, &base, &boris).await;
    b.goto(&format!("{base}/#/uplinks/{uplink}")).await.unwrap();
    wait_text(&b, "#state", "draft", 30).await;
    // The package's own satellite is the one its page's form has chosen.
    wait_for(&b, "#usat option[value='1']:checked", 10).await;
    click(&b, "#approve").await;
    wait_text(&b, "#confirm-q", &format!("Approve uplink {uplink}"), 10).await;
    wait_text(&b, "#confirm-q", "SIRIUSSAT-1 (NORAD 43595)", 5).await;
    wait_text(&b, "#confirm-q", "k_ω 20000.0", 5).await;
    click(&b, "#confirm-no").await;
    after_dialog(
        &b,
        "document.getElementById('state').textContent === 'draft'",
        "cancelled approval",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(state().await, "draft");
    click(&b, "#approve").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#state", "approved", 20).await;
    assert_eq!(state().await, "approved");

    // Mark sent likewise.
    login(&b, &base, &oleg).await;
    b.goto(&format!("{base}/#/uplinks/{uplink}")).await.unwrap();
    wait_text(&b, "#state", "approved", 30).await;
    click(&b, "#sent").await;
    wait_text(&b, "#confirm-q", &format!("Mark uplink {uplink}"), 10).await;
    wait_text(&b, "#confirm-q", "SIRIUSSAT-1 (NORAD 43595)", 5).await;
    click(&b, "#confirm-no").await;
    after_dialog(
        &b,
        "document.getElementById('state').textContent === 'approved'",
        "cancelled mark sent",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(state().await, "approved");
    click(&b, "#sent").await;
    click(&b, "#confirm-ok").await;
    wait_text(&b, "#state", "sent", 20).await;
    assert_eq!(state().await, "sent");

    // Delete satellite and delete station ask first, naming what goes.
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/satellite/{twin}")).await.unwrap();
    click(&b, "#se-del").await;
    wait_text(&b, "#confirm-q", "TWIN (NORAD 99002)", 10).await;
    click(&b, "#confirm-no").await;
    after_dialog(
        &b,
        "location.hash.startsWith('#/satellite/')",
        "cancelled delete",
    )
    .await;
    let sat_url = format!("/api/v1/satellites/{twin}");
    let status = |path: String| {
        let (c, url, admin) = (c.clone(), s.url(&path), admin.clone());
        async move { c.get(url).bearer_auth(admin).status_code().await }
    };
    assert_eq!(status(sat_url.clone()).await, 200);
    click(&b, "#se-del").await;
    click(&b, "#confirm-ok").await;
    wait_for(&b, "#stations", 20).await;
    assert_eq!(status(sat_url).await, 404);
    let row = "#stations tr:has(input[value='Spare'])";
    click(&b, &format!("{row} .st-del")).await;
    wait_text(&b, "#confirm-q", "Delete ground station Spare", 10).await;
    click(&b, "#confirm-no").await;
    after_dialog(
        &b,
        "document.querySelector(\"#stations input[value='Spare']\")",
        "cancelled station delete",
    )
    .await;
    let stations = get_json(&c, &s, &admin, "/api/v1/stations").await;
    assert!(stations.to_string().contains("Spare"), "{stations}");
    click(&b, &format!("{row} .st-del")).await;
    click(&b, "#confirm-ok").await;
    poll_js(
        &b,
        "return document.getElementById('stations') && !document.querySelector(\"#stations input[value='Spare']\")",
        20,
        "the station stayed",
    )
    .await;
    let stations = get_json(&c, &s, &admin, "/api/v1/stations").await;
    assert!(!stations.to_string().contains("Spare"), "{stations}");

    // (4) A duplicate NORAD id: the server's words, naming the satellite that has it.
    fill_in(&b, "#ns-name", "SIRIUS-AGAIN").await;
    fill_in(&b, "#ns-norad", "43595").await;
    click(&b, "#new-sat button[type='submit']").await;
    wait_text(
        &b,
        "#ns-out .error",
        "a satellite with NORAD id 43595 exists already (id 1)",
        20,
    )
    .await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Whether the page scrolls sideways (`document.documentElement.scrollWidth` past the window)
/// and which table wrappers scroll inside: `[page fits, [id of each wrapper that scrolls]]`.
async fn overflow(b: &fantoccini::Client) -> Value {
    b.execute(
        "return [document.documentElement.scrollWidth <= window.innerWidth, [...document.querySelectorAll('.table-wrap')].filter(w => w.scrollWidth > w.clientWidth + 1).map(w => (w.querySelector('table') || {}).id)]",
        vec![],
    )
    .await
    .unwrap()
}

/// Issue 24 item 4: the Mission page's station table and a satellite's passes table fit the
/// page at 1 280 px (no table even scrolls in its wrapper) and reflow at 800 px (the page does
/// not scroll sideways). The old style sheet let the station table (an input per cell) push the
/// page past 1 280 px, and the header past 800 px.
#[tokio::test(flavor = "multi_thread")]
async fn tables_fit_at_1280_and_reflow_at_800_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("t.db");
    let (mut s, admin) = Server::start_demo(&db);
    let c = client();
    for (name, call) in [
        ("Kaliningrad-Primorsky-Oblast Ground Station", "UA2ABC-7"),
        ("Samara University Mission Control", "R2TST-15"),
    ] {
        assert_eq!(c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": name, "lat_deg": 54.710123456, "lon_deg": 20.510123456, "alt_m": 1234.5, "min_elevation_deg": 10.25, "callsign": call})).status_code().await, 201);
    }
    assert_eq!(
        wait_run(&c, &mut s, &admin, 1, 120).await["status"],
        "succeeded"
    );
    let (b, mut driver) = chromium(dir.path(), (1280, 1000)).await;
    let base = s.base.clone();
    login(&b, &base, &admin).await;
    for width in [1280u32, 800] {
        b.set_window_size(width, 1000).await.unwrap();
        for (page, ready) in [
            ("#/mission", "#stations tr[data-id] .st-save"),
            ("#/passes/1", "#plist a[href^='#/pass/']"),
        ] {
            b.goto(&format!("{base}/{page}")).await.unwrap();
            wait_for(&b, ready, 30).await;
            tokio::time::sleep(Duration::from_millis(300)).await;
            let o = overflow(&b).await;
            assert_eq!(
                o[0],
                json!(true),
                "{page} at {width} px scrolls sideways: {o}"
            );
            if width == 1280 {
                assert_eq!(
                    o[1],
                    json!([]),
                    "{page} at {width} px: a table does not fit"
                );
            }
        }
    }
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Issue 24 item 4: with an empty database (no satellite, no station), every page shows a clean
/// message: never `Invalid URL`, never the Rust parser's `Cannot parse`, never a control
/// character, and no console error. On the old dashboard the Uplink page asked for
/// `/satellites//passes` and showed axum's `Invalid URL: Cannot parse `` to a `i64``.
#[tokio::test(flavor = "multi_thread")]
async fn every_page_is_clean_on_an_empty_database_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("e.db");
    let admin = token(&db, "ada", "admin");
    let s = Server::start(&db, &["--no-demo"]);
    let (b, mut driver) = chromium(dir.path(), (1400, 1000)).await;
    let base = s.base.clone();
    login(&b, &base, &admin).await;
    for (page, ready, says) in [
        ("#/", "#next-why", "No satellite yet"),
        ("#/passes/1", "#main .error", "satellite 1 does not exist"),
        ("#/upload", "#no-sats", "No satellite yet"),
        ("#/uplinks", "#no-sats", "No satellite yet"),
        ("#/mission", "#sats", "Name"),
        ("#/settings", "#tle-src-current", "No feed is set"),
        ("#/audit", "#acount", "shown"),
        (
            "#/satellite/999",
            "#main .error",
            "satellite 999 does not exist",
        ),
        ("#/pass/999", "#main .error", "pass 999 does not exist"),
        ("#/alarms", "#alarm-status", "No open alarm"),
        (
            "#/housekeeping/999",
            "#main .error",
            "satellite 999 does not exist",
        ),
        ("#/housekeeping/abc", "#main .error", "No such satellite"),
        ("#/satellite/abc", "#main .error", "No such satellite"),
        ("#/passes/", "#main .error", "No such satellite"),
        ("#/pass/%1B%5B31m", "#main .error", "No such pass"),
    ] {
        // Straight from the last page, once it is shown: a page still loading could be
        // overwritten by the one before it.
        b.goto(&format!("{base}/{page}")).await.unwrap();
        wait_text(&b, ready, says, 20).await;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let text: String = b
            .execute("return document.getElementById('main').textContent", vec![])
            .await
            .unwrap()
            .as_str()
            .unwrap()
            .to_string();
        for bad in ["Invalid URL", "Cannot parse", "undefined", "NaN"] {
            assert!(!text.contains(bad), "{page} shows `{bad}`: {text}");
        }
        assert!(
            !text
                .chars()
                .any(|c| c.is_control() && !matches!(c, '\n' | '\t')),
            "{page} shows a control character: {text:?}"
        );
        let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
        assert_eq!(errors, json!([]), "{page}: console errors");
    }
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Issue 24 item 5: a new user spends the enrolment code an admin made on the login page's
/// "Enrol with a code" form, is shown their token once and is logged in as themselves; a wrong
/// code shows the server's refusal. The old login page had only the token box, which answered
/// 401 to a code.
#[tokio::test(flavor = "multi_thread")]
async fn enrol_with_a_code_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("n.db");
    let admin = token(&db, "ada", "admin");
    let s = Server::start(&db, &["--no-demo"]);
    let c = client();
    let made: Value = c
        .post(s.url("/api/v1/users"))
        .bearer_auth(&admin)
        .json(&json!({"name": "nina", "role": "operator"}))
        .json_value()
        .await;
    let code = made["enrolment_code"].as_str().expect("a code").to_string();
    let (b, mut driver) = chromium(dir.path(), (1400, 1000)).await;
    let base = s.base.clone();
    b.goto(&format!("{base}/#/")).await.unwrap();
    fill_in(&b, "#enrol-code", "not-a-code").await;
    click(&b, "#enrol button[type='submit']").await;
    wait_text(&b, "#enrol-out .error", "not valid", 20).await;
    fill_in(&b, "#enrol-code", &code).await;
    fill_in(&b, "#enrol-label", "test browser").await;
    click(&b, "#enrol button[type='submit']").await;
    wait_text(&b, "#enrol-done", "enrolled as operator", 20).await;
    let shown = wait_for(&b, "#enrol-token", 5).await.text().await.unwrap();
    // The token shown is nina's, and the session is too.
    let me = get_json(&c, &s, &shown, "/api/v1/meta").await;
    assert_eq!(me["me"]["name"], "nina", "{me}");
    click(&b, "#enrol-continue").await;
    wait_text(&b, "#who", "nina (operator)", 20).await;
    wait_for(&b, "#next-why", 20).await;
    // Spent: the same code again is refused.
    let again = c
        .post(s.url("/api/v1/enrol"))
        .json(&json!({"code": code}))
        .status_code()
        .await;
    assert_eq!(again, 401);
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Issue 24 item 5: the audit page's objects are links to their pages (a satellite to its page,
/// a run through its pass's page) and its action filter is a list of the actions the server
/// writes. On the old page the object was text and the action a free-text box.
#[tokio::test(flavor = "multi_thread")]
async fn audit_objects_are_links_and_actions_a_list_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("a.db");
    let admin = token(&db, "ada", "admin");
    let mut s = Server::start(&db, &["--no-demo"]);
    let c = client();
    let sat = preset(&c, &s, &admin).await;
    let (_, sim) = simulated(300.0);
    let up = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/passes")))
        .bearer_auth(&admin)
        .header("content-type", "text/csv")
        .body(sim.telemetry.to_csv())
        .json_value()
        .await;
    let (pass, run) = (
        up["id"].as_i64().expect("a pass"),
        up["run_id"].as_i64().expect("a run"),
    );
    wait_run(&c, &mut s, &admin, run, 120).await;
    let (b, mut driver) = chromium(dir.path(), (1400, 1000)).await;
    let base = s.base.clone();
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/audit")).await.unwrap();
    wait_text(&b, "#alist", "satellite.create", 20).await;
    let listed: Value = b
        .execute(
            "const a = document.getElementById('af-action'); return [a.tagName, [...a.options].map(o => o.value)]",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(listed[0], "SELECT", "{listed}");
    for action in [
        "",
        "satellite.create",
        "uplink.approve",
        "uplink.sent",
        "run.queue",
        "token.enrol",
    ] {
        assert!(
            listed[1].as_array().unwrap().contains(&json!(action)),
            "{action}: {listed}"
        );
    }
    // The satellite's entry links its page.
    click(
        &b,
        &format!("#alist a.audit-object[href='#/satellite/{sat}']"),
    )
    .await;
    wait_text(&b, "#main h2", "SIRIUSSAT-1", 20).await;
    // Filtered by a chosen action: only those rows; a run's object opens its pass's page.
    b.goto(&format!("{base}/#/audit")).await.unwrap();
    wait_for(&b, "#af-action option[value='run.queue']", 20)
        .await
        .click()
        .await
        .unwrap();
    click(&b, "#af button").await;
    wait_text(&b, "#acount", "1 shown", 20).await;
    let actions: Value = b
        .execute(
            "return [location.hash, [...document.querySelectorAll('#alist tr td:nth-child(3)')].map(td => td.textContent)]",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        actions,
        json!(["#/audit?action=run.queue", ["run.queue"]]),
        "{actions}"
    );
    click(&b, &format!("#alist a.audit-object[href='#/run/{run}']")).await;
    poll_js(
        &b,
        &format!("return location.hash === '#/pass/{pass}/run/{run}'"),
        20,
        "the run's link did not open its pass's page",
    )
    .await;
    wait_text(&b, "#run", &format!("Run {run}"), 30).await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// The operator's console in Chromium: housekeeping frames out of limits raise alarms that
/// the Overview opens with; the operator acknowledges one; the Housekeeping page plots the
/// battery against UTC with a hover readout and a drag zoom; the Overview's schedule is sorted
/// by AOS with a polar plot of the chosen pass. A viewer sees the same alarms but no button.
#[tokio::test(flavor = "multi_thread")]
async fn console_walk_alarms_housekeeping_schedule() {
    use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("c.db");
    let (s, admin) = Server::start_demo(&db);
    let viewer = token(&db, "vera", "viewer");
    let c = client();
    // A pass of housekeeping beacons a minute apart, the battery sagging below its limits.
    let t0 = chrono::Utc::now() - chrono::Duration::hours(2);
    let lines: String = (0..8)
        .map(|k| {
            let mv = 7950.0 - 200.0 * k as f64;
            let f = magops::beacons::encode_beacon(
                "RS13S",
                "R2ANF",
                &[
                    ("battery_voltage_mV", mv),
                    ("battery_temp1_degC", 10.0 + k as f64),
                ],
            );
            let at = t0 + chrono::Duration::seconds(60 * k);
            format!("{} {}\n", estimator::time::format_utc(&at), hex::encode(f))
        })
        .collect();
    let up = c
        .post(s.url("/api/v1/satellites/1/passes?format=ax25-hex"))
        .bearer_auth(&admin)
        .header("content-type", "application/octet-stream")
        .body(lines)
        .json_value()
        .await;
    assert!(up["id"].is_i64(), "{up}");
    let (b, mut driver) = chromium(dir.path(), (1280, 1400)).await;
    let base = s.base.clone();

    // The viewer: the alarms first, without an Acknowledge button.
    login(&b, &base, &viewer).await;
    wait_for(&b, "#open-alarms tr.alarm", 30).await;
    let buttons: Value = b
        .execute(
            "return document.querySelectorAll('#open-alarms button.ack').length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(buttons, json!(0), "a viewer cannot acknowledge");

    // The operator: a critical alarm first, then the warning; acknowledging the warning.
    login(&b, &base, &admin).await;
    let rows = poll_js(
        &b,
        "const r = [...document.querySelectorAll('#open-alarms tr.alarm')].map(t => t.cells[0].textContent + ' ' + t.cells[2].textContent); return r.length === 2 ? r : null",
        30,
        "two open alarms on the Overview",
    )
    .await;
    assert_eq!(
        rows,
        json!(["critical battery_voltage_mV", "warning battery_voltage_mV"])
    );
    b.find(fantoccini::Locator::Css(
        "#open-alarms tr.alarm.warning button.ack",
    ))
    .await
    .unwrap()
    .click()
    .await
    .unwrap();
    poll_js(
        &b,
        "return document.querySelectorAll('#open-alarms tr.alarm').length === 1",
        20,
        "the acknowledged alarm left the list",
    )
    .await;
    let acked = get_json(&c, &s, &admin, "/api/v1/alarms?state=acknowledged").await;
    assert_eq!(acked["items"][0]["severity"], "warning", "{acked}");

    // The schedule: sorted by AOS, a polar plot of the first pass with its track.
    let aos = poll_js(
        &b,
        "const t = [...document.querySelectorAll('#next tr.pass-row')].map(r => r.cells[0].textContent); return t.length ? t : null",
        60,
        "no scheduled pass",
    )
    .await;
    let aos: Vec<String> = aos
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let mut sorted = aos.clone();
    sorted.sort();
    assert_eq!(aos, sorted, "the schedule is sorted by AOS");
    let track = poll_js(
        &b,
        "const p = document.querySelector('#polar polyline.polar-track'); return p ? p.getAttribute('points').split(' ').length : 0",
        20,
        "no polar track",
    )
    .await;
    assert!(track.as_u64().unwrap() > 5, "{track}");

    // Housekeeping: the battery against UTC; hover reads a value, a drag zooms.
    b.goto(&format!("{base}/#/housekeeping/1")).await.unwrap();
    let x = poll_js(
        &b,
        "const c = window.__magopsPlots.charts.find(c => c.id === 'hk_mV' && c.el.isConnected); return c ? c.u.data[0].length : 0",
        30,
        "no battery chart",
    )
    .await;
    assert_eq!(x, json!(8));
    let (over, w) = plot_area(&b, "hk_mV").await;
    b.perform_actions(
        MouseActions::new("mouse".into()).then(PointerAction::MoveToElement {
            element: over.clone(),
            duration: Some(Duration::from_millis(100)),
            x: 0.0,
            y: 0.0,
        }),
    )
    .await
    .unwrap();
    let readout = poll_js(
        &b,
        "const v = [...document.querySelectorAll('#plot-hk_mV .u-legend .u-value')].map(e => e.textContent); return v.length > 1 && v[1].endsWith(' mV') ? v : null",
        20,
        "no readout on hover",
    )
    .await;
    assert_eq!(readout[0].as_str().unwrap().len(), 12, "{readout}");
    let whole = x_scale(&b, "hk_mV").await;
    b.perform_actions(
        MouseActions::new("mouse".into())
            .then(PointerAction::MoveToElement {
                element: over,
                duration: None,
                x: -0.3 * w,
                y: 0.0,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::MoveBy {
                duration: Some(Duration::from_millis(300)),
                x: 0.4 * w,
                y: 5.0,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            }),
    )
    .await
    .unwrap();
    let span = whole[3] - whole[2];
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let z = x_scale(&b, "hk_mV").await;
        if z[0] > whole[2] + 0.1 * span && z[1] < whole[3] - 0.1 * span {
            break;
        }
        assert!(Instant::now() < deadline, "the drag did not zoom: {z:?}");
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
    // The limits, as the admin edits them: the defaults until saved.
    poll_js(
        &b,
        "return [...document.querySelectorAll('#hk-limit-table input[name=field]')].some(i => i.value === 'battery_voltage_mV')",
        10,
        "the limits table shows the defaults",
    )
    .await;
    // A page still loading when the reader goes on never draws over the next one (the old
    // router let the pass page, answered last, replace the audit the reader had gone to).
    b.execute(
        "location.hash = '#/pass/1'; setTimeout(() => { location.hash = '#/audit'; }, 0)",
        vec![],
    )
    .await
    .unwrap();
    wait_for(&b, "#alist", 30).await;
    poll_js(
        &b,
        "const e = performance.getEntriesByType('resource').filter(e => /\\/api\\/v1\\/passes\\/1(\\/|$)/.test(e.name)); return e.length > 0 && e.every(x => x.responseEnd > 0)",
        30,
        "the pass page's reads were answered",
    )
    .await;
    let shown: Value = b
        .execute_async(
            "const done = arguments[0]; fetch('/api/v1/me').then(() => requestAnimationFrame(() => done([location.hash, !!document.getElementById('alist'), !!document.getElementById('plots')])))",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        shown,
        json!(["#/audit", true, false]),
        "the audit stays shown"
    );
    // The error hooks see what a console would: console.error and a resource that failed.
    b.execute(
        "console.error('probe', 1); const i = document.createElement('img'); i.src = '/no-such-image.png'; document.body.append(i);",
        vec![],
    )
    .await
    .unwrap();
    let seen = poll_js(
        &b,
        "const e = window.__errors; return e.length >= 2 ? e : null",
        20,
        "the error hooks saw nothing",
    )
    .await;
    assert_eq!(seen[0], "probe 1", "{seen}");
    assert!(
        seen[1].as_str().unwrap().starts_with("failed to load ")
            && seen[1].as_str().unwrap().ends_with("/no-such-image.png"),
        "{seen}"
    );
    b.execute("window.__errors = []", vec![]).await.unwrap();
    if std::env::var("MAGOPS_SCREENSHOTS").is_ok() {
        for (width, name) in [(1280, "console-1280.png"), (800, "console-0800.png")] {
            b.set_window_size(width, 1400).await.unwrap();
            b.goto(&format!("{base}/#/")).await.unwrap();
            wait_for(&b, "#polar polyline", 60).await;
            let png = b.screenshot().await.unwrap();
            std::fs::write(
                format!("{}/../docs/{name}", env!("CARGO_MANIFEST_DIR")),
                png,
            )
            .unwrap();
        }
    }
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    let _ = driver.kill();
}
