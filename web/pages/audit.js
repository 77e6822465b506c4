// The audit log, newest first, a page at a time, filtered by actor, action, object and time.
import { api, nextPage } from "/api.js";
import { appendHtml, html, setHtml } from "/html.js";
import { problem, show } from "/ui.js";

export async function audit() {
  const q = new URLSearchParams(location.hash.split("?")[1] || "");
  const field = (k, label, ph) =>
    html`<label>${label} <input id="af-${k}" placeholder="${ph}" value="${q.get(k) || ""}" /></label>`;
  const fields = [
    field("actor", "Who", "user name"),
    field("action", "Action", "uplink.approve"),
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
          <td>${a.object}</td>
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
