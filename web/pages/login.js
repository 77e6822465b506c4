// The login page: an API token, exchanged for the session cookie (POST /api/v1/login).
import { post } from "/api.js";
import { html } from "/html.js";
import { show } from "/ui.js";

/** Asks for a token (saying `message` above, if any); `loggedIn` runs once the cookie is set. */
export function loginPage(message, loggedIn) {
  show(
    html`<section>
      <h2>Log in</h2>
      ${message ? html`<p class="warn">${message}</p>` : ""}
      <form id="login" class="row">
        <label>API token <input id="token" type="password" autocomplete="current-password" size="50" required /></label
        ><button type="submit">Log in</button>
      </form>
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
  document.getElementById("token").focus();
}
