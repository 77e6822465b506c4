// What the server says about the caller and itself (GET /api/v1/meta): the caller, its role's
// permissions, the roles in order, the plot names, the default run options. No copies here.
import { api } from "/api.js";

export const session = { me: null, meta: null };

export const can = (role) => Boolean(session.me && session.meta && session.meta.acts_as.includes(role));

export async function loadMeta() {
  session.meta = await api("/meta");
  session.me = session.meta.me;
}

export function forget() {
  session.me = null;
  session.meta = null;
}
