// A satellite's housekeeping: any decoded beacon fields against UTC across its passes
// (GET /satellites/{id}/housekeeping), its open alarms, and its limits (an admin edits them).
import { api, items, put } from "/api.js";
import { html, setHtml } from "/html.js";
import { housekeeping as plot } from "/plots.js";
import { can } from "/session.js";
import { problem, show } from "/ui.js";

// What the page plots first: the battery and the temperatures the default limits watch.
const FIRST = ["battery_voltage_mV", "battery_temp1_degC", "board_temp_degC"];

const sevClass = (a) => (a.severity === "critical" ? "bad" : "warn");

export async function housekeepingPage(satId) {
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  const [s, limits, alarms] = await Promise.all([
    api(`/satellites/${satId}`),
    api(`/satellites/${satId}/alarm-limits`),
    items(`/alarms?state=open&satellite_id=${satId}&limit=100`),
  ]);
  // Every field the frames carry, from one page of them.
  const all = await api(`/satellites/${satId}/housekeeping?limit=200`);
  const chosen = (q.get("fields") || FIRST.filter((f) => all.fields.includes(f)).join(",")).split(",").filter((f) => f);
  const box = (f) =>
    html`<label class="hk-field"
      ><input type="checkbox" name="hk-field" value="${f}" ${chosen.includes(f) ? "checked" : ""} />${f}</label
    >`;
  show(
    html`<section>
        <h2>Housekeeping of ${s.name}</h2>
        <p class="dim">
          Decoded beacon fields by frame time (reception, else the corrected on-board clock), across every pass and
          station. <a href="#/satellite/${satId}">Satellite page</a> ·
          <a href="#/alarms?state=all&satellite_id=${satId}">its alarms</a>
        </p>
        <div id="hk-alarms">
          ${
            alarms.length
              ? html`<p class="bad">
                  ${alarms.length} open alarm(s):
                  ${alarms.map((a) => html`<span class="${sevClass(a)}">${a.field}</span> `)} (acknowledge on the
                  <a href="#/">Overview</a>)
                </p>`
              : html`<p class="ok">No open alarm.</p>`
          }
        </div>
        <form id="hk-form">
          <fieldset>
            <legend>Fields</legend>
            ${all.fields.length ? all.fields.map(box) : html`<span class="dim">No decoded frame yet.</span>`}
          </fieldset>
          <div class="row">
            <label>From <input id="hk-from" placeholder="2026-01-01T00:00:00Z" value="${q.get("from") || ""}" /></label
            ><label>To <input id="hk-to" value="${q.get("to") || ""}" /></label><button>Plot</button>
            <a id="hk-csv" href="#">CSV</a>
          </div>
        </form>
        <div id="hk-status"></div>
        <div id="hk-plots"></div>
      </section>
      <section>
        <h2>Limits</h2>
        <p class="dim">
          ${limits.defaults ? "The SiriusSat defaults (no limits of its own)." : html`Set ${limits.updated_at}.`} Every
          frame stored is checked: a value outside a range, or a flag set, opens an alarm.
        </p>
        <div id="hk-limits"></div>
      </section>`,
  );
  const params = () => {
    const f = new URLSearchParams();
    const fields = [...document.querySelectorAll("input[name=hk-field]:checked")].map((i) => i.value);
    if (fields.length) f.set("fields", fields.join(","));
    for (const k of ["from", "to"]) {
      const v = document.getElementById(`hk-${k}`).value.trim();
      if (v) f.set(k, v);
    }
    return f;
  };
  document.getElementById("hk-form").onsubmit = (ev) => {
    ev.preventDefault();
    location.hash = `#/housekeeping/${satId}?${params()}`;
  };
  const csv = document.getElementById("hk-csv");
  csv.href = `/api/v1/satellites/${satId}/housekeeping?${params()}&format=csv&limit=20000`;
  limitsEditor(document.getElementById("hk-limits"), satId, limits, all.fields);
  const status = document.getElementById("hk-status");
  if (!chosen.length) return;
  const f = new URLSearchParams({ fields: chosen.join(","), limit: "20000" });
  for (const k of ["from", "to"]) if (q.get(k)) f.set(k, q.get(k));
  try {
    const data = await api(`/satellites/${satId}/housekeeping?${f}`);
    if (data.next) setHtml(status, html`<p class="warn">The first 20 000 frames: narrow the window for more.</p>`);
    plot(document.getElementById("hk-plots"), { data });
  } catch (e) {
    setHtml(status, problem(e));
  }
}

// The limit set as a table; an admin edits it in place and saves it whole (PUT).
function limitsEditor(box, satId, limits, fields) {
  const admin = can("admin");
  const ro = admin ? "" : "disabled";
  const sev = (v) =>
    html`<select name="severity" ${ro}>
      ${["warning", "critical"].map((x) => html`<option ${x === v ? "selected" : ""}>${x}</option>`)}
    </select>`;
  const num = (name, v) => html`<input name="${name}" type="number" step="any" value="${v ?? ""}" ${ro} />`;
  const field = (v) => html`<input name="field" list="hk-known" value="${v}" ${ro} />`;
  const del = admin ? html`<button type="button" class="hk-del">Remove</button>` : "";
  const rangeRow = (l) =>
    html`<tr class="hk-range">
      <td>${field(l.field)}</td>
      <td>${num("min", l.min)}</td>
      <td>${num("max", l.max)}</td>
      <td>${sev(l.severity)}</td>
      <td>${del}</td>
    </tr>`;
  const flagRow = (l) =>
    html`<tr class="hk-flag">
      <td>${field(l.field)}</td>
      <td colspan="2" class="dim">alarms when set</td>
      <td>${sev(l.severity)}</td>
      <td>${del}</td>
    </tr>`;
  setHtml(
    box,
    html`<datalist id="hk-known">${fields.map((f) => html`<option value="${f}"></option>`)}</datalist>
      <div class="table-wrap">
        <table id="hk-limit-table">
          <tr>
            <th>Field</th>
            <th>Min</th>
            <th>Max</th>
            <th>Severity</th>
            <th></th>
          </tr>
          ${limits.limits.map(rangeRow)} ${limits.flags.map(flagRow)}
        </table>
      </div>
      ${
        admin
          ? html`<div class="row">
              <button type="button" id="hk-add-range">Add a range</button
              ><button type="button" id="hk-add-flag">Add a flag</button
              ><button type="button" id="hk-save">Save limits</button>
            </div>`
          : html`<p class="dim">An admin sets the limits.</p>`
      }
      <div id="hk-limit-status" aria-live="polite"></div>`,
  );
  if (!admin) return;
  const table = document.getElementById("hk-limit-table");
  const wire = () =>
    table.querySelectorAll(".hk-del").forEach((b) => {
      b.onclick = () => b.closest("tr").remove();
    });
  const addRow = (fragment) => {
    const t = document.createElement("tbody");
    setHtml(t, fragment);
    table.append(...t.children);
    wire();
  };
  wire();
  document.getElementById("hk-add-range").onclick = () =>
    addRow(rangeRow({ field: "", min: null, max: null, severity: "warning" }));
  document.getElementById("hk-add-flag").onclick = () => addRow(flagRow({ field: "", severity: "warning" }));
  document.getElementById("hk-save").onclick = async () => {
    const status = document.getElementById("hk-limit-status");
    const val = (tr, n) => tr.querySelector(`[name=${n}]`).value.trim();
    const numOrNull = (v) => (v === "" ? undefined : Number(v));
    const body = {
      limits: [...table.querySelectorAll("tr.hk-range")].map((tr) => ({
        field: val(tr, "field"),
        min: numOrNull(val(tr, "min")),
        max: numOrNull(val(tr, "max")),
        severity: val(tr, "severity"),
      })),
      flags: [...table.querySelectorAll("tr.hk-flag")].map((tr) => ({
        field: val(tr, "field"),
        severity: val(tr, "severity"),
      })),
    };
    try {
      const saved = await put(`/satellites/${satId}/alarm-limits`, body);
      setHtml(status, html`<p class="ok">Saved: ${saved.limits.length} ranges, ${saved.flags.length} flags.</p>`);
    } catch (e) {
      setHtml(status, problem(e));
    }
  };
}
