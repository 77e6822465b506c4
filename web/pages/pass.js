// A pass: its facts and downloads, its runs (rerun, compare), its telemetry as received, and
// the chosen run with its figures, consistency and plots.
import { api, items, post } from "/api.js";
import { html, join, setHtml } from "/html.js";
import { can, session } from "/session.js";
import { consistencyHtml, fmt, problem, show } from "/ui.js";

export async function passPage(id) {
  const [p, runs] = await Promise.all([api(`/passes/${id}`), items(`/passes/${id}/runs?limit=500`)]);
  const kinds = Object.entries(p.frames || {})
    .map(([k, n]) => `${n} ${k}`)
    .join(", ");
  const live = p.live_until
    ? html`<p class="warn" id="live">
        Live: frames are coming in over SiDS (${kinds || "none yet"}); the pass closes at ${p.live_until} and is then
        reconstructed.
      </p>`
    : "";
  const runRows = runs.map(
    (r) =>
      html`<tr>
        <td><a href="#/pass/${id}/run/${r.id}">${r.id}</a></td>
        <td>${r.status}</td>
        <td>${fmt(100 * r.progress, 0)} %</td>
        <td>${r.estimator_version}</td>
        <td>${r.created_at}</td>
      </tr>`,
  );
  const rerunForm = can("operator")
    ? html`<h3>Rerun</h3>
        <form id="rerun" class="row">
          <label><input type="checkbox" id="o-dipole" checked /> residual dipole</label
          ><label><input type="checkbox" id="o-inertia" checked /> inertia</label
          ><label><input type="checkbox" id="o-full" checked /> 9-parameter calibration</label
          ><button>Queue run</button>
        </form>
        <div id="rerun-msg"></div>`
    : "";
  const compareForm =
    runs.length > 1
      ? html`<h3>Compare</h3>
          <form id="cmp" class="row">
            <label
              >Run A
              <select id="ca">
                ${runs.map((r) => html`<option>${r.id}</option>`)}
              </select></label
            ><label
              >Run B
              <select id="cb">
                ${runs.map((r, i) => html`<option ${i === 1 ? "selected" : ""}>${r.id}</option>`)}
              </select></label
            ><button>Compare</button>
          </form>
          <div id="cmp-out"></div>`
      : "";
  telemetryOf = { id: null, p: null };
  show(
    html`<section>
        <h2>Pass ${p.id}</h2>
        ${live}
        <p>
          ${p.start_utc} – ${p.end_utc} · ${p.samples} samples · ${p.format} · gyro
          ${p.has_gyro ? "yes" : "no"}${kinds ? " · frames: " + kinds : ""}
        </p>
        <p>
          <a href="/api/v1/passes/${p.id}/telemetry?format=csv" download="pass-${p.id}.csv">Telemetry (CSV)</a> ·
          <a href="/api/v1/passes/${p.id}/raw" download="pass-${p.id}-upload">Upload as received</a
          >${kinds ? html` · <a href="/api/v1/passes/${p.id}/frames">Frames (JSON)</a>` : ""}
        </p>
        <table>
          <tr>
            <th>Run</th>
            <th>Status</th>
            <th>Progress</th>
            <th>Estimator</th>
            <th>Created</th>
          </tr>
          ${runRows}
        </table>
        ${rerunForm}${compareForm}
      </section>
      <section>
        <details id="raw" class="raw">
          <summary><h2>Telemetry as received</h2></summary>
          <div class="plots" id="raw-plots"><p class="dim">loading the telemetry…</p></div>
        </details>
      </section>
      <div id="run" data-pass="${p.id}"></div>`,
  );
  // A live pass fills as frames come: look again every 5 s while it is on screen.
  if (p.live_until) {
    setTimeout(() => {
      if (location.hash === `#/pass/${id}`) passPage(id);
    }, 5000);
  }
  const rerun = document.getElementById("rerun");
  if (rerun) {
    rerun.onsubmit = async (ev) => {
      ev.preventDefault();
      const checked = (x) => document.getElementById(x).checked;
      const options = {
        estimate_residual_dipole: checked("o-dipole"),
        estimate_inertia: checked("o-inertia"),
        full_calibration: checked("o-full"),
        attitude_starts: session.meta.default_attitude_starts,
      };
      try {
        const r = await post(`/passes/${id}/runs`, { options });
        location.hash = `#/pass/${id}/run/${r.id}`;
      } catch (e) {
        setHtml(document.getElementById("rerun-msg"), problem(e));
      }
    };
  }
  const cmp = document.getElementById("cmp");
  if (cmp) {
    cmp.onsubmit = async (ev) => {
      ev.preventDefault();
      const out = document.getElementById("cmp-out");
      try {
        const c = await api(
          `/runs/compare?a=${document.getElementById("ca").value}&b=${document.getElementById("cb").value}`,
        );
        const rows = Object.entries(c.differences).map(
          ([k, v]) =>
            html`<tr>
              <td>${k}</td>
              <td>${fmt(v.a, 3)}</td>
              <td>${fmt(v.b, 3)}</td>
              <td>${fmt(v.difference ?? v.rms, 3)}</td>
              <td>${fmt(v.sigma, 3)}</td>
              <td>${fmt(v.z, 2)}</td>
            </tr>`,
        );
        setHtml(
          out,
          html`<table>
            <tr>
              <th>Estimate</th>
              <th>A</th>
              <th>B</th>
              <th>B − A</th>
              <th>σ</th>
              <th>z</th>
            </tr>
            ${rows}
          </table>`,
        );
      } catch (e) {
        setHtml(out, problem(e));
      }
    };
  }
  const latest = runs.find((r) => r.status === "succeeded");
  rawTelemetryView(p, !latest);
  const chosen = location.hash.split("/run/")[1] || (latest && latest.id) || (runs[0] && runs[0].id);
  if (chosen) runView(id, chosen);
}

async function runView(passId, runId) {
  const box = document.getElementById("run");
  const r = await api(`/runs/${runId}`);
  if (r.status !== "succeeded") {
    setHtml(
      box,
      html`<section>
        <h2>Run ${r.id}: ${r.status} ${r.error ? html`<span class="bad">${r.error}</span>` : ""}</h2>
        <p>${fmt(100 * r.progress, 0)} %</p>
      </section>`,
    );
    if (r.status === "queued" || r.status === "running") {
      setTimeout(() => {
        if (location.hash.startsWith(`#/pass/${passId}`)) runView(passId, runId);
      }, 1000);
    }
    return;
  }
  const res = r.result,
    b = res.batch;
  const un = Object.entries(res.unobservable || {}).map(([k, v]) => html`<li>${k}: ${v}</li>`);
  if (res.mode === "calibration_only") return calibrationOnlyView(box, r, un);
  const sigma = b.coupling_sigma_nT_per_Am2;
  const coupling = b.coupling_nT_per_Am2
    ? html`<tr>
        <th>Torquer coupling C</th>
        <td colspan="3">
          ${b.coupling_nT_per_Am2.map((row, i) => `${fmt(row, 0)} ± ${fmt(sigma[i], 0)}`).join(" ")} nT/(A·m²)
        </td>
      </tr>`
    : "";
  const svgs = session.meta.plots.map(
    (p) =>
      html`<a href="/api/v1/runs/${r.id}/plots/${p}.svg" download="run-${r.id}-${p}.svg">${p.replace(/_/g, " ")}</a>`,
  );
  setHtml(
    box,
    html`<section>
        <h2>Run ${r.id}</h2>
        <table>
          <tr>
            <th>Calibration ΔB</th>
            <td>${fmt(res.calibration.mag_bias_nT, 0)} ± ${fmt(res.calibration.mag_bias_sigma_nT, 0)} nT</td>
            <th>residual</th>
            <td>${fmt(res.calibration.residual_rms_nT)} nT</td>
          </tr>
          <tr>
            <th>Batch ΔB</th>
            <td>${fmt(b.mag_bias_nT, 0)} ± ${fmt(b.mag_bias_sigma_nT, 0)} nT</td>
            <th>converged</th>
            <td>
              ${b.converged ? html`<span class="ok">yes</span>` : html`<span class="bad">no</span>`} (${b.termination},
              ${b.iterations} it.)
            </td>
          </tr>
          <tr>
            <th>Attitude σ</th>
            <td>${fmt(b.attitude_sigma_deg, 3)}°</td>
            <th>residual</th>
            <td>${fmt(b.residual_rms_nT)} nT</td>
          </tr>
          <tr>
            <th>Gyro bias Δω</th>
            <td>${fmt(res.gyro_bias_dps, 3)} ± ${fmt(res.gyro_bias_sigma_dps, 3)} deg/s</td>
            <th>EKF final ΔB</th>
            <td>${fmt(res.ekf.final_mag_bias_nT, 0)} ± ${fmt(res.ekf.final_mag_bias_sigma_nT, 0)} nT</td>
          </tr>
          ${coupling}
          <tr>
            <th>Estimated</th>
            <td colspan="3">${b.estimated.join(", ")}</td>
          </tr>
        </table>
        <p id="exports">
          Downloads:
          <a href="/api/v1/runs/${r.id}/series?format=csv" download="run-${r.id}-series.csv">Series (CSV)</a> ·
          <a href="/api/v1/runs/${r.id}/attitude.aem" download="run-${r.id}-attitude.aem">Attitude (CCSDS AEM)</a> ·
          <a href="/api/v1/runs/${r.id}/result.json" download="run-${r.id}-result.json">Result (JSON)</a>
        </p>
        ${consistencyHtml(res)}${
          un.length
            ? html`<h3>Not observable</h3>
                <ul>
                  ${un}
                </ul>`
            : ""
        }
        <p id="svg-links" class="dim">SVG for reports: ${join(svgs, " · ")}</p>
      </section>
      <section>
        <h2>Plots of run ${r.id}</h2>
        <div class="plots" id="plots"><p class="dim">loading the series…</p></div>
      </section>`,
  );
  drawRunPlots(passId, r);
}

// A calibration-only run: the pass could not give the attitude (the reason in numbers), so the
// bias of the scalar calibration is what it has, and the field magnitude is its one plot.
function calibrationOnlyView(box, r, un) {
  const res = r.result,
    c = res.calibration,
    u = res.uplink;
  const scale =
    c.scale_applied && c.full
      ? html`<tr>
          <th>Scale D (applied)</th>
          <td colspan="3">${c.full.scale_matrix.map((row) => fmt(row, 4)).join(" ")}</td>
        </tr>`
      : "";
  setHtml(
    box,
    html`<section>
        <h2>Run ${r.id}: calibration only</h2>
        <p class="warn" id="calonly">
          The attitude is not observable from this pass: ${res.unobservable.attitude || ""}
        </p>
        <table>
          <tr>
            <th>Calibration ΔB</th>
            <td>${fmt(c.mag_bias_nT, 0)} ± ${fmt(c.mag_bias_sigma_nT, 0)} nT</td>
            <th>residual</th>
            <td>${fmt(c.residual_rms_nT)} nT</td>
          </tr>
          ${scale}
          <tr>
            <th>Uplink ΔB (${u.source})</th>
            <td colspan="3">${fmt(u.mag_bias_nT, 0)} ± ${fmt(u.mag_bias_sigma_nT, 0)} nT</td>
          </tr>
          <tr>
            <th>Samples</th>
            <td>${res.samples}</td>
            <th>outliers</th>
            <td>${res.outliers.count}</td>
          </tr>
        </table>
        <p id="exports">
          Downloads: <a href="/api/v1/runs/${r.id}/result.json" download="run-${r.id}-result.json">Result (JSON)</a>
        </p>
        ${
          un.length
            ? html`<h3>Not observable</h3>
                <ul>
                  ${un}
                </ul>`
            : ""
        }
      </section>
      <section>
        <h2>Plots of run ${r.id}</h2>
        <div class="plots" id="plots"><p class="dim">loading the series…</p></div>
      </section>`,
  );
  drawRunPlots(box.dataset.pass, r);
}

// The plots (web/plots.js, a module that announces itself with `magops-plots` once loaded):
// the run's series and the pass's telemetry, drawn in the browser with uPlot.
const plotsModule = () =>
  window.magopsPlots
    ? Promise.resolve(window.magopsPlots)
    : new Promise((ok) => window.addEventListener("magops-plots", () => ok(window.magopsPlots), { once: true }));

// One fetch of a pass's telemetry per visit of its page (the raw view and the run share it, and
// so do its addresses, one per run: the read persists across them).
let telemetryOf = { id: null, p: null };
function passTelemetry(passId) {
  if (telemetryOf.id !== passId || !telemetryOf.p) {
    telemetryOf = { id: passId, p: api(`/passes/${passId}/telemetry`, { persist: true }) };
  }
  return telemetryOf.p;
}

// A failure to draw, shown in element `id` if it is still on the page.
function showProblemIn(id) {
  return (e) => {
    const el = document.getElementById(id);
    if (el) setHtml(el, problem(e));
  };
}

function drawRunPlots(passId, r) {
  Promise.all([plotsModule(), api(`/runs/${r.id}/series?digits=6`), passTelemetry(passId), api(`/passes/${passId}`)])
    .then(([P, series, telemetry, pass]) => {
      const el = document.getElementById("plots");
      if (el) P.run(el, { series, telemetry, result: r.result, startUtc: pass.start_utc });
    })
    .catch(showProblemIn("plots"));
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
      .then(([P, telemetry]) => {
        const el = document.getElementById("raw-plots");
        if (el) P.pass(el, { telemetry, startUtc: p.start_utc });
      })
      .catch(showProblemIn("raw-plots"));
  };
  d.addEventListener("toggle", () => {
    if (d.open) draw();
  });
  if (open) draw();
}
