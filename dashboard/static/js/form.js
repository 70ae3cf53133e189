// The "New job" form: built from GET /tasks, submitted to POST /jobs; a 422 puts each message next to
// the field its `loc` names. The browser does not validate (novalidate): the API is the one authority.

import { api, ApiError, h } from "./api.js";

// form field key -> element ids (input and its error slot)
const FIELDS = {
  "task.family": ["f-family", "f-family-error"],
  "task.bodies": ["f-bodies", "f-bodies-error"],
  "task.seed": ["f-task-seed", "f-task-seed-error"],
  k: ["f-k", "f-k-error"],
  budget_s: ["f-budget", "f-budget-error"],
  stop: ["f-stop", "f-stop-error"],
  seed: ["f-seed", "f-seed-error"],
};

// Map an API error location to a form field key, e.g. ["body","task","transport","bodies"] -> "task.bodies".
export function fieldFor(loc, families) {
  const path = loc[0] === "body" ? loc.slice(1) : loc.slice();
  if (path.length === 0) return null;
  if (path[0] === "task") {
    let rest = path.slice(1);
    if (rest.length && families.has(String(rest[0]))) rest = rest.slice(1); // the union's tag
    const name = rest.length ? String(rest[0]) : "family";
    return `task.${name}`;
  }
  return String(path[0]);
}

export class JobForm {
  constructor(form, { onSubmitted }) {
    this.form = form;
    this.onSubmitted = onSubmitted;
    this.families = new Map(); // family -> its JSON schema
    this.el = (id) => form.querySelector(`#${id}`);
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      this.submit();
    });
    form.addEventListener("reset", () => setTimeout(() => this.applyDefaults(), 0));
    this.el("f-family").addEventListener("change", () => this.familyChanged());
    for (const [key, [inputId]] of Object.entries(FIELDS)) {
      this.el(inputId).addEventListener("input", () => this.clearField(key));
    }
  }

  async load() {
    const tasks = await api("/tasks");
    this.jobSchema = tasks.job_parameters;
    const select = this.el("f-family");
    select.replaceChildren();
    for (const family of tasks.families) {
      if (family.family === "custom") continue; // a custom scene is JSON: submit it through the API
      this.families.set(family.family, family);
      select.append(h("option", { value: family.family, title: family.description }, family.family));
    }
    this.applyDefaults();
  }

  applyDefaults() {
    const props = this.jobSchema?.properties ?? {};
    this.el("f-k").value = props.k?.default ?? 50;
    this.el("f-budget").value = props.budget_s?.default ?? 60;
    this.el("f-stop").value = props.stop?.default ?? "first";
    this.el("f-seed").value = props.seed?.default ?? 0;
    this.familyChanged(true);
    this.clearErrors();
  }

  familyChanged(resetValues = false) {
    const family = this.families.get(this.el("f-family").value);
    const props = family?.parameters?.properties ?? {};
    this.el("f-family-hint").textContent = family?.description ?? "";
    const bodies = props.bodies;
    const bodiesField = this.el("f-bodies").closest(".field");
    bodiesField.hidden = !bodies;
    if (bodies) {
      const current = this.el("f-bodies").value;
      if (resetValues || current === "") this.el("f-bodies").value = bodies.default ?? 1;
      const range = bodies.minimum !== undefined && bodies.maximum !== undefined ? `${bodies.minimum}–${bodies.maximum}` : "";
      this.el("f-bodies-hint").textContent = [range, bodies.description].filter(Boolean).join(": ");
    }
    const seedField = this.el("f-task-seed").closest(".field");
    seedField.hidden = !props.seed;
    if (props.seed && (resetValues || this.el("f-task-seed").value === "")) {
      this.el("f-task-seed").value = props.seed.default ?? 0;
    }
    this.clearField("task.bodies");
  }

  // The request body; an empty box is left out so the API's default applies.
  body() {
    const family = this.el("f-family").value;
    const props = this.families.get(family)?.parameters?.properties ?? {};
    const task = { family };
    const num = (id) => {
      const input = this.el(id);
      if (input.value.trim() === "") return undefined;
      const n = Number(input.value);
      return Number.isFinite(n) ? n : input.value; // not a number: send as is, the API names the field
    };
    if (props.bodies) task.bodies = num("f-bodies");
    if (props.seed) task.seed = num("f-task-seed");
    const body = { task, k: num("f-k"), budget_s: num("f-budget"), stop: this.el("f-stop").value, seed: num("f-seed") };
    return JSON.parse(JSON.stringify(body)); // drops the undefined ones
  }

  async submit() {
    this.clearErrors();
    const button = this.el("f-submit");
    button.disabled = true;
    try {
      const created = await api("/jobs", { method: "POST", body: this.body() });
      const ok = this.el("form-ok");
      ok.replaceChildren("Job ", h("a", { href: `/ui/jobs/${created.id}` }, created.id), " queued.");
      ok.hidden = false;
      this.onSubmitted?.(created);
    } catch (err) {
      this.showError(err);
    } finally {
      button.disabled = false;
    }
  }

  showError(err) {
    if (err instanceof ApiError && err.status === 422 && Array.isArray(err.body?.detail)) {
      const general = [];
      for (const problem of err.body.detail) {
        const key = fieldFor(problem.loc ?? [], this.families);
        if (key && FIELDS[key] && !this.el(FIELDS[key][0]).closest(".field").hidden) {
          this.setFieldError(key, problem.msg);
        } else {
          general.push(`${(problem.loc ?? []).filter((p) => p !== "body").join(".")}: ${problem.msg}`);
        }
      }
      if (general.length) this.showFormError(general.join("; "));
      const first = this.form.querySelector(".field.invalid input, .field.invalid select");
      first?.focus();
      return;
    }
    this.showFormError(err.message || String(err));
  }

  setFieldError(key, message) {
    const [inputId, errorId] = FIELDS[key];
    const slot = this.el(errorId);
    slot.textContent = slot.textContent ? `${slot.textContent}; ${message}` : message;
    this.el(inputId).setAttribute("aria-invalid", "true");
    this.el(inputId).setAttribute("aria-describedby", errorId);
    this.el(inputId).closest(".field").classList.add("invalid");
  }

  clearField(key) {
    const [inputId, errorId] = FIELDS[key];
    this.el(errorId).textContent = "";
    this.el(inputId).removeAttribute("aria-invalid");
    this.el(inputId).closest(".field").classList.remove("invalid");
  }

  showFormError(message) {
    const box = this.el("form-error");
    box.textContent = message;
    box.hidden = false;
  }

  clearErrors() {
    for (const key of Object.keys(FIELDS)) this.clearField(key);
    this.el("form-error").hidden = true;
    this.el("form-error").textContent = "";
    this.el("form-ok").hidden = true;
  }
}
