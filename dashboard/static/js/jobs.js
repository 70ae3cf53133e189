// The live jobs table: GET /jobs every second, rows updated in place (no reload, no flicker).

import { api, badge, bestCost, fmtAgo, fmtNumber, fmtSeconds, h, taskLabel } from "./api.js";

const PAGE = 50;
const MOST = 200; // the API's largest page

export class JobsTable {
  constructor(table, { empty, count, more }) {
    this.tbody = table.querySelector("tbody");
    this.empty = empty;
    this.count = count;
    this.more = more;
    this.rows = new Map(); // job id -> <tr>
    this.state = "";
    this.limit = PAGE;
    more.addEventListener("click", () => {
      this.limit = Math.min(MOST, this.limit + PAGE);
      this.refresh();
    });
  }

  setFilter(state) {
    this.state = state;
    this.limit = PAGE;
    return this.refresh();
  }

  async refresh() {
    const query = new URLSearchParams({ limit: String(this.limit) });
    if (this.state) query.append("state", this.state);
    const page = await api(`/jobs?${query}`);
    this.render(page);
  }

  render(page) {
    const seen = new Set();
    let previous = null;
    for (const job of page.items) {
      seen.add(job.id);
      let row = this.rows.get(job.id);
      if (!row) {
        row = this.newRow(job.id);
        this.rows.set(job.id, row);
      }
      this.fill(row, job);
      // keep the API's order (newest first) without re-creating rows
      const want = previous ? previous.nextSibling : this.tbody.firstChild;
      if (row !== want) this.tbody.insertBefore(row, want);
      previous = row;
    }
    for (const [id, row] of this.rows) {
      if (!seen.has(id)) {
        row.remove();
        this.rows.delete(id);
      }
    }
    this.empty.hidden = page.items.length > 0;
    this.empty.textContent = this.state ? `No ${this.state} jobs.` : "No jobs yet: submit one with the form.";
    const shown = page.items.length;
    this.count.textContent = page.total > shown ? `newest ${shown} of ${page.total}` : `${page.total}`;
    this.more.hidden = !(page.total > shown && this.limit < MOST);
  }

  newRow(id) {
    const href = `/ui/jobs/${encodeURIComponent(id)}`;
    const row = h("tr", { class: "clickable", "data-job-id": id });
    row.addEventListener("click", (event) => {
      if (event.target.closest("a")) return;
      window.location.href = href;
    });
    row.append(
      h("td", {}, h("a", { href, class: "mono", title: id }, id.length > 10 ? `${id.slice(0, 8)}…` : id)),
      h("td", { class: "task" }),
      h("td", { class: "state" }),
      h("td", { class: "phase" }),
      h("td", { class: "num elapsed" }),
      h("td", { class: "num cost" }),
      h("td", { class: "num created" }),
    );
    return row;
  }

  fill(row, job) {
    const cell = (name) => row.querySelector(`td.${name}`);
    row.dataset.state = job.state;
    cell("task").textContent = taskLabel(job.spec?.task);
    cell("task").title = `k=${job.spec?.k}, budget ${job.spec?.budget_s} s, stop=${job.spec?.stop}, seed ${job.spec?.seed}`;
    if (cell("state").dataset.state !== job.state || job.cancel_requested) {
      cell("state").dataset.state = job.state;
      cell("state").replaceChildren(badge(job.state), job.cancel_requested ? " stopping…" : "");
    }
    const p = job.progress ?? {};
    let phase = "–";
    if (job.state === "running") {
      phase = p.phase ?? "starting";
      if (p.iterations !== undefined && p.iterations !== null) phase += ` · ${fmtNumber(p.iterations)} it`;
    } else if (job.state === "succeeded" && job.result?.actions !== undefined && job.result?.actions !== null) {
      phase = `plan of ${job.result.actions} actions`;
    } else if (job.reason) {
      phase = job.reason;
    }
    cell("phase").textContent = phase;
    cell("phase").title = job.reason ?? "";
    cell("elapsed").textContent = fmtSeconds(job.elapsed_s);
    cell("cost").textContent = fmtNumber(bestCost(job));
    cell("created").textContent = fmtAgo(job.created_at);
    cell("created").title = new Date(job.created_at).toLocaleString();
  }
}
