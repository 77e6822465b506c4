// MagOps dashboard: plain JavaScript, no build step, everything served by MagOps itself.
"use strict";
// Errors are kept for the browser tests (and shown in the console as usual).
window.__errors = [];
window.addEventListener("error", (e) => window.__errors.push(String(e.message)));
window.addEventListener("unhandledrejection", (e) => window.__errors.push(String(e.reason)));
const main = document.getElementById("main");
// What the server says about the caller and itself (GET /api/v1/meta): the caller, its role's
// permissions, the roles in order, the plot names, the default run options. No copies here.
let me = null, meta = null;
const can = (role) => Boolean(me && meta && meta.acts_as.includes(role));
async function loadMeta() { meta = await api("/meta"); me = meta.me; }
const esc = (s) => String(s ?? "").replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
const fmt = (x, d = 1) => (x === null || x === undefined ? "—" : Array.isArray(x) ? "[" + x.map((v) => fmt(v, d)).join(", ") + "]" : Number(x).toFixed(d));

async function api(path, opts = {}) {
  const r = await fetch("/api/v1" + path, { credentials: "same-origin", ...opts });
  const ct = r.headers.get("content-type") || "";
  const body = ct.includes("json") ? await r.json() : await r.text();
  if (!r.ok) throw Object.assign(new Error(body.detail || body.title || String(body)), { status: r.status, problem: body });
  return body;
}
// Lists answer {"items": [...], "next": "/api/v1/...?cursor=…" | null}, newest first.
const items = async (path) => (await api(path)).items;
const nextPage = (next) => api(next.replace(/^\/api\/v1/, ""));
const post = (path, json) => api(path, { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(json ?? {}) });
const patch = (path, json) => api(path, { method: "PATCH", headers: { "content-type": "application/json" }, body: JSON.stringify(json) });
const del = (path) => api(path, { method: "DELETE" });
// A list answer: an array, or a page of one (`items`).
const listOf = (x) => (Array.isArray(x) ? x : (x && x.items) || []);
const ageDays = (t) => (Date.now() - Date.parse(t)) / 86400e3;

function show(html) { main.innerHTML = html; main.focus(); }
function problem(e) {
  const reasons = e.problem && e.problem.reasons && e.problem.reasons.length ? `<ul class="reasons">${e.problem.reasons.map((r) => `<li>${esc(r)}</li>`).join("")}</ul>` : "";
  return `<div class="error" role="alert"><p>${esc(e.message)}${e.problem && e.problem.row ? " (row " + e.problem.row + ")" : ""}${e.problem && e.problem.field ? " [" + esc(e.problem.field) + "]" : ""}</p>${reasons}</div>`;
}

// A modal question before an act that cannot be taken back (a transmission, a removal):
// a <dialog>, so that it is focus-trapped, closes on Escape and is read out as a dialog.
// Resolves true only on the confirm button.
function confirmDialog(question, yes) {
  return new Promise((resolve) => {
    const d = document.createElement("dialog");
    d.id = "confirm";
    d.setAttribute("aria-labelledby", "confirm-q");
    d.innerHTML = `<p id="confirm-q">${esc(question)}</p><form method="dialog" class="row"><button value="no" id="confirm-no">Cancel</button><button value="yes" id="confirm-ok">${esc(yes)}</button></form>`;
    d.addEventListener("close", () => { d.remove(); resolve(d.returnValue === "yes"); });
    document.body.append(d);
    d.showModal();
    document.getElementById("confirm-no").focus();
  });
}

// Copies `text` to the clipboard, saying so in `status` (an aria-live element). Without the
// clipboard API (a page not served over https or localhost), selects `node` for Ctrl+C.
async function copyText(text, node, status) {
  try {
    // A browser may leave the promise pending while it asks for permission: 3 s at most.
    await Promise.race([navigator.clipboard.writeText(text), new Promise((_, no) => setTimeout(() => no(new Error("timeout")), 3000))]);
    status.textContent = "Copied.";
  } catch {
    const r = document.createRange();
    r.selectNodeContents(node);
    const sel = window.getSelection();
    sel.removeAllRanges();
    sel.addRange(r);
    status.textContent = "Selected: press Ctrl+C to copy.";
  }
}

// The run's consistency verdict, what an uplink would carry, and the readings set aside.
function consistencyHtml(res) {
  const c = res.consistency, u = res.uplink, o = res.outliers;
  if (!c || !u) return `<p class="warn" id="consistency">This run predates the consistency checks: rerun it before building an uplink.</p>`;
  const pairs = c.pairs.map((p) => `<tr><td>${esc(p.a)} → ${esc(p.b)}</td><td>${fmt(p.difference_nT, 0)}</td><td>${fmt(p.sigma_nT, 0)}</td><td class="${p.consistent ? "ok" : "bad"}">${fmt(p.max_z, 1)}σ</td></tr>`).join("");
  const refusals = u.refusals.length ? `<ul class="bad">${u.refusals.map((r) => `<li>${esc(r)}</li>`).join("")}</ul>` : `<p class="ok">An uplink may be built from this run.</p>`;
  const steps = (res.batch.bias_steps || []).map((s) => `<li>from ${esc(s.time_utc)}: ${fmt(s.delta_nT, 0)} ± ${fmt(s.delta_sigma_nT, 0)} nT</li>`).join("");
  return `<div id="consistency"><h3>Consistency: <span class="${c.verdict === "consistent" ? "ok" : "bad"}">${esc(c.verdict)}</span></h3>
    <table><tr><th>Pair</th><th>Difference [nT]</th><th>Combined σ [nT]</th><th>Worst axis</th></tr>${pairs}</table>
    <h3>For the uplink</h3><p>ΔB ${fmt(u.mag_bias_nT, 0)} ± ${fmt(u.mag_bias_sigma_nT, 1)} nT from <b>${esc(u.source)}</b></p>${refusals}
    ${steps ? `<h3>Bias steps</h3><ul>${steps}</ul>` : ""}
    ${o ? `<p>Outliers set aside: ${o.count} readings (calibration ${o.calibration} samples, batch ${o.batch}, filter ${o.filter})</p>` : ""}</div>`;
}

function loginPage(message) {
  show(`<section><h2>Log in</h2>${message ? `<p class="warn">${esc(message)}</p>` : ""}
    <form id="login" class="row"><label>API token <input id="token" type="password" autocomplete="current-password" size="50" required></label><button type="submit">Log in</button></form></section>`);
  document.getElementById("login").onsubmit = async (ev) => {
    ev.preventDefault();
    try { await post("/login", { token: document.getElementById("token").value.trim() }); await loadMeta(); renderWho(); route(); }
    catch (e) { loginPage(e.message); }
  };
  document.getElementById("token").focus();
}

function renderWho() {
  document.getElementById("who").innerHTML = me ? `${esc(me.name)} (${esc(me.role)}) <button id="logout">Log out</button>` : "";
  document.querySelectorAll("[data-role]").forEach((a) => { a.hidden = !can(a.dataset.role); });
  if (me) document.getElementById("logout").onclick = async () => { await api("/logout", { method: "POST" }); me = null; meta = null; renderWho(); loginPage(); };
}

function countdown(t) {
  const s = Math.round((Date.parse(t) - Date.now()) / 1000);
  if (s <= 0) return "in progress";
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return `${h}h ${String(m).padStart(2, "0")}m ${String(r).padStart(2, "0")}s`;
}

async function overview() {
  const [sats, stations] = await Promise.all([items("/satellites?limit=500"), items("/stations?limit=500")]);
  let html = `<section><h2>Satellites</h2><table><tr><th>Name</th><th>NORAD</th><th>Callsign</th><th>Gains</th></tr>`;
  for (const s of sats) html += `<tr><td><a href="#/passes/${s.id}" title="all passes of ${esc(s.name)}">${esc(s.name)}</a></td><td>${esc(s.norad_id)}</td><td>${esc(s.callsign)}</td><td>${s.gains ? esc(JSON.stringify(s.gains)) : "—"}</td></tr>`;
  html += `</table></section><section><h2>Next passes</h2><table id="next"><tr><th>Satellite</th><th>Station</th><th>AOS (UTC)</th><th>Countdown</th><th>Max el</th><th>Duration</th></tr></table><p id="next-why" class="warn"></p></section>`;
  html += `<section><h2>Latest runs</h2><table id="runs"><tr><th>Pass</th><th>Run</th><th>Status</th><th>Converged</th><th>ΔB [nT]</th><th>Δω [deg/s]</th><th>Residual [nT]</th></tr></table></section>`;
  show(html);
  const next = document.getElementById("next");
  nextPassesWhy(listOf(sats), listOf(stations));
  for (const s of sats) for (const st of stations) {
    api(`/satellites/${s.id}/predicted-passes?station=${st.id}&hours=24`).then((p) => {
      for (const q of p.passes.slice(0, 3)) next.insertAdjacentHTML("beforeend", `<tr><td>${esc(s.name)}</td><td>${esc(st.name)}</td><td>${esc(q.aos_utc)}</td><td data-aos="${esc(q.aos_utc)}">${countdown(q.aos_utc)}</td><td>${fmt(q.max_elevation_deg)}°</td><td>${fmt(q.duration_s / 60)} min</td></tr>`);
    }).catch(() => {});
  }
  const runs = document.getElementById("runs");
  for (const s of sats) {
    const passes = await items(`/satellites/${s.id}/passes?limit=10`);
    for (const p of passes) {
      if (!p.latest_run) { runs.insertAdjacentHTML("beforeend", `<tr><td><a href="#/pass/${p.id}">${p.id}</a></td><td>—</td><td class="dim">no run (${p.samples} samples)</td><td></td><td></td><td></td><td></td></tr>`); continue; }
      const r = await api(`/runs/${p.latest_run.id}`);
      const res = r.result || {};
      runs.insertAdjacentHTML("beforeend", `<tr><td><a href="#/pass/${p.id}">${p.id}</a> ${esc(p.start_utc)}</td><td>${r.id}</td><td class="${r.status === "succeeded" ? "ok" : r.status === "failed" ? "bad" : "warn"}">${esc(r.status)}</td>
        <td>${res.batch ? (res.batch.converged ? '<span class="ok">yes</span>' : '<span class="bad">no</span>') : res.mode === "calibration_only" ? '<span class="warn">calibration only</span>' : ""}</td><td>${res.batch ? fmt(res.batch.mag_bias_nT, 0) : res.calibration ? fmt(res.calibration.mag_bias_nT, 0) : ""}</td><td>${fmt(res.gyro_bias_dps, 3)}</td><td>${res.batch ? fmt(res.batch.residual_rms_nT) : ""}</td></tr>`);
    }
  }
}

// Why "Next passes" may be empty or wrong: no satellite, no station, a stale TLE, or no pass
// above any mask in the next 24 h.
async function nextPassesWhy(sats, stations) {
  const why = document.getElementById("next-why");
  const say = (t) => { why.insertAdjacentHTML("beforeend", `${why.innerHTML ? "<br>" : ""}${t}`); };
  if (!sats.length) return say(`No satellite yet: add one on the <a href="#/mission">Mission</a> page.`);
  if (!stations.length) return say(`No ground station yet: add one, with its elevation mask, on the <a href="#/mission">Mission</a> page.`);
  let any = false;
  for (const s of sats) {
    const t = listOf(await api(`/satellites/${s.id}/tles`));
    if (!t.length) { say(`${esc(s.name)} has no TLE: add one on <a href="#/satellite/${s.id}">its page</a>.`); continue; }
    if (ageDays(t[0].epoch_utc) > 7) say(`The TLE of ${esc(s.name)} is ${fmt(ageDays(t[0].epoch_utc), 0)} days old: predictions drift; add a fresh one on <a href="#/satellite/${s.id}">its page</a>.`);
    for (const st of stations) {
      const p = await api(`/satellites/${s.id}/predicted-passes?station=${st.id}&hours=24`).catch(() => null);
      if (p && p.passes && p.passes.length) any = true;
    }
  }
  if (!any && !why.innerHTML) say("No pass above any station's elevation mask in the next 24 hours.");
}

async function passPage(id) {
  const [p, runs] = await Promise.all([api(`/passes/${id}`), items(`/passes/${id}/runs?limit=500`)]);
  const kinds = Object.entries(p.frames || {}).map(([k, n]) => `${n} ${esc(k)}`).join(", ");
  let html = `<section><h2>Pass ${p.id}</h2>${p.live_until ? `<p class="warn" id="live">Live: frames are coming in over SiDS (${kinds || "none yet"}); the pass closes at ${esc(p.live_until)} and is then reconstructed.</p>` : ""}<p>${esc(p.start_utc)} – ${esc(p.end_utc)} · ${p.samples} samples · ${esc(p.format)} · gyro ${p.has_gyro ? "yes" : "no"}${kinds ? " · frames: " + kinds : ""}</p>
    <p><a href="/api/v1/passes/${p.id}/telemetry?format=csv" download="pass-${p.id}.csv">Telemetry (CSV)</a> · <a href="/api/v1/passes/${p.id}/raw" download="pass-${p.id}-upload">Upload as received</a>${kinds ? ` · <a href="/api/v1/passes/${p.id}/frames">Frames (JSON)</a>` : ""}</p>
    <table><tr><th>Run</th><th>Status</th><th>Progress</th><th>Estimator</th><th>Created</th></tr>`;
  for (const r of runs) html += `<tr><td><a href="#/pass/${id}/run/${r.id}">${r.id}</a></td><td>${esc(r.status)}</td><td>${fmt(100 * r.progress, 0)} %</td><td>${esc(r.estimator_version)}</td><td>${esc(r.created_at)}</td></tr>`;
  html += `</table>`;
  if (can("operator")) html += `<h3>Rerun</h3><form id="rerun" class="row"><label><input type="checkbox" id="o-dipole" checked> residual dipole</label><label><input type="checkbox" id="o-inertia" checked> inertia</label><label><input type="checkbox" id="o-full" checked> 9-parameter calibration</label><button>Queue run</button></form><div id="rerun-msg"></div>`;
  if (runs.length > 1) html += `<h3>Compare</h3><form id="cmp" class="row"><label>Run A <select id="ca">${runs.map((r) => `<option>${r.id}</option>`).join("")}</select></label><label>Run B <select id="cb">${runs.map((r, i) => `<option ${i === 1 ? "selected" : ""}>${r.id}</option>`).join("")}</select></label><button>Compare</button></form><div id="cmp-out"></div>`;
  html += `</section><section><details id="raw" class="raw"><summary><h2>Telemetry as received</h2></summary><div class="plots" id="raw-plots"><p class="dim">loading the telemetry…</p></div></details></section><div id="run" data-pass="${p.id}"></div>`;
  telemetryOf = { id: null, p: null };
  show(html);
  // A live pass fills as frames come: look again every 5 s while it is on screen.
  if (p.live_until) setTimeout(() => { if (location.hash === `#/pass/${id}`) passPage(id); }, 5000);
  const rerun = document.getElementById("rerun");
  if (rerun) rerun.onsubmit = async (ev) => {
    ev.preventDefault();
    try { const r = await post(`/passes/${id}/runs`, { options: { estimate_residual_dipole: document.getElementById("o-dipole").checked, estimate_inertia: document.getElementById("o-inertia").checked, full_calibration: document.getElementById("o-full").checked, attitude_starts: meta.default_attitude_starts } }); location.hash = `#/pass/${id}/run/${r.id}`; }
    catch (e) { document.getElementById("rerun-msg").innerHTML = problem(e); }
  };
  const cmp = document.getElementById("cmp");
  if (cmp) cmp.onsubmit = async (ev) => {
    ev.preventDefault();
    try {
      const c = await api(`/runs/compare?a=${document.getElementById("ca").value}&b=${document.getElementById("cb").value}`);
      let t = `<table><tr><th>Estimate</th><th>A</th><th>B</th><th>B − A</th><th>σ</th><th>z</th></tr>`;
      for (const [k, v] of Object.entries(c.differences)) t += `<tr><td>${esc(k)}</td><td>${fmt(v.a, 3)}</td><td>${fmt(v.b, 3)}</td><td>${fmt(v.difference ?? v.rms, 3)}</td><td>${fmt(v.sigma, 3)}</td><td>${fmt(v.z, 2)}</td></tr>`;
      document.getElementById("cmp-out").innerHTML = t + "</table>";
    } catch (e) { document.getElementById("cmp-out").innerHTML = problem(e); }
  };
  const latest = runs.find((r) => r.status === "succeeded");
  rawTelemetryView(p, !latest);
  const chosen = location.hash.split("/run/")[1] || (latest && latest.id) || (runs[0] && runs[0].id);
  if (chosen) runView(id, chosen);
}

async function runView(passId, runId) {
  const box = document.getElementById("run");
  const r = await api(`/runs/${runId}`);
  if (r.status !== "succeeded") {
    box.innerHTML = `<section><h2>Run ${r.id}: ${esc(r.status)} ${r.error ? `<span class="bad">${esc(r.error)}</span>` : ""}</h2><p>${fmt(100 * r.progress, 0)} %</p></section>`;
    if (r.status === "queued" || r.status === "running") setTimeout(() => { if (location.hash.startsWith(`#/pass/${passId}`)) runView(passId, runId); }, 1000);
    return;
  }
  const res = r.result, b = res.batch;
  const un = Object.entries(res.unobservable || {}).map(([k, v]) => `<li>${esc(k)}: ${esc(v)}</li>`).join("");
  if (res.mode === "calibration_only") return calibrationOnlyView(box, r, un);
  box.innerHTML = `<section><h2>Run ${r.id}</h2><table>
    <tr><th>Calibration ΔB</th><td>${fmt(res.calibration.mag_bias_nT, 0)} ± ${fmt(res.calibration.mag_bias_sigma_nT, 0)} nT</td><th>residual</th><td>${fmt(res.calibration.residual_rms_nT)} nT</td></tr>
    <tr><th>Batch ΔB</th><td>${fmt(b.mag_bias_nT, 0)} ± ${fmt(b.mag_bias_sigma_nT, 0)} nT</td><th>converged</th><td>${b.converged ? '<span class="ok">yes</span>' : '<span class="bad">no</span>'} (${esc(b.termination)}, ${b.iterations} it.)</td></tr>
    <tr><th>Attitude σ</th><td>${fmt(b.attitude_sigma_deg, 3)}°</td><th>residual</th><td>${fmt(b.residual_rms_nT)} nT</td></tr>
    <tr><th>Gyro bias Δω</th><td>${fmt(res.gyro_bias_dps, 3)} ± ${fmt(res.gyro_bias_sigma_dps, 3)} deg/s</td><th>EKF final ΔB</th><td>${fmt(res.ekf.final_mag_bias_nT, 0)} ± ${fmt(res.ekf.final_mag_bias_sigma_nT, 0)} nT</td></tr>
    ${b.coupling_nT_per_Am2 ? `<tr><th>Torquer coupling C</th><td colspan="3">${b.coupling_nT_per_Am2.map((row, i) => `${fmt(row, 0)} ± ${fmt(b.coupling_sigma_nT_per_Am2[i], 0)}`).join(" ")} nT/(A·m²)</td></tr>` : ""}
    <tr><th>Estimated</th><td colspan="3">${esc(b.estimated.join(", "))}</td></tr></table>
    <p id="exports">Downloads: <a href="/api/v1/runs/${r.id}/series?format=csv" download="run-${r.id}-series.csv">Series (CSV)</a> · <a href="/api/v1/runs/${r.id}/attitude.aem" download="run-${r.id}-attitude.aem">Attitude (CCSDS AEM)</a> · <a href="/api/v1/runs/${r.id}/result.json" download="run-${r.id}-result.json">Result (JSON)</a></p>${consistencyHtml(res)}${un ? `<h3>Not observable</h3><ul>${un}</ul>` : ""}
    <p id="svg-links" class="dim">SVG for reports: ${meta.plots.map((p) => `<a href="/api/v1/runs/${r.id}/plots/${p}.svg" download="run-${r.id}-${p}.svg">${p.replace(/_/g, " ")}</a>`).join(" · ")}</p></section>
    <section><h2>Plots of run ${r.id}</h2><div class="plots" id="plots"><p class="dim">loading the series…</p></div></section>`;
  drawRunPlots(passId, r);
}

// A calibration-only run: the pass could not give the attitude (the reason in numbers), so the
// bias of the scalar calibration is what it has, and the field magnitude is its one plot.
function calibrationOnlyView(box, r, un) {
  const res = r.result, c = res.calibration, u = res.uplink;
  const scale = c.scale_applied && c.full ? `<tr><th>Scale D (applied)</th><td colspan="3">${c.full.scale_matrix.map((row) => fmt(row, 4)).join(" ")}</td></tr>` : "";
  box.innerHTML = `<section><h2>Run ${r.id}: calibration only</h2>
    <p class="warn" id="calonly">The attitude is not observable from this pass: ${esc(res.unobservable.attitude || "")}</p><table>
    <tr><th>Calibration ΔB</th><td>${fmt(c.mag_bias_nT, 0)} ± ${fmt(c.mag_bias_sigma_nT, 0)} nT</td><th>residual</th><td>${fmt(c.residual_rms_nT)} nT</td></tr>${scale}
    <tr><th>Uplink ΔB (${esc(u.source)})</th><td colspan="3">${fmt(u.mag_bias_nT, 0)} ± ${fmt(u.mag_bias_sigma_nT, 0)} nT</td></tr>
    <tr><th>Samples</th><td>${res.samples}</td><th>outliers</th><td>${res.outliers.count}</td></tr></table>
    <p id="exports">Downloads: <a href="/api/v1/runs/${r.id}/result.json" download="run-${r.id}-result.json">Result (JSON)</a></p>${un ? `<h3>Not observable</h3><ul>${un}</ul>` : ""}</section>
    <section><h2>Plots of run ${r.id}</h2><div class="plots" id="plots"><p class="dim">loading the series…</p></div></section>`;
  drawRunPlots(box.dataset.pass, r);
}

// The plots (web/plots.js, a module that announces itself with `magops-plots` once loaded):
// the run's series and the pass's telemetry, drawn in the browser with uPlot.
const plotsModule = () => (window.magopsPlots ? Promise.resolve(window.magopsPlots) : new Promise((ok) => window.addEventListener("magops-plots", () => ok(window.magopsPlots), { once: true })));
// One fetch of a pass's telemetry per visit of its page (the raw view and the run share it).
let telemetryOf = { id: null, p: null };
function passTelemetry(passId) {
  if (telemetryOf.id !== passId || !telemetryOf.p) telemetryOf = { id: passId, p: api(`/passes/${passId}/telemetry`) };
  return telemetryOf.p;
}
function drawRunPlots(passId, r) {
  const fail = (e) => { const el = document.getElementById("plots"); if (el) el.innerHTML = problem(e); };
  Promise.all([plotsModule(), api(`/runs/${r.id}/series`), passTelemetry(passId), api(`/passes/${passId}`)])
    .then(([P, series, telemetry, pass]) => { const el = document.getElementById("plots"); if (el) P.run(el, { series, telemetry, result: r.result, startUtc: pass.start_utc }); })
    .catch(fail);
}
// Every pass's telemetry as received, run or no run: |B|, its components, the gyro. Open when
// there is no succeeded run to look at; drawn when opened.
function rawTelemetryView(p, open) {
  const d = document.getElementById("raw");
  if (!d) return;
  d.open = open;
  const draw = () => {
    if (d.dataset.drawn) return;
    d.dataset.drawn = "1";
    Promise.all([plotsModule(), passTelemetry(String(p.id))])
      .then(([P, telemetry]) => { const el = document.getElementById("raw-plots"); if (el) P.pass(el, { telemetry, startUtc: p.start_utc }); })
      .catch((e) => { const el = document.getElementById("raw-plots"); if (el) el.innerHTML = problem(e); });
  };
  d.addEventListener("toggle", () => { if (d.open) draw(); });
  if (open) draw();
}

// A satellite's passes, newest first, a page at a time ("More" follows the `next` link),
// filtered by station and start time.
async function passList(satId) {
  const [s, stations] = await Promise.all([api(`/satellites/${satId}`), items("/stations?limit=500")]);
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  show(`<section><h2>Passes of ${esc(s.name)}</h2><form id="pf" class="row">
    <label>Station <select id="pf-station"><option value="">any</option>${stations.map((st) => `<option value="${st.id}" ${q.get("station") === String(st.id) ? "selected" : ""}>${esc(st.name)}</option>`).join("")}</select></label>
    <label>From <input id="pf-from" placeholder="2026-01-01T00:00:00Z" value="${esc(q.get("from") || "")}"></label><label>To <input id="pf-to" value="${esc(q.get("to") || "")}"></label><button>Filter</button></form>
    <table id="plist"><tr><th>Pass</th><th>Start (UTC)</th><th>End (UTC)</th><th>Samples</th><th>Format</th><th>Station</th><th>Latest run</th></tr></table>
    <div class="row"><button id="more" hidden>More</button><span id="pcount" class="dim"></span></div><div id="perr"></div></section>`);
  document.getElementById("pf").onsubmit = (ev) => {
    ev.preventDefault();
    const f = new URLSearchParams();
    for (const k of ["station", "from", "to"]) { const v = document.getElementById(`pf-${k}`).value.trim(); if (v) f.set(k, v); }
    location.hash = `#/passes/${satId}?${f}`;
  };
  const t = document.getElementById("plist"), more = document.getElementById("more");
  let shown = 0;
  const add = (page) => {
    for (const p of page.items) t.insertAdjacentHTML("beforeend", `<tr><td><a href="#/pass/${p.id}">${p.id}</a></td><td>${esc(p.start_utc)}</td><td>${esc(p.end_utc)}</td><td>${p.samples}</td><td>${esc(p.format)}</td><td>${esc((stations.find((st) => st.id === p.station_id) || {}).name || "")}</td><td>${p.latest_run ? `<a href="#/pass/${p.id}/run/${p.latest_run.id}">${p.latest_run.id}</a> ${esc(p.latest_run.status)}` : "—"}</td></tr>`);
    shown += page.items.length;
    document.getElementById("pcount").textContent = `${shown} shown${page.next ? ", more after these" : ""}`;
    more.hidden = !page.next;
    more.onclick = async () => { try { add(await nextPage(page.next)); } catch (e) { document.getElementById("perr").innerHTML = problem(e); } };
  };
  if (!q.has("limit")) q.set("limit", "50");
  try { add(await api(`/satellites/${satId}/passes?${q}`)); } catch (e) { document.getElementById("perr").innerHTML = problem(e); }
}

async function upload() {
  const sats = await items("/satellites?limit=500");
  show(`<section><h2>Upload a pass</h2><form id="up" class="row">
    <label>Satellite <select id="sat">${sats.map((s) => `<option value="${s.id}">${esc(s.name)}</option>`).join("")}</select></label>
    <label>Format <select id="fmt"><option value="csv">CSV</option><option value="json">JSON</option><option value="ax25-hex">AX.25 hex lines</option><option value="kiss">KISS</option><option value="satnogs">SatNOGS</option></select></label>
    <label>File <input id="file" type="file"></label><button>Upload</button></form>
    <div class="drop" id="drop" tabindex="0">or drop a file here</div><div id="up-out" aria-live="polite"></div></section>`);
  let dropped = null;
  const drop = document.getElementById("drop");
  drop.ondragover = (e) => { e.preventDefault(); drop.classList.add("over"); };
  drop.ondragleave = () => drop.classList.remove("over");
  drop.ondrop = (e) => { e.preventDefault(); drop.classList.remove("over"); dropped = e.dataTransfer.files[0]; drop.textContent = dropped ? dropped.name : "or drop a file here"; };
  document.getElementById("up").onsubmit = async (ev) => {
    ev.preventDefault();
    const file = dropped || document.getElementById("file").files[0];
    const out = document.getElementById("up-out");
    if (!file) { out.innerHTML = '<p class="error">choose a file</p>'; return; }
    const fmtv = document.getElementById("fmt").value;
    const ct = fmtv === "csv" ? "text/csv" : fmtv === "json" ? "application/json" : "application/octet-stream";
    const q = ct === "application/octet-stream" ? `?format=${fmtv}` : "";
    try {
      const r = await api(`/satellites/${document.getElementById("sat").value}/passes${q}`, { method: "POST", headers: { "content-type": ct }, body: await file.arrayBuffer() });
      let html = `<p class="ok">Pass <a href="#/pass/${r.id}">${r.id}</a>: ${r.samples} samples${r.run_id ? `, run ${r.run_id} queued` : ""}.</p>${r.warnings.map((w) => `<p class="warn">${esc(w)}</p>`).join("")}`;
      if (r.frames.length) html += `<table><tr><th>Frame</th><th>Kind</th><th>Note</th></tr>${r.frames.map((f) => `<tr><td>${f.index}</td><td class="${f.kind === "error" ? "bad" : f.kind === "all_zero_sensors" ? "warn" : "ok"}">${esc(f.kind)}</td><td>${esc(f.error || "")}</td></tr>`).join("")}</table>`;
      out.innerHTML = html;
    } catch (e) { out.innerHTML = problem(e); }
  };
}

async function uplinks() {
  const sats = await items("/satellites?limit=500");
  let html = `<section><h2>Uplink packages</h2>`;
  if (can("operator")) html += `<form id="mk" class="row"><label>Satellite <select id="usat">${sats.map((s) => `<option value="${s.id}">${esc(s.name)}</option>`).join("")}</select></label>
      <label>Run <select id="urun" required></select></label><label>Bias from multi-pass calibration (id, optional) <input id="ucal" type="number" min="1" size="6"></label><label>k_ω [A·m²·s/T] <input id="ukw" type="number" step="any" placeholder="proposed"></label><label>k_a [A·m²/T] <input id="uka" type="number" step="any" placeholder="proposed"></label><button>Build draft</button></form><div id="mk-out" aria-live="polite"></div>`;
  html += `<div id="list"></div></section><div id="detail"></div>`;
  show(html);
  const mk = document.getElementById("mk");
  // The run is picked from the satellite's succeeded runs, newest first, with its verdict.
  const fillRuns = async () => {
    const sel = document.getElementById("urun");
    const sat = document.getElementById("usat").value;
    const passes = listOf(await api(`/satellites/${sat}/passes`));
    sel.innerHTML = passes.filter((p) => p.latest_run && p.latest_run.status === "succeeded").map((p) => `<option value="${p.latest_run.id}">run ${p.latest_run.id} · pass ${p.id} · ${esc(p.start_utc)}</option>`).join("") || `<option value="" disabled>no succeeded run</option>`;
  };
  if (mk) { document.getElementById("usat").onchange = fillRuns; await fillRuns(); }
  if (mk) mk.onsubmit = async (ev) => {
    ev.preventDefault();
    const body = { run_id: Number(document.getElementById("urun").value) };
    const cal = document.getElementById("ucal").value;
    if (cal !== "") body.calibration_id = Number(cal);
    const kw = document.getElementById("ukw").value, ka = document.getElementById("uka").value;
    if (kw !== "" || ka !== "") { body.k_omega = Number(kw); body.k_a = Number(ka); }
    document.getElementById("mk-out").innerHTML = '<p class="dim">building (the gain design takes a few seconds)…</p>';
    try { const u = await post(`/satellites/${document.getElementById("usat").value}/uplinks`, body); document.getElementById("mk-out").innerHTML = ""; location.hash = `#/uplinks/${u.id}`; }
    catch (e) { document.getElementById("mk-out").innerHTML = problem(e); }
  };
  let rows = "";
  for (const s of sats) for (const u of await items(`/satellites/${s.id}/uplinks?limit=100`)) rows += `<tr><td><a href="#/uplinks/${u.id}">${u.id}</a></td><td>${esc(s.name)}</td><td>${u.sequence}</td><td>${esc(u.state)}</td><td>${esc(u.created_by)}</td><td>${esc(u.approved_by || "")}</td></tr>`;
  document.getElementById("list").innerHTML = `<table><tr><th>Id</th><th>Satellite</th><th>Seq</th><th>State</th><th>Author</th><th>Approver</th></tr>${rows}</table>`;
  const id = location.hash.split("/")[2];
  if (id) uplinkDetail(id);
}

async function uplinkDetail(id) {
  const u = await api(`/uplinks/${id}`);
  const f = u.fields;
  let html = `<section><h2>Uplink ${u.id} · sequence ${u.sequence} · <span class="${u.state === "approved" || u.state === "sent" ? "ok" : u.state === "cancelled" ? "bad" : "warn"}" id="state">${esc(u.state)}</span></h2>
    <table><tr><th>NORAD</th><td>${f.norad_id}</td><th>Valid</th><td>${esc(f.valid_from_utc)} – ${esc(f.valid_until_utc)}</td></tr>
    <tr><th>k_ω</th><td>${fmt(f.k_omega, 1)} A·m²·s/T</td><th>k_a</th><td>${fmt(f.k_a, 2)} A·m²/T</td></tr>
    <tr><th>ΔB</th><td>${fmt(f.mag_bias_nT, 0)} nT</td><th>Δω</th><td>${fmt(f.gyro_bias_dps, 3)} deg/s</td></tr>
    <tr><th>From → to</th><td>${esc(u.source)} → ${esc(u.destination)}</td><th>Author / approver</th><td>${esc(u.created_by)} / ${esc(u.approved_by || "—")}</td></tr></table>
    <h3>Review</h3><div id="review"><p class="dim">loading the run, what is on board and the next pass…</p></div>
    ${u.design ? `<p class="dim">Proposed by the gain design: settles ${u.design.settled}/${u.design.starts} starts, reaches 10° in ${fmt(u.design.settle_time_s / 3600)} h, steady error ${fmt(u.design.steady_error_deg)}°, peak dipole ${fmt(u.design.peak_dipole_am2, 3)} A·m².</p>` : ""}
    <h3>Bytes</h3><p class="dim" id="bytes">${u.downloadable ? "Approved: operators download the transmit-ready bytes below (each download is audited)." : u.state === "approved" ? "Expired: past valid_until, the package can no longer be downloaded; build a new one." : "Transmit-ready bytes are given only once the package is approved, and only as an audited download."}</p><div class="row" id="actions">`;
  // The server says whether this caller's approval would be taken (two-person rule, role,
  // state, expiry): the button only then, the reason otherwise.
  if (u.may_approve) html += `<button id="approve">Approve</button>`;
  else if (u.state === "draft" && u.why_not) html += `<p class="warn" id="why-not">Not yours to approve: ${esc(u.why_not)}</p>`;
  if (u.downloadable && can("operator")) html += ["kiss", "ax25", "raw", "hex"].map((x) => `<a href="/api/v1/uplinks/${u.id}/download?format=${x}" download>Download ${x}</a>`).join(" ");
  // The TNC (`--tnc`) takes the same KISS frame as the download; the server answers 503 when
  // none is configured or it does not take the frame.
  if (u.downloadable && can("operator")) html += `<button id="transmit">Transmit to TNC</button>`;
  if (u.state === "approved" && can("operator")) html += `<button id="sent">Mark sent</button>`;
  if ((u.state === "draft" || u.state === "approved") && can("operator")) html += `<button id="cancel">Cancel</button>`;
  html += `</div><div id="act-out"></div><h3>Audit trail</h3><table id="trail"><tr><th>When</th><th>Who</th><th>Action</th><th>Detail</th></tr></table></section>`;
  document.getElementById("detail").innerHTML = html;
  review(u).catch((e) => { document.getElementById("review").innerHTML = problem(e); });
  items(`/audit?object=uplink/${u.id}&limit=500`).then((rows) => {
    const t = document.getElementById("trail");
    for (const a of rows.reverse()) t.insertAdjacentHTML("beforeend", `<tr><td>${esc(a.at)}</td><td>${esc(a.user || "system")}</td><td>${esc(a.action)}</td><td>${esc(a.detail || "")}</td></tr>`);
  }).catch(() => {});
  for (const a of ["approve", "sent", "cancel"]) {
    const b = document.getElementById(a);
    if (b) b.onclick = async () => { try { await post(`/uplinks/${u.id}/${a}`); uplinks(); } catch (e) { document.getElementById("act-out").innerHTML = problem(e); } };
  }  const tx = document.getElementById("transmit");
  if (tx) tx.onclick = () => transmit(u, tx);
}

// Hands an approved package to the TNC after a confirmation naming what goes where, and shows
// how many bytes the TNC took, or the server's reason (503 without a TNC, 409 if expired).
async function transmit(u, button) {
  const out = document.getElementById("act-out");
  if (!(await confirmDialog(`Transmit uplink ${u.id} (sequence ${u.sequence}, ${u.source} → ${u.destination}) to the TNC now? It goes on the air as soon as the TNC keys up.`, "Transmit"))) return;
  button.disabled = true;
  out.innerHTML = `<p class="dim">handing the frame to the TNC…</p>`;
  try {
    const r = await post(`/uplinks/${u.id}/transmit`);
    out.innerHTML = `<p class="ok" id="transmit-out" role="status">The TNC at ${esc(r.tnc)} accepted ${r.bytes_accepted} bytes (the KISS frame around ${r.ax25_bytes} bytes of AX.25, ${esc(r.source)} → ${esc(r.destination)}). Mark the package sent once it went up.</p>`;
  } catch (e) { out.innerHTML = problem(e); }
  finally { button.disabled = false; }
}

// What an approver signs: each value beside the one on board and the change, with its σ from
// the run (linked, with its consistency verdict), and the pass the package is meant for.
async function review(u) {
  const [run, onboard, stations] = await Promise.all([api(`/runs/${u.run_id}`), api(`/satellites/${u.satellite_id}/onboard`), api("/stations")]);
  const res = run.result || {}, up = res.uplink || {}, f = u.fields;
  const now = (listOf(onboard)[0] || {}).values || {};
  const row = (name, unit, value, board, sigma, d) => {
    const arr = (x) => (Array.isArray(x) ? x : [x]);
    const v = arr(value), b = board === undefined || board === null ? null : arr(board), sg = sigma === undefined || sigma === null ? null : arr(sigma);
    return v.map((x, i) => `<tr><th>${name}${v.length > 1 ? "xyz"[i] : ""}</th><td>${fmt(x, d)}</td><td>${b ? fmt(b[i], d) : "—"}</td><td>${b ? fmt(x - b[i], d) : "—"}</td><td>${sg ? "± " + fmt(sg[i], d) : "—"}</td><td>${unit}</td></tr>`).join("");
  };
  const passPage = run.pass_id ? `#/pass/${run.pass_id}/run/${run.id}` : `#/uplinks/${u.id}`;
  let html = `<p>From <a href="${passPage}">run ${run.id}</a>:</p>${consistencyHtml(res)}<table id="review-table"><tr><th></th><th>New</th><th>On board</th><th>Change</th><th>1σ</th><th></th></tr>`;
  html += row("k_ω", "A·m²·s/T", f.k_omega, now.k_omega, null, 1) + row("k_a", "A·m²/T", f.k_a, now.k_a, null, 2);
  html += row("ΔB", "nT", f.mag_bias_nT, now.mag_bias_nT, up.mag_bias_sigma_nT, 0) + row("Δω", "deg/s", f.gyro_bias_dps, now.gyro_bias_dps, res.gyro_bias_sigma_dps, 3);
  html += `</table>`;
  const figures = (d) => `settles ${d.settled}/${d.starts} starts, 10° in ${fmt(d.settle_time_s / 3600)} h, steady error ${fmt(d.steady_error_deg)}°, peak dipole ${fmt(d.peak_dipole_am2, 3)} A·m²`;
  if (u.design) html += `<p>Gain design: ${figures(u.design)}.</p>`;
  if (u.design && u.design.onboard) html += `<p id="design-onboard">The gains on board now (k_ω ${fmt(u.design.onboard.k_omega, 1)}, k_a ${fmt(u.design.onboard.k_a, 2)}) over the same starts: ${figures(u.design.onboard)}.</p>`;
  const station = listOf(stations).find((s) => s.callsign && s.callsign === u.source);
  if (station) {
    const p = await api(`/satellites/${u.satellite_id}/predicted-passes?station=${station.id}&hours=24`).catch(() => null);
    const next = p && p.passes && p.passes.find((q) => Date.parse(q.los_utc || q.aos_utc) > Date.now());
    html += next ? `<p id="meant-for">Meant for the next pass over ${esc(station.name)}: AOS ${esc(next.aos_utc)}, <span data-aos="${esc(next.aos_utc)}">${countdown(next.aos_utc)}</span> from now; the package is valid until ${esc(f.valid_until_utc)}.</p>` : `<p class="warn" id="meant-for">No pass over ${esc(station.name)} in the next 24 h.</p>`;
  } else html += `<p class="warn" id="meant-for">No station with the callsign ${esc(u.source)}.</p>`;
  document.getElementById("review").innerHTML = html;
}

// The audit log, newest first, a page at a time, filtered by actor, action, object and time.
async function audit() {
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  const field = (k, label, ph) => `<label>${label} <input id="af-${k}" placeholder="${ph}" value="${esc(q.get(k) || "")}"></label>`;
  show(`<section><h2>Audit trail</h2><form id="af" class="row">${field("actor", "Who", "user name")}${field("action", "Action", "uplink.approve")}${field("object", "Object", "uplink/3")}${field("from", "From", "2026-01-01T00:00:00Z")}${field("to", "To", "")}<button>Filter</button></form>
    <table id="alist"><tr><th>When</th><th>Who</th><th>Action</th><th>Object</th><th>Detail</th></tr></table>
    <div class="row"><button id="amore" hidden>More</button><span id="acount" class="dim"></span></div><div id="aerr"></div></section>`);
  document.getElementById("af").onsubmit = (ev) => {
    ev.preventDefault();
    const f = new URLSearchParams();
    for (const k of ["actor", "action", "object", "from", "to"]) { const v = document.getElementById(`af-${k}`).value.trim(); if (v) f.set(k, v); }
    location.hash = `#/audit?${f}`;
  };
  const t = document.getElementById("alist"), more = document.getElementById("amore");
  let shown = 0;
  const add = (page) => {
    for (const a of page.items) t.insertAdjacentHTML("beforeend", `<tr><td>${esc(a.at)}</td><td>${esc(a.user || "system")}</td><td>${esc(a.action)}</td><td>${esc(a.object)}</td><td>${esc(a.detail || "")}</td></tr>`);
    shown += page.items.length;
    document.getElementById("acount").textContent = `${shown} shown${page.next ? ", older entries after these" : ""}`;
    more.hidden = !page.next;
    more.onclick = async () => { try { add(await nextPage(page.next)); } catch (e) { document.getElementById("aerr").innerHTML = problem(e); } };
  };
  if (!q.has("limit")) q.set("limit", "100");
  try { add(await api(`/audit?${q}`)); } catch (e) { document.getElementById("aerr").innerHTML = problem(e); }
}

// The mission: stations, satellites and users, created, edited and deleted here.
async function mission() {
  const [sats, stations] = await Promise.all([api("/satellites"), api("/stations")]);
  let html = `<section><h2>Satellites</h2><table id="sats"><tr><th>Name</th><th>NORAD</th><th>Callsign</th><th>Gains on board</th></tr>`;
  for (const s of listOf(sats)) html += `<tr><td><a href="#/satellite/${s.id}">${esc(s.name)}</a></td><td>${esc(s.norad_id)}</td><td>${esc(s.callsign)}</td><td>${s.gains ? esc(JSON.stringify(s.gains)) : "—"}</td></tr>`;
  html += `</table>`;
  if (can("operator")) html += `<form id="new-sat" class="row"><label>Name <input id="ns-name" required></label><label>NORAD <input id="ns-norad" type="number" min="1" max="99999"></label><label>Callsign <input id="ns-call" size="9"></label><label>Magnetorquer limit [A·m²] <input id="ns-dip" type="number" step="any" value="0.2" required></label><label>Inertia diagonal [kg·m²] <input id="ns-inertia" value="0.0069 0.0069 0.0029" required></label><button type="submit">Add satellite</button> <button type="button" id="ns-preset">Add SiriusSat-2 preset</button></form><div id="ns-out"></div>`;
  html += `</section><section><h2>Ground stations</h2><table id="stations"><tr><th>Name</th><th>Lat [°]</th><th>Lon [°]</th><th>Alt [m]</th><th>Mask [°]</th><th>Callsign</th><th></th></tr>`;
  for (const st of listOf(stations)) html += `<tr data-id="${st.id}"><td><input class="st-name" value="${esc(st.name)}" aria-label="name"></td><td><input class="st-lat" type="number" step="any" value="${st.lat_deg}" aria-label="latitude"></td><td><input class="st-lon" type="number" step="any" value="${st.lon_deg}" aria-label="longitude"></td><td><input class="st-alt" type="number" step="any" value="${st.alt_m}" aria-label="altitude"></td><td><input class="st-mask" type="number" step="any" value="${st.min_elevation_deg}" aria-label="elevation mask"></td><td><input class="st-call" value="${esc(st.callsign || "")}" size="9" aria-label="callsign"></td><td>${can("operator") ? `<button class="st-save">Save</button>` : ""}${can("admin") ? ` <button class="st-del">Delete</button> <button class="st-token"${st.callsign ? "" : ` disabled title="set a callsign first: the token's frames are checked against it"`}>Receiver token</button>` : ""}</td></tr>`;
  html += `</table>`;
  if (can("operator")) html += `<form id="new-st" class="row"><label>Name <input id="nst-name" required></label><label>Lat [°] <input id="nst-lat" type="number" step="any" required></label><label>Lon [°] <input id="nst-lon" type="number" step="any" required></label><label>Alt [m] <input id="nst-alt" type="number" step="any" value="0"></label><label>Mask [°] <input id="nst-mask" type="number" step="any" value="5"></label><label>Callsign <input id="nst-call" size="9"></label><button type="submit">Add station</button></form>`;
  html += `<div id="st-out"></div>`;
  if (can("admin")) html += `<h3>Receiver tokens</h3><p>A station's receiver posts its SiDS frames with its own token (yours; it may do nothing else, and only as the station's callsign or name). Stock clients take it in the URL, <code>POST /api/v1/sids/{token}/telemetry</code>, shown once when you make it.</p><table id="st-tokens"><tr><th>Station</th><th>Label</th><th>Created</th><th>Expires</th><th></th></tr></table>`;
  html += `</section>`;
  if (can("admin")) html += `<section><h2>Users</h2><table id="users"><tr><th>Name</th><th>Role</th><th>Created by</th><th title="the two-person rule: a package's author and approver descend from two different roots">Root</th><th>State</th><th></th></tr></table><form id="new-user" class="row"><label>Name <input id="nu-name" required></label><label>Role <select id="nu-role">${meta.roles.map((r) => `<option>${esc(r)}</option>`).join("")}</select></label><button type="submit">Create user</button></form><div id="nu-out"></div></section>`;
  show(html);
  const out = (id, e) => { document.getElementById(id).innerHTML = problem(e); };
  const n = (v) => (v === "" ? null : Number(v));
  if (can("operator")) {
    document.getElementById("new-sat").onsubmit = async (ev) => {
      ev.preventDefault();
      const d = document.getElementById("ns-inertia").value.trim().split(/[\s,]+/).map(Number);
      const body = { name: document.getElementById("ns-name").value, norad_id: n(document.getElementById("ns-norad").value), callsign: document.getElementById("ns-call").value.trim() || null, dipole_max_Am2: Number(document.getElementById("ns-dip").value), inertia_kgm2: [[d[0], 0, 0], [0, d[1], 0], [0, 0, d[2]]] };
      try { const s = await post("/satellites", body); location.hash = `#/satellite/${s.id}`; } catch (e) { out("ns-out", e); }
    };
    document.getElementById("ns-preset").onclick = async () => { try { const s = await post("/satellites/presets/siriussat-2"); location.hash = `#/satellite/${s.id}`; } catch (e) { out("ns-out", e); } };
    document.getElementById("new-st").onsubmit = async (ev) => {
      ev.preventDefault();
      const v = (id) => document.getElementById(id).value;
      try { await post("/stations", { name: v("nst-name"), lat_deg: Number(v("nst-lat")), lon_deg: Number(v("nst-lon")), alt_m: Number(v("nst-alt")), min_elevation_deg: Number(v("nst-mask")), callsign: v("nst-call").trim() || null }); await mission(); } catch (e) { out("st-out", e); }
    };
  }
  for (const tr of document.querySelectorAll("#stations tr[data-id]")) {
    const id = tr.dataset.id, q = (c) => tr.querySelector(c);
    if (q(".st-save")) q(".st-save").onclick = async () => {
      try { await patch(`/stations/${id}`, { name: q(".st-name").value, lat_deg: Number(q(".st-lat").value), lon_deg: Number(q(".st-lon").value), alt_m: Number(q(".st-alt").value), min_elevation_deg: Number(q(".st-mask").value), callsign: q(".st-call").value.trim() || null }); document.getElementById("st-out").innerHTML = `<p class="ok">Station ${id} saved.</p>`; } catch (e) { out("st-out", e); }
    };
    if (q(".st-del")) q(".st-del").onclick = async () => { try { await del(`/stations/${id}`); await mission(); } catch (e) { out("st-out", e); } };
    if (q(".st-token")) q(".st-token").onclick = async () => {
      const name = q(".st-name").value;
      try {
        const r = await post(`/stations/${id}/tokens`, { label: `receiver at ${name}`.slice(0, 100) });
        stationTokenShown(name, r);
        await receiverTokens(listOf(stations));
      } catch (e) { out("st-out", e); }
    };
  }
  if (can("admin")) await receiverTokens(listOf(stations));
  if (can("admin")) {
    const users = document.getElementById("users");
    for (const u of listOf(await api("/users"))) {
      users.insertAdjacentHTML("beforeend", `<tr data-id="${u.id}"><td>${esc(u.name)}</td><td><select class="u-role" aria-label="role of ${esc(u.name)}">${meta.roles.map((r) => `<option${r === u.role ? " selected" : ""}>${esc(r)}</option>`).join("")}</select></td><td>${esc(u.created_by || "—")}</td><td>${esc(u.root || "—")}</td><td>${u.disabled_at ? `<span class="bad">disabled</span>` : "active"}</td><td>${u.id === me.id ? "" : `<button class="u-toggle">${u.disabled_at ? "Enable" : "Disable"}</button>`}</td></tr>`);
    }
    for (const tr of users.querySelectorAll("tr[data-id]")) {
      const id = tr.dataset.id;
      tr.querySelector(".u-role").onchange = async (ev) => { try { await patch(`/users/${id}`, { role: ev.target.value }); } catch (e) { out("nu-out", e); } };
      const t = tr.querySelector(".u-toggle");
      if (t) t.onclick = async () => { try { await patch(`/users/${id}`, { disabled: t.textContent === "Disable" }); await mission(); } catch (e) { out("nu-out", e); } };
    }
    document.getElementById("new-user").onsubmit = async (ev) => {
      ev.preventDefault();
      try {
        const r = await post("/users", { name: document.getElementById("nu-name").value, role: document.getElementById("nu-role").value });
        document.getElementById("nu-out").innerHTML = `<p class="ok">Give ${esc(r.user.name)} this one-time enrolment code (valid until ${esc(r.expires_at)}); they exchange it for their own token with <code>POST /api/v1/enrol</code>. As you held the code, ${esc(r.user.name)} descends from your root account: their packages are approved by someone under another root, and they approve only such packages.</p><p class="mono" id="enrolment-code">${esc(r.enrolment_code)}</p>`;
      } catch (e) { out("nu-out", e); }
    };
  }
}

// A new station token, shown once, as what a stock client needs: the whole URL with the token
// in its path (docs/sids.md; gr-satellites and SatNOGS-style forwarders cannot add a header).
// That URL is the secret itself, so the page says so.
function stationTokenShown(name, r) {
  const url = `${location.origin}/api/v1/sids/${encodeURIComponent(r.token)}/telemetry`;
  document.getElementById("st-out").innerHTML = `<div id="station-url-box" role="group" aria-labelledby="station-url-h">
    <h3 id="station-url-h">Receiver URL for ${esc(name)}</h3>
    <p class="ok">Shown once; valid until ${esc(r.expires_at || "revoked")}. The receiver posts its frames (SiDS form fields) to:</p>
    <p><code>POST</code> <span class="mono" id="station-url">${esc(url)}</span> <button type="button" id="copy-station-url">Copy URL</button> <span id="copy-out" class="dim" aria-live="polite"></span></p>
    <p class="warn" id="station-url-secret">This URL is a secret: the station's token is in it. Anyone who has it may post frames as ${esc(name)}. Keep it out of shared configuration, screenshots and public logs; revoke the token below if it leaks.</p>
    <p class="dim">gr-satellites: list it under <code>telemetry_servers</code> in the satellite's SatYAML file as <code>SIDS ${esc(url)}</code>. A client that can send a header may instead post to <code>POST /api/v1/sids/telemetry</code> with <code>Authorization: Bearer</code> and the token:</p>
    <p class="mono" id="station-token">${esc(r.token)}</p></div>`;
  document.getElementById("copy-station-url").onclick = () => copyText(url, document.getElementById("station-url"), document.getElementById("copy-out"));
}

// The admin's live station tokens, each with its station and a Revoke button.
async function receiverTokens(stations) {
  const t = document.getElementById("st-tokens");
  if (!t) return;
  const mine = listOf(await api(`/users/${me.id}/tokens?limit=500`)).filter((k) => k.station_id !== null && !k.revoked_at);
  t.querySelectorAll("tr[data-id]").forEach((tr) => tr.remove());
  for (const k of mine) {
    const st = stations.find((x) => x.id === k.station_id) || { name: `station ${k.station_id}` };
    t.insertAdjacentHTML("beforeend", `<tr data-id="${k.id}"><td>${esc(st.name)}</td><td>${esc(k.label || "")}</td><td>${esc(k.created_at)}</td><td>${esc(k.expires_at || "never")}</td><td><button class="tok-revoke">Revoke</button></td></tr>`);
  }
  for (const tr of t.querySelectorAll("tr[data-id]")) {
    tr.querySelector(".tok-revoke").onclick = async () => {
      try { await del(`/tokens/${tr.dataset.id}`); document.getElementById("st-out").innerHTML = `<p class="ok">Token ${esc(tr.dataset.id)} revoked: its receiver's frames are refused from now on.</p>`; await receiverTokens(stations); } catch (e) { document.getElementById("st-out").innerHTML = problem(e); }
    };
  }
}

// One satellite: its values (editable), its TLE history (add by paste or file), what is on board.
// A satellite's multi-pass calibrations (docs/calibrations.md): pooled bias ± σ, the passes
// used and set aside, and the check against the latest full run; an operator queues a new one.
async function calibrationsSection(id) {
  const el = document.getElementById("calibrations");
  const list = await items(`/satellites/${id}/calibrations?limit=10`);
  const row = (c) => {
    const r = c.result || {}, k = r.consistency || {};
    const aside = (r.passes_set_aside || []).map((p) => `pass ${p.pass_id}: ${esc(p.reason)}`).join(", ") || "—";
    const check = k.run_id == null ? `<span class="dim">no full run</span>` : `<span class="${k.consistent ? "ok" : "bad"}">run ${k.run_id}: ${fmt(k.max_abs_z, 1)}σ</span>`;
    const bias = r.mag_bias_nT ? `${fmt(r.mag_bias_nT, 0)} ± ${fmt(r.mag_bias_sigma_nT, 0)}` : "—";
    return `<tr><td>${c.id}</td><td>${esc(c.from)} → ${esc(c.to)}</td><td>${esc(c.status)}${c.error ? ` <span class="bad">${esc(c.error)}</span>` : ""}</td><td>${bias}</td>
      <td>${(r.passes_used || []).length} (${r.samples ?? "—"} readings)</td><td>${aside}</td><td>${fmt(r.residual_rms_nT, 0)}</td><td>${r.consistency ? check : "—"}</td></tr>`;
  };
  let html = `<h2>Multi-pass calibrations</h2><table id="cal-list"><tr><th>Id</th><th>Span (UTC)</th><th>Status</th><th>ΔB ± σ [nT]</th><th>Passes used</th><th>Set aside</th><th>Residual [nT]</th><th>vs latest full run</th></tr>${list.map(row).join("") || `<tr><td colspan="8" class="dim">None yet.</td></tr>`}</table>`;
  if (can("operator")) html += `<form id="cal-new" class="row"><label>From <input id="cal-from" type="datetime-local" required></label><label>To <input id="cal-to" type="datetime-local" required></label><button type="submit">Calibrate from these passes</button></form>`;
  el.innerHTML = html + `<div id="cal-out"></div>`;
  const f = document.getElementById("cal-new");
  if (f) f.onsubmit = async (ev) => {
    ev.preventDefault();
    const z = (x) => new Date(document.getElementById(x).value + "Z").toISOString();
    try { await post(`/satellites/${id}/calibrations`, { from: z("cal-from"), to: z("cal-to") }); await calibrationsSection(id); } catch (e) { document.getElementById("cal-out").innerHTML = problem(e); }
  };
}

async function satellitePage(id) {
  const [s, tles, onboard] = await Promise.all([api(`/satellites/${id}`), api(`/satellites/${id}/tles`), api(`/satellites/${id}/onboard`)]);
  const p = s.params || {};
  const t = listOf(tles);
  let html = `<section><h2>${esc(s.name)}</h2>`;
  if (t.length && ageDays(t[0].epoch_utc) > 7) html += `<p class="warn" id="tle-age">The newest TLE is ${fmt(ageDays(t[0].epoch_utc), 0)} days old: predictions and runs need a fresh one.</p>`;
  if (!t.length) html += `<p class="warn" id="tle-age">No TLE yet: paste one below.</p>`;
  // What the gates take as given (security review F3, F16): the uplink limits in force, the
  // noise figures the run gates scale with and the on-board gains, shown to everyone who
  // reviews a package; only an admin edits them (the API refuses anyone else, 403).
  const adminOnly = can("admin") ? "" : ` disabled title="only an admin sets the noise figures: the run gates scale with them"`;
  const lim = s.limits || {};
  html += `<p id="sat-gates">Uplink limits${s.limits_default ? " (the defaults)" : " (set by an admin)"}: bias σ ≤ ${fmt(lim.max_mag_bias_sigma_nT, 1)} nT, |ΔB| ≤ ${fmt(lim.max_mag_bias_nT, 0)} nT, gyro bias σ ≤ ${fmt(lim.max_gyro_bias_sigma_dps, 3)} deg/s, |Δω| ≤ ${fmt(lim.max_gyro_bias_dps, 2)} deg/s, k_ω ≤ ${fmt(lim.max_k_omega, 0)}, k_a ≤ ${fmt(lim.max_k_a, 1)}. Noise: ${fmt(p.mag_noise_nT, 1)} nT, ${fmt(p.gyro_noise_dps, 3)} deg/s. Gains on board: ${s.gains ? `k_ω ${fmt(s.gains.k_omega, 1)}, k_a ${fmt(s.gains.k_a, 2)}` : "unknown"}. Changes are in the <a href="#/audit?object=satellite/${s.id}">audit</a>.</p>`;
  html += `<form id="sat-edit" class="grid"><label>Name <input id="se-name" value="${esc(s.name)}"></label><label>Callsign <input id="se-call" value="${esc(s.callsign || "")}"></label><label>NORAD <input id="se-norad" type="number" value="${esc(s.norad_id ?? "")}"></label><label>Magnetometer noise [nT] <input id="se-mnoise" type="number" step="any" value="${esc(p.mag_noise_nT)}"${adminOnly}></label><label>Gyro noise [deg/s] <input id="se-gnoise" type="number" step="any" value="${esc(p.gyro_noise_dps)}"${adminOnly}></label><label>Magnetorquer limit [A·m²] <input id="se-dip" type="number" step="any" value="${esc(p.dipole_max_Am2)}"></label><label>Inertia [kg·m²] <input id="se-inertia" size="50" value="${esc(JSON.stringify(p.inertia_kgm2))}"></label>${can("admin") ? `<label>Uplink limits (JSON) <input id="se-limits" size="50" placeholder="defaults" value=""></label>` : ""}${can("operator") ? `<button type="submit">Save</button>` : ""}${can("admin") ? ` <button type="button" id="se-del">Delete satellite</button>` : ""}</form><div id="se-out"></div></section>`;
  html += `<section><h2>TLEs</h2><table id="tles"><tr><th>Epoch (UTC)</th><th>Age</th><th>Lines</th><th></th></tr>${t.map((x) => `<tr data-id="${x.id}"><td>${esc(x.epoch_utc)}</td><td class="${ageDays(x.epoch_utc) > 7 ? "warn" : "ok"}">${fmt(ageDays(x.epoch_utc), 1)} d</td><td class="mono">${esc(x.line1)}<br>${esc(x.line2)}</td><td>${can("operator") ? `<button class="tle-del">Delete</button>` : ""}</td></tr>`).join("")}</table>`;
  if (can("operator")) html += `<form id="tle-add"><label>TLEs (2- or 3-line sets) <textarea id="tle-text" rows="4" cols="72"></textarea></label><label>or a file <input id="tle-file" type="file" accept=".txt,.tle,text/plain"></label><button type="submit">Add TLEs</button></form>`;
  html += `<div id="tle-out"></div></section>`;
  html += `<section><h2>On board</h2><table id="onboard"><tr><th>Since</th><th>Package</th><th>k_ω</th><th>k_a</th><th>ΔB [nT]</th><th>Δω [deg/s]</th><th>By</th></tr>${listOf(onboard).map((o) => `<tr><td>${esc(o.set_at)}</td><td><a href="#/uplinks/${o.uplink_id}">${o.uplink_id}</a></td><td>${fmt(o.values.k_omega, 1)}</td><td>${fmt(o.values.k_a, 2)}</td><td>${fmt(o.values.mag_bias_nT, 0)}</td><td>${fmt(o.values.gyro_bias_dps, 3)}</td><td>${esc(o.set_by)}</td></tr>`).join("") || `<tr><td colspan="7" class="dim">Nothing sent yet: the first package marked sent sets what is on board.</td></tr>`}</table></section>`;
  html += `<section id="calibrations"></section>`;
  show(html);
  calibrationsSection(id).catch((e) => { const el = document.getElementById("calibrations"); if (el) el.innerHTML = problem(e); });
  const out = (el, e) => { document.getElementById(el).innerHTML = problem(e); };
  if (can("operator")) {
    document.getElementById("sat-edit").onsubmit = async (ev) => {
      ev.preventDefault();
      const v = (x) => document.getElementById(x).value;
      const body = { name: v("se-name"), callsign: v("se-call").trim() || null, norad_id: v("se-norad") === "" ? null : Number(v("se-norad")), dipole_max_Am2: Number(v("se-dip")) };
      if (can("admin")) { body.mag_noise_nT = Number(v("se-mnoise")); body.gyro_noise_dps = Number(v("se-gnoise")); }
      try {
        body.inertia_kgm2 = JSON.parse(v("se-inertia"));
        if (can("admin") && v("se-limits").trim()) body.limits = JSON.parse(v("se-limits"));
        await patch(`/satellites/${id}`, body);
        document.getElementById("se-out").innerHTML = `<p class="ok">Saved.</p>`;
      } catch (e) { out("se-out", e); }
    };
    document.getElementById("tle-add").onsubmit = async (ev) => {
      ev.preventDefault();
      const f = document.getElementById("tle-file").files[0];
      const text = f ? await f.text() : document.getElementById("tle-text").value;
      try { const r = await api(`/satellites/${id}/tles`, { method: "POST", headers: { "content-type": "text/plain" }, body: text }); await satellitePage(id); document.getElementById("tle-out").innerHTML = `<p class="ok">${r.added} new of ${r.received}.</p>`; } catch (e) { out("tle-out", e); }
    };
    for (const tr of document.querySelectorAll("#tles tr[data-id]")) {
      const b = tr.querySelector(".tle-del");
      if (b) b.onclick = async () => { try { await del(`/tles/${tr.dataset.id}`); await satellitePage(id); } catch (e) { out("tle-out", e); } };
    }
  }
  const d = document.getElementById("se-del");
  if (d) d.onclick = async () => { try { await del(`/satellites/${id}`); location.hash = "#/mission"; } catch (e) { out("se-out", e); } };
}

// Settings: the mission's TLE feed (docs/tle-feed.md). An operator sees it and fetches it now;
// only an admin sets or removes the URL (it decides where MagOps connects to).
async function settings() {
  if (!can("operator")) return show(`<section><h2>Settings</h2><p class="warn">The settings are an operator's: the feed's URL may hold a provider's key.</p></section>`);
  show(`<section aria-labelledby="tle-src-h"><h2 id="tle-src-h">TLE feed</h2>
    <p>MagOps fetches each satellite's OMM JSON from this URL, <code>{norad}</code> standing for its NORAD id, every few hours (<code>--tle-fetch-hours</code>) and on request; each new epoch is stored once. CelesTrak's GP service is the model: <code>https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&amp;FORMAT=json</code>.</p>
    <div id="tle-src"><p class="dim">loading…</p></div>
    ${can("admin") ? `<form id="tle-src-form" class="row"><label>Feed URL <input id="tle-src-url" type="text" inputmode="url" spellcheck="false" autocomplete="off" size="70" maxlength="2000" placeholder="https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&amp;FORMAT=json" required></label><button type="submit">Save feed</button> <button type="button" id="tle-src-remove">Remove feed</button></form>` : `<p class="dim">Only an admin sets or removes the feed.</p>`}
    <div id="tle-src-out" aria-live="polite"></div>
    <div class="row"><button type="button" id="tle-fetch">Fetch now</button></div>
    <div id="tle-fetch-out" aria-live="polite"></div></section>`);
  const box = document.getElementById("tle-src"), out = document.getElementById("tle-src-out");
  const fetchButton = document.getElementById("tle-fetch");
  const showSource = (src) => {
    fetchButton.disabled = !src;
    box.innerHTML = src
      ? `<table id="tle-src-table"><tr><th>URL</th><td class="mono" id="tle-src-current">${esc(src.url)}</td></tr><tr><th>Set</th><td>${esc(src.set_at)} by ${esc(src.set_by || "—")}</td></tr><tr><th>Last fetched</th><td>${esc(src.last_fetch_at || "never")}</td></tr><tr><th>Next fetch</th><td>${esc(src.next_fetch_at || "at the next check (within a minute)")}</td></tr></table>`
      : `<p class="warn" id="tle-src-current">No feed is set: TLEs come only by paste or upload on each satellite's page.</p>`;
    const input = document.getElementById("tle-src-url");
    if (input) input.value = src ? src.url : "";
    const rm = document.getElementById("tle-src-remove");
    if (rm) rm.disabled = !src;
  };
  showSource(await api("/tle-source"));
  const form = document.getElementById("tle-src-form");
  if (form) {
    form.onsubmit = async (ev) => {
      ev.preventDefault();
      try { showSource(await api("/tle-source", { method: "PUT", headers: { "content-type": "application/json" }, body: JSON.stringify({ url: document.getElementById("tle-src-url").value.trim() }) })); out.innerHTML = `<p class="ok">Feed saved: the first fetch is within a minute, or now with "Fetch now".</p>`; }
      catch (e) { out.innerHTML = problem(e); }
    };
    document.getElementById("tle-src-remove").onclick = async () => {
      if (!(await confirmDialog("Remove the TLE feed? TLEs then come only by paste or upload.", "Remove feed"))) return;
      try { showSource(await api("/tle-source", { method: "PUT", headers: { "content-type": "application/json" }, body: JSON.stringify({ url: null }) })); out.innerHTML = `<p class="ok">Feed removed.</p>`; }
      catch (e) { out.innerHTML = problem(e); }
    };
  }
  fetchButton.onclick = async () => {
    const res = document.getElementById("tle-fetch-out");
    fetchButton.disabled = true;
    res.innerHTML = `<p class="dim">fetching (up to 20 s a satellite)…</p>`;
    try {
      const [r, sats] = await Promise.all([post("/tle-source/fetch"), items("/satellites?limit=500")]);
      const name = (id) => (sats.find((s) => s.id === id) || { name: `satellite ${id}` }).name;
      const rows = r.satellites.map((x) => `<tr><td><a href="#/satellite/${x.satellite_id}">${esc(name(x.satellite_id))}</a></td><td>${x.norad_id}</td><td>${x.stored.length ? x.stored.map(esc).join("<br>") : "—"}</td><td>${x.already_stored}</td><td class="${x.error ? "bad" : "ok"}">${x.error ? esc(x.error) : "ok"}</td></tr>`).join("");
      res.innerHTML = `<p class="${r.failures ? "warn" : "ok"}" id="tle-fetch-summary" role="status">Fetched from ${esc(r.source)} at ${esc(r.fetched_at)}: ${r.stored} element set${r.stored === 1 ? "" : "s"} stored, ${r.failures} satellite${r.failures === 1 ? "" : "s"} failed.</p>
        <table id="tle-fetch-table"><tr><th>Satellite</th><th>NORAD</th><th>New epochs (UTC)</th><th>Already stored</th><th>Result</th></tr>${rows || `<tr><td colspan="5" class="dim">No satellite has a NORAD id.</td></tr>`}</table>`;
      showSource(await api("/tle-source"));
    } catch (e) { res.innerHTML = problem(e); fetchButton.disabled = false; }
  };
  await webhookSettings();
}

// Settings: the mission's webhook (docs/webhooks.md). The API keeps it an admin's (its URL may
// hold the receiver's key, and it decides where MagOps connects to); the signing secret is in
// the answer to the PUT that generated it only, so it is shown once here and never kept.
async function webhookSettings() {
  const sec = document.createElement("section");
  sec.setAttribute("aria-labelledby", "wh-h");
  main.append(sec);
  if (!can("admin")) { sec.innerHTML = `<h2 id="wh-h">Webhook</h2><p class="dim" id="wh-current">Only an admin sees and sets the webhook: its URL may hold the receiver's key.</p>`; return; }
  sec.innerHTML = `<h2 id="wh-h">Webhook</h2>
    <p>MagOps <code>POST</code>s a signed JSON event (<code>X-MagOps-Signature</code>, HMAC-SHA256 with the secret) to this URL when something needs someone: a package awaiting approval, a failed run, a stale TLE or failed fetch, a pass with an approved package not sent. Deliveries are retried and audited.</p>
    <div id="wh-current"><p class="dim">loading…</p></div>
    <form id="wh-form" class="grid">
      <label>Receiver URL <input id="wh-url" type="text" inputmode="url" spellcheck="false" autocomplete="off" size="70" maxlength="2000" placeholder="https://chat.example/hooks/magops" required></label>
      <label>Secret (16–256 printable characters; empty: MagOps generates one) <input id="wh-secret" type="password" spellcheck="false" autocomplete="new-password" size="40" maxlength="256"></label>
      <label>Event kinds (e.g. <code>run.* tle.stale</code>; empty: every kind) <input id="wh-events" type="text" spellcheck="false" autocomplete="off" size="50" placeholder="every kind"></label>
      <div class="row"><button type="submit">Save webhook</button> <button type="button" id="wh-remove">Remove webhook</button></div>
    </form>
    <div id="wh-out" aria-live="polite"></div>
    <div class="row"><button type="button" id="wh-test">Send test event</button></div>
    <div id="wh-test-out" aria-live="polite"></div>`;
  const box = document.getElementById("wh-current"), out = document.getElementById("wh-out");
  const inputs = { url: "wh-url", secret: "wh-secret", events: "wh-events" };
  const showHook = (w) => {
    box.innerHTML = w
      ? `<table id="wh-table"><tr><th>URL</th><td class="mono" id="wh-current-url">${esc(w.url)}</td></tr><tr><th>Set</th><td>${esc(w.set_at)} by ${esc(w.set_by || "—")}</td></tr><tr><th>Events</th><td id="wh-current-events">${w.events ? w.events.map(esc).join(", ") + " (and <code>test</code>)" : "every kind"}</td></tr><tr><th>Secret</th><td class="dim">kept by MagOps; shown only when it was generated</td></tr></table>`
      : `<p class="warn" id="wh-current-none">No webhook is set: events wait in the outbox until one is.</p>`;
    document.getElementById("wh-url").value = w ? w.url : "";
    document.getElementById("wh-events").value = w && w.events ? w.events.join(" ") : "";
    document.getElementById("wh-remove").disabled = !w;
  };
  // A refusal names its field (`url`, `secret`, `events[i]`): mark that input for the reader.
  const refused = (e) => {
    for (const id of Object.values(inputs)) document.getElementById(id).removeAttribute("aria-invalid");
    const f = e.problem && e.problem.field ? String(e.problem.field).replace(/\[\d+\]$/, "") : "";
    const el = inputs[f] && document.getElementById(inputs[f]);
    if (el) { el.setAttribute("aria-invalid", "true"); el.focus(); }
    out.innerHTML = problem(e);
  };
  const putHook = (body) => api("/webhook", { method: "PUT", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
  showHook(await api("/webhook"));
  document.getElementById("wh-form").onsubmit = async (ev) => {
    ev.preventDefault();
    const secretInput = document.getElementById("wh-secret");
    const body = { url: document.getElementById("wh-url").value.trim() };
    if (secretInput.value) body.secret = secretInput.value;
    const events = document.getElementById("wh-events").value.split(/[\s,]+/).filter(Boolean);
    if (events.length) body.events = events;
    try {
      const w = await putHook(body);
      // The typed secret is not left in the page.
      secretInput.value = "";
      for (const id of Object.values(inputs)) document.getElementById(id).removeAttribute("aria-invalid");
      showHook(w);
      if (w && w.secret) {
        out.innerHTML = `<div id="wh-secret-once" class="secret-once"><p class="ok">Webhook saved. Its signing secret:</p>
          <p><span class="mono" id="wh-secret-value">${esc(w.secret)}</span> <button type="button" id="wh-copy">Copy secret</button> <span id="wh-copy-out" class="dim" aria-live="polite"></span></p>
          <p class="warn" role="alert">Copy it to the receiver now: it will not be shown again. Saving the URL again without a secret makes a new one.</p></div>`;
        document.getElementById("wh-copy").onclick = () => copyText(w.secret, document.getElementById("wh-secret-value"), document.getElementById("wh-copy-out"));
      } else out.innerHTML = `<p class="ok">Webhook saved with the secret you gave.</p>`;
    } catch (e) { refused(e); }
  };
  document.getElementById("wh-remove").onclick = async () => {
    if (!(await confirmDialog("Remove the webhook? Events then wait in the outbox until one is set.", "Remove webhook"))) return;
    try { showHook(await putHook({ url: null })); out.innerHTML = `<p class="ok">Webhook removed.</p>`; } catch (e) { refused(e); }
  };
  const testButton = document.getElementById("wh-test");
  testButton.onclick = async () => {
    const res = document.getElementById("wh-test-out");
    testButton.disabled = true;
    try {
      const r = await post("/webhook/test");
      res.innerHTML = `<p class="ok" id="wh-test-queued" role="status">Test event ${r.event_id} queued: it is delivered within seconds, and its delivery is in the <a href="#/audit?object=webhook_event/${r.event_id}">audit</a> (<code>webhook.delivered</code> or <code>webhook.failed</code>).</p>`;
    } catch (e) { res.innerHTML = problem(e); }
    testButton.disabled = false;
  };
}

async function route() {
  if (!me) { try { await loadMeta(); renderWho(); } catch { return loginPage(); } }
  const h = location.hash || "#/";
  try {
    if (h.startsWith("#/pass/")) await passPage(h.split("/")[2]);
    else if (h.startsWith("#/passes/")) await passList(h.split("/")[2].split("?")[0]);
    else if (h.startsWith("#/upload")) await upload();
    else if (h.startsWith("#/uplinks")) await uplinks();
    else if (h.startsWith("#/audit")) await audit();
    else if (h.startsWith("#/mission")) await mission();
    else if (h.startsWith("#/settings")) await settings();
    else if (h.startsWith("#/satellite/")) await satellitePage(h.split("/")[2]);
    else await overview();
  } catch (e) {
    if (e.status === 401) { me = null; meta = null; renderWho(); loginPage("Your session has ended."); } else show(problem(e));
  }
}
window.addEventListener("hashchange", route);
setInterval(() => document.querySelectorAll("[data-aos]").forEach((td) => { td.textContent = countdown(td.dataset.aos); }), 1000);
route();
