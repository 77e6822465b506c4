// HTML from templates, escaped by default: html`<td>${name}</td>` escapes every interpolated
// value (& < > " '), so data from the API can never become markup. A fragment that is already
// HTML (another html`` result, or raw() around a string known to be safe) goes in as it is.
// The page's markup is set only here (setHtml, appendHtml): the lint forbids innerHTML and
// insertAdjacentHTML everywhere else, so that escaping stays the default.

/** A fragment of HTML that is safe to insert as it is. */
class Html {
  constructor(text) {
    this.text = text;
  }
  toString() {
    return this.text;
  }
}

const ENTITIES = { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" };

/** The text of `value` with every HTML-special character escaped; null and undefined are "". */
export const escape = (value) => String(value ?? "").replace(/[&<>"']/g, (c) => ENTITIES[c]);

/** `text` as markup, unescaped: only for fragments known to be safe. */
export const raw = (text) => new Html(String(text));

// A fragment as it is, an array as its items one after the other, anything else escaped.
const render = (value) => {
  if (value instanceof Html) return value.text;
  if (Array.isArray(value)) return value.map(render).join("");
  return escape(value);
};

/** The tagged template: its literal parts as written, each interpolated value escaped. */
export function html(strings, ...values) {
  let out = strings[0];
  values.forEach((v, i) => {
    out += render(v) + strings[i + 1];
  });
  return new Html(out);
}

/** The items (each escaped unless a fragment) with `separator` between them. */
export const join = (items, separator = "") => raw(items.map(render).join(render(separator)));

/** Replaces the content of `el` with `fragment` (a string is escaped, so shown as text). */
export function setHtml(el, fragment) {
  el.innerHTML = render(fragment);
}

/** Appends `fragment` at the end of `el`'s content. */
export function appendHtml(el, fragment) {
  el.insertAdjacentHTML("beforeend", render(fragment));
}
