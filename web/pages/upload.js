// Uploading a pass: a file (chosen or dropped) in one of the formats, and what came of it:
// the pass (named with its satellite), its run, warnings and each frame.
import { api, items } from "/api.js";
import { html, setHtml } from "/html.js";
import { problem, satelliteLabel, satelliteOptions, show } from "/ui.js";

export async function upload() {
  const sats = await items("/satellites?limit=500");
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  if (!sats.length) {
    show(
      html`<section>
        <h2>Upload a pass</h2>
        <p class="warn" id="no-sats">No satellite yet: add one on the <a href="#/mission">Mission</a> page first.</p>
      </section>`,
    );
    return;
  }
  show(
    html`<section>
      <h2>Upload a pass</h2>
      <form id="up" class="row">
        <label
          >Satellite
          <select id="sat" required>
            ${satelliteOptions(sats, q.get("satellite"))}
          </select></label
        >
        <label
          >Format
          <select id="fmt">
            <option value="csv">CSV</option>
            <option value="json">JSON</option>
            <option value="ax25-hex">AX.25 hex lines</option>
            <option value="kiss">KISS</option>
            <option value="satnogs">SatNOGS</option>
          </select></label
        >
        <label>File <input id="file" type="file" /></label><button>Upload</button>
      </form>
      <div class="drop" id="drop" tabindex="0">or drop a file here</div>
      <div id="up-out" aria-live="polite"></div>
    </section>`,
  );
  let dropped = null;
  const drop = document.getElementById("drop");
  drop.ondragover = (e) => {
    e.preventDefault();
    drop.classList.add("over");
  };
  drop.ondragleave = () => drop.classList.remove("over");
  drop.ondrop = (e) => {
    e.preventDefault();
    drop.classList.remove("over");
    dropped = e.dataTransfer.files[0];
    drop.textContent = dropped ? dropped.name : "or drop a file here";
  };
  document.getElementById("up").onsubmit = async (ev) => {
    ev.preventDefault();
    const file = dropped || document.getElementById("file").files[0];
    const out = document.getElementById("up-out");
    if (!file) {
      setHtml(out, html`<p class="error">choose a file</p>`);
      return;
    }
    // The form's `required` refuses an empty choice already; this is for a form without it.
    const sat = sats.find((s) => String(s.id) === document.getElementById("sat").value);
    if (!sat) {
      setHtml(out, html`<p class="error">choose a satellite</p>`);
      return;
    }
    const fmtv = document.getElementById("fmt").value;
    const ct = fmtv === "csv" ? "text/csv" : fmtv === "json" ? "application/json" : "application/octet-stream";
    const query = ct === "application/octet-stream" ? `?format=${fmtv}` : "";
    try {
      const r = await api(`/satellites/${sat.id}/passes${query}`, {
        method: "POST",
        headers: { "content-type": ct },
        body: await file.arrayBuffer(),
      });
      const page = [
        html`<p class="ok" id="up-done">
            Filed under ${satelliteLabel(sat)}: pass <a href="#/pass/${r.id}" id="up-pass">${r.id}</a>, ${r.samples}
            samples${r.run_id ? `, run ${r.run_id} queued` : ""}.
          </p>
          ${r.warnings.map((w) => html`<p class="warn">${w}</p>`)}`,
      ];
      if (r.frames.length)
        page.push(
          html`<table>
            <tr>
              <th>Frame</th>
              <th>Kind</th>
              <th>Note</th>
            </tr>
            ${r.frames.map(
              (f) =>
                html`<tr>
                  <td>${f.index}</td>
                  <td class="${f.kind === "error" ? "bad" : f.kind === "all_zero_sensors" ? "warn" : "ok"}">
                    ${f.kind}
                  </td>
                  <td>${f.error || ""}</td>
                </tr>`,
            )}
          </table>`,
        );
      setHtml(out, page);
    } catch (e) {
      setHtml(out, problem(e));
    }
  };
}
