// What every page shares: the main area, figures, a problem shown, a confirmation, a copy.
import { html, setHtml } from "/html.js";

export const main = document.getElementById("main");

export const fmt = (x, d = 1) =>
  x === null || x === undefined
    ? "—"
    : Array.isArray(x)
      ? "[" + x.map((v) => fmt(v, d)).join(", ") + "]"
      : Number(x).toFixed(d);

export const ageDays = (t) => (Date.now() - Date.parse(t)) / 86400e3;

/** Puts a page in the main area and moves the focus there. */
export function show(fragment) {
  setHtml(main, fragment);
  main.focus();
}

/** An error for the reader: its message, the row and field it names, and its reasons. */
export function problem(e) {
  const p = e.problem;
  const reasons =
    p && p.reasons && p.reasons.length
      ? html`<ul class="reasons">
          ${p.reasons.map((r) => html`<li>${r}</li>`)}
        </ul>`
      : "";
  const row = p && p.row ? " (row " + p.row + ")" : "";
  const field = p && p.field ? html` [${p.field}]` : "";
  return html`<div class="error" role="alert">
    <p>${e.message}${row}${field}</p>
    ${reasons}
  </div>`;
}

/** A satellite as a confirmation names it: "SIRIUSSAT-1 (NORAD 43595)". */
export const satelliteLabel = (s) => `${s.name} (${s.norad_id ? `NORAD ${s.norad_id}` : "no NORAD id"})`;

// A form's satellite choice: an explicit "choose" first, and `chosen` (the satellite the
// caller came from) selected if it is one of them; never silently the newest, under which a
// pass was once filed by mistake.
export function satelliteOptions(sats, chosen) {
  const known = sats.some((s) => String(s.id) === String(chosen));
  return [
    html`<option value="" ${known ? "" : "selected"}>— choose a satellite —</option>`,
    sats.map((s) => {
      const selected = String(s.id) === String(chosen) ? "selected" : "";
      return html`<option value="${s.id}" ${selected}>${satelliteLabel(s)}</option>`;
    }),
  ];
}

export function countdown(t) {
  const s = Math.round((Date.parse(t) - Date.now()) / 1000);
  if (s <= 0) return "in progress";
  const h = Math.floor(s / 3600),
    m = Math.floor((s % 3600) / 60),
    r = s % 60;
  return `${h}h ${String(m).padStart(2, "0")}m ${String(r).padStart(2, "0")}s`;
}

// A modal question before an act that cannot be taken back (a transmission, a removal):
// a <dialog>, so that it is focus-trapped, closes on Escape and is read out as a dialog.
// Resolves true only on the confirm button.
export function confirmDialog(question, yes) {
  return new Promise((resolve) => {
    const d = document.createElement("dialog");
    d.id = "confirm";
    d.setAttribute("aria-labelledby", "confirm-q");
    setHtml(
      d,
      html`<p id="confirm-q">${question}</p>
        <form method="dialog" class="row">
          <button value="no" id="confirm-no">Cancel</button><button value="yes" id="confirm-ok">${yes}</button>
        </form>`,
    );
    d.addEventListener("close", () => {
      d.remove();
      resolve(d.returnValue === "yes");
    });
    document.body.append(d);
    d.showModal();
    document.getElementById("confirm-no").focus();
  });
}

// Copies `text` to the clipboard, saying so in `status` (an aria-live element). Without the
// clipboard API (a page not served over https or localhost), selects `node` for Ctrl+C.
export async function copyText(text, node, status) {
  try {
    // A browser may leave the promise pending while it asks for permission: 3 s at most.
    const timeout = new Promise((_, no) => setTimeout(() => no(new Error("timeout")), 3000));
    await Promise.race([navigator.clipboard.writeText(text), timeout]);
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
export function consistencyHtml(res) {
  const c = res.consistency,
    u = res.uplink,
    o = res.outliers;
  if (!c || !u) {
    return html`<p class="warn" id="consistency">
      This run predates the consistency checks: rerun it before building an uplink.
    </p>`;
  }
  const pairs = c.pairs.map(
    (p) =>
      html`<tr>
        <td>${p.a} → ${p.b}</td>
        <td>${fmt(p.difference_nT, 0)}</td>
        <td>${fmt(p.sigma_nT, 0)}</td>
        <td class="${p.consistent ? "ok" : "bad"}">${fmt(p.max_z, 1)}σ</td>
      </tr>`,
  );
  const refusals = u.refusals.length
    ? html`<ul class="bad">
        ${u.refusals.map((r) => html`<li>${r}</li>`)}
      </ul>`
    : html`<p class="ok">An uplink may be built from this run.</p>`;
  const steps = (res.batch.bias_steps || []).map(
    (s) => html`<li>from ${s.time_utc}: ${fmt(s.delta_nT, 0)} ± ${fmt(s.delta_sigma_nT, 0)} nT</li>`,
  );
  const outliers = o
    ? html`<p>
        Outliers set aside: ${o.count} readings (calibration ${o.calibration} samples, batch ${o.batch}, filter
        ${o.filter})
      </p>`
    : "";
  return html`<div id="consistency">
    <h3>Consistency: <span class="${c.verdict === "consistent" ? "ok" : "bad"}">${c.verdict}</span></h3>
    <table>
      <tr>
        <th>Pair</th>
        <th>Difference [nT]</th>
        <th>Combined σ [nT]</th>
        <th>Worst axis</th>
      </tr>
      ${pairs}
    </table>
    <h3>For the uplink</h3>
    <p>ΔB ${fmt(u.mag_bias_nT, 0)} ± ${fmt(u.mag_bias_sigma_nT, 1)} nT from <b>${u.source}</b></p>
    ${refusals}
    ${
      steps.length
        ? html`<h3>Bias steps</h3>
            <ul>
              ${steps}
            </ul>`
        : ""
    }
    ${outliers}
  </div>`;
}
