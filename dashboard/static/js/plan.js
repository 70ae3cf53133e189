// Rendering a plan file (GET /jobs/{id}/plan) and skeletons: steps, arguments, trajectories.

import { fmtNumber, fmtSeconds, h } from "./api.js";

function short(value, depth = 0) {
  if (value === null || value === undefined) return "–";
  if (typeof value === "number") return fmtNumber(value, 3);
  if (typeof value === "string") return value;
  if (Array.isArray(value)) {
    if (value.length > 0 && value.every((v) => typeof v === "number")) {
      const head = value.slice(0, 3).map((v) => fmtNumber(v, 2)).join(", ");
      return `[${head}${value.length > 3 ? `, … ${value.length}` : ""}]`;
    }
    return `[${value.length} items]`;
  }
  if (typeof value === "object") {
    if (depth > 0) return "{…}";
    const keys = Object.keys(value);
    if ("path" in value && Array.isArray(value.path)) return `trajectory (${value.path.length} waypoints)`;
    return `{${keys.slice(0, 3).map((k) => `${k}: ${short(value[k], 1)}`).join(", ")}${keys.length > 3 ? ", …" : ""}}`;
  }
  return String(value);
}

function waypoints(action) {
  if (Array.isArray(action.trajectory)) return action.trajectory.length;
  const t = action.values?.t;
  if (t && Array.isArray(t.path)) return t.path.length;
  return null;
}

function args(action) {
  if (Array.isArray(action.args) && action.args.length) return action.args.join(", ");
  if (Array.isArray(action.parameters)) return action.parameters.map((p) => short(p)).join(", ");
  return "";
}

function parameters(action) {
  const values = action.values ?? (Array.isArray(action.parameters) ? null : action.parameters);
  if (!values || typeof values !== "object") return "";
  return Object.entries(values)
    .filter(([k]) => k !== "t")
    .map(([k, v]) => `${k} = ${short(v)}`)
    .join("; ");
}

export function renderPlan(container, meta, plan) {
  const actions = Array.isArray(plan?.actions) ? plan.actions : [];
  const bits = [];
  if (typeof plan?.cost === "number") bits.push(`cost ${fmtNumber(plan.cost)}`);
  bits.push(`${actions.length} action${actions.length === 1 ? "" : "s"}`);
  if (typeof plan?.time_s === "number" && plan.time_s > 0) bits.push(`found in ${fmtSeconds(plan.time_s)}`);
  meta.textContent = bits.join(" · ");
  if (actions.length === 0) {
    container.replaceChildren(h("div", { class: "empty" }, "The plan has no actions: the goal already holds."));
    return;
  }
  const rows = actions.map((a, i) => {
    const params = parameters(a);
    const n = waypoints(a);
    return h(
      "tr",
      { "data-step": i + 1 },
      h("td", { class: "num" }, String(i + 1)),
      h("td", {}, h("strong", {}, a.name ?? a.action ?? "?")),
      h("td", { class: "mono" }, args(a)),
      h("td", { class: "num" }, n === null ? "–" : String(n)),
      h("td", { class: "wrap mono", title: params }, params.length > 160 ? `${params.slice(0, 160)}…` : params),
    );
  });
  container.replaceChildren(
    h(
      "div",
      { style: "overflow-x: auto" },
      h(
        "table",
        { id: "plan-steps" },
        h("thead", {}, h("tr", {}, h("th", { class: "num" }, "#"), h("th", {}, "Action"), h("th", {}, "Arguments"),
          h("th", { class: "num" }, "Waypoints"), h("th", {}, "Parameters"))),
        h("tbody", {}, rows),
      ),
    ),
  );
}

// One skeleton's steps: stream steps (muted) and action steps, in order.
export function skeletonSteps(skeleton) {
  const steps = Array.isArray(skeleton?.steps) ? skeleton.steps : [];
  return h(
    "ol",
    { class: "steps" },
    steps.map((s, i) => {
      const isStream = s.type === "stream";
      const text = isStream
        ? `${s.name}(${(s.inputs ?? []).join(", ")})${s.outputs?.length ? ` → ${s.outputs.join(", ")}` : ""}`
        : `${s.name}(${(s.args ?? []).join(", ")})`;
      return h(
        "li",
        {},
        h("span", { class: "n" }, String(i + 1)),
        h("span", { class: "kind" }, isStream ? "stream" : "action"),
        h("span", { class: isStream ? "mono stream" : "mono" }, text),
      );
    }),
  );
}

// A list of skeleton summaries (objects) as a small table with the keys they share.
export function skeletonTable(list) {
  const keys = [];
  for (const item of list.slice(0, 50)) {
    for (const k of Object.keys(item ?? {})) if (k !== "steps" && !keys.includes(k) && keys.length < 6) keys.push(k);
  }
  return h(
    "div",
    { class: "scroll" },
    h("table",
    { id: "skeleton-table" },
    h("thead", {}, h("tr", {}, keys.map((k) => h("th", {}, k.replaceAll("_", " "))))),
    h("tbody", {}, list.map((item) => h("tr", {}, keys.map((k) => h("td", { class: typeof item?.[k] === "number" ? "num" : "" }, short(item?.[k])))))),
  ));
}
