//! An operator's day in Chromium, and names that are data, never markup.
use super::*;

#[tokio::test(flavor = "multi_thread")]
async fn browser_walkthrough_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("b.db");
    let (mut s, admin) = Server::start_demo(&db);
    let oleg = token(&db, "oleg", "operator");
    let boris = token(&db, "boris", "approver");
    let c = client();
    assert_eq!(c.post(s.url("/api/v1/stations")).bearer_auth(&admin).json(&json!({"name": "Moscow", "lat_deg": 55.75, "lon_deg": 37.62, "alt_m": 150.0, "min_elevation_deg": 10.0, "callsign": "R2ANF"})).status_code().await, 201);

    let (b, driver) = chromium(dir.path(), (1600, 2200)).await;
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
    fill_in(&b, "#nst-name", "Kaliningrad").await;
    fill_in(&b, "#nst-lat", "54.71").await;
    fill_in(&b, "#nst-lon", "20.51").await;
    fill_in(&b, "#nst-mask", "10").await;
    fill_in(&b, "#nst-call", "ua2abc").await;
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
    fill_in(&b, "#tle-text", "SIRIUSSAT-1\n1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869").await;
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
    let w = Walk {
        b: &b,
        base: &base,
        c: &c,
        s: &s,
        admin: &admin,
        oleg: &oleg,
        boris: &boris,
    };
    demo_pass_page_and_exports(&w).await;
    let shots = std::env::var("MAGOPS_SCREENSHOTS").is_ok();
    if shots {
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/pass-page.png"),
            b.screenshot().await.unwrap(),
        )
        .unwrap();
    }

    draft_approve_and_send(&w, shots).await;
    satellite_audit_and_pass_pages(&w).await;
    station_token_from_the_mission_page(&w).await;
    login(&b, &base, &oleg).await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");

    a_stored_script_runs_nothing(&w).await;
    b.close().await.unwrap();
    drop(driver);
}

/// The walkthrough's browser, service and users, for its steps.
#[derive(Clone, Copy)]
struct Walk<'a> {
    b: &'a fantoccini::Client,
    base: &'a str,
    c: &'a reqwest::Client,
    s: &'a Server,
    admin: &'a str,
    oleg: &'a str,
    boris: &'a str,
}

/// The demo pass's page: its run summary (consistency, what an uplink would carry), every plot
/// the server names drawn in the browser as uPlot (no SVG, no error box), and the run's exports
/// linked and downloadable with the browser's session.
async fn demo_pass_page_and_exports(w: &Walk<'_>) {
    let Walk { b, base, .. } = *w;
    // The demo pass's page for the screenshot.
    b.goto(&format!("{base}/#/pass/1")).await.unwrap();
    wait_text(b, "#run", "Run 1", 60).await;
    // The run summary says whether the bias estimates agree and what an uplink would carry.
    wait_text(b, "#consistency", "Consistency: consistent", 60).await;
    wait_text(
        b,
        "#consistency",
        "An uplink may be built from this run.",
        10,
    )
    .await;
    wait_text(b, "#consistency", "from batch", 10).await;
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
        b,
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
}

/// The operator builds a draft with edited gains; an approver (another user) approves it,
/// seeing each value beside the one on board; the audited downloads appear; the operator marks
/// it sent and its gains are on board.
async fn draft_approve_and_send(w: &Walk<'_>, shots: bool) {
    let Walk {
        b,
        base,
        oleg,
        boris,
        ..
    } = *w;
    // The operator builds a draft with edited gains; an approver (another user) approves it.
    b.goto(&format!("{base}/#/uplinks?satellite=1"))
        .await
        .unwrap();
    // The run is picked from the satellite's succeeded runs.
    wait_for(b, "#urun option[value='1']", 20)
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
    wait_text(b, "#state", "draft", 30).await;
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
    login(b, base, boris).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    // What the approver signs: each value beside the one on board, the run's verdict, the pass.
    wait_text(b, "#review-table", "On board", 30).await;
    wait_text(b, "#review-table", "ΔBx", 5).await;
    wait_for(b, "#meant-for", 30).await;
    wait_for(b, "#approve", 20).await.click().await.unwrap();
    click(b, "#confirm-ok").await;
    wait_text(b, "#state", "approved", 20).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_text(b, "#state", "approved", 20).await;
    // Approved: the audited downloads appear (never bytes on the page).
    wait_text(b, "#bytes", "Approved", 10).await;
    wait_for(b, "#actions a[href*='download?format=kiss']", 10).await;
    wait_text(b, "#trail", "uplink.approve", 20).await;
    if shots {
        std::fs::write(
            concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/uplink-page.png"),
            b.screenshot().await.unwrap(),
        )
        .unwrap();
    }
    // The operator marks it sent: its gains are on board now, on the satellite's page.
    login(b, base, oleg).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_for(b, "#sent", 20).await.click().await.unwrap();
    click(b, "#confirm-ok").await;
    wait_text(b, "#state", "sent", 20).await;
    b.goto(&format!("{base}/{uplink_hash}")).await.unwrap();
    wait_text(b, "#state", "sent", 20).await;
    b.goto(&format!("{base}/#/satellite/1")).await.unwrap();
    wait_text(b, "#onboard", "23000.0", 20).await;
    wait_text(b, "#onboard", "oleg", 5).await;
}

/// An operator adds a satellite from the Mission page, whose page then opens; the audit page,
/// newest first, filtered and paged ("More" follows `next`); a satellite's passes.
async fn satellite_audit_and_pass_pages(w: &Walk<'_>) {
    let Walk {
        b,
        base,
        c,
        s,
        admin,
        ..
    } = *w;
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    fill_in(b, "#ns-name", "TESTSAT-3").await;
    fill_in(b, "#ns-norad", "99003").await;
    fill_in(b, "#ns-call", "TS3").await;
    b.find(fantoccini::Locator::Css("#new-sat button[type='submit']"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(b, "h2", "TESTSAT-3", 20).await;
    let listed = get_json(c, s, admin, "/api/v1/satellites").await;
    assert!(listed.to_string().contains("TESTSAT-3"), "{listed}");
    // The audit page, newest first, filtered and paged ("More" follows `next`).
    b.goto(&format!("{base}/#/audit?action=uplink.approve"))
        .await
        .unwrap();
    wait_text(b, "#alist", "boris", 20).await;
    b.goto(&format!("{base}/#/audit?limit=2")).await.unwrap();
    wait_text(b, "#acount", "2 shown, older", 20).await;
    wait_for(b, "#amore", 10).await.click().await.unwrap();
    wait_text(b, "#acount", "4 shown", 20).await;
    // A satellite's passes, from the overview's satellite link.
    b.goto(&format!("{base}/#/passes/1")).await.unwrap();
    wait_for(b, "#plist a[href^='#/pass/']", 20).await;
}

/// An admin gives the new station's receiver its own token from the Mission page: scoped
/// (another route answers 403) until revoked there (then 401).
async fn station_token_from_the_mission_page(w: &Walk<'_>) {
    let Walk {
        b,
        base,
        c,
        s,
        admin,
        ..
    } = *w;
    login(b, base, admin).await;
    b.goto(&format!("{base}/#/mission")).await.unwrap();
    let row = "#stations tr:has(input[value='Kaliningrad'])";
    wait_for(b, &format!("{row} .st-token"), 20)
        .await
        .click()
        .await
        .unwrap();
    let secret = wait_for(b, "#station-token", 20)
        .await
        .text()
        .await
        .unwrap();
    assert!(secret.starts_with("mgs_"), "{secret}");
    wait_text(b, "#st-tokens", "receiver at Kaliningrad", 20).await;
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
    wait_for(b, "#st-tokens .tok-revoke", 20)
        .await
        .click()
        .await
        .unwrap();
    wait_text(b, "#st-out", "revoked", 20).await;
    assert_eq!(as_receiver(secret).await, 401, "revoked from the page");
}

/// A stored script, opened by a logged-in approver, runs nothing. The operator uploads a CSV
/// under a content type that smuggles text/html, with a script in an extra column that would
/// approve the operator's own draft with the approver's session.
async fn a_stored_script_runs_nothing(w: &Walk<'_>) {
    let Walk {
        b,
        base,
        c,
        s,
        admin,
        oleg,
        boris,
    } = *w;
    let sat = 1;
    let draft: Value = c
        .post(s.url(&format!("/api/v1/satellites/{sat}/uplinks")))
        .bearer_auth(oleg)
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
        .bearer_auth(oleg)
        .header("content-type", "text/csv;x=1, text/html")
        .body(hostile)
        .send()
        .await
        .unwrap();
    assert_eq!(up.status(), 201);
    let pass = up.json::<Value>().await.unwrap()["id"].as_i64().unwrap();
    let raw = c
        .get(s.url(&format!("/api/v1/passes/{pass}/raw")))
        .bearer_auth(boris)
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
    wait_for(b, "#logout", 20).await;
    let _ = b.goto(&format!("{base}/api/v1/passes/{pass}/raw")).await;
    // Whatever the browser did with it (a download), for three seconds nothing runs.
    let watch_until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < watch_until {
        let title = b.title().await.unwrap_or_default();
        assert_ne!(title, "pwned", "the uploaded script ran");
        let state = get_json(c, s, admin, &format!("/api/v1/uplinks/{draft_id}")).await;
        assert_eq!(
            state["state"], "draft",
            "the uploaded script approved the draft"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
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
    let (b, driver) = chromium(dir.path(), (1400, 1000)).await;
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
    drop(driver);
}
