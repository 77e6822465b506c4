//! The operator's console (issue 24): alarms, the schedule, housekeeping, a viewer's walk.
use super::*;

/// The operator's console in Chromium: housekeeping frames out of limits raise alarms that
/// the Overview opens with; the operator acknowledges one; the Housekeeping page plots the
/// battery against UTC with a hover readout and a drag zoom; the Overview's schedule is sorted
/// by AOS with a polar plot of the chosen pass. A viewer sees the same alarms but no button.
#[tokio::test(flavor = "multi_thread")]
async fn console_walk_alarms_housekeeping_schedule() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("c.db");
    let (s, admin) = Server::start_demo(&db);
    let viewer = token(&db, "vera", "viewer");
    let operator = token(&db, "oleg", "operator");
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
    let hk_file = dir.path().join("housekeeping.txt");
    std::fs::write(&hk_file, lines).unwrap();
    let (b, driver) = chromium(dir.path(), (1280, 1400)).await;
    let base = s.base.clone();

    console_operator_uploads_and_acknowledges(&b, &base, &operator, &hk_file).await;
    let acked = get_json(&c, &s, &admin, "/api/v1/alarms?state=acknowledged").await;
    assert_eq!(acked["items"][0]["severity"], "warning", "{acked}");
    assert_eq!(acked["items"][0]["acked_by"], "oleg", "{acked}");
    console_schedule_sorted_with_a_track(&b).await;
    console_housekeeping_hover_and_zoom(&b, &base).await;
    console_no_stale_page_and_error_hooks(&b).await;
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
    console_viewer_walk(&b, &base, &viewer).await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    drop(driver);
}

/// The console walk's operator: uploads the housekeeping beacons from the Upload page as AX.25
/// hex lines, sees the critical alarm first and then the warning on the Overview, and
/// acknowledges the warning.
async fn console_operator_uploads_and_acknowledges(
    b: &fantoccini::Client,
    base: &str,
    operator: &str,
    hk_file: &std::path::Path,
) {
    // The operator uploads the beacons from the Upload page as AX.25 hex lines...
    login(b, base, operator).await;
    b.goto(&format!("{base}/#/upload?satellite=1"))
        .await
        .unwrap();
    wait_for(b, "#sat option[value='1']:checked", 20).await;
    b.execute("document.getElementById('fmt').value = 'ax25-hex'", vec![])
        .await
        .unwrap();
    wait_for(b, "#file", 20)
        .await
        .send_keys(hk_file.to_str().unwrap())
        .await
        .unwrap();
    click(b, "#up button").await;
    wait_text(b, "#up-done", "Filed under", 30).await;
    // ... sees a critical alarm first, then the warning, on the Overview, and acknowledges
    // the warning.
    b.goto(&format!("{base}/#/")).await.unwrap();
    let rows = poll_js(
        b,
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
        b,
        "return document.querySelectorAll('#open-alarms tr.alarm').length === 1",
        20,
        "the acknowledged alarm left the list",
    )
    .await;
}

/// The Overview's schedule: sorted by AOS, a polar plot of the first pass with its track.
async fn console_schedule_sorted_with_a_track(b: &fantoccini::Client) {
    // The schedule: sorted by AOS, a polar plot of the first pass with its track.
    let aos = poll_js(
        b,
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
        b,
        "const p = document.querySelector('#polar polyline.polar-track'); return p ? p.getAttribute('points').split(' ').length : 0",
        20,
        "no polar track",
    )
    .await;
    assert!(track.as_u64().unwrap() > 5, "{track}");
}

/// Housekeeping: the battery against UTC; hover reads a value, a drag zooms; the limits table
/// shows the defaults.
async fn console_housekeeping_hover_and_zoom(b: &fantoccini::Client, base: &str) {
    use fantoccini::actions::{InputSource, MouseActions, PointerAction};
    // Housekeeping: the battery against UTC; hover reads a value, a drag zooms.
    b.goto(&format!("{base}/#/housekeeping/1")).await.unwrap();
    let x = poll_js(
        b,
        "const c = window.__magopsPlots.charts.find(c => c.id === 'hk_mV' && c.el.isConnected); return c ? c.u.data[0].length : 0",
        30,
        "no battery chart",
    )
    .await;
    assert_eq!(x, json!(8));
    let (over, w) = plot_area(b, "hk_mV").await;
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
        b,
        "const v = [...document.querySelectorAll('#plot-hk_mV .u-legend .u-value')].map(e => e.textContent); return v.length > 1 && v[1].endsWith(' mV') ? v : null",
        20,
        "no readout on hover",
    )
    .await;
    assert_eq!(readout[0].as_str().unwrap().len(), 12, "{readout}");
    let whole = x_scale(b, "hk_mV").await;
    drag_to_zoom(b, "hk_mV", over, w, &whole).await;
    // The limits, as the admin edits them: the defaults until saved.
    poll_js(
        b,
        "return [...document.querySelectorAll('#hk-limit-table input[name=field]')].some(i => i.value === 'battery_voltage_mV')",
        10,
        "the limits table shows the defaults",
    )
    .await;
}

/// A page still loading never draws over the next; the error hooks see what a console would.
async fn console_no_stale_page_and_error_hooks(b: &fantoccini::Client) {
    // A page still loading when the reader goes on never draws over the next one (the old
    // router let the pass page, answered last, replace the audit the reader had gone to).
    b.execute(
        "location.hash = '#/pass/1'; setTimeout(() => { location.hash = '#/audit'; }, 0)",
        vec![],
    )
    .await
    .unwrap();
    wait_for(b, "#alist", 30).await;
    poll_js(
        b,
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
        b,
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
}

/// The viewer's walk: every page reads, none offers to change anything.
async fn console_viewer_walk(b: &fantoccini::Client, base: &str, viewer: &str) {
    // The viewer's walk: every page reads, none offers to change anything.
    login(b, base, viewer).await;
    wait_for(b, "#open-alarms tr.alarm.critical", 30).await;
    for (page, shown, absent) in [
        ("#/", "#open-alarms tr.alarm", "#open-alarms button.ack"),
        ("#/alarms", "tr.alarm", "button.ack"),
        (
            "#/housekeeping/1",
            "#hk-limit-table",
            "#hk-limit-table input:not([disabled]), button.hk-del",
        ),
        ("#/pass/1", "#plots", "#rerun"),
        (
            "#/satellite/1",
            "#tles",
            ".tle-del, #tle-add, #se-del, #sat-upload",
        ),
        (
            "#/uplinks",
            "section",
            "#mk, #approve, #sent, #cancel, #transmit",
        ),
        ("#/audit", "#alist", "#main form:not(#af)"),
    ] {
        b.goto(&format!("{base}/{page}")).await.unwrap();
        wait_for(b, shown, 30).await;
        let found: Value = b
            .execute(
                &format!("return document.querySelectorAll({absent:?}).length"),
                vec![],
            )
            .await
            .unwrap();
        assert_eq!(found, json!(0), "{page}: a viewer is offered {absent}");
    }
    let nav: Value = b
        .execute(
            "return [...document.querySelectorAll('nav [data-role]')].filter(a => !a.hidden).map(a => a.textContent)",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(nav, json!([]), "operator links shown to a viewer");
}
