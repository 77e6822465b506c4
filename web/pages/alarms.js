// Housekeeping alarms: the table the Overview opens with (open alarms, critical first) and the
// Alarms page (any state, a satellite's or all). An operator acknowledges an alarm here; it
// then leaves the open list and the field's next violation opens a new one.
import { api, items, nextPage, post } from "/api.js";
import { html, setHtml } from "/html.js";
import { can } from "/session.js";
import { problem, show } from "/ui.js";

const HEAD = html`<tr>
  <th>Severity</th>
  <th>Satellite</th>
  <th>Field</th>
  <th>Last value</th>
  <th>Limit</th>
  <th>Violations</th>
  <th>First (UTC)</th>
  <th>Last (UTC)</th>
  <th>State</th>
</tr>`;

function row(a) {
  const ack =
    a.state === "open"
      ? can("operator")
        ? html`<button class="ack" data-alarm="${a.id}">Acknowledge</button>`
        : "open"
      : html`<span class="dim">acknowledged by ${a.acked_by} ${a.acked_at}</span>`;
  return html`<tr id="alarm-${a.id}" class="alarm ${a.severity}">
    <td class="${a.severity === "critical" ? "bad" : "warn"}">${a.severity}</td>
    <td><a href="#/housekeeping/${a.satellite_id}">${a.satellite}</a></td>
    <td>${a.field}</td>
    <td>${a.last_value}</td>
    <td>${a.limit}</td>
    <td>${a.violations}</td>
    <td><a href="#/pass/${a.first_pass_id}">${a.first_utc || "—"}</a></td>
    <td><a href="#/pass/${a.last_pass_id}">${a.last_utc || "—"}</a></td>
    <td>${ack}</td>
  </tr>`;
}

// Fills `table` (with its header) from one page of alarms; `again` re-renders after an ack.
function fill(table, list, again, status) {
  setHtml(table, html`${HEAD}${list.map(row)}`);
  table.querySelectorAll("button.ack").forEach((b) => {
    b.onclick = async () => {
      b.disabled = true;
      try {
        await post(`/alarms/${b.dataset.alarm}/ack`);
        await again();
      } catch (e) {
        setHtml(status, problem(e));
        b.disabled = false;
      }
    };
  });
}

/** The Overview's first section: open alarms, critical first; nothing when there are none. */
export async function openAlarms(box) {
  const list = await items("/alarms?state=open&limit=100");
  if (!list.length) {
    setHtml(box, "");
    return;
  }
  setHtml(
    box,
    html`<h2>Open alarms <span class="bad">(${list.length})</span></h2>
      <div class="table-wrap"><table id="open-alarms"></table></div>
      <div id="alarm-status"></div>
      <p class="dim"><a href="#/alarms">All alarms</a></p>`,
  );
  fill(document.getElementById("open-alarms"), list, () => openAlarms(box), document.getElementById("alarm-status"));
}

/** The Alarms page: by state (open by default) and satellite, a page at a time. */
export async function alarmsPage() {
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  const state = q.get("state") || "open";
  const sats = await items("/satellites?limit=500");
  const option = (v, label, sel) => html`<option value="${v}" ${sel ? "selected" : ""}>${label}</option>`;
  show(
    html`<section>
      <h2>Alarms</h2>
      <form id="af" class="row">
        <label
          >State
          <select id="af-state">
            ${["open", "acknowledged", "all"].map((s) => option(s, s, s === state))}
          </select></label
        >
        <label
          >Satellite
          <select id="af-sat">
            ${option("", "any", !q.get("satellite_id"))}
            ${sats.map((s) => option(s.id, s.name, q.get("satellite_id") === String(s.id)))}
          </select></label
        ><button>Show</button>
      </form>
      <div class="table-wrap"><table id="alarm-list"></table></div>
      <div class="row"><button id="alarm-more" hidden>More</button></div>
      <div id="alarm-status"></div>
    </section>`,
  );
  document.getElementById("af").onsubmit = (ev) => {
    ev.preventDefault();
    const f = new URLSearchParams({ state: document.getElementById("af-state").value });
    const sat = document.getElementById("af-sat").value;
    if (sat) f.set("satellite_id", sat);
    location.hash = `#/alarms?${f}`;
  };
  const f = new URLSearchParams({ state, limit: "100" });
  if (q.get("satellite_id")) f.set("satellite_id", q.get("satellite_id"));
  const table = document.getElementById("alarm-list"),
    more = document.getElementById("alarm-more"),
    status = document.getElementById("alarm-status");
  const page = await api(`/alarms?${f}`);
  fill(table, page.items, alarmsPage, status);
  if (!page.items.length) setHtml(status, html`<p class="dim">No ${state === "all" ? "" : state} alarm.</p>`);
  let next = page.next,
    all = page.items;
  more.hidden = !next;
  more.onclick = async () => {
    const p = await nextPage(next);
    all = all.concat(p.items);
    fill(table, all, alarmsPage, status);
    next = p.next;
    more.hidden = !next;
  };
}
