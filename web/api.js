// The API under /api/v1, with the session cookie (the login page sets it). An error answer
// (problem+json) throws an Error with its detail (or title) as message, its status and the
// whole problem (`field`, `reasons`, `row`…) for the page to show.

export async function api(path, opts = {}) {
  const r = await fetch("/api/v1" + path, { credentials: "same-origin", ...opts });
  const ct = r.headers.get("content-type") || "";
  const body = ct.includes("json") ? await r.json() : await r.text();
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
