// The jobs page: live table, submit form, workers, service status.

import { every, refreshHealth } from "./api.js";
import { JobForm } from "./form.js";
import { JobsTable } from "./jobs.js";
import { refreshWorkers } from "./workers.js";

const $ = (id) => document.getElementById(id);

const table = new JobsTable($("jobs-table"), { empty: $("jobs-empty"), count: $("jobs-count"), more: $("jobs-more") });
const form = new JobForm($("job-form"), { onSubmitted: () => table.refresh() });

for (const chip of document.querySelectorAll("#state-filter .chip")) {
  chip.addEventListener("click", () => {
    for (const other of document.querySelectorAll("#state-filter .chip")) other.setAttribute("aria-pressed", "false");
    chip.setAttribute("aria-pressed", "true");
    table.setFilter(chip.dataset.state);
  });
}

form.load().catch((err) => form.showFormError(`cannot load the task families: ${err.message}`));
every(1000, () => table.refresh());
every(2000, () => Promise.all([refreshWorkers($("workers-body"), $("workers-updated")), refreshHealth($("service-status"))]));
