// Talking to the eTAMP job service, and small formatting helpers shared by both pages.

export class ApiError extends Error {
  constructor(status, body, message) {
    super(message);
    this.status = status;
    this.body = body;
  }
}

// JSON request; a non-2xx answer becomes an ApiError carrying the parsed body (422: {detail: [...]}).
export async function api(path, { method = "GET", body } = {}) {
  // X-Requested-With: the service refuses a POST without it (or a JSON body), as a cross-site page would send
  const init = { method, headers: { Accept: "application/json", "X-Requested-With": "etamp-dashboard" } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, null, `the service cannot be reached (${err.message})`);
  }
  const text = await response.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = text;
  }
  if (response.status === 401 && !location.pathname.startsWith("/login")) {
    location.href = `/login?next=${encodeURIComponent(location.pathname + location.search)}`;
  }
  if (!response.ok) {
    throw new ApiError(response.status, data, errorMessage(response.status, data));
  }
  return data;
}

function errorMessage(status, data) {
  if (data && typeof data.detail === "string") return data.detail;
  if (data && typeof data.message === "string") return data.message;
  return `HTTP ${status}`;
}

let configPromise = null;
export function config() {
  configPromise ??= api("/ui/config.json");
  return configPromise;
}

export const FINISHED = new Set(["succeeded", "failed", "cancelled"]);

// Element builder: h("td", {class: "num"}, "3.2") -> <td class="num">3.2</td>. Text is never parsed as HTML.
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (value === null || value === undefined || value === false) continue;
    if (key.startsWith("on")) el.addEventListener(key.slice(2), value);
    else if (key === "dataset") Object.assign(el.dataset, value);
    else el.setAttribute(key, value === true ? "" : String(value));
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : String(child));
  }
  return el;
}

export function badge(state) {
  return h("span", { class: `badge ${state}`, "data-state": state }, state);
}

export function taskLabel(task) {
  if (!task) return "?";
  const parts = [task.family];
  if (task.bodies !== undefined) parts.push(`${task.bodies} bod${task.bodies === 1 ? "y" : "ies"}`);
  if (task.seed !== undefined) parts.push(`seed ${task.seed}`);
  return parts.join(" · ");
}

export function fmtSeconds(s) {
  if (s === null || s === undefined || Number.isNaN(s)) return "–";
  if (s < 10) return `${s.toFixed(1)} s`;
  if (s < 120) return `${Math.round(s)} s`;
  const m = Math.floor(s / 60);
  if (m < 120) return `${m} min ${Math.round(s - 60 * m)} s`;
  return `${Math.floor(m / 60)} h ${m % 60} min`;
}

export function fmtNumber(x, digits = 3) {
  if (x === null || x === undefined || x === "") return "–";
  if (typeof x !== "number") return String(x);
  if (Number.isInteger(x)) return x.toLocaleString("en-US");
  const a = Math.abs(x);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return x.toExponential(2);
  return x.toLocaleString("en-US", { maximumFractionDigits: digits });
}

export function fmtAgo(iso) {
  if (!iso) return "–";
  const s = (Date.now() - new Date(iso).getTime()) / 1000;
  if (s < 5) return "just now";
  if (s < 60) return `${Math.round(s)} s ago`;
  if (s < 3600) return `${Math.round(s / 60)} min ago`;
  if (s < 86400) return `${Math.round(s / 3600)} h ago`;
  return new Date(iso).toLocaleString();
}

// Best cost of a job: the plan's once it succeeded, else the newest progress report's.
export function bestCost(job) {
  return job.result?.cost ?? job.progress?.best_cost ?? null;
}

// Service status in the top bar, refreshed by the page's poll loop.
export async function refreshHealth(el) {
  try {
    const health = await api("/health");
    el.replaceChildren(
      h("span", { class: "dot up" }),
      `v${health.version} · ${health.running} running · ${health.queued} queued`,
    );
    el.title = "the job service is up";
    return health;
  } catch (err) {
    el.replaceChildren(h("span", { class: "dot down" }), "service unreachable");
    el.title = err.message;
    return null;
  }
}

// Run fn now and then every `ms` while the tab is visible; returns a stop function.
export function every(ms, fn) {
  let timer = null;
  let stopped = false;
  const tick = async () => {
    if (stopped) return;
    if (!document.hidden) {
      try {
        await fn();
      } catch (err) {
        console.warn(err);
      }
    }
    if (!stopped) timer = setTimeout(tick, ms);
  };
  tick();
  return () => {
    stopped = true;
    clearTimeout(timer);
  };
}
