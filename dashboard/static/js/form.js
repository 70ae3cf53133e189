// The "New job" form: built from GET /tasks, submitted to POST /jobs; a 422 puts each message next to
// the field its `loc` names. The browser does not validate (novalidate): the API is the authority. JSON
// documents (a custom scene) are also checked here against the schema GET /tasks gives, as you type.
//
// Every family GET /tasks lists gets a form: `bodies` and `seed` have their fixed inputs, and any other
// parameter of the family's schema gets one made from its type: an object is a JSON document (paste or
// upload; `<name>_schema` in GET /tasks is its schema, e.g. scene_schema), a string with `enum` a select,
// a long string (contentMediaType, format "textarea" or maxLength > 200) a text area with upload, a
// number a number box, a boolean a checkbox. A new family (a domain package: package, problem, values)
// needs no change here. "Preview" shows the task's scene in the embedded viewer (POST /tasks/preview).

import { api, ApiError, config, h } from "./api.js";
import { parseJson, pathText, validate } from "./schema.js";

// form field key -> element ids (input and its error slot); dynamic task fields are added per family
const FIXED = {
  "task.family": ["f-family", "f-family-error"],
  "task.bodies": ["f-bodies", "f-bodies-error"],
  "task.seed": ["f-task-seed", "f-task-seed-error"],
  k: ["f-k", "f-k-error"],
  budget_s: ["f-budget", "f-budget-error"],
  stop: ["f-stop", "f-stop-error"],
  seed: ["f-seed", "f-seed-error"],
};
const FIXED_TASK_PARAMS = new Set(["family", "bodies", "seed"]);

// Map an API error location to a form field key, e.g. ["body","task","transport","bodies"] -> "task.bodies".
export function fieldFor(loc, families) {
  return locate(loc, families).key;
}

// The field key and the path inside it: ["body","task","custom","scene","bodies",0] -> {key: "task.scene", sub: ["bodies", 0]}
export function locate(loc, families) {
  const path = loc[0] === "body" ? loc.slice(1) : loc.slice();
  if (path.length === 0) return { key: null, sub: [] };
  if (path[0] === "task") {
    let rest = path.slice(1);
    if (rest.length && families.has(String(rest[0]))) rest = rest.slice(1); // the union's tag
    const name = rest.length ? String(rest[0]) : "family";
    return { key: `task.${name}`, sub: rest.slice(1) };
  }
  return { key: String(path[0]), sub: path.slice(1) };
}

function widget(name, prop, tasks) {
  if (prop.type === "object" || tasks[`${name}_schema`]) return "document";
  if (prop.enum) return "select";
  if (prop.type === "boolean") return "checkbox";
  if (prop.type === "integer" || prop.type === "number") return "number";
  if (prop.contentMediaType || prop.format === "textarea" || (prop.maxLength ?? 0) > 200) return "text";
  return "string";
}

function label(name, prop) {
  return prop.title && prop.title.toLowerCase() !== name.replaceAll("_", " ") ? prop.title : name.replaceAll("_", " ").replace(/^./, (c) => c.toUpperCase());
}

export class JobForm {
  constructor(form, { onSubmitted }) {
    this.form = form;
    this.onSubmitted = onSubmitted;
    this.families = new Map(); // family -> its GET /tasks entry
    this.tasks = {};
    this.fields = { ...FIXED };
    this.dynamic = new Map(); // task param name -> {kind, schema, input}
    this.el = (id) => form.querySelector(`#${id}`);
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      this.submit();
    });
    form.addEventListener("reset", () => setTimeout(() => this.applyDefaults(), 0));
    this.el("f-family").addEventListener("change", () => this.familyChanged());
    for (const [key, [inputId]] of Object.entries(FIXED)) {
      this.el(inputId).addEventListener("input", () => this.clearField(key));
    }
    this.el("f-preview-button").addEventListener("click", () => this.preview());
  }

  async load() {
    const tasks = await api("/tasks");
    this.tasks = tasks;
    this.jobSchema = tasks.job_parameters;
    const select = this.el("f-family");
    select.replaceChildren();
    for (const family of tasks.families) {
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
    this.el("f-bodies").closest(".row").hidden = !bodies && !props.seed;
    this.clearField("task.bodies");
    this.buildTaskFields(props, family?.parameters?.required ?? [], resetValues);
  }

  // The inputs of the family's other parameters (a custom task's scene, a package's problem and values).
  buildTaskFields(props, required, resetValues) {
    const box = this.el("f-task-fields");
    const keep = resetValues ? new Map() : new Map([...this.dynamic].map(([name, f]) => [name, f.input.value]));
    for (const name of this.dynamic.keys()) delete this.fields[`task.${name}`];
    this.dynamic.clear();
    box.replaceChildren();
    for (const [name, prop] of Object.entries(props)) {
      if (FIXED_TASK_PARAMS.has(name)) continue;
      const kind = widget(name, prop, this.tasks);
      const id = `f-task-${name}`;
      const errorId = `${id}-error`;
      const schema = this.tasks[`${name}_schema`] ?? prop;
      let input;
      if (kind === "document" || kind === "text") {
        input = h("textarea", { id, name, rows: kind === "document" ? 12 : 8, spellcheck: "false", class: "mono", placeholder: kind === "document" ? "paste JSON here, or upload a file" : "" });
      } else if (kind === "select") {
        input = h("select", { id, name }, ...prop.enum.map((v) => h("option", { value: v }, v)));
      } else if (kind === "checkbox") {
        input = h("input", { id, name, type: "checkbox" });
      } else {
        input = h("input", { id, name, type: kind === "number" ? "number" : "text", step: prop.type === "integer" ? "1" : "any" });
      }
      const extras = [];
      if (kind === "document" || kind === "text") {
        const upload = h("input", { type: "file", id: `${id}-file`, accept: kind === "document" ? ".json,application/json" : undefined, class: "file" });
        upload.addEventListener("change", async () => {
          const file = upload.files?.[0];
          if (!file) return;
          input.value = await file.text();
          upload.value = "";
          input.dispatchEvent(new Event("input"));
        });
        extras.push(h("label", { class: "upload", for: `${id}-file` }, "upload a file"), upload);
        if (name === "scene") {
          extras.push(h("button", { type: "button", class: "link", id: `${id}-example`, onclick: () => this.exampleScene(input) }, "start from the transport scene"));
        }
      }
      const field = h(
        "div",
        { class: `field${kind === "document" || kind === "text" ? " wide" : ""}`, "data-field": `task.${name}` },
        h("label", { for: id }, label(name, prop), required.includes(name) ? "" : " (optional)"),
        input,
        extras.length ? h("div", { class: "field-tools" }, ...extras) : null,
        h("span", { class: "hint" }, prop.description ?? ""),
        h("span", { class: "field-error", id: errorId }),
      );
      box.append(field);
      if (keep.has(name)) input.value = keep.get(name);
      else if (prop.default !== undefined && kind !== "document") {
        if (kind === "checkbox") input.checked = Boolean(prop.default);
        else input.value = prop.default;
      }
      this.fields[`task.${name}`] = [id, errorId];
      this.dynamic.set(name, { kind, schema, input });
      let timer = null;
      input.addEventListener("input", () => {
        this.clearField(`task.${name}`);
        if (kind === "document") {
          clearTimeout(timer);
          timer = setTimeout(() => {
            this.checkDocument(name); // as you type, once you pause
            input.dataset.checked = String(Number(input.dataset.checked ?? 0) + 1); // a test waits for it
          }, 400);
        }
      });
    }
    // a document to edit and its preview need more room than the numbers of a family
    const roomy = [...this.dynamic.values()].some((f) => f.kind === "document" || f.kind === "text");
    this.form.closest(".grid")?.classList.toggle("wide-form", roomy);
    this.el("f-preview").hidden = true;
  }

  async exampleScene(input) {
    try {
      const preview = await api("/tasks/preview", { method: "POST", body: { family: "transport", bodies: 2, seed: 0 } });
      input.value = JSON.stringify({ ...preview.scene, family: "custom", name: "my-scene" }, null, 2);
      input.dispatchEvent(new Event("input"));
    } catch (err) {
      this.showFormError(`cannot load the example scene: ${err.message}`);
    }
  }

  // Parse and check one JSON document field; shows its problems at the field. Returns the value or undefined.
  checkDocument(name) {
    const f = this.dynamic.get(name);
    const key = `task.${name}`;
    this.clearField(key);
    const text = f.input.value.trim();
    if (text === "") return undefined;
    const parsed = parseJson(text);
    if (parsed.error !== undefined) {
      this.setFieldError(key, `not JSON: ${parsed.error}`);
      return undefined;
    }
    const problems = validate(parsed.value, f.schema);
    for (const p of problems) this.setFieldError(key, p.path.length ? `${pathText(p.path)}: ${p.msg}` : p.msg);
    return problems.length ? undefined : parsed.value;
  }

  // The task object; an empty box is left out so the API's default applies (or names what is missing).
  task() {
    const family = this.el("f-family").value;
    const props = this.families.get(family)?.parameters?.properties ?? {};
    const task = { family };
    const num = (input) => {
      if (input.value.trim() === "") return undefined;
      const n = Number(input.value);
      return Number.isFinite(n) ? n : input.value; // not a number: send as is, the API names the field
    };
    if (props.bodies) task.bodies = num(this.el("f-bodies"));
    if (props.seed) task.seed = num(this.el("f-task-seed"));
    let ok = true;
    for (const [name, f] of this.dynamic) {
      if (f.kind === "document") {
        if (f.input.value.trim() === "") continue; // the API says it is required, at the field
        const value = this.checkDocument(name);
        if (value === undefined) ok = false;
        else task[name] = value;
      } else if (f.kind === "checkbox") {
        task[name] = f.input.checked;
      } else if (f.kind === "number") {
        task[name] = num(f.input);
      } else if (f.input.value !== "") {
        task[name] = f.input.value;
      }
    }
    return ok ? JSON.parse(JSON.stringify(task)) : null; // drops the undefined ones
  }

  // The request body, or null when a field's own check failed (its message is shown at the field).
  body() {
    const task = this.task();
    if (task === null) return null;
    const num = (id) => {
      const input = this.el(id);
      if (input.value.trim() === "") return undefined;
      const n = Number(input.value);
      return Number.isFinite(n) ? n : input.value;
    };
    const body = { task, k: num("f-k"), budget_s: num("f-budget"), stop: this.el("f-stop").value, seed: num("f-seed") };
    return JSON.parse(JSON.stringify(body));
  }

  async submit() {
    this.clearErrors();
    const body = this.body();
    if (body === null) return this.focusFirstError();
    const button = this.el("f-submit");
    button.disabled = true;
    try {
      if ([...this.dynamic.values()].some((f) => f.kind === "document")) {
        // a scene of one's own: let the planner's rules (overlaps, floating bodies, reach) check it first, so a
        // mistake is shown at its field now instead of failing the job later
        await api("/tasks/preview", { method: "POST", body: body.task }).catch((err) => {
          if (err instanceof ApiError && err.status === 422 && Array.isArray(err.body?.detail)) {
            for (const p of err.body.detail) if (p.loc?.[0] === "body") p.loc = ["body", "task", ...p.loc.slice(1)];
            throw err;
          }
        });
      }
      const created = await api("/jobs", { method: "POST", body });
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

  // The task's scene in the embedded viewer, checked by the API as a job would be (and by the planner's rules).
  async preview() {
    this.clearErrors();
    const task = this.task();
    if (task === null) return this.focusFirstError();
    const button = this.el("f-preview-button");
    button.disabled = true;
    const box = this.el("f-preview");
    try {
      const [result, cfg] = await Promise.all([api("/tasks/preview", { method: "POST", body: task }), config()]);
      const rrd = new URL(result.url, window.location.origin);
      const src = `${cfg.viewer_url}?url=${encodeURIComponent(rrd.href)}&persist=0&notebook=0&hide_welcome_screen=1`;
      box.replaceChildren(
        h("div", { class: "preview-head" }, `Scene preview: ${result.bodies} bod${result.bodies === 1 ? "y" : "ies"}`,
          h("a", { href: src, target: "_blank", rel: "noopener" }, "open in a new tab")),
        h("iframe", { class: "viewer-frame preview", id: "f-preview-frame", src, title: "scene preview", allow: "fullscreen" }),
      );
      box.hidden = false;
      box.dataset.url = result.url;
    } catch (err) {
      box.hidden = true;
      // the preview's body is the task itself: its locations have no "task" step
      if (err instanceof ApiError && err.status === 422 && Array.isArray(err.body?.detail)) {
        for (const p of err.body.detail) if (p.loc?.[0] === "body") p.loc = ["body", "task", ...p.loc.slice(1)];
      }
      this.showError(err);
    } finally {
      button.disabled = false;
    }
  }

  showError(err) {
    if (err instanceof ApiError && err.status === 422 && Array.isArray(err.body?.detail)) {
      const general = [];
      for (const problem of err.body.detail) {
        const { key, sub } = locate(problem.loc ?? [], this.families);
        const field = key && this.fields[key] ? this.el(this.fields[key][0])?.closest(".field") : null;
        if (field && !field.hidden) {
          this.setFieldError(key, sub.length ? `${pathText(sub)}: ${problem.msg}` : problem.msg);
        } else {
          general.push(`${(problem.loc ?? []).filter((p) => p !== "body").join(".")}: ${problem.msg}`);
        }
      }
      if (general.length) this.showFormError(general.join("; "));
      this.focusFirstError();
      return;
    }
    this.showFormError(err.message || String(err));
  }

  focusFirstError() {
    this.form.querySelector(".field.invalid input, .field.invalid select, .field.invalid textarea")?.focus();
  }

  setFieldError(key, message) {
    const [inputId, errorId] = this.fields[key];
    const slot = this.el(errorId);
    slot.textContent = slot.textContent ? `${slot.textContent}; ${message}` : message;
    this.el(inputId).setAttribute("aria-invalid", "true");
    this.el(inputId).setAttribute("aria-describedby", errorId);
    this.el(inputId).closest(".field").classList.add("invalid");
  }

  clearField(key) {
    if (!this.fields[key]) return;
    const [inputId, errorId] = this.fields[key];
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
    for (const key of Object.keys(this.fields)) this.clearField(key);
    this.el("form-error").hidden = true;
    this.el("form-error").textContent = "";
    this.el("form-ok").hidden = true;
  }
}
