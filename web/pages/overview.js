// The overview: open alarms first, the satellites, the pass schedule over every station sorted
// by AOS with its countdown, overlaps and a polar plot of the next pass (and why there may be
// none), and each satellite's latest runs.
import { api, items, listOf } from "/api.js";
import { appendHtml, html, setHtml } from "/html.js";
import { openAlarms } from "/pages/alarms.js";
import { ageDays, countdown, fmt, show } from "/ui.js";

export async function overview() {
  const [sats, stations] = await Promise.all([items("/satellites?limit=500"), items("/stations?limit=500")]);
  const satRows = sats.map(
    (s) =>
      html`<tr>
        <td>
          <a href="#/passes/${s.id}" title="all passes of ${s.name}">${s.name}</a>
          <a href="#/housekeeping/${s.id}" class="dim">housekeeping</a>
        </td>
        <td>${s.norad_id}</td>
        <td>${s.callsign}</td>
        <td>${s.gains ? JSON.stringify(s.gains) : "—"}</td>
      </tr>`,
  );
  show(
    html`<section id="alarms"></section>
      <section>
        <h2>Satellites</h2>
        <table>
          <tr>
            <th>Name</th>
            <th>NORAD</th>
            <th>Callsign</th>
            <th>Gains</th>
          </tr>
          ${satRows}
        </table>
      </section>
      <section>
        <h2>Next passes</h2>
        <div class="schedule">
          <div>
            <table id="next">
              <tr>
                <th>AOS (UTC)</th>
                <th>Countdown</th>
                <th>Satellite</th>
                <th>Station</th>
                <th>Max el</th>
                <th>Duration</th>
                <th>Notes</th>
              </tr>
            </table>
            <p class="dim">
              Every satellite over every station in the next 24 h, soonest first ·
              <a href="/api/v1/schedule?hours=48&format=ics" download="magops-passes.ics">calendar (iCalendar, 48 h)</a>
            </p>
          </div>
          <figure id="polar" class="polar"></figure>
        </div>
        <p id="next-why" class="warn"></p>
      </section>
      <section>
        <h2>Latest runs</h2>
        <table id="runs">
          <tr>
            <th>Pass</th>
            <th>Run</th>
            <th>Status</th>
            <th>Converged</th>
            <th>ΔB [nT]</th>
            <th>Δω [deg/s]</th>
            <th>Residual [nT]</th>
          </tr>
        </table>
      </section>`,
  );
  // Open alarms come first: what needs an operator now.
  await openAlarms(document.getElementById("alarms"));
  nextPassesWhy(listOf(sats), listOf(stations));
  if (sats.length && stations.length) await schedule();
  const runs = document.getElementById("runs");
  for (const s of sats) {
    const passes = await items(`/satellites/${s.id}/passes?limit=10`);
    for (const p of passes) {
      if (!p.latest_run) {
        appendHtml(
          runs,
          html`<tr>
            <td><a href="#/pass/${p.id}">${p.id}</a></td>
            <td>—</td>
            <td class="dim">no run (${p.samples} samples)</td>
            <td></td>
            <td></td>
            <td></td>
            <td></td>
          </tr>`,
        );
        continue;
      }
      const r = await api(`/runs/${p.latest_run.id}`);
      appendHtml(runs, runRow(p, r, r.result || {}));
    }
  }
}

function runRow(p, r, res) {
  const status = r.status === "succeeded" ? "ok" : r.status === "failed" ? "bad" : "warn";
  const converged = res.batch
    ? res.batch.converged
      ? html`<span class="ok">yes</span>`
      : html`<span class="bad">no</span>`
    : res.mode === "calibration_only"
      ? html`<span class="warn">calibration only</span>`
      : "";
  const bias = res.batch ? fmt(res.batch.mag_bias_nT, 0) : res.calibration ? fmt(res.calibration.mag_bias_nT, 0) : "";
  return html`<tr>
    <td><a href="#/pass/${p.id}">${p.id}</a> ${p.start_utc}</td>
    <td>${r.id}</td>
    <td class="${status}">${r.status}</td>
    <td>${converged}</td>
    <td>${bias}</td>
    <td>${fmt(res.gyro_bias_dps, 3)}</td>
    <td>${res.batch ? fmt(res.batch.residual_rms_nT) : ""}</td>
  </tr>`;
}

// Why "Next passes" may be empty or wrong: no satellite, no station, a stale TLE, or no pass
// above any mask in the next 24 h.
async function nextPassesWhy(sats, stations) {
  const why = document.getElementById("next-why");
  const say = (t) => {
    appendHtml(why, html`${why.hasChildNodes() ? html`<br />` : ""}${t}`);
  };
  if (!sats.length) return say(html`No satellite yet: add one on the <a href="#/mission">Mission</a> page.`);
  if (!stations.length)
    return say(
      html`No ground station yet: add one, with its elevation mask, on the <a href="#/mission">Mission</a> page.`,
    );
  let any = false;
  for (const s of sats) {
    const t = listOf(await api(`/satellites/${s.id}/tles`));
    if (!t.length) {
      say(html`${s.name} has no TLE: add one on <a href="#/satellite/${s.id}">its page</a>.`);
      continue;
    }
    if (ageDays(t[0].epoch_utc) > 7)
      say(
        html`The TLE of ${s.name} is ${fmt(ageDays(t[0].epoch_utc), 0)} days old: predictions drift; add a fresh one on
          <a href="#/satellite/${s.id}">its page</a>.`,
      );
    for (const st of stations) {
      const p = await api(`/satellites/${s.id}/predicted-passes?station=${st.id}&hours=24`).catch(() => null);
      if (p && p.passes && p.passes.length) any = true;
    }
  }
  if (!any && !why.hasChildNodes()) say("No pass above any station's elevation mask in the next 24 hours.");
}

// The schedule (GET /schedule): sorted by AOS, overlaps at one station marked, approved
// packages waiting named; the next pass's track drawn on a polar plot (and any row's on click).
async function schedule() {
  const sch = await api("/schedule?hours=24&track_step_s=10");
  const next = document.getElementById("next");
  const passes = sch.passes.slice(0, 30);
  passes.forEach((q, i) => {
    const notes = [];
    if (q.overlaps.length)
      notes.push(
        html`<span class="warn" title="the station can track only one"
          >overlaps ${q.overlaps.map((j) => sch.passes[j].satellite).join(", ")}</span
        >`,
      );
    if (q.uplinks_waiting.length)
      notes.push(html`<a href="#/uplinks" class="ok">package ${q.uplinks_waiting.join(", ")} waiting</a>`);
    if (q.partial) notes.push(html`<span class="dim">cut by the window</span>`);
    appendHtml(
      next,
      html`<tr class="pass-row${q.overlaps.length ? " overlap" : ""}" data-i="${i}">
        <td>${q.aos_utc}</td>
        <td data-aos="${q.aos_utc}">${countdown(q.aos_utc)}</td>
        <td>${q.satellite}</td>
        <td>${q.station}</td>
        <td>${fmt(q.max_elevation_deg)}°</td>
        <td>${fmt(q.duration_s / 60)} min</td>
        <td>${notes}</td>
      </tr>`,
    );
  });
  const polar = document.getElementById("polar");
  const draw = (i) => {
    next.querySelectorAll("tr.pass-row").forEach((tr) => tr.classList.toggle("chosen", tr.dataset.i === String(i)));
    setHtml(polar, polarPlot(passes[i]));
  };
  next.querySelectorAll("tr.pass-row").forEach((tr) => {
    tr.onclick = () => draw(Number(tr.dataset.i));
  });
  if (passes.length) draw(0);
}

// Azimuth (clockwise from north) and elevation on a polar plot: the zenith at the centre, the
// horizon the outer ring, rings at 30° and 60°; the track from AOS (dot) to LOS (arrow).
function polarPlot(q) {
  const R = 90,
    c = 100;
  const at = (az, el) => {
    const r = (R * (90 - Math.max(0, el))) / 90,
      a = (az * Math.PI) / 180;
    return [c + r * Math.sin(a), c - r * Math.cos(a)];
  };
  const pts = (q.track || []).map((p) => at(p.azimuth_deg, p.elevation_deg));
  const line = pts.map(([x, y]) => `${x.toFixed(1)},${y.toFixed(1)}`).join(" ");
  const first = pts[0],
    last = pts[pts.length - 1];
  const rings = [90, 60, 30].map((el) => html`<circle cx="${c}" cy="${c}" r="${(R * (90 - el)) / 90 || 1}" />`);
  const labels = [
    ["N", c, 8],
    ["E", 196, c + 4],
    ["S", c, 198],
    ["W", 4, c + 4],
  ].map(([t, x, y]) => html`<text x="${x}" y="${y}" text-anchor="middle">${t}</text>`);
  return html`<svg viewBox="0 0 200 205" role="img" aria-label="sky track of ${q.satellite} over ${q.station}">
      <g class="polar-grid">
        ${rings}
        <line x1="10" y1="${c}" x2="190" y2="${c}" />
        <line x1="${c}" y1="10" x2="${c}" y2="190" />
      </g>
      <g class="polar-labels">${labels}</g>
      ${
        pts.length
          ? html`<polyline class="polar-track" points="${line}" />
              <circle class="polar-aos" cx="${first[0]}" cy="${first[1]}" r="3" />
              <circle class="polar-los" cx="${last[0]}" cy="${last[1]}" r="2" />`
          : ""
      }
    </svg>
    <figcaption>
      ${q.satellite} over ${q.station}: AOS ${q.aos_utc} at ${fmt(q.aos_azimuth_deg, 0)}°, max el
      ${fmt(q.max_elevation_deg)}°, LOS at ${fmt(q.los_azimuth_deg, 0)}° (dot: AOS)
    </figcaption>`;
}
