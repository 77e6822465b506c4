// A satellite's passes, newest first, a page at a time ("More" follows the `next` link),
// filtered by station and start time.
import { api, items, nextPage } from "/api.js";
import { appendHtml, html, setHtml } from "/html.js";
import { can } from "/session.js";
import { problem, show } from "/ui.js";

export async function passList(satId) {
  const [s, stations] = await Promise.all([api(`/satellites/${satId}`), items("/stations?limit=500")]);
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  const stationOptions = stations.map(
    (st) => html`<option value="${st.id}" ${q.get("station") === String(st.id) ? "selected" : ""}>${st.name}</option>`,
  );
  const latestRun = (p) =>
    p.latest_run
      ? html`<a href="#/pass/${p.id}/run/${p.latest_run.id}">${p.latest_run.id}</a> ${p.latest_run.status}`
      : "—";
  show(
    html`<section>
      <h2>Passes of ${s.name}</h2>
      <p class="row">
        ${can("operator") ? html`<a href="#/upload?satellite=${s.id}" id="passes-upload">Upload a pass</a>` : ""}
        <a href="#/satellite/${s.id}">The satellite's page</a>
      </p>
      <form id="pf" class="row">
        <label
          >Station
          <select id="pf-station">
            <option value="">any</option>
            ${stationOptions}
          </select></label
        >
        <label>From <input id="pf-from" placeholder="2026-01-01T00:00:00Z" value="${q.get("from") || ""}" /></label
        ><label>To <input id="pf-to" value="${q.get("to") || ""}" /></label><button>Filter</button>
      </form>
      <div class="table-wrap">
        <table id="plist" class="reflow">
          <tr>
            <th>Pass</th>
            <th>Start (UTC)</th>
            <th>End (UTC)</th>
            <th>Samples</th>
            <th>Format</th>
            <th>Station</th>
            <th>Latest run</th>
          </tr>
        </table>
      </div>
      <div class="row"><button id="more" hidden>More</button><span id="pcount" class="dim"></span></div>
      <div id="perr"></div>
    </section>`,
  );
  document.getElementById("pf").onsubmit = (ev) => {
    ev.preventDefault();
    const f = new URLSearchParams();
    for (const k of ["station", "from", "to"]) {
      const v = document.getElementById(`pf-${k}`).value.trim();
      if (v) f.set(k, v);
    }
    location.hash = `#/passes/${satId}?${f}`;
  };
  const t = document.getElementById("plist"),
    more = document.getElementById("more");
  let shown = 0;
  const add = (page) => {
    for (const p of page.items)
      appendHtml(
        t,
        html`<tr>
          <td data-label="Pass"><a href="#/pass/${p.id}">${p.id}</a></td>
          <td data-label="Start (UTC)">${p.start_utc}</td>
          <td data-label="End (UTC)">${p.end_utc}</td>
          <td data-label="Samples">${p.samples}</td>
          <td data-label="Format">${p.format}</td>
          <td data-label="Station">${(stations.find((st) => st.id === p.station_id) || {}).name || ""}</td>
          <td data-label="Latest run">${latestRun(p)}</td>
        </tr>`,
      );
    shown += page.items.length;
    document.getElementById("pcount").textContent = `${shown} shown${page.next ? ", more after these" : ""}`;
    more.hidden = !page.next;
    more.onclick = async () => {
      try {
        add(await nextPage(page.next));
      } catch (e) {
        setHtml(document.getElementById("perr"), problem(e));
      }
    };
  };
  if (!q.has("limit")) q.set("limit", "50");
  try {
    add(await api(`/satellites/${satId}/passes?${q}`));
  } catch (e) {
    setHtml(document.getElementById("perr"), problem(e));
  }
}
