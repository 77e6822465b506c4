// MagOps dashboard: plain JavaScript modules, no build step, everything served by MagOps itself.
// This is the entry: the header's caller, the router from the location's hash to a page
// (web/pages/), and the countdowns ticking. Markup goes through html.js, escaped by default.
import { api } from "/api.js";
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

// Errors are kept for the browser tests (and shown in the console as usual).
window.__errors = [];
window.addEventListener("error", (e) => window.__errors.push(String(e.message)));
window.addEventListener("unhandledrejection", (e) => window.__errors.push(String(e.reason)));

const login = (message) =>
  loginPage(message, async () => {
    await loadMeta();
    renderWho();
    route();
  });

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
  if (!session.me) {
    try {
      await loadMeta();
      renderWho();
    } catch {
      return login();
    }
  }
  const h = location.hash || "#/";
  try {
    if (h.startsWith("#/pass/")) await passPage(h.split("/")[2]);
    else if (h.startsWith("#/passes/")) await passList(h.split("/")[2].split("?")[0]);
    else if (h.startsWith("#/upload")) await upload();
    else if (h.startsWith("#/uplinks")) await uplinks();
    else if (h.startsWith("#/audit")) await audit();
    else if (h.startsWith("#/alarms")) await alarmsPage();
    else if (h.startsWith("#/housekeeping/")) await housekeepingPage(h.split("/")[2].split("?")[0]);
    else if (h.startsWith("#/mission")) await mission();
    else if (h.startsWith("#/settings")) await settings();
    else if (h.startsWith("#/satellite/")) await satellitePage(h.split("/")[2]);
    else await overview();
  } catch (e) {
    if (e.status === 401) {
      forget();
      renderWho();
      login("Your session has ended.");
    } else show(problem(e));
  }
}

window.addEventListener("hashchange", route);
setInterval(() => {
  document.querySelectorAll("[data-aos]").forEach((td) => {
    td.textContent = countdown(td.dataset.aos);
  });
}, 1000);
route();
