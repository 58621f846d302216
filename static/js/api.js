// The API client of the page: JSON requests under /api/v1, errors as exceptions that carry the
// server's message, and the status line.
export const API = "api/v1";
export const $ = (id) => document.getElementById(id);

export async function api(path, body) {
  const init = body === undefined ? {} : { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) };
  const r = await fetch(`${API}/${path}`, init);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(`${path}: ${data.message || r.status}`);
  return data;
}

export function status(text, kind = "ok") {
  $("status").textContent = text;
  document.body.dataset.status = kind;
}

export const fail = (e) => status(e.message, "error");

// The WebSocket address of the live stream, beside the page.
export function streamUrl(query = "") {
  const base = new URL(`${API}/stream`, location.href);
  base.protocol = base.protocol === "https:" ? "wss:" : "ws:";
  return `${base}${query}`;
}
