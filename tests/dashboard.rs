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
    for f in ["/app.js", "/style.css"] {
        assert_eq!(c.get(s.url(f)).status_code().await, 200);
    }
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
        assert!(svg.starts_with("<svg viewBox"), "{name}");
        // Lines with data: a polyline with many points.
        let longest = svg
            .split("points=\"")
            .skip(1)
            .map(|p| p.split('"').next().unwrap().split(' ').count())
            .max()
            .unwrap_or(0);
        assert!(longest > 100, "{name}: longest line has {longest} points");
    }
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

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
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

    let port = free_port();
    let mut driver = std::process::Command::new(
        std::env::var("CHROMEDRIVER").unwrap_or_else(|_| "chromedriver".into()),
    )
    .arg(format!("--port={port}"))
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::null())
    .spawn()
    .expect("chromedriver (apt-get install chromium chromium-driver)");
    let profile = dir.path().join("chrome-profile");
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({"binary": std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into()), "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--window-size=1600,2200", format!("--user-data-dir={}", profile.display())]}),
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
    // ... and pastes a TLE on the satellite's page.
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    fill("#tle-text", "SIRIUSSAT-1\n1 43595U 98067PG  19298.76289908 +.00016989 +00000-0 +18100-3 0  9990\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869").await;
    b.find(fantoccini::Locator::Css("#tle-add button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&b, "#tle-out", "1 new of 1", 20).await;
    wait_text(&b, "#tles", "2019-10-25", 20).await;
    let (_, sim) = simulated(900.0);
    let csv_path = dir.path().join("pass.csv");
    std::fs::write(&csv_path, sim.telemetry.to_csv()).unwrap();
    b.goto(&format!("{base}/#/upload")).await.unwrap();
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
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        let n: Value = b
            .execute(
                "return document.querySelectorAll('#plots svg polyline').length",
                vec![],
            )
            .await
            .unwrap();
        if n.as_u64().unwrap_or(0) >= 8 {
            break;
        }
        assert!(Instant::now() < deadline, "plots never drew");
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    let points: Value = b.execute("return Math.max(...[...document.querySelectorAll('#plots svg polyline')].map(p => p.getAttribute('points').split(' ').length))", vec![]).await.unwrap();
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
    let deadline = Instant::now() + Duration::from_secs(60);
    while b
        .execute(
            "return document.querySelectorAll('#plots svg').length",
            vec![],
        )
        .await
        .unwrap()
        .as_u64()
        .unwrap_or(0)
        < magops::plots::PlotName::ALL.len() as u64
    {
        assert!(Instant::now() < deadline);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    // Every plot the server names draws (unit_vectors answered 404 once): no error box.
    let errors: Value = b
        .execute(
            "return [...document.querySelectorAll('#plots .error')].map(e => e.textContent)",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        errors,
        serde_json::json!([]),
        "plot errors on the pass page"
    );
    let unit: Value = b
        .execute(
            "return document.querySelectorAll('#plot-unit_vectors svg').length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        unit.as_u64(),
        Some(1),
        "the unit-vectors plot is on the page"
    );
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
    b.goto(&format!("{base}/#/uplinks")).await.unwrap();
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
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_text(&b, "#state", "sent", 20).await;
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    wait_text(&b, "#onboard", "23000.0", 20).await;
    wait_text(&b, "#onboard", "oleg", 5).await;
    // An operator adds a satellite from the Mission page, whose page then opens (after the
    // uploads above, whose form would otherwise offer the new satellite first).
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
