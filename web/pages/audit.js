// The audit log, newest first, a page at a time, filtered by actor, action (one of those the
// server writes), object and time; each object links to its page where it has one.
import { api, nextPage } from "/api.js";
import { appendHtml, html, setHtml } from "/html.js";
import { problem, show } from "/ui.js";

// The actions the server writes to the audit (`audit(` in server/src), by area.
export const ACTIONS = [
  "calibration.queue",
  "calibration.succeeded",
  "calibration.failed",
  "pass.upload",
  "pass.live",
  "pass.closed",
  "run.queue",
  "run.succeeded",
  "run.failed",
  "run.cancel",
  "satellite.create",
  "satellite.edit",
  "satellite.delete",
  "station.create",
  "station.edit",
  "station.delete",
  "tle.upload",
  "tle.delete",
  "tle.fetch",
  "tle.fetch_failed",
  "tle_source.set",
  "token.create",
  "token.enrol",
  "token.revoke",
  "uplink.create",
  "uplink.approve",
  "uplink.sent",
  "uplink.cancel",
  "uplink.download",
  "uplink.transmit",
  "uplink.transmit_failed",
  "user.create",
  "user.role",
  "user.disable",
  "user.enable",
  "webhook.set",
  "webhook.test",
  "webhook.delivered",
  "webhook.failed",
  "webhook.gave_up",
];

// Where an object (`kind/id`) is shown: a run through its pass (#/run/ looks it up), stations
// and users on the Mission page; other kinds (a TLE, a token) have no page.
const PAGES = {
  satellite: (id) => `#/satellite/${id}`,
  pass: (id) => `#/pass/${id}`,
  run: (id) => `#/run/${id}`,
  uplink: (id) => `#/uplinks/${id}`,
  station: () => "#/mission",
  user: () => "#/mission",
};

/** An audit object as a link to its page, or as text where it has none. */
export function objectLink(object) {
  const [kind, id, ...rest] = String(object || "").split("/");
  const page = PAGES[kind];
  if (!page || !/^\d+$/.test(id || "") || rest.length) return html`${object || ""}`;
  return html`<a href="${page(id)}" class="audit-object">${object}</a>`;
}

export async function audit() {
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  const field = (k, label, ph) =>
    html`<label>${label} <input id="af-${k}" placeholder="${ph}" value="${q.get(k) || ""}" /></label>`;
  const chosen = q.get("action") || "";
  // An action this list lacks (a newer server's) stays selectable when it came in the link.
  const actions = ACTIONS.includes(chosen) || !chosen ? ACTIONS : [chosen, ...ACTIONS];
  const actionField = html`<label
    >Action
    <select id="af-action">
      <option value="">any</option>
      ${actions.map((a) => html`<option value="${a}" ${a === chosen ? "selected" : ""}>${a}</option>`)}
    </select></label
  >`;
  const fields = [
    field("actor", "Who", "user name"),
    actionField,
    field("object", "Object", "uplink/3"),
    field("from", "From", "2026-01-01T00:00:00Z"),
    field("to", "To", ""),
  ];
  show(
    html`<section>
      <h2>Audit trail</h2>
      <form id="af" class="row">${fields}<button>Filter</button></form>
      <table id="alist">
        <tr>
          <th>When</th>
          <th>Who</th>
          <th>Action</th>
          <th>Object</th>
          <th>Detail</th>
        </tr>
      </table>
      <div class="row"><button id="amore" hidden>More</button><span id="acount" class="dim"></span></div>
      <div id="aerr"></div>
    </section>`,
  );
  document.getElementById("af").onsubmit = (ev) => {
    ev.preventDefault();
    const f = new URLSearchParams();
    for (const k of ["actor", "action", "object", "from", "to"]) {
      const v = document.getElementById(`af-${k}`).value.trim();
      if (v) f.set(k, v);
    }
    location.hash = `#/audit?${f}`;
  };
  const t = document.getElementById("alist"),
    more = document.getElementById("amore");
  let shown = 0;
  const add = (page) => {
    for (const a of page.items)
      appendHtml(
        t,
        html`<tr>
          <td>${a.at}</td>
          <td>${a.user || "system"}</td>
          <td>${a.action}</td>
          <td>${objectLink(a.object)}</td>
          <td>${a.detail || ""}</td>
        </tr>`,
      );
    shown += page.items.length;
    document.getElementById("acount").textContent = `${shown} shown${page.next ? ", older entries after these" : ""}`;
    more.hidden = !page.next;
    more.onclick = async () => {
      try {
        add(await nextPage(page.next));
      } catch (e) {
        setHtml(document.getElementById("aerr"), problem(e));
      }
    };
  };
  if (!q.has("limit")) q.set("limit", "100");
  try {
    add(await api(`/audit?${q}`));
  } catch (e) {
    setHtml(document.getElementById("aerr"), problem(e));
  }
}
