// Settings: the mission's TLE feed and its webhook.
import { api, items, post, put } from "/api.js";
import { html, join, setHtml } from "/html.js";
import { can } from "/session.js";
import { confirmDialog, copyText, main, problem, show } from "/ui.js";

// Settings: the mission's TLE feed (docs/tle-feed.md). An operator sees it and fetches it now;
// only an admin sets or removes the URL (it decides where MagOps connects to).
export async function settings() {
  if (!can("operator"))
    return show(
      html`<section>
        <h2>Settings</h2>
        <p class="warn">The settings are an operator's: the feed's URL may hold a provider's key.</p>
      </section>`,
    );
  show(
    html`<section aria-labelledby="tle-src-h">
      <h2 id="tle-src-h">TLE feed</h2>
      <p>
        MagOps fetches each satellite's OMM JSON from this URL, <code>{norad}</code> standing for its NORAD id, every
        few hours (<code>--tle-fetch-hours</code>) and on request; each new epoch is stored once. CelesTrak's GP service
        is the model: <code>https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&amp;FORMAT=json</code>.
      </p>
      <div id="tle-src"><p class="dim">loading…</p></div>
      ${
        can("admin")
          ? html`<form id="tle-src-form" class="row">
              <label
                >Feed URL
                <input
                  id="tle-src-url"
                  type="text"
                  inputmode="url"
                  spellcheck="false"
                  autocomplete="off"
                  size="70"
                  maxlength="2000"
                  placeholder="https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&amp;FORMAT=json"
                  required /></label
              ><button type="submit">Save feed</button> <button type="button" id="tle-src-remove">Remove feed</button>
            </form>`
          : html`<p class="dim">Only an admin sets or removes the feed.</p>`
      }
      <div id="tle-src-out" aria-live="polite"></div>
      <div class="row"><button type="button" id="tle-fetch">Fetch now</button></div>
      <div id="tle-fetch-out" aria-live="polite"></div>
    </section>`,
  );
  const box = document.getElementById("tle-src"),
    out = document.getElementById("tle-src-out");
  const fetchButton = document.getElementById("tle-fetch");
  const showSource = (src) => {
    fetchButton.disabled = !src;
    setHtml(
      box,
      src
        ? html`<table id="tle-src-table">
            <tr>
              <th>URL</th>
              <td class="mono" id="tle-src-current">${src.url}</td>
            </tr>
            <tr>
              <th>Set</th>
              <td>${src.set_at} by ${src.set_by || "—"}</td>
            </tr>
            <tr>
              <th>Last fetched</th>
              <td>${src.last_fetch_at || "never"}</td>
            </tr>
            <tr>
              <th>Next fetch</th>
              <td>${src.next_fetch_at || "at the next check (within a minute)"}</td>
            </tr>
          </table>`
        : html`<p class="warn" id="tle-src-current">
            No feed is set: TLEs come only by paste or upload on each satellite's page.
          </p>`,
    );
    const input = document.getElementById("tle-src-url");
    if (input) input.value = src ? src.url : "";
    const rm = document.getElementById("tle-src-remove");
    if (rm) rm.disabled = !src;
  };
  showSource(await api("/tle-source"));
  const form = document.getElementById("tle-src-form");
  if (form) {
    form.onsubmit = async (ev) => {
      ev.preventDefault();
      try {
        showSource(await put("/tle-source", { url: document.getElementById("tle-src-url").value.trim() }));
        setHtml(out, html`<p class="ok">Feed saved: the first fetch is within a minute, or now with "Fetch now".</p>`);
      } catch (e) {
        setHtml(out, problem(e));
      }
    };
    document.getElementById("tle-src-remove").onclick = async () => {
      if (!(await confirmDialog("Remove the TLE feed? TLEs then come only by paste or upload.", "Remove feed"))) return;
      try {
        showSource(await put("/tle-source", { url: null }));
        setHtml(out, html`<p class="ok">Feed removed.</p>`);
      } catch (e) {
        setHtml(out, problem(e));
      }
    };
  }
  fetchButton.onclick = async () => {
    const res = document.getElementById("tle-fetch-out");
    fetchButton.disabled = true;
    setHtml(res, html`<p class="dim">fetching (up to 20 s a satellite)…</p>`);
    try {
      const [r, sats] = await Promise.all([post("/tle-source/fetch"), items("/satellites?limit=500")]);
      const name = (id) => (sats.find((s) => s.id === id) || { name: `satellite ${id}` }).name;
      const rows = r.satellites.map(
        (x) =>
          html`<tr>
            <td><a href="#/satellite/${x.satellite_id}">${name(x.satellite_id)}</a></td>
            <td>${x.norad_id}</td>
            <td>${x.stored.length ? join(x.stored, html`<br />`) : "—"}</td>
            <td>${x.already_stored}</td>
            <td class="${x.error ? "bad" : "ok"}">${x.error ? x.error : "ok"}</td>
          </tr>`,
      );
      setHtml(
        res,
        html`<p class="${r.failures ? "warn" : "ok"}" id="tle-fetch-summary" role="status">
            Fetched from ${r.source} at ${r.fetched_at}: ${r.stored} element set${r.stored === 1 ? "" : "s"} stored,
            ${r.failures} satellite${r.failures === 1 ? "" : "s"} failed.
          </p>
          <table id="tle-fetch-table">
            <tr>
              <th>Satellite</th>
              <th>NORAD</th>
              <th>New epochs (UTC)</th>
              <th>Already stored</th>
              <th>Result</th>
            </tr>
            ${
              rows.length
                ? rows
                : html`<tr>
                    <td colspan="5" class="dim">No satellite has a NORAD id.</td>
                  </tr>`
            }
          </table>`,
      );
      showSource(await api("/tle-source"));
    } catch (e) {
      setHtml(res, problem(e));
      fetchButton.disabled = false;
    }
  };
  await webhookSettings();
}

// Settings: the mission's webhook (docs/webhooks.md). The API keeps it an admin's (its URL may
// hold the receiver's key, and it decides where MagOps connects to); the signing secret is in
// the answer to the PUT that generated it only, so it is shown once here and never kept.
async function webhookSettings() {
  const sec = document.createElement("section");
  sec.setAttribute("aria-labelledby", "wh-h");
  main.append(sec);
  if (!can("admin")) {
    setHtml(
      sec,
      html`<h2 id="wh-h">Webhook</h2>
        <p class="dim" id="wh-current">
          Only an admin sees and sets the webhook: its URL may hold the receiver's key.
        </p>`,
    );
    return;
  }
  setHtml(
    sec,
    html`<h2 id="wh-h">Webhook</h2>
      <p>
        MagOps <code>POST</code>s a signed JSON event (<code>X-MagOps-Signature</code>, HMAC-SHA256 with the secret) to
        this URL when something needs someone: a package awaiting approval, a failed run, a stale TLE or failed fetch, a
        pass with an approved package not sent. Deliveries are retried and audited.
      </p>
      <div id="wh-current"><p class="dim">loading…</p></div>
      <form id="wh-form" class="grid">
        <label
          >Receiver URL
          <input
            id="wh-url"
            type="text"
            inputmode="url"
            spellcheck="false"
            autocomplete="off"
            size="70"
            maxlength="2000"
            placeholder="https://chat.example/hooks/magops"
            required
        /></label>
        <label
          >Secret (16–256 printable characters; empty: MagOps generates one)
          <input
            id="wh-secret"
            type="password"
            spellcheck="false"
            autocomplete="new-password"
            size="40"
            maxlength="256"
        /></label>
        <label
          >Event kinds (e.g. <code>run.* tle.stale</code>; empty: every kind)
          <input id="wh-events" type="text" spellcheck="false" autocomplete="off" size="50" placeholder="every kind"
        /></label>
        <div class="row">
          <button type="submit">Save webhook</button> <button type="button" id="wh-remove">Remove webhook</button>
        </div>
      </form>
      <div id="wh-out" aria-live="polite"></div>
      <div class="row"><button type="button" id="wh-test">Send test event</button></div>
      <div id="wh-test-out" aria-live="polite"></div>`,
  );
  const box = document.getElementById("wh-current"),
    out = document.getElementById("wh-out");
  const inputs = { url: "wh-url", secret: "wh-secret", events: "wh-events" };
  const showHook = (w) => {
    setHtml(
      box,
      w
        ? html`<table id="wh-table">
            <tr>
              <th>URL</th>
              <td class="mono" id="wh-current-url">${w.url}</td>
            </tr>
            <tr>
              <th>Set</th>
              <td>${w.set_at} by ${w.set_by || "—"}</td>
            </tr>
            <tr>
              <th>Events</th>
              <td id="wh-current-events">
                ${w.events ? html`${join(w.events, ", ")} (and <code>test</code>)` : "every kind"}
              </td>
            </tr>
            <tr>
              <th>Secret</th>
              <td class="dim">kept by MagOps; shown only when it was generated</td>
            </tr>
          </table>`
        : html`<p class="warn" id="wh-current-none">No webhook is set: events wait in the outbox until one is.</p>`,
    );
    document.getElementById("wh-url").value = w ? w.url : "";
    document.getElementById("wh-events").value = w && w.events ? w.events.join(" ") : "";
    document.getElementById("wh-remove").disabled = !w;
  };
  // A refusal names its field (`url`, `secret`, `events[i]`): mark that input for the reader.
  const refused = (e) => {
    for (const id of Object.values(inputs)) document.getElementById(id).removeAttribute("aria-invalid");
    const f = e.problem && e.problem.field ? String(e.problem.field).replace(/\[\d+\]$/, "") : "";
    const el = inputs[f] && document.getElementById(inputs[f]);
    if (el) {
      el.setAttribute("aria-invalid", "true");
      el.focus();
    }
    setHtml(out, problem(e));
  };
  const putHook = (body) => put("/webhook", body);
  showHook(await api("/webhook"));
  document.getElementById("wh-form").onsubmit = async (ev) => {
    ev.preventDefault();
    const secretInput = document.getElementById("wh-secret");
    const body = { url: document.getElementById("wh-url").value.trim() };
    if (secretInput.value) body.secret = secretInput.value;
    const events = document
      .getElementById("wh-events")
      .value.split(/[\s,]+/)
      .filter(Boolean);
    if (events.length) body.events = events;
    try {
      const w = await putHook(body);
      // The typed secret is not left in the page.
      secretInput.value = "";
      for (const id of Object.values(inputs)) document.getElementById(id).removeAttribute("aria-invalid");
      showHook(w);
      if (w && w.secret) {
        setHtml(
          out,
          html`<div id="wh-secret-once" class="secret-once">
            <p class="ok">Webhook saved. Its signing secret:</p>
            <p>
              <span class="mono" id="wh-secret-value">${w.secret}</span>
              <button type="button" id="wh-copy">Copy secret</button>
              <span id="wh-copy-out" class="dim" aria-live="polite"></span>
            </p>
            <p class="warn" role="alert">
              Copy it to the receiver now: it will not be shown again. Saving the URL again without a secret makes a new
              one.
            </p>
          </div>`,
        );
        document.getElementById("wh-copy").onclick = () =>
          copyText(w.secret, document.getElementById("wh-secret-value"), document.getElementById("wh-copy-out"));
      } else setHtml(out, html`<p class="ok">Webhook saved with the secret you gave.</p>`);
    } catch (e) {
      refused(e);
    }
  };
  document.getElementById("wh-remove").onclick = async () => {
    if (
      !(await confirmDialog("Remove the webhook? Events then wait in the outbox until one is set.", "Remove webhook"))
    )
      return;
    try {
      showHook(await putHook({ url: null }));
      setHtml(out, html`<p class="ok">Webhook removed.</p>`);
    } catch (e) {
      refused(e);
    }
  };
  const testButton = document.getElementById("wh-test");
  testButton.onclick = async () => {
    const res = document.getElementById("wh-test-out");
    testButton.disabled = true;
    try {
      const r = await post("/webhook/test");
      setHtml(
        res,
        html`<p class="ok" id="wh-test-queued" role="status">
          Test event ${r.event_id} queued: it is delivered within seconds, and its delivery is in the
          <a href="#/audit?object=webhook_event/${r.event_id}">audit</a> (<code>webhook.delivered</code> or
          <code>webhook.failed</code>).
        </p>`,
      );
    } catch (e) {
      setHtml(res, problem(e));
    }
    testButton.disabled = false;
  };
}
