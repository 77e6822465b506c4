//! Fewer ways to err (issue 24 items 4–5): choices, confirmations, tables that fit, clean
//! empty pages, enrolment, audit links.
use super::*;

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
    let (b, driver) = chromium(dir.path(), (1400, 1200)).await;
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

    approve_and_mark_sent_ask_first(&b, &base, &c, &s, (&admin, &oleg, &boris)).await;

    deletes_ask_first(&b, &base, &c, &s, &admin, twin).await;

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
    drop(driver);
}

/// (3) Approve asks first, naming the package and its satellite, and so does Mark sent: a
/// cancelled dialog changes nothing, a confirmed one acts. `users` are the admin, the operator
/// and the approver.
async fn approve_and_mark_sent_ask_first(
    b: &fantoccini::Client,
    base: &str,
    c: &reqwest::Client,
    s: &Server,
    users: (&str, &str, &str),
) {
    let (admin, oleg, boris) = users;
    let draft: Value = c
        .post(s.url("/api/v1/satellites/1/uplinks"))
        .bearer_auth(oleg)
        .json(&json!({"run_id": 1, "k_omega": 2e4, "k_a": 10.0}))
        .json_value()
        .await;
    let uplink = draft["id"].as_i64().expect("a draft");
    let path = format!("/api/v1/uplinks/{uplink}");
    let state = || {
        let (c, s, admin, path) = (c.clone(), &s, admin, path.clone());
        async move {
            get_json(&c, s, admin, &path).await["state"]
                .as_str()
                .unwrap()
                .to_string()
        }
    };
    login(b, base, boris).await;
    b.goto(&format!("{base}/#/uplinks/{uplink}")).await.unwrap();
    wait_text(b, "#state", "draft", 30).await;
    // The package's own satellite is the one its page's form has chosen.
    wait_for(b, "#usat option[value='1']:checked", 10).await;
    click(b, "#approve").await;
    wait_text(b, "#confirm-q", &format!("Approve uplink {uplink}"), 10).await;
    wait_text(b, "#confirm-q", "SIRIUSSAT-1 (NORAD 43595)", 5).await;
    wait_text(b, "#confirm-q", "k_ω 20000.0", 5).await;
    click(b, "#confirm-no").await;
    after_dialog(
        b,
        "document.getElementById('state').textContent === 'draft'",
        "cancelled approval",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(state().await, "draft");
    click(b, "#approve").await;
    click(b, "#confirm-ok").await;
    wait_text(b, "#state", "approved", 20).await;
    assert_eq!(state().await, "approved");

    // Mark sent likewise.
    login(b, base, oleg).await;
    b.goto(&format!("{base}/#/uplinks/{uplink}")).await.unwrap();
    wait_text(b, "#state", "approved", 30).await;
    click(b, "#sent").await;
    wait_text(b, "#confirm-q", &format!("Mark uplink {uplink}"), 10).await;
    wait_text(b, "#confirm-q", "SIRIUSSAT-1 (NORAD 43595)", 5).await;
    click(b, "#confirm-no").await;
    after_dialog(
        b,
        "document.getElementById('state').textContent === 'approved'",
        "cancelled mark sent",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(state().await, "approved");
    click(b, "#sent").await;
    click(b, "#confirm-ok").await;
    wait_text(b, "#state", "sent", 20).await;
    assert_eq!(state().await, "sent");
}

/// Delete satellite and delete station ask first, naming what goes.
async fn deletes_ask_first(
    b: &fantoccini::Client,
    base: &str,
    c: &reqwest::Client,
    s: &Server,
    admin: &str,
    twin: i64,
) {
    login(b, base, admin).await;
    b.goto(&format!("{base}/#/satellite/{twin}")).await.unwrap();
    click(b, "#se-del").await;
    wait_text(b, "#confirm-q", "TWIN (NORAD 99002)", 10).await;
    click(b, "#confirm-no").await;
    after_dialog(
        b,
        "location.hash.startsWith('#/satellite/')",
        "cancelled delete",
    )
    .await;
    let sat_url = format!("/api/v1/satellites/{twin}");
    let status = |path: String| {
        let (c, url, admin) = (c.clone(), s.url(&path), admin);
        async move { c.get(url).bearer_auth(admin).status_code().await }
    };
    assert_eq!(status(sat_url.clone()).await, 200);
    click(b, "#se-del").await;
    click(b, "#confirm-ok").await;
    wait_for(b, "#stations", 20).await;
    assert_eq!(status(sat_url).await, 404);
    let row = "#stations tr:has(input[value='Spare'])";
    click(b, &format!("{row} .st-del")).await;
    wait_text(b, "#confirm-q", "Delete ground station Spare", 10).await;
    click(b, "#confirm-no").await;
    after_dialog(
        b,
        "document.querySelector(\"#stations input[value='Spare']\")",
        "cancelled station delete",
    )
    .await;
    let stations = get_json(c, s, admin, "/api/v1/stations").await;
    assert!(stations.to_string().contains("Spare"), "{stations}");
    click(b, &format!("{row} .st-del")).await;
    click(b, "#confirm-ok").await;
    poll_js(
        b,
        "return document.getElementById('stations') && !document.querySelector(\"#stations input[value='Spare']\")",
        20,
        "the station stayed",
    )
    .await;
    let stations = get_json(c, s, admin, "/api/v1/stations").await;
    assert!(!stations.to_string().contains("Spare"), "{stations}");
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
    let (b, driver) = chromium(dir.path(), (1280, 1000)).await;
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
    drop(driver);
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
    let (b, driver) = chromium(dir.path(), (1400, 1000)).await;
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
    drop(driver);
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
    let (b, driver) = chromium(dir.path(), (1400, 1000)).await;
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
    drop(driver);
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
    let (b, driver) = chromium(dir.path(), (1400, 1000)).await;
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
    drop(driver);
}

/// A Log out clicked while a page is still loading leaves the login form: the page's reads
/// that answer after it are dropped. CI failed on this race once (the overview, answered just
/// before the log-out, drew over the form). Here every read's answer is handed to the page
/// 1 s late, so the race happens every time.
#[tokio::test(flavor = "multi_thread")]
async fn a_log_out_while_a_page_loads_leaves_the_login_form_in_chromium() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("a.db");
    let admin = token(&db, "ada", "admin");
    let s = Server::start(&db, &["--no-demo"]);
    let (b, driver) = chromium(dir.path(), (1400, 1000)).await;
    let base = s.base.clone();
    login(&b, &base, &admin).await;
    b.goto(&format!("{base}/#/audit")).await.unwrap();
    wait_for(&b, "#alist", 20).await;
    b.execute(
        "window.__held = 0; const real = window.fetch; window.fetch = (u, o) => { if (o && o.method && o.method !== 'GET') return real(u, o); window.__held += 1; return real(u, o).then((r) => new Promise((done) => setTimeout(() => { window.__held -= 1; done(r); }, 1000))); };",
        vec![],
    )
    .await
    .unwrap();
    b.execute("location.hash = '#/'", vec![]).await.unwrap();
    poll_js(
        &b,
        "return window.__held > 0",
        10,
        "the overview asked nothing",
    )
    .await;
    click(&b, "#logout").await;
    wait_for(&b, "#token", 10).await;
    // From the form on: did anything of the overview appear, even for a moment?
    b.execute(
        "window.__drew = false; new MutationObserver(() => { if (document.getElementById('next')) window.__drew = true; }).observe(document.body, { childList: true, subtree: true });",
        vec![],
    )
    .await
    .unwrap();
    poll_js(
        &b,
        "return window.__held === 0",
        20,
        "the held answers never came",
    )
    .await;
    // Past the last held answer, and a moment for whatever it would draw.
    b.execute_async("setTimeout(arguments[0], 300)", vec![])
        .await
        .unwrap();
    let page: Value = b
        .execute(
            "return [!!document.getElementById('token'), window.__drew, !!document.getElementById('logout'), document.getElementById('main').innerText.includes('session has ended')]",
            vec![],
        )
        .await
        .unwrap();
    // The old page drew the overview over the form, then met a 401 and drew the form again
    // with "Your session has ended".
    assert_eq!(
        page,
        json!([true, false, false, false]),
        "form, overview drawn, logout, session ended"
    );
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    drop(driver);
}
