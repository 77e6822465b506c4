//! The run's plots in the browser: hover, zoom, the shared cursor, every width.
use super::*;

/// The run page's plots in Chromium, drawn by uPlot in the browser: canvases (no SVG), a
/// hover readout shared by every chart at one instant, a drag that zooms every chart, a
/// double-click that resets them, the UTC axis and its seconds-from-start toggle, widths that
/// follow the window; and the raw telemetry of a pass that has no run.
#[tokio::test(flavor = "multi_thread")]
async fn plots_in_chromium() {
    use fantoccini::actions::{InputSource, MouseActions, PointerAction};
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
    let (b, driver) = chromium(dir.path(), (1600, 1400)).await;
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
    let zoomed = drag_to_zoom(&b, "field_components", over.clone(), w, &whole).await;
    let span = whole[3] - whole[2];
    assert!(zoomed[1] - zoomed[0] < 0.6 * span, "{zoomed:?}");
    let other = x_scale(&b, "angular_velocity").await;
    assert!(
        (other[0] - zoomed[0]).abs() < 0.01 * span && (other[1] - zoomed[1]).abs() < 0.01 * span,
        "the zoom is not shared: {other:?} vs {zoomed:?}"
    );

    seconds_axis_and_reset(&b, &whole, &zoomed).await;
    charts_follow_the_window(&b).await;

    raw_view_of_a_pass_without_a_run(&b, &base, bare, samples).await;
    let errors: Value = b.execute("return window.__errors", vec![]).await.unwrap();
    assert_eq!(errors, json!([]), "console errors");
    b.close().await.unwrap();
    drop(driver);
}

/// Seconds from the pass start on request (the same window, on the other axis), then a
/// double-click resets every chart to the whole pass. `whole` and `zoomed` are the x scale
/// before and after the drag.
async fn seconds_axis_and_reset(b: &fantoccini::Client, whole: &[f64], zoomed: &[f64]) {
    use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
    wait_for(b, "#t-rel", 10).await.click().await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let r = x_scale(b, "field_components").await;
        if r[2].abs() < 1.0 && (r[0] - (zoomed[0] - whole[2])).abs() < 1.0 {
            break;
        }
        assert!(Instant::now() < deadline, "no seconds axis: {r:?}");
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
    wait_for(b, "#t-utc", 10).await.click().await.unwrap();

    // A double-click resets every chart to the whole pass.
    let (over, _) = plot_area(b, "field_components").await;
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
            let r = x_scale(b, id).await;
            if (r[0] - r[2]).abs() < 1e-3 && (r[1] - r[3]).abs() < 1e-3 && r[2] > 1e9 {
                break;
            }
            assert!(Instant::now() < deadline, "{id}: not reset: {r:?}");
            tokio::time::sleep(Duration::from_millis(150)).await;
        }
    }
}

/// Narrower windows: every chart follows its column and fits it (screenshots at 1 280 and
/// 800 px with `MAGOPS_SCREENSHOTS`).
async fn charts_follow_the_window(b: &fantoccini::Client) {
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
    let wide = x_scale(b, "field_components").await[4];
    for (width, name) in [(1280, "plots-1280.png"), (800, "plots-0800.png")] {
        b.set_window_size(width, 1400).await.unwrap();
        let fits = poll_js(
            b,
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
    let narrow = x_scale(b, "field_components").await[4];
    assert!(narrow < wide, "{narrow} vs {wide}");
    b.set_window_size(1600, 1400).await.unwrap();
}

/// A pass without a run: its telemetry as received, drawn at once, every sample's |B|.
async fn raw_view_of_a_pass_without_a_run(
    b: &fantoccini::Client,
    base: &str,
    bare: i64,
    samples: u64,
) {
    b.goto(&format!("{base}/#/pass/{bare}")).await.unwrap();
    poll_js(
        b,
        "return document.querySelector('#raw[open] #plot-raw_field_magnitude .uplot canvas') && document.querySelector('#plot-raw_field_components .uplot canvas') && document.querySelector('#plot-raw_gyro .uplot canvas')",
        30,
        "no raw telemetry plot for a pass without a run",
    )
    .await;
    let raw = x_scale(b, "raw_field_magnitude").await;
    let n: Value = b
        .execute(
            "return window.__magopsPlots.charts.find(c => c.id === 'raw_field_magnitude' && c.el.isConnected).u.data[1].filter(v => v > 0).length",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(n.as_u64(), Some(samples), "every sample's |B|");
    assert!(raw[3] - raw[2] > 250.0, "{raw:?}");
}
