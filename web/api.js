// The API under /api/v1, with the session cookie (the login page sets it). An error answer
// (problem+json) throws an Error with its detail (or title) as message, its status and the
// whole problem (`field`, `reasons`, `row`…) for the page to show.

//
// A read made for a page that is no longer shown never settles: the page that asked for it
// does not draw over the one the reader went to meanwhile (`navigated()`, called by the router
// on every new address). Writes always settle: what they did, they did; so does a read made
// with `{ persist: true }`, which a page keeps to share across its addresses.

let navigation = 0;

/** A new address is being shown: reads still on their way for the page before it are dropped. */
export function navigated() {
  navigation += 1;
}

export async function api(path, opts = {}) {
  const { persist, ...init } = opts;
  const at = navigation;
  const droppable = !persist && (!init.method || init.method === "GET");
  const r = await fetch("/api/v1" + path, { credentials: "same-origin", ...init });
  const ct = r.headers.get("content-type") || "";
  const body = ct.includes("json") ? await r.json() : await r.text();
  if (droppable && at !== navigation) return new Promise(() => {});
  if (!r.ok) {
    throw Object.assign(new Error(body.detail || body.title || String(body)), { status: r.status, problem: body });
  }
  return body;
}

const sendJson = (method, path, json) =>
  api(path, { method, headers: { "content-type": "application/json" }, body: JSON.stringify(json) });

// Lists answer {"items": [...], "next": "/api/v1/...?cursor=…" | null}, newest first.
export const items = async (path) => (await api(path)).items;
export const nextPage = (next) => api(next.replace(/^\/api\/v1/, ""));
export const post = (path, json) => sendJson("POST", path, json ?? {});
export const patch = (path, json) => sendJson("PATCH", path, json);
export const put = (path, json) => sendJson("PUT", path, json);
export const del = (path) => api(path, { method: "DELETE" });
// A list answer: an array, or a page of one (`items`).
export const listOf = (x) => (Array.isArray(x) ? x : (x && x.items) || []);
