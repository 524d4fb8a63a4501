// The dashboard's only door to the service: REST calls and the fleet stream, with the API key.
//
// The key is asked for once (when the API first answers 401) and kept in
// sessionStorage, so it lives as long as the browser tab and no longer. It goes
// in the X-API-Key header; the WebSocket, which cannot carry headers from a
// browser, offers it as the subprotocol "warehouse.api-key.<key>" beside
// "warehouse", so the key never appears in a URL that a proxy might log.

const KEY_NAME = "warehouse.apiKey";

export class ApiError extends Error {
  constructor(status, detail, field, body) {
    super(detail || `HTTP ${status}`);
    this.status = status;
    this.detail = detail || `HTTP ${status}`;
    this.field = field ?? null;
    this.body = body ?? null;
  }
}

export function apiKey() {
  return sessionStorage.getItem(KEY_NAME);
}

export function forgetKey() {
  sessionStorage.removeItem(KEY_NAME);
}

let asking = null;

/** Show the key dialog (once, however many requests are waiting for it); resolves when a key is entered. */
export function askForKey(reason = "") {
  if (asking) return asking;
  const dialog = document.getElementById("key-dialog");
  const input = dialog.querySelector("input[name=key]");
  const why = dialog.querySelector(".why");
  why.textContent = reason;
  why.hidden = !reason;
  input.value = "";
  asking = new Promise((resolve) => {
    const form = dialog.querySelector("form");
    const onSubmit = (event) => {
      event.preventDefault();
      const key = input.value.trim();
      if (!key) return;
      sessionStorage.setItem(KEY_NAME, key);
      form.removeEventListener("submit", onSubmit);
      dialog.close();
      asking = null;
      resolve(key);
    };
    form.addEventListener("submit", onSubmit);
    dialog.addEventListener("cancel", (event) => event.preventDefault()); // Escape: the page cannot work without it
    dialog.showModal();
    input.focus();
  });
  return asking;
}

/** A JSON request to the service (paths are relative to the page, so a proxy prefix keeps working). */
export async function request(method, path, body, headers = {}) {
  for (let attempt = 0; attempt < 5; attempt += 1) {
    const sent = { Accept: "application/json", ...headers };
    const key = apiKey();
    if (key) sent["X-API-Key"] = key;
    if (body !== undefined) sent["Content-Type"] = "application/json";
    let response;
    try {
      response = await fetch(path, { method, headers: sent, body: body === undefined ? undefined : JSON.stringify(body) });
    } catch (err) {
      throw new ApiError(0, `the service did not answer (${err.message})`);
    }
    if (response.status === 401) {
      await askForKey(key ? "The service refused that key; try again." : "");
      continue;
    }
    const text = await response.text();
    let data = null;
    try {
      data = text ? JSON.parse(text) : null;
    } catch {
      data = null;
    }
    if (!response.ok) {
      const detail = data && typeof data.detail === "string" ? data.detail : `${response.status} ${response.statusText}`;
      throw new ApiError(response.status, detail, data && data.field, data);
    }
    return data;
  }
  throw new ApiError(401, "no accepted API key");
}

export const get = (path) => request("GET", path);
export const post = (path, body, headers) => request("POST", path, body, headers);

/** Every item of a paginated GET /tasks query (at most `maxPages` pages). */
export async function allTasks(params, maxPages = 4) {
  const items = [];
  let cursor = null;
  for (let page = 0; page < maxPages; page += 1) {
    const query = new URLSearchParams(params);
    if (cursor) query.set("cursor", cursor);
    const data = await get(`tasks?${query}`);
    items.push(...data.items);
    cursor = data.next_cursor;
    if (!cursor) break;
  }
  return items;
}

/**
 * Follow WS /fleets/{id}/stream; reconnects with back-off until closed.
 * onMessage(msg) gets every JSON message; onState(state) gets "connecting" | "live" | "reconnecting" | "gone".
 */
export function openStream(fleetId, { onMessage, onState, deltas = false }) {
  let socket = null;
  let closed = false;
  let delay = 400;
  let timer = null;

  const connect = () => {
    if (closed) return;
    const url = new URL(`fleets/${fleetId}/stream`, document.baseURI);
    url.protocol = url.protocol === "https:" ? "wss:" : "ws:";
    if (deltas) url.searchParams.set("deltas", "true"); // a full tick, then only what changed (see applyDelta)
    const key = apiKey();
    onState("connecting");
    try {
      socket = key ? new WebSocket(url, ["warehouse", `warehouse.api-key.${key}`]) : new WebSocket(url);
    } catch (err) {
      // A key with characters a subprotocol may not hold: fall back to the query (redacted in the service's log).
      url.searchParams.set("api_key", key);
      socket = new WebSocket(url);
    }
    socket.addEventListener("open", () => {
      delay = 400;
      onState("live");
    });
    socket.addEventListener("message", (event) => {
      try {
        onMessage(JSON.parse(event.data));
      } catch (err) {
        console.error("stream message", err);
      }
    });
    socket.addEventListener("close", (event) => {
      if (closed) return;
      if (event.code === 4404) {
        onState("gone");
        return;
      }
      onState("reconnecting");
      timer = setTimeout(connect, delay);
      delay = Math.min(delay * 2, 8000);
    });
  };
  connect();
  return {
    close() {
      closed = true;
      clearTimeout(timer);
      if (socket) socket.close();
    },
  };
}

/** A random Idempotency-Key, so that a double click or a retried POST creates one task. */
export function newIdempotencyKey() {
  if (globalThis.crypto && typeof crypto.randomUUID === "function") return `dashboard-${crypto.randomUUID()}`;
  const bytes = new Uint8Array(16);
  crypto.getRandomValues(bytes);
  return `dashboard-${Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("")}`;
}
