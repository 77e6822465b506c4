// MagOps dashboard: plain JavaScript modules, no build step, everything served by MagOps itself.
// This is the entry: the header's caller, the router from the location's hash to a page
// (web/pages/), and the countdowns ticking. Markup goes through html.js, escaped by default.
import { api, navigated } from "/api.js";
import { html, setHtml } from "/html.js";
import { can, forget, loadMeta, session } from "/session.js";
import { countdown, problem, show } from "/ui.js";
import { alarmsPage } from "/pages/alarms.js";
import { audit } from "/pages/audit.js";
import { housekeepingPage } from "/pages/housekeeping.js";
import { loginPage } from "/pages/login.js";
import { mission } from "/pages/mission.js";
import { overview } from "/pages/overview.js";
import { passPage } from "/pages/pass.js";
import { passList } from "/pages/passes.js";
import { satellitePage } from "/pages/satellite.js";
import { settings } from "/pages/settings.js";
import { uplinks } from "/pages/uplinks.js";
import { upload } from "/pages/upload.js";

// Errors are kept for the browser tests (and shown in the console as usual): uncaught errors and
// rejections, anything written with console.error, a script, style or image that failed to
// load (its `error` fires on the element, seen only while capturing), and what the Content
// Security Policy blocked.
window.__errors = [];
const keep = (text) => window.__errors.push(text);
window.addEventListener("error", (e) => keep(String(e.message)));
window.addEventListener(
  "error",
  (e) => {
    const t = e.target;
    if (t && t !== window && (t.src || t.href)) keep(`failed to load ${t.src || t.href}`);
  },
  true,
);
window.addEventListener("unhandledrejection", (e) => keep(String(e.reason)));
window.addEventListener("securitypolicyviolation", (e) => keep(`CSP blocked ${e.blockedURI} (${e.violatedDirective})`));
const consoleError = console.error.bind(console);
console.error = (...args) => {
  keep(args.map(String).join(" "));
  consoleError(...args);
};

// The login form is a new address too: a page's reads still on their way (say, the overview's,
// when its Log out was clicked before it finished) must not draw over the form.
const login = (message) => {
  navigated();
  return loginPage(message, async () => {
    await loadMeta();
    renderWho();
    route();
  });
};

function renderWho() {
  const me = session.me;
  setHtml(document.getElementById("who"), me ? html`${me.name} (${me.role}) <button id="logout">Log out</button>` : "");
  document.querySelectorAll("[data-role]").forEach((a) => {
    a.hidden = !can(a.dataset.role);
  });
  if (me) {
    document.getElementById("logout").onclick = async () => {
      await api("/logout", { method: "POST" });
      forget();
      renderWho();
      login();
    };
  }
}

async function route() {
  navigated();
  if (!session.me) {
    try {
      await loadMeta();
      renderWho();
    } catch {
      return login();
    }
  }
  const h = location.hash || "#/";
  // The id in a page's address, or a clean refusal before anything is asked of the server.
  const id = (what) => {
    const v = (h.split("/")[2] || "").split("?")[0];
    if (!/^\d+$/.test(v)) throw new Error(`No such ${what}: “${printable(v)}” is not a ${what} id (a whole number).`);
    return v;
  };
  try {
    if (h.startsWith("#/pass/")) await passPage(id("pass"));
    else if (h.startsWith("#/run/")) await runPage(id("run"));
    else if (h.startsWith("#/passes/")) await passList(id("satellite"));
    else if (h.startsWith("#/upload")) await upload();
    else if (h.startsWith("#/uplinks")) await uplinks();
    else if (h.startsWith("#/audit")) await audit();
    else if (h.startsWith("#/alarms")) await alarmsPage();
    else if (h.startsWith("#/housekeeping/")) await housekeepingPage(id("satellite"));
    else if (h.startsWith("#/mission")) await mission();
    else if (h.startsWith("#/settings")) await settings();
    else if (h.startsWith("#/satellite/")) await satellitePage(id("satellite"));
    else await overview();
  } catch (e) {
    if (e.status === 401) {
      forget();
      renderWho();
      login("Your session has ended.");
    } else show(problem(e));
  }
}

// Text from the address bar as a message may quote it: decoded, without control characters.
function printable(text) {
  let t = text;
  try {
    t = decodeURIComponent(text);
  } catch {
    // kept as typed
  }
  // eslint-disable-next-line no-control-regex
  return t.replace(/[\u0000-\u001f\u007f-\u009f]/g, "").slice(0, 40);
}

// A run by its id alone (the audit's `run/7`): its page is its pass's.
async function runPage(id) {
  const r = await api(`/runs/${encodeURIComponent(id)}`);
  location.replace(`#/pass/${r.pass_id}/run/${r.id}`);
}

window.addEventListener("hashchange", route);
setInterval(() => {
  document.querySelectorAll("[data-aos]").forEach((td) => {
    td.textContent = countdown(td.dataset.aos);
  });
}, 1000);
route();
