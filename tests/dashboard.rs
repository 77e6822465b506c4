//! The dashboard: its files and plots over HTTP, then the real thing in Debian's Chromium
//! (headless, through chromedriver): log in, upload a pass, wait for its run, see the plots,
//! build and approve an uplink as two users, and no console error.
mod common;
use common::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

#[path = "dashboard/console.rs"]
mod console;
#[path = "dashboard/integrations.rs"]
mod integrations;
#[path = "dashboard/mistakes.rs"]
mod mistakes;
#[path = "dashboard/plots.rs"]
mod plots;
#[path = "dashboard/served.rs"]
mod served;
#[path = "dashboard/walkthrough.rs"]
mod walkthrough;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A chromedriver process and the Chromium it started, in a process group of their own: killed
/// when dropped, so that a test that fails (panics) leaves no browser running either.
struct Driver(std::process::Child);

impl Drop for Driver {
    fn drop(&mut self) {
        // The whole group: chromedriver's Chromium and its helpers outlive a killed chromedriver.
        let _ = std::process::Command::new("kill")
            .args(["-KILL", "--", &format!("-{}", self.0.id())])
            .status();
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// chromedriver on a free port and a headless Chromium of `size` through it, with its profile
/// in `dir`.
async fn chromium(dir: &std::path::Path, size: (u32, u32)) -> (fantoccini::Client, Driver) {
    use std::os::unix::process::CommandExt;
    let port = free_port();
    let driver = std::process::Command::new(
        std::env::var("CHROMEDRIVER").unwrap_or_else(|_| "chromedriver".into()),
    )
    .arg(format!("--port={port}"))
    .process_group(0)
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::null())
    .spawn()
    .expect("chromedriver (apt-get install chromium chromium-driver)");
    let driver = Driver(driver);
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

/// Drags across the middle 40 % of chart `id` (its plot area `over`, `w` pixels wide) and waits
/// until its x scale is inside the middle of `whole` (its [`x_scale`] before): the zoomed scale.
async fn drag_to_zoom(
    b: &fantoccini::Client,
    id: &str,
    over: fantoccini::elements::Element,
    w: f64,
    whole: &[f64],
) -> Vec<f64> {
    use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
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
        let z = x_scale(b, id).await;
        if z[0] > whole[2] + 0.1 * span && z[1] < whole[3] - 0.1 * span {
            return z;
        }
        assert!(
            Instant::now() < deadline,
            "the drag did not zoom {id}: {z:?} of {whole:?}"
        );
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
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
