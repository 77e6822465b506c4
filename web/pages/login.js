// The login page: an API token, exchanged for the session cookie (POST /api/v1/login); or, for
// a new user, the one-time enrolment code an admin gave, exchanged for the user's own token
// (POST /api/v1/enrol), shown once, and logged in with at once.
import { post } from "/api.js";
import { html, setHtml } from "/html.js";
import { copyText, problem, show } from "/ui.js";

/** Asks for a token (saying `message` above, if any); `loggedIn` runs once the cookie is set. */
export function loginPage(message, loggedIn) {
  show(
    html`<section>
        <h2>Log in</h2>
        ${message ? html`<p class="warn">${message}</p>` : ""}
        <form id="login" class="row">
          <label
            >API token <input id="token" type="password" autocomplete="current-password" size="50" required /></label
          ><button type="submit">Log in</button>
        </form>
      </section>
      <section>
        <h2>Enrol with a code</h2>
        <p class="dim">
          New here? An admin gave you a one-time enrolment code: exchange it for your own token, which logs you in.
        </p>
        <form id="enrol" class="row">
          <label>Enrolment code <input id="enrol-code" autocomplete="one-time-code" size="40" required /></label
          ><label
            >Name of the token (optional)
            <input id="enrol-label" maxlength="64" placeholder="e.g. the control-room PC" /></label
          ><button type="submit">Enrol</button>
        </form>
        <div id="enrol-out" aria-live="polite"></div>
      </section>`,
  );
  document.getElementById("login").onsubmit = async (ev) => {
    ev.preventDefault();
    try {
      await post("/login", { token: document.getElementById("token").value.trim() });
      await loggedIn();
    } catch (e) {
      loginPage(e.message, loggedIn);
    }
  };
  document.getElementById("enrol").onsubmit = async (ev) => {
    ev.preventDefault();
    const out = document.getElementById("enrol-out");
    const label = document.getElementById("enrol-label").value.trim();
    const body = { code: document.getElementById("enrol-code").value.trim() };
    if (label) body.label = label;
    try {
      const r = await post("/enrol", body);
      await post("/login", { token: r.token });
      enrolled(r, loggedIn);
    } catch (e) {
      setHtml(out, problem(e));
    }
  };
  document.getElementById("token").focus();
}

// The new token, shown this once (the server keeps only its hash): the user is logged in
// already, and goes on once they have kept it.
function enrolled(r, loggedIn) {
  show(
    html`<section>
      <h2>Welcome, ${r.user.name}</h2>
      <p class="ok" id="enrol-done">You are enrolled as ${r.user.role} and logged in.</p>
      <p class="warn" id="enrol-once">
        This is your token, shown only now: keep it (a password manager) to log in next time. Anyone who has it acts as
        you; revoke it if it leaks.
      </p>
      <p class="mono" id="enrol-token">${r.token}</p>
      <p class="row">
        <button type="button" id="enrol-copy">Copy token</button
        ><span id="enrol-copy-out" class="dim" aria-live="polite"></span
        ><button type="button" id="enrol-continue">Continue to the dashboard</button>
      </p>
    </section>`,
  );
  document.getElementById("enrol-copy").onclick = () =>
    copyText(r.token, document.getElementById("enrol-token"), document.getElementById("enrol-copy-out"));
  document.getElementById("enrol-continue").onclick = () => loggedIn();
}
