// The mission: stations, satellites and users, created, edited and deleted here, and the
// stations' receiver tokens.
import { api, del, listOf, patch, post } from "/api.js";
import { appendHtml, html, setHtml } from "/html.js";
import { can, session } from "/session.js";
import { confirmDialog, copyText, problem, show } from "/ui.js";

function stationRow(st) {
  const noCallsign = html` disabled title="set a callsign first: the token's frames are checked against it"`;
  const buttons = [
    can("operator") ? html`<button class="st-save">Save</button>` : "",
    can("admin")
      ? html` <button class="st-del">Delete</button>
          <button class="st-token" ${st.callsign ? "" : noCallsign}>Receiver token</button>`
      : "",
  ];
  return html`<tr data-id="${st.id}">
    <td data-label="Name"><input class="st-name" value="${st.name}" aria-label="name" /></td>
    <td data-label="Lat [°]">
      <input class="st-lat" type="number" step="any" value="${st.lat_deg}" aria-label="latitude" />
    </td>
    <td data-label="Lon [°]">
      <input class="st-lon" type="number" step="any" value="${st.lon_deg}" aria-label="longitude" />
    </td>
    <td data-label="Alt [m]">
      <input class="st-alt" type="number" step="any" value="${st.alt_m}" aria-label="altitude" />
    </td>
    <td data-label="Mask [°]">
      <input class="st-mask" type="number" step="any" value="${st.min_elevation_deg}" aria-label="elevation mask" />
    </td>
    <td data-label="Callsign"><input class="st-call" value="${st.callsign || ""}" size="9" aria-label="callsign" /></td>
    <td>${buttons}</td>
  </tr>`;
}

export async function mission() {
  const [sats, stations] = await Promise.all([api("/satellites"), api("/stations")]);
  const satRows = listOf(sats).map(
    (s) =>
      html`<tr>
        <td><a href="#/satellite/${s.id}">${s.name}</a></td>
        <td>${s.norad_id}</td>
        <td>${s.callsign}</td>
        <td>${s.gains ? JSON.stringify(s.gains) : "—"}</td>
      </tr>`,
  );
  const newSat = can("operator")
    ? html`<form id="new-sat" class="row">
          <label>Name <input id="ns-name" required /></label
          ><label>NORAD <input id="ns-norad" type="number" min="1" max="99999" /></label
          ><label>Callsign <input id="ns-call" size="9" /></label
          ><label>Magnetorquer limit [A·m²] <input id="ns-dip" type="number" step="any" value="0.2" required /></label
          ><label>Inertia diagonal [kg·m²] <input id="ns-inertia" value="0.0069 0.0069 0.0029" required /></label
          ><button type="submit">Add satellite</button>
          <button type="button" id="ns-preset">Add SiriusSat-2 preset</button>
        </form>
        <div id="ns-out"></div>`
    : "";
  const newStation = can("operator")
    ? html`<form id="new-st" class="row">
        <label>Name <input id="nst-name" required /></label
        ><label>Lat [°] <input id="nst-lat" type="number" step="any" required /></label
        ><label>Lon [°] <input id="nst-lon" type="number" step="any" required /></label
        ><label>Alt [m] <input id="nst-alt" type="number" step="any" value="0" /></label
        ><label>Mask [°] <input id="nst-mask" type="number" step="any" value="5" /></label
        ><label>Callsign <input id="nst-call" size="9" /></label><button type="submit">Add station</button>
      </form>`
    : "";
  const tokens = can("admin")
    ? html`<h3>Receiver tokens</h3>
        <p>
          A station's receiver posts its SiDS frames with its own token (yours; it may do nothing else, and only as the
          station's callsign or name). Stock clients take it in the URL,
          <code>POST /api/v1/sids/{token}/telemetry</code>, shown once when you make it.
        </p>
        <div class="table-wrap">
          <table id="st-tokens">
            <tr>
              <th>Station</th>
              <th>Label</th>
              <th>Created</th>
              <th>Expires</th>
              <th></th>
            </tr>
          </table>
        </div>`
    : "";
  const users = can("admin")
    ? html`<section>
        <h2>Users</h2>
        <div class="table-wrap">
          <table id="users">
            <tr>
              <th>Name</th>
              <th>Role</th>
              <th>Created by</th>
              <th title="the two-person rule: a package's author and approver descend from two different roots">
                Root
              </th>
              <th>State</th>
              <th></th>
            </tr>
          </table>
        </div>
        <form id="new-user" class="row">
          <label>Name <input id="nu-name" required /></label
          ><label
            >Role
            <select id="nu-role">
              ${session.meta.roles.map((r) => html`<option>${r}</option>`)}
            </select></label
          ><button type="submit">Create user</button>
        </form>
        <div id="nu-out"></div>
      </section>`
    : "";
  show(
    html`<section>
        <h2>Satellites</h2>
        <div class="table-wrap">
          <table id="sats">
            <tr>
              <th>Name</th>
              <th>NORAD</th>
              <th>Callsign</th>
              <th>Gains on board</th>
            </tr>
            ${satRows}
          </table>
        </div>
        ${newSat}
      </section>
      <section>
        <h2>Ground stations</h2>
        <div class="table-wrap">
          <table id="stations" class="reflow">
            <tr>
              <th>Name</th>
              <th>Lat [°]</th>
              <th>Lon [°]</th>
              <th>Alt [m]</th>
              <th>Mask [°]</th>
              <th>Callsign</th>
              <th></th>
            </tr>
            ${listOf(stations).map(stationRow)}
          </table>
        </div>
        ${newStation}
        <div id="st-out"></div>
        ${tokens}
      </section>
      ${users}`,
  );
  const out = (id, e) => {
    setHtml(document.getElementById(id), problem(e));
  };
  const n = (v) => (v === "" ? null : Number(v));
  if (can("operator")) {
    document.getElementById("new-sat").onsubmit = async (ev) => {
      ev.preventDefault();
      const v = (id) => document.getElementById(id).value;
      const d = v("ns-inertia")
        .trim()
        .split(/[\s,]+/)
        .map(Number);
      const body = {
        name: v("ns-name"),
        norad_id: n(v("ns-norad")),
        callsign: v("ns-call").trim() || null,
        dipole_max_Am2: Number(v("ns-dip")),
        inertia_kgm2: [
          [d[0], 0, 0],
          [0, d[1], 0],
          [0, 0, d[2]],
        ],
      };
      try {
        const s = await post("/satellites", body);
        location.hash = `#/satellite/${s.id}`;
      } catch (e) {
        out("ns-out", e);
      }
    };
    document.getElementById("ns-preset").onclick = async () => {
      try {
        const s = await post("/satellites/presets/siriussat-2");
        location.hash = `#/satellite/${s.id}`;
      } catch (e) {
        out("ns-out", e);
      }
    };
    document.getElementById("new-st").onsubmit = async (ev) => {
      ev.preventDefault();
      const v = (id) => document.getElementById(id).value;
      try {
        await post("/stations", {
          name: v("nst-name"),
          lat_deg: Number(v("nst-lat")),
          lon_deg: Number(v("nst-lon")),
          alt_m: Number(v("nst-alt")),
          min_elevation_deg: Number(v("nst-mask")),
          callsign: v("nst-call").trim() || null,
        });
        await mission();
      } catch (e) {
        out("st-out", e);
      }
    };
  }
  for (const tr of document.querySelectorAll("#stations tr[data-id]")) stationButtons(tr, listOf(stations), out);
  if (can("admin")) await receiverTokens(listOf(stations));
  if (can("admin")) await usersTable(out);
}

// A station row's Save, Delete and Receiver token buttons (those this caller has).
function stationButtons(tr, stations, out) {
  const id = tr.dataset.id,
    q = (c) => tr.querySelector(c);
  if (q(".st-save")) {
    q(".st-save").onclick = async () => {
      try {
        await patch(`/stations/${id}`, {
          name: q(".st-name").value,
          lat_deg: Number(q(".st-lat").value),
          lon_deg: Number(q(".st-lon").value),
          alt_m: Number(q(".st-alt").value),
          min_elevation_deg: Number(q(".st-mask").value),
          callsign: q(".st-call").value.trim() || null,
        });
        setHtml(document.getElementById("st-out"), html`<p class="ok">Station ${id} saved.</p>`);
      } catch (e) {
        out("st-out", e);
      }
    };
  }
  if (q(".st-del")) {
    q(".st-del").onclick = async () => {
      const st = stations.find((x) => String(x.id) === id) || { name: q(".st-name").value };
      if (!(await confirmDialog(`Delete ground station ${st.name} (id ${id})?`, "Delete station"))) return;
      try {
        await del(`/stations/${id}`);
        await mission();
      } catch (e) {
        out("st-out", e);
      }
    };
  }
  if (q(".st-token")) {
    q(".st-token").onclick = async () => {
      const name = q(".st-name").value;
      try {
        const r = await post(`/stations/${id}/tokens`, { label: `receiver at ${name}`.slice(0, 100) });
        stationTokenShown(name, r);
        await receiverTokens(stations);
      } catch (e) {
        out("st-out", e);
      }
    };
  }
}

// The users (an admin's): each one's role, who created them, their root and state, and a new one.
async function usersTable(out) {
  const users = document.getElementById("users");
  for (const u of listOf(await api("/users"))) {
    const roles = session.meta.roles.map((r) => html`<option${r === u.role ? " selected" : ""}>${r}</option>`);
    const toggle =
      u.id === session.me.id ? "" : html`<button class="u-toggle">${u.disabled_at ? "Enable" : "Disable"}</button>`;
    appendHtml(
      users,
      html`<tr data-id="${u.id}">
        <td>${u.name}</td>
        <td>
          <select class="u-role" aria-label="role of ${u.name}">
            ${roles}
          </select>
        </td>
        <td>${u.created_by || "—"}</td>
        <td>${u.root || "—"}</td>
        <td>${u.disabled_at ? html`<span class="bad">disabled</span>` : "active"}</td>
        <td>${toggle}</td>
      </tr>`,
    );
  }
  for (const tr of users.querySelectorAll("tr[data-id]")) {
    const id = tr.dataset.id;
    tr.querySelector(".u-role").onchange = async (ev) => {
      try {
        await patch(`/users/${id}`, { role: ev.target.value });
      } catch (e) {
        out("nu-out", e);
      }
    };
    const t = tr.querySelector(".u-toggle");
    if (t) {
      t.onclick = async () => {
        try {
          await patch(`/users/${id}`, { disabled: t.textContent.trim() === "Disable" });
          await mission();
        } catch (e) {
          out("nu-out", e);
        }
      };
    }
  }
  document.getElementById("new-user").onsubmit = async (ev) => {
    ev.preventDefault();
    try {
      const r = await post("/users", {
        name: document.getElementById("nu-name").value,
        role: document.getElementById("nu-role").value,
      });
      setHtml(
        document.getElementById("nu-out"),
        html`<p class="ok">
            Give ${r.user.name} this one-time enrolment code (valid until ${r.expires_at}); they exchange it for their
            own token with <code>POST /api/v1/enrol</code>. As you held the code, ${r.user.name} descends from your root
            account: their packages are approved by someone under another root, and they approve only such packages.
          </p>
          <p class="mono" id="enrolment-code">${r.enrolment_code}</p>`,
      );
    } catch (e) {
      out("nu-out", e);
    }
  };
}

// A new station token, shown once, as what a stock client needs: the whole URL with the token
// in its path (docs/sids.md; gr-satellites and SatNOGS-style forwarders cannot add a header).
// That URL is the secret itself, so the page says so.
function stationTokenShown(name, r) {
  const url = `${location.origin}/api/v1/sids/${encodeURIComponent(r.token)}/telemetry`;
  setHtml(
    document.getElementById("st-out"),
    html`<div id="station-url-box" role="group" aria-labelledby="station-url-h">
      <h3 id="station-url-h">Receiver URL for ${name}</h3>
      <p class="ok">
        Shown once; valid until ${r.expires_at || "revoked"}. The receiver posts its frames (SiDS form fields) to:
      </p>
      <p>
        <code>POST</code> <span class="mono" id="station-url">${url}</span>
        <button type="button" id="copy-station-url">Copy URL</button>
        <span id="copy-out" class="dim" aria-live="polite"></span>
      </p>
      <p class="warn" id="station-url-secret">
        This URL is a secret: the station's token is in it. Anyone who has it may post frames as ${name}. Keep it out of
        shared configuration, screenshots and public logs; revoke the token below if it leaks.
      </p>
      <p class="dim">
        gr-satellites: list it under <code>telemetry_servers</code> in the satellite's SatYAML file as
        <code>SIDS ${url}</code>. A client that can send a header may instead post to
        <code>POST /api/v1/sids/telemetry</code> with <code>Authorization: Bearer</code> and the token:
      </p>
      <p class="mono" id="station-token">${r.token}</p>
    </div>`,
  );
  document.getElementById("copy-station-url").onclick = () =>
    copyText(url, document.getElementById("station-url"), document.getElementById("copy-out"));
}

// The admin's live station tokens, each with its station and a Revoke button.
async function receiverTokens(stations) {
  const t = document.getElementById("st-tokens");
  if (!t) return;
  const mine = listOf(await api(`/users/${session.me.id}/tokens?limit=500`)).filter(
    (k) => k.station_id !== null && !k.revoked_at,
  );
  t.querySelectorAll("tr[data-id]").forEach((tr) => tr.remove());
  for (const k of mine) {
    const st = stations.find((x) => x.id === k.station_id) || { name: `station ${k.station_id}` };
    appendHtml(
      t,
      html`<tr data-id="${k.id}">
        <td>${st.name}</td>
        <td>${k.label || ""}</td>
        <td>${k.created_at}</td>
        <td>${k.expires_at || "never"}</td>
        <td><button class="tok-revoke">Revoke</button></td>
      </tr>`,
    );
  }
  for (const tr of t.querySelectorAll("tr[data-id]")) {
    tr.querySelector(".tok-revoke").onclick = async () => {
      const out = document.getElementById("st-out");
      try {
        await del(`/tokens/${tr.dataset.id}`);
        setHtml(
          out,
          html`<p class="ok">Token ${tr.dataset.id} revoked: its receiver's frames are refused from now on.</p>`,
        );
        await receiverTokens(stations);
      } catch (e) {
        setHtml(out, problem(e));
      }
    };
  }
}
