// The overview: the satellites, the next passes over every station with their countdown (and
// why there may be none), and each satellite's latest runs.
import { api, items, listOf } from "/api.js";
import { appendHtml, html } from "/html.js";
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
        <table id="next">
          <tr>
            <th>Satellite</th>
            <th>Station</th>
            <th>AOS (UTC)</th>
            <th>Countdown</th>
            <th>Max el</th>
            <th>Duration</th>
          </tr>
        </table>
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
  const next = document.getElementById("next");
  nextPassesWhy(listOf(sats), listOf(stations));
  for (const s of sats) {
    for (const st of stations) {
      api(`/satellites/${s.id}/predicted-passes?station=${st.id}&hours=24`)
        .then((p) => {
          for (const q of p.passes.slice(0, 3))
            appendHtml(
              next,
              html`<tr>
                <td>${s.name}</td>
                <td>${st.name}</td>
                <td>${q.aos_utc}</td>
                <td data-aos="${q.aos_utc}">${countdown(q.aos_utc)}</td>
                <td>${fmt(q.max_elevation_deg)}°</td>
                <td>${fmt(q.duration_s / 60)} min</td>
              </tr>`,
            );
        })
        .catch(() => {});
    }
  }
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
