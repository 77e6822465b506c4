// Uplink packages: building a draft from a run, the list, and one package with what an
// approver reviews, its bytes, its actions (approve, transmit, mark sent, cancel) and its trail.
import { api, items, listOf, post } from "/api.js";
import { appendHtml, html, join, setHtml } from "/html.js";
import { can } from "/session.js";
import {
  confirmDialog,
  consistencyHtml,
  countdown,
  fmt,
  problem,
  satelliteLabel,
  satelliteOptions,
  show,
} from "/ui.js";

export async function uplinks() {
  const sats = await items("/satellites?limit=500");
  // The satellite the caller came from: `?satellite=ID`, or the package shown; else none.
  const [path, query] = location.hash.split("?");
  const id = path.split("/")[2];
  const shown = id ? await api(`/uplinks/${id}`) : null;
  const chosen = new URLSearchParams(query || "").get("satellite") ?? (shown && shown.satellite_id);
  const form = !sats.length
    ? html`<p class="warn" id="no-sats">
        No satellite yet, so no package: add one on the <a href="#/mission">Mission</a> page first.
      </p>`
    : can("operator")
      ? html`<form id="mk" class="row">
            <label
              >Satellite
              <select id="usat" required>
                ${satelliteOptions(sats, chosen)}
              </select></label
            >
            <label
              >Run
              <select id="urun" required></select></label
            ><label
              >Bias from multi-pass calibration (id, optional) <input id="ucal" type="number" min="1" size="6" /></label
            ><label>k_ω [A·m²·s/T] <input id="ukw" type="number" step="any" placeholder="proposed" /></label
            ><label>k_a [A·m²/T] <input id="uka" type="number" step="any" placeholder="proposed" /></label
            ><button>Build draft</button>
          </form>
          <div id="mk-out" aria-live="polite"></div>`
      : "";
  show(
    html`<section>
        <h2>Uplink packages</h2>
        ${form}
        <div id="list"></div>
      </section>
      <div id="detail"></div>`,
  );
  const mk = document.getElementById("mk");
  // The run is picked from the satellite's succeeded runs, newest first, with its verdict.
  const fillRuns = async () => {
    const sel = document.getElementById("urun");
    const sat = document.getElementById("usat").value;
    if (!sat) {
      setHtml(sel, html`<option value="">choose a satellite first</option>`);
      return;
    }
    const passes = listOf(await api(`/satellites/${sat}/passes`));
    const options = passes
      .filter((p) => p.latest_run && p.latest_run.status === "succeeded")
      .map(
        (p) => html`<option value="${p.latest_run.id}">run ${p.latest_run.id} · pass ${p.id} · ${p.start_utc}</option>`,
      );
    setHtml(sel, options.length ? options : html`<option value="" disabled>no succeeded run</option>`);
  };
  if (mk) {
    document.getElementById("usat").onchange = fillRuns;
    await fillRuns();
    mk.onsubmit = async (ev) => {
      ev.preventDefault();
      const out = document.getElementById("mk-out");
      const sat = document.getElementById("usat").value;
      const run = document.getElementById("urun").value;
      // `required` refuses these in the browser already; the words are for a form without it.
      if (!sat || !run) {
        setHtml(out, html`<p class="error">${sat ? "choose a run" : "choose a satellite"}</p>`);
        return;
      }
      const body = { run_id: Number(run) };
      const cal = document.getElementById("ucal").value;
      if (cal !== "") body.calibration_id = Number(cal);
      const kw = document.getElementById("ukw").value,
        ka = document.getElementById("uka").value;
      if (kw !== "" || ka !== "") {
        body.k_omega = Number(kw);
        body.k_a = Number(ka);
      }
      setHtml(out, html`<p class="dim">building (the gain design takes a few seconds)…</p>`);
      try {
        const u = await post(`/satellites/${sat}/uplinks`, body);
        setHtml(out, "");
        location.hash = `#/uplinks/${u.id}`;
      } catch (e) {
        setHtml(out, problem(e));
      }
    };
  }
  const rows = [];
  for (const s of sats) {
    for (const u of await items(`/satellites/${s.id}/uplinks?limit=100`)) {
      rows.push(
        html`<tr>
          <td><a href="#/uplinks/${u.id}">${u.id}</a></td>
          <td>${s.name}</td>
          <td>${u.sequence}</td>
          <td>${u.state}</td>
          <td>${u.created_by}</td>
          <td>${u.approved_by || ""}</td>
        </tr>`,
      );
    }
  }
  setHtml(
    document.getElementById("list"),
    html`<table>
      <tr>
        <th>Id</th>
        <th>Satellite</th>
        <th>Seq</th>
        <th>State</th>
        <th>Author</th>
        <th>Approver</th>
      </tr>
      ${rows}
    </table>`,
  );
  if (shown) uplinkDetail(shown, sats);
}

async function uplinkDetail(u, sats) {
  const f = u.fields;
  const sat = sats.find((s) => s.id === u.satellite_id);
  const satName = sat ? satelliteLabel(sat) : `satellite ${u.satellite_id}`;
  const state = u.state === "approved" || u.state === "sent" ? "ok" : u.state === "cancelled" ? "bad" : "warn";
  const design = u.design
    ? html`<p class="dim">
        Proposed by the gain design: settles ${u.design.settled}/${u.design.starts} starts, reaches 10° in
        ${fmt(u.design.settle_time_s / 3600)} h, steady error ${fmt(u.design.steady_error_deg)}°, peak dipole
        ${fmt(u.design.peak_dipole_am2, 3)} A·m².
      </p>`
    : "";
  const bytes = u.downloadable
    ? "Approved: operators download the transmit-ready bytes below (each download is audited)."
    : u.state === "approved"
      ? "Expired: past valid_until, the package can no longer be downloaded; build a new one."
      : "Transmit-ready bytes are given only once the package is approved, and only as an audited download.";
  const actions = [];
  // The server says whether this caller's approval would be taken (two-person rule, role,
  // state, expiry): the button only then, the reason otherwise.
  if (u.may_approve) actions.push(html`<button id="approve">Approve</button>`);
  else if (u.state === "draft" && u.why_not)
    actions.push(html`<p class="warn" id="why-not">Not yours to approve: ${u.why_not}</p>`);
  if (u.downloadable && can("operator")) {
    const formats = ["kiss", "ax25", "raw", "hex"];
    actions.push(
      join(
        formats.map((x) => html`<a href="/api/v1/uplinks/${u.id}/download?format=${x}" download>Download ${x}</a>`),
        " ",
      ),
    );
  }
  // The TNC (`--tnc`) takes the same KISS frame as the download; the server answers 503 when
  // none is configured or it does not take the frame.
  if (u.downloadable && can("operator")) actions.push(html`<button id="transmit">Transmit to TNC</button>`);
  if (u.state === "approved" && can("operator")) actions.push(html`<button id="sent">Mark sent</button>`);
  if ((u.state === "draft" || u.state === "approved") && can("operator"))
    actions.push(html`<button id="cancel">Cancel</button>`);
  setHtml(
    document.getElementById("detail"),
    html`<section>
      <h2>Uplink ${u.id} · sequence ${u.sequence} · <span class="${state}" id="state">${u.state}</span></h2>
      <table>
        <tr>
          <th>NORAD</th>
          <td>${f.norad_id}</td>
          <th>Valid</th>
          <td>${f.valid_from_utc} – ${f.valid_until_utc}</td>
        </tr>
        <tr>
          <th>k_ω</th>
          <td>${fmt(f.k_omega, 1)} A·m²·s/T</td>
          <th>k_a</th>
          <td>${fmt(f.k_a, 2)} A·m²/T</td>
        </tr>
        <tr>
          <th>ΔB</th>
          <td>${fmt(f.mag_bias_nT, 0)} nT</td>
          <th>Δω</th>
          <td>${fmt(f.gyro_bias_dps, 3)} deg/s</td>
        </tr>
        <tr>
          <th>From → to</th>
          <td>${u.source} → ${u.destination}</td>
          <th>Author / approver</th>
          <td>${u.created_by} / ${u.approved_by || "—"}</td>
        </tr>
      </table>
      <h3>Review</h3>
      <div id="review"><p class="dim">loading the run, what is on board and the next pass…</p></div>
      ${design}
      <h3>Bytes</h3>
      <p class="dim" id="bytes">${bytes}</p>
      <div class="row" id="actions">${actions}</div>
      <div id="act-out"></div>
      <h3>Audit trail</h3>
      <table id="trail">
        <tr>
          <th>When</th>
          <th>Who</th>
          <th>Action</th>
          <th>Detail</th>
        </tr>
      </table>
    </section>`,
  );
  review(u).catch((e) => {
    setHtml(document.getElementById("review"), problem(e));
  });
  items(`/audit?object=uplink/${u.id}&limit=500`)
    .then((rows) => {
      const t = document.getElementById("trail");
      for (const a of rows.reverse())
        appendHtml(
          t,
          html`<tr>
            <td>${a.at}</td>
            <td>${a.user || "system"}</td>
            <td>${a.action}</td>
            <td>${a.detail || ""}</td>
          </tr>`,
        );
    })
    .catch(() => {});
  // Approving, marking sent and cancelling cannot be undone: each asks first, naming the package,
  // its satellite and its values.
  const values =
    `k_ω ${fmt(f.k_omega, 1)} A·m²·s/T, k_a ${fmt(f.k_a, 2)} A·m²/T, ΔB ${fmt(f.mag_bias_nT, 0)} nT, ` +
    `Δω ${fmt(f.gyro_bias_dps, 3)} deg/s`;
  const ask = {
    approve: [`Approve uplink ${u.id} (sequence ${u.sequence}) for ${satName}: ${values}?`, "Approve"],
    sent: [
      `Mark uplink ${u.id} (sequence ${u.sequence}) sent to ${satName}? Its values become what is on board: ${values}.`,
      "Mark sent",
    ],
    cancel: [
      `Cancel uplink ${u.id} (sequence ${u.sequence}) for ${satName}? A cancelled package is never approved or sent.`,
      "Cancel uplink",
    ],
  };
  for (const a of ["approve", "sent", "cancel"]) {
    const b = document.getElementById(a);
    if (b) {
      b.onclick = async () => {
        if (ask[a] && !(await confirmDialog(...ask[a]))) return;
        try {
          await post(`/uplinks/${u.id}/${a}`);
          uplinks();
        } catch (e) {
          setHtml(document.getElementById("act-out"), problem(e));
        }
      };
    }
  }
  const tx = document.getElementById("transmit");
  if (tx) tx.onclick = () => transmit(u, tx);
}

// Hands an approved package to the TNC after a confirmation naming what goes where, and shows
// how many bytes the TNC took, or the server's reason (503 without a TNC, 409 if expired).
async function transmit(u, button) {
  const out = document.getElementById("act-out");
  const question =
    `Transmit uplink ${u.id} (sequence ${u.sequence}, ${u.source} → ${u.destination}) to the TNC now? ` +
    "It goes on the air as soon as the TNC keys up.";
  if (!(await confirmDialog(question, "Transmit"))) return;
  button.disabled = true;
  setHtml(out, html`<p class="dim">handing the frame to the TNC…</p>`);
  try {
    const r = await post(`/uplinks/${u.id}/transmit`);
    setHtml(
      out,
      html`<p class="ok" id="transmit-out" role="status">
        The TNC at ${r.tnc} accepted ${r.bytes_accepted} bytes (the KISS frame around ${r.ax25_bytes} bytes of AX.25,
        ${r.source} → ${r.destination}). Mark the package sent once it went up.
      </p>`,
    );
  } catch (e) {
    setHtml(out, problem(e));
  } finally {
    button.disabled = false;
  }
}

// One value of the review: new, on board, the change and its σ, a row per axis for a vector.
function reviewRows(name, unit, value, board, sigma, d) {
  const arr = (x) => (Array.isArray(x) ? x : [x]);
  const v = arr(value),
    b = board === undefined || board === null ? null : arr(board),
    sg = sigma === undefined || sigma === null ? null : arr(sigma);
  return v.map(
    (x, i) =>
      html`<tr>
        <th>${name}${v.length > 1 ? "xyz"[i] : ""}</th>
        <td>${fmt(x, d)}</td>
        <td>${b ? fmt(b[i], d) : "—"}</td>
        <td>${b ? fmt(x - b[i], d) : "—"}</td>
        <td>${sg ? "± " + fmt(sg[i], d) : "—"}</td>
        <td>${unit}</td>
      </tr>`,
  );
}

const figures = (d) =>
  `settles ${d.settled}/${d.starts} starts, 10° in ${fmt(d.settle_time_s / 3600)} h, ` +
  `steady error ${fmt(d.steady_error_deg)}°, peak dipole ${fmt(d.peak_dipole_am2, 3)} A·m²`;

// What an approver signs: each value beside the one on board and the change, with its σ from
// the run (linked, with its consistency verdict), and the pass the package is meant for.
async function review(u) {
  const [run, onboard, stations] = await Promise.all([
    api(`/runs/${u.run_id}`),
    api(`/satellites/${u.satellite_id}/onboard`),
    api("/stations"),
  ]);
  const res = run.result || {},
    up = res.uplink || {},
    f = u.fields;
  const now = (listOf(onboard)[0] || {}).values || {};
  const rows = [
    reviewRows("k_ω", "A·m²·s/T", f.k_omega, now.k_omega, null, 1),
    reviewRows("k_a", "A·m²/T", f.k_a, now.k_a, null, 2),
    reviewRows("ΔB", "nT", f.mag_bias_nT, now.mag_bias_nT, up.mag_bias_sigma_nT, 0),
    reviewRows("Δω", "deg/s", f.gyro_bias_dps, now.gyro_bias_dps, res.gyro_bias_sigma_dps, 3),
  ];
  const runPage = run.pass_id ? `#/pass/${run.pass_id}/run/${run.id}` : `#/uplinks/${u.id}`;
  const page = [
    html`<p>From <a href="${runPage}">run ${run.id}</a>:</p>
      ${consistencyHtml(res)}
      <table id="review-table">
        <tr>
          <th></th>
          <th>New</th>
          <th>On board</th>
          <th>Change</th>
          <th>1σ</th>
          <th></th>
        </tr>
        ${rows}
      </table>`,
  ];
  if (u.design) page.push(html`<p>Gain design: ${figures(u.design)}.</p>`);
  if (u.design && u.design.onboard)
    page.push(
      html`<p id="design-onboard">
        The gains on board now (k_ω ${fmt(u.design.onboard.k_omega, 1)}, k_a ${fmt(u.design.onboard.k_a, 2)}) over the
        same starts: ${figures(u.design.onboard)}.
      </p>`,
    );
  const station = listOf(stations).find((s) => s.callsign && s.callsign === u.source);
  if (station) {
    const p = await api(`/satellites/${u.satellite_id}/predicted-passes?station=${station.id}&hours=24`).catch(
      () => null,
    );
    const next = p && p.passes && p.passes.find((q) => Date.parse(q.los_utc || q.aos_utc) > Date.now());
    page.push(
      next
        ? html`<p id="meant-for">
            Meant for the next pass over ${station.name}: AOS ${next.aos_utc},
            <span data-aos="${next.aos_utc}">${countdown(next.aos_utc)}</span> from now; the package is valid until
            ${f.valid_until_utc}.
          </p>`
        : html`<p class="warn" id="meant-for">No pass over ${station.name} in the next 24 h.</p>`,
    );
  } else page.push(html`<p class="warn" id="meant-for">No station with the callsign ${u.source}.</p>`);
  setHtml(document.getElementById("review"), page);
}
