// The worker pool: how many workers, how busy (GET /workers).

import { api, h } from "./api.js";

// A worker's load as a number of tasks in flight: `busy` may be a count or a flag, depending on the pool.
function load(worker) {
  const busy = worker.busy ?? worker.in_flight ?? worker.load ?? 0;
  if (typeof busy === "boolean") return busy ? 1 : 0;
  return Number(busy) || 0;
}

export async function refreshWorkers(body, updated) {
  let view;
  try {
    view = await api("/workers");
  } catch (err) {
    body.replaceChildren(h("div", { class: "alert error" }, err.message));
    return;
  }
  const workers = view.workers ?? [];
  const alive = workers.filter((w) => w.alive !== false);
  const busy = alive.filter((w) => load(w) > 0).length;
  const share = alive.length ? busy / alive.length : 0;
  const bar = h("div", {});
  bar.style.width = `${Math.round(share * 100)}%`;
  const list = h(
    "ul",
    { class: "worker-list" },
    workers.map((w) =>
      h(
        "li",
        { class: w.alive === false ? "gone" : "", "data-worker": w.id ?? "" },
        h("span", { class: "mono" }, w.id ?? "?", w.host ? h("span", { class: "hint" }, ` @ ${w.host}`) : null),
        h("span", {}, w.alive === false ? "gone" : load(w) > 0 ? `busy (${load(w)})` : "idle"),
      ),
    ),
  );
  body.replaceChildren(
    h(
      "div",
      { class: "workers-summary" },
      h("div", {}, h("span", { class: "big", id: "workers-count" }, String(alive.length)), ` worker${alive.length === 1 ? "" : "s"}`),
      h("div", { class: "meta", id: "workers-busy" }, `${busy} busy · ${Math.round(share * 100)}%`),
    ),
    h("div", { class: "meter", title: `${busy} of ${alive.length} busy` }, bar),
    workers.length ? list : h("div", { class: "empty" }, "No workers connected."),
  );
  updated.textContent = `updated ${new Date().toLocaleTimeString()}`;
}
