// One satellite: its values (editable), its TLE history (add by paste or file), what is on
// board, and its multi-pass calibrations.
import { api, del, items, listOf, patch, post } from "/api.js";
import { html, setHtml } from "/html.js";
import { can } from "/session.js";
import { ageDays, confirmDialog, fmt, problem, satelliteLabel, show } from "/ui.js";

// A satellite's multi-pass calibrations (docs/calibrations.md): pooled bias ± σ, the passes
// used and set aside, and the check against the latest full run; an operator queues a new one.
async function calibrationsSection(id) {
  const el = document.getElementById("calibrations");
  const list = await items(`/satellites/${id}/calibrations?limit=10`);
  const row = (c) => {
    const r = c.result || {},
      k = r.consistency || {};
    const aside = (r.passes_set_aside || []).map((p) => `pass ${p.pass_id}: ${p.reason}`).join(", ") || "—";
    const check =
      k.run_id == null
        ? html`<span class="dim">no full run</span>`
        : html`<span class="${k.consistent ? "ok" : "bad"}">run ${k.run_id}: ${fmt(k.max_abs_z, 1)}σ</span>`;
    const bias = r.mag_bias_nT ? `${fmt(r.mag_bias_nT, 0)} ± ${fmt(r.mag_bias_sigma_nT, 0)}` : "—";
    return html`<tr>
      <td>${c.id}</td>
      <td>${c.from} → ${c.to}</td>
      <td>${c.status}${c.error ? html` <span class="bad">${c.error}</span>` : ""}</td>
      <td>${bias}</td>
      <td>${(r.passes_used || []).length} (${r.samples ?? "—"} readings)</td>
      <td>${aside}</td>
      <td>${fmt(r.residual_rms_nT, 0)}</td>
      <td>${r.consistency ? check : "—"}</td>
    </tr>`;
  };
  const rows = list.length
    ? list.map(row)
    : html`<tr>
        <td colspan="8" class="dim">None yet.</td>
      </tr>`;
  const form = can("operator")
    ? html`<form id="cal-new" class="row">
        <label>From <input id="cal-from" type="datetime-local" required /></label
        ><label>To <input id="cal-to" type="datetime-local" required /></label
        ><button type="submit">Calibrate from these passes</button>
      </form>`
    : "";
  setHtml(
    el,
    html`<h2>Multi-pass calibrations</h2>
      <table id="cal-list">
        <tr>
          <th>Id</th>
          <th>Span (UTC)</th>
          <th>Status</th>
          <th>ΔB ± σ [nT]</th>
          <th>Passes used</th>
          <th>Set aside</th>
          <th>Residual [nT]</th>
          <th>vs latest full run</th>
        </tr>
        ${rows}
      </table>
      ${form}
      <div id="cal-out"></div>`,
  );
  const f = document.getElementById("cal-new");
  if (f) {
    f.onsubmit = async (ev) => {
      ev.preventDefault();
      const z = (x) => new Date(document.getElementById(x).value + "Z").toISOString();
      try {
        await post(`/satellites/${id}/calibrations`, { from: z("cal-from"), to: z("cal-to") });
        await calibrationsSection(id);
      } catch (e) {
        setHtml(document.getElementById("cal-out"), problem(e));
      }
    };
  }
}

// What the gates take as given (security review F3, F16): the uplink limits in force, the
// noise figures the run gates scale with and the on-board gains, shown to everyone who
// reviews a package; only an admin edits them (the API refuses anyone else, 403).
function gates(s, p) {
  const lim = s.limits || {};
  const gains = s.gains ? `k_ω ${fmt(s.gains.k_omega, 1)}, k_a ${fmt(s.gains.k_a, 2)}` : "unknown";
  return html`<p id="sat-gates">
    Uplink limits${s.limits_default ? " (the defaults)" : " (set by an admin)"}: bias σ ≤
    ${fmt(lim.max_mag_bias_sigma_nT, 1)} nT, |ΔB| ≤ ${fmt(lim.max_mag_bias_nT, 0)} nT, gyro bias σ ≤
    ${fmt(lim.max_gyro_bias_sigma_dps, 3)} deg/s, |Δω| ≤ ${fmt(lim.max_gyro_bias_dps, 2)} deg/s, k_ω ≤
    ${fmt(lim.max_k_omega, 0)}, k_a ≤ ${fmt(lim.max_k_a, 1)}. Noise: ${fmt(p.mag_noise_nT, 1)} nT,
    ${fmt(p.gyro_noise_dps, 3)} deg/s. Gains on board: ${gains}. Changes are in the
    <a href="#/audit?object=satellite/${s.id}">audit</a>.
  </p>`;
}

function editForm(s, p) {
  const adminOnly = can("admin")
    ? ""
    : html` disabled title="only an admin sets the noise figures: the run gates scale with them"`;
  const limits = can("admin")
    ? html`<label>Uplink limits (JSON) <input id="se-limits" size="50" placeholder="defaults" value="" /></label>`
    : "";
  const save = can("operator") ? html`<button type="submit">Save</button>` : "";
  const remove = can("admin") ? html` <button type="button" id="se-del">Delete satellite</button>` : "";
  return html`<form id="sat-edit" class="grid">
      <label>Name <input id="se-name" value="${s.name}" /></label
      ><label>Callsign <input id="se-call" value="${s.callsign || ""}" /></label
      ><label>NORAD <input id="se-norad" type="number" value="${s.norad_id ?? ""}" /></label
      ><label
        >Magnetometer noise [nT]
        <input id="se-mnoise" type="number" step="any" value="${p.mag_noise_nT}" ${adminOnly} /></label
      ><label
        >Gyro noise [deg/s]
        <input id="se-gnoise" type="number" step="any" value="${p.gyro_noise_dps}" ${adminOnly} /></label
      ><label
        >Magnetorquer limit [A·m²] <input id="se-dip" type="number" step="any" value="${p.dipole_max_Am2}" /></label
      ><label>Inertia [kg·m²] <input id="se-inertia" size="50" value="${JSON.stringify(p.inertia_kgm2)}" /></label
      >${limits}${save}${remove}
    </form>
    <div id="se-out"></div>`;
}

export async function satellitePage(id) {
  const [s, tles, onboard] = await Promise.all([
    api(`/satellites/${id}`),
    api(`/satellites/${id}/tles`),
    api(`/satellites/${id}/onboard`),
  ]);
  const p = s.params || {};
  const t = listOf(tles);
  const age = !t.length
    ? html`<p class="warn" id="tle-age">No TLE yet: paste one below.</p>`
    : ageDays(t[0].epoch_utc) > 7
      ? html`<p class="warn" id="tle-age">
          The newest TLE is ${fmt(ageDays(t[0].epoch_utc), 0)} days old: predictions and runs need a fresh one.
        </p>`
      : "";
  const tleRows = t.map(
    (x) =>
      html`<tr data-id="${x.id}">
        <td>${x.epoch_utc}</td>
        <td class="${ageDays(x.epoch_utc) > 7 ? "warn" : "ok"}">${fmt(ageDays(x.epoch_utc), 1)} d</td>
        <td class="mono">${x.line1}<br />${x.line2}</td>
        <td>${can("operator") ? html`<button class="tle-del">Delete</button>` : ""}</td>
      </tr>`,
  );
  const addTles = can("operator")
    ? html`<form id="tle-add">
        <label>TLEs (2- or 3-line sets) <textarea id="tle-text" rows="4" cols="72"></textarea></label
        ><label>or a file <input id="tle-file" type="file" accept=".txt,.tle,text/plain" /></label
        ><button type="submit">Add TLEs</button>
      </form>`
    : "";
  const sent = listOf(onboard).map(
    (o) =>
      html`<tr>
        <td>${o.set_at}</td>
        <td><a href="#/uplinks/${o.uplink_id}">${o.uplink_id}</a></td>
        <td>${fmt(o.values.k_omega, 1)}</td>
        <td>${fmt(o.values.k_a, 2)}</td>
        <td>${fmt(o.values.mag_bias_nT, 0)}</td>
        <td>${fmt(o.values.gyro_bias_dps, 3)}</td>
        <td>${o.set_by}</td>
      </tr>`,
  );
  const onboardRows = sent.length
    ? sent
    : html`<tr>
        <td colspan="7" class="dim">Nothing sent yet: the first package marked sent sets what is on board.</td>
      </tr>`;
  show(
    html`<section>
        <h2>${s.name}</h2>
        <p class="row" id="sat-links">
          <a href="#/passes/${s.id}">Passes</a>
          ${can("operator") ? html`<a href="#/upload?satellite=${s.id}" id="sat-upload">Upload a pass</a>` : ""}
          <a href="#/uplinks?satellite=${s.id}" id="sat-uplinks">Uplink packages</a>
        </p>
        ${age}${gates(s, p)}${editForm(s, p)}
      </section>
      <section>
        <h2>TLEs</h2>
        <table id="tles">
          <tr>
            <th>Epoch (UTC)</th>
            <th>Age</th>
            <th>Lines</th>
            <th></th>
          </tr>
          ${tleRows}
        </table>
        ${addTles}
        <div id="tle-out"></div>
      </section>
      <section>
        <h2>On board</h2>
        <table id="onboard">
          <tr>
            <th>Since</th>
            <th>Package</th>
            <th>k_ω</th>
            <th>k_a</th>
            <th>ΔB [nT]</th>
            <th>Δω [deg/s]</th>
            <th>By</th>
          </tr>
          ${onboardRows}
        </table>
      </section>
      <section id="calibrations"></section>`,
  );
  calibrationsSection(id).catch((e) => {
    const el = document.getElementById("calibrations");
    if (el) setHtml(el, problem(e));
  });
  const out = (el, e) => {
    setHtml(document.getElementById(el), problem(e));
  };
  if (can("operator")) {
    document.getElementById("sat-edit").onsubmit = async (ev) => {
      ev.preventDefault();
      const v = (x) => document.getElementById(x).value;
      const body = {
        name: v("se-name"),
        callsign: v("se-call").trim() || null,
        norad_id: v("se-norad") === "" ? null : Number(v("se-norad")),
        dipole_max_Am2: Number(v("se-dip")),
      };
      if (can("admin")) {
        body.mag_noise_nT = Number(v("se-mnoise"));
        body.gyro_noise_dps = Number(v("se-gnoise"));
      }
      try {
        body.inertia_kgm2 = JSON.parse(v("se-inertia"));
        if (can("admin") && v("se-limits").trim()) body.limits = JSON.parse(v("se-limits"));
        await patch(`/satellites/${id}`, body);
        setHtml(document.getElementById("se-out"), html`<p class="ok">Saved.</p>`);
      } catch (e) {
        out("se-out", e);
      }
    };
    document.getElementById("tle-add").onsubmit = async (ev) => {
      ev.preventDefault();
      const f = document.getElementById("tle-file").files[0];
      const text = f ? await f.text() : document.getElementById("tle-text").value;
      try {
        const r = await api(`/satellites/${id}/tles`, {
          method: "POST",
          headers: { "content-type": "text/plain" },
          body: text,
        });
        await satellitePage(id);
        setHtml(document.getElementById("tle-out"), html`<p class="ok">${r.added} new of ${r.received}.</p>`);
      } catch (e) {
        out("tle-out", e);
      }
    };
    for (const tr of document.querySelectorAll("#tles tr[data-id]")) {
      const b = tr.querySelector(".tle-del");
      if (b) {
        b.onclick = async () => {
          const epoch = tr.querySelector("td").textContent;
          const question = `Delete the TLE of epoch ${epoch} (id ${tr.dataset.id}) of ${satelliteLabel(s)}?`;
          if (!(await confirmDialog(question, "Delete TLE"))) return;
          try {
            await del(`/tles/${tr.dataset.id}`);
            await satellitePage(id);
          } catch (e) {
            out("tle-out", e);
          }
        };
      }
    }
  }
  const d = document.getElementById("se-del");
  if (d) {
    d.onclick = async () => {
      if (!(await confirmDialog(`Delete satellite ${satelliteLabel(s)}, id ${s.id}?`, "Delete satellite"))) return;
      try {
        await del(`/satellites/${id}`);
        location.hash = "#/mission";
      } catch (e) {
        out("se-out", e);
      }
    };
  }
}
