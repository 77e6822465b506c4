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
const post = (path, json) => api(path, { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(json ?? {}) });

function show(html) { main.innerHTML = html; main.focus(); }
function problem(e) {
  const reasons = e.problem && e.problem.reasons && e.problem.reasons.length ? `<ul class="reasons">${e.problem.reasons.map((r) => `<li>${esc(r)}</li>`).join("")}</ul>` : "";
  return `<div class="error" role="alert"><p>${esc(e.message)}${e.problem && e.problem.row ? " (row " + e.problem.row + ")" : ""}${e.problem && e.problem.field ? " [" + esc(e.problem.field) + "]" : ""}</p>${reasons}</div>`;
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
  const [sats, stations] = await Promise.all([api("/satellites"), api("/stations")]);
  let html = `<section><h2>Satellites</h2><table><tr><th>Name</th><th>NORAD</th><th>Callsign</th><th>Gains</th></tr>`;
  for (const s of sats) html += `<tr><td>${esc(s.name)}</td><td>${esc(s.norad_id)}</td><td>${esc(s.callsign)}</td><td>${s.gains ? esc(JSON.stringify(s.gains)) : "—"}</td></tr>`;
  html += `</table></section><section><h2>Next passes</h2><table id="next"><tr><th>Satellite</th><th>Station</th><th>AOS (UTC)</th><th>Countdown</th><th>Max el</th><th>Duration</th></tr></table></section>`;
  html += `<section><h2>Latest runs</h2><table id="runs"><tr><th>Pass</th><th>Run</th><th>Status</th><th>Converged</th><th>ΔB [nT]</th><th>Δω [deg/s]</th><th>Residual [nT]</th></tr></table></section>`;
  show(html);
  const next = document.getElementById("next");
  for (const s of sats) for (const st of stations) {
    api(`/satellites/${s.id}/predicted-passes?station=${st.id}&hours=24`).then((p) => {
      for (const q of p.passes.slice(0, 3)) next.insertAdjacentHTML("beforeend", `<tr><td>${esc(s.name)}</td><td>${esc(st.name)}</td><td>${esc(q.aos_utc)}</td><td data-aos="${esc(q.aos_utc)}">${countdown(q.aos_utc)}</td><td>${fmt(q.max_elevation_deg)}°</td><td>${fmt(q.duration_s / 60)} min</td></tr>`);
    }).catch(() => {});
  }
  const runs = document.getElementById("runs");
  for (const s of sats) {
    const passes = await api(`/satellites/${s.id}/passes`);
    for (const p of passes.slice(0, 10)) {
      if (!p.latest_run) { runs.insertAdjacentHTML("beforeend", `<tr><td><a href="#/pass/${p.id}">${p.id}</a></td><td>—</td><td class="dim">no run (${p.samples} samples)</td><td></td><td></td><td></td><td></td></tr>`); continue; }
      const r = await api(`/runs/${p.latest_run.id}`);
      const res = r.result || {};
      runs.insertAdjacentHTML("beforeend", `<tr><td><a href="#/pass/${p.id}">${p.id}</a> ${esc(p.start_utc)}</td><td>${r.id}</td><td class="${r.status === "succeeded" ? "ok" : r.status === "failed" ? "bad" : "warn"}">${esc(r.status)}</td>
        <td>${res.batch ? (res.batch.converged ? '<span class="ok">yes</span>' : '<span class="bad">no</span>') : ""}</td><td>${res.batch ? fmt(res.batch.mag_bias_nT, 0) : ""}</td><td>${fmt(res.gyro_bias_dps, 3)}</td><td>${res.batch ? fmt(res.batch.residual_rms_nT) : ""}</td></tr>`);
    }
  }
}

async function passPage(id) {
  const [p, runs] = await Promise.all([api(`/passes/${id}`), api(`/passes/${id}/runs`)]);
  const kinds = Object.entries(p.frames || {}).map(([k, n]) => `${n} ${esc(k)}`).join(", ");
  let html = `<section><h2>Pass ${p.id}</h2><p>${esc(p.start_utc)} – ${esc(p.end_utc)} · ${p.samples} samples · ${esc(p.format)} · gyro ${p.has_gyro ? "yes" : "no"}${kinds ? " · frames: " + kinds : ""}</p>
    <p><a href="/api/v1/passes/${p.id}/telemetry?format=csv" download="pass-${p.id}.csv">Telemetry (CSV)</a> · <a href="/api/v1/passes/${p.id}/raw" download="pass-${p.id}-upload">Upload as received</a>${kinds ? ` · <a href="/api/v1/passes/${p.id}/frames">Frames (JSON)</a>` : ""}</p>
    <table><tr><th>Run</th><th>Status</th><th>Progress</th><th>Estimator</th><th>Created</th></tr>`;
  for (const r of runs) html += `<tr><td><a href="#/pass/${id}/run/${r.id}">${r.id}</a></td><td>${esc(r.status)}</td><td>${fmt(100 * r.progress, 0)} %</td><td>${esc(r.estimator_version)}</td><td>${esc(r.created_at)}</td></tr>`;
  html += `</table>`;
  if (can("operator")) html += `<h3>Rerun</h3><form id="rerun" class="row"><label><input type="checkbox" id="o-dipole" checked> residual dipole</label><label><input type="checkbox" id="o-inertia" checked> inertia</label><label><input type="checkbox" id="o-full" checked> 9-parameter calibration</label><button>Queue run</button></form><div id="rerun-msg"></div>`;
  if (runs.length > 1) html += `<h3>Compare</h3><form id="cmp" class="row"><label>Run A <select id="ca">${runs.map((r) => `<option>${r.id}</option>`).join("")}</select></label><label>Run B <select id="cb">${runs.map((r, i) => `<option ${i === 1 ? "selected" : ""}>${r.id}</option>`).join("")}</select></label><button>Compare</button></form><div id="cmp-out"></div>`;
  html += `</section><div id="run"></div>`;
  show(html);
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
  box.innerHTML = `<section><h2>Run ${r.id}</h2><table>
    <tr><th>Calibration ΔB</th><td>${fmt(res.calibration.mag_bias_nT, 0)} ± ${fmt(res.calibration.mag_bias_sigma_nT, 0)} nT</td><th>residual</th><td>${fmt(res.calibration.residual_rms_nT)} nT</td></tr>
    <tr><th>Batch ΔB</th><td>${fmt(b.mag_bias_nT, 0)} ± ${fmt(b.mag_bias_sigma_nT, 0)} nT</td><th>converged</th><td>${b.converged ? '<span class="ok">yes</span>' : '<span class="bad">no</span>'} (${esc(b.termination)}, ${b.iterations} it.)</td></tr>
    <tr><th>Attitude σ</th><td>${fmt(b.attitude_sigma_deg, 3)}°</td><th>residual</th><td>${fmt(b.residual_rms_nT)} nT</td></tr>
    <tr><th>Gyro bias Δω</th><td>${fmt(res.gyro_bias_dps, 3)} ± ${fmt(res.gyro_bias_sigma_dps, 3)} deg/s</td><th>EKF final ΔB</th><td>${fmt(res.ekf.final_mag_bias_nT, 0)} ± ${fmt(res.ekf.final_mag_bias_sigma_nT, 0)} nT</td></tr>
    ${b.coupling_nT_per_Am2 ? `<tr><th>Torquer coupling C</th><td colspan="3">${b.coupling_nT_per_Am2.map((row, i) => `${fmt(row, 0)} ± ${fmt(b.coupling_sigma_nT_per_Am2[i], 0)}`).join(" ")} nT/(A·m²)</td></tr>` : ""}
    <tr><th>Estimated</th><td colspan="3">${esc(b.estimated.join(", "))}</td></tr></table>
    <p id="exports">Downloads: <a href="/api/v1/runs/${r.id}/series?format=csv" download="run-${r.id}-series.csv">Series (CSV)</a> · <a href="/api/v1/runs/${r.id}/attitude.aem" download="run-${r.id}-attitude.aem">Attitude (CCSDS AEM)</a> · <a href="/api/v1/runs/${r.id}/result.json" download="run-${r.id}-result.json">Result (JSON)</a></p>${consistencyHtml(res)}${un ? `<h3>Not observable</h3><ul>${un}</ul>` : ""}
    <form id="zoom" class="row"><label>From [s] <input id="z0" type="number" step="any" size="8"></label><label>To [s] <input id="z1" type="number" step="any" size="8"></label><button>Zoom</button><button type="button" id="zr">Whole pass</button></form></section>
    <div class="grid" id="plots"></div>`;
  const draw = (a, z) => {
    const q = [a !== "" && a !== undefined ? `from_s=${a}` : "", z !== "" && z !== undefined ? `to_s=${z}` : ""].filter(Boolean).join("&");
    const grid = document.getElementById("plots");
    grid.innerHTML = meta.plots.map((p) => `<figure class="plot" id="plot-${p}" role="img" aria-label="${p.replace(/_/g, " ")} plot of run ${r.id}"><p class="dim">loading ${p.replace(/_/g, " ")}…</p></figure>`).join("");
    // Inline SVG (served by MagOps, drawn server-side) so the plots scale and stay crisp.
    for (const p of meta.plots) {
      api(`/runs/${r.id}/plots/${p}.svg${q ? "?" + q : ""}`).then((svg) => { const f = document.getElementById(`plot-${p}`); if (f) f.innerHTML = svg; })
        .catch((e) => { const f = document.getElementById(`plot-${p}`); if (f) f.innerHTML = problem(e); });
    }
  };
  document.getElementById("zoom").onsubmit = (ev) => { ev.preventDefault(); draw(document.getElementById("z0").value, document.getElementById("z1").value); };
  document.getElementById("zr").onclick = () => draw();
  draw();
}

async function upload() {
  const sats = await api("/satellites");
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
  const sats = await api("/satellites");
  let html = `<section><h2>Uplink packages</h2>`;
  if (can("operator")) html += `<form id="mk" class="row"><label>Satellite <select id="usat">${sats.map((s) => `<option value="${s.id}">${esc(s.name)}</option>`).join("")}</select></label>
      <label>Run <input id="urun" type="number" required size="6"></label><label>k_ω [A·m²·s/T] <input id="ukw" type="number" step="any" placeholder="proposed"></label><label>k_a [A·m²/T] <input id="uka" type="number" step="any" placeholder="proposed"></label><button>Build draft</button></form><div id="mk-out" aria-live="polite"></div>`;
  html += `<div id="list"></div></section><div id="detail"></div>`;
  show(html);
  const mk = document.getElementById("mk");
  if (mk) mk.onsubmit = async (ev) => {
    ev.preventDefault();
    const body = { run_id: Number(document.getElementById("urun").value) };
    const kw = document.getElementById("ukw").value, ka = document.getElementById("uka").value;
    if (kw !== "" || ka !== "") { body.k_omega = Number(kw); body.k_a = Number(ka); }
    document.getElementById("mk-out").innerHTML = '<p class="dim">building (the gain design takes a few seconds)…</p>';
    try { const u = await post(`/satellites/${document.getElementById("usat").value}/uplinks`, body); document.getElementById("mk-out").innerHTML = ""; location.hash = `#/uplinks/${u.id}`; }
    catch (e) { document.getElementById("mk-out").innerHTML = problem(e); }
  };
  let rows = "";
  for (const s of sats) for (const u of await api(`/satellites/${s.id}/uplinks`)) rows += `<tr><td><a href="#/uplinks/${u.id}">${u.id}</a></td><td>${esc(s.name)}</td><td>${u.sequence}</td><td>${esc(u.state)}</td><td>${esc(u.created_by)}</td><td>${esc(u.approved_by || "")}</td></tr>`;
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
    ${u.design ? `<p class="dim">Proposed by the gain design: settles ${u.design.settled}/${u.design.starts} starts, reaches 10° in ${fmt(u.design.settle_time_s / 3600)} h, steady error ${fmt(u.design.steady_error_deg)}°, peak dipole ${fmt(u.design.peak_dipole_am2, 3)} A·m².</p>` : ""}
    <h3>Bytes</h3><p class="dim" id="bytes">${u.downloadable ? "Approved: operators download the transmit-ready bytes below (each download is audited)." : u.state === "approved" ? "Expired: past valid_until, the package can no longer be downloaded; build a new one." : "Transmit-ready bytes are given only once the package is approved, and only as an audited download."}</p><div class="row" id="actions">`;
  if (u.state === "draft" && can("approver") && me.id !== u.created_by_id) html += `<button id="approve">Approve</button>`;
  if (u.downloadable && can("operator")) html += ["kiss", "ax25", "raw", "hex"].map((x) => `<a href="/api/v1/uplinks/${u.id}/download?format=${x}" download>Download ${x}</a>`).join(" ");
  if (u.state === "approved" && can("operator")) html += `<button id="sent">Mark sent</button>`;
  if ((u.state === "draft" || u.state === "approved") && can("operator")) html += `<button id="cancel">Cancel</button>`;
  html += `</div><div id="act-out"></div><h3>Audit trail</h3><table id="trail"><tr><th>When</th><th>Who</th><th>Action</th><th>Detail</th></tr></table></section>`;
  document.getElementById("detail").innerHTML = html;
  api(`/audit?object=uplink/${u.id}`).then((rows) => {
    const t = document.getElementById("trail");
    for (const a of rows) t.insertAdjacentHTML("beforeend", `<tr><td>${esc(a.at)}</td><td>${esc(a.user || "system")}</td><td>${esc(a.action)}</td><td>${esc(a.detail || "")}</td></tr>`);
  }).catch(() => {});
  for (const a of ["approve", "sent", "cancel"]) {
    const b = document.getElementById(a);
    if (b) b.onclick = async () => { try { await post(`/uplinks/${u.id}/${a}`); uplinks(); } catch (e) { document.getElementById("act-out").innerHTML = problem(e); } };
  }
}

async function audit() {
  const rows = await api("/audit?limit=500");
  show(`<section><h2>Audit trail</h2><table><tr><th>When</th><th>Who</th><th>Action</th><th>Object</th><th>Detail</th></tr>${rows.reverse().map((a) => `<tr><td>${esc(a.at)}</td><td>${esc(a.user || "system")}</td><td>${esc(a.action)}</td><td>${esc(a.object)}</td><td>${esc(a.detail || "")}</td></tr>`).join("")}</table></section>`);
}

async function route() {
  if (!me) { try { await loadMeta(); renderWho(); } catch { return loginPage(); } }
  const h = location.hash || "#/";
  try {
    if (h.startsWith("#/pass/")) await passPage(h.split("/")[2]);
    else if (h.startsWith("#/upload")) await upload();
    else if (h.startsWith("#/uplinks")) await uplinks();
    else if (h.startsWith("#/audit")) await audit();
    else await overview();
  } catch (e) {
    if (e.status === 401) { me = null; meta = null; renderWho(); loginPage("Your session has ended."); } else show(problem(e));
  }
}
window.addEventListener("hashchange", route);
setInterval(() => document.querySelectorAll("[data-aos]").forEach((td) => { td.textContent = countdown(td.dataset.aos); }), 1000);
route();
