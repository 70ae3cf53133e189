// One job: live progress over server-sent events (polling if they fail), chart, skeletons, plan,
// failure reason, cancel, and the recording in the embedded Rerun web viewer.

import { api, ApiError, badge, config, every, FINISHED, fmtNumber, fmtSeconds, h, refreshHealth, taskLabel } from "./api.js";
import { DualChart } from "./chart.js";
import { renderPlan, skeletonSteps, skeletonTable } from "./plan.js";

const $ = (id) => document.getElementById(id);
const jobId = decodeURIComponent(window.location.pathname.split("/").filter(Boolean).pop() ?? "");
const KNOWN = new Set(["phase", "iterations", "tree_nodes", "evaluations", "skeletons_tried", "best_cost", "best_reward", "elapsed_s", "busy_workers", "skeletons"]);

let job = null;
let plan = null;
let finishedShown = false;
const chart = new DualChart($("chart"), [
  { key: "best_reward", name: "best reward", color: "#2f6fed" },
  { key: "tree_nodes", name: "tree nodes", color: "#e0892b" },
]);
const history = `etamp-chart-${jobId}`; // chart points survive a reload of this tab

function restoreChart() {
  try {
    for (const p of JSON.parse(sessionStorage.getItem(history) ?? "[]")) chart.points.push(p);
  } catch {
    sessionStorage.removeItem(history);
  }
  chart.draw();
}

function elapsedNow() {
  if (!job?.started_at) return null;
  if (FINISHED.has(job.state)) return job.elapsed_s;
  return Math.max(0, (Date.now() - new Date(job.started_at).getTime()) / 1000);
}

function addPoint(progress) {
  if (!progress) return;
  const reward = progress.best_reward;
  const nodes = progress.tree_nodes;
  if (typeof reward !== "number" && typeof nodes !== "number") return;
  const x = typeof progress.elapsed_s === "number" ? progress.elapsed_s : elapsedNow() ?? 0;
  chart.add({ x, best_reward: reward ?? null, tree_nodes: nodes ?? null });
  try {
    sessionStorage.setItem(history, JSON.stringify(chart.points.slice(-2000)));
  } catch {
    /* storage full: the chart still works */
  }
}

// Take a newer view of the job, unless it would undo its end: the answer to a cancel request can arrive
// after the stream already delivered the end of the job.
function setJob(next) {
  if (job && FINISHED.has(job.state) && !FINISHED.has(next.state)) return false;
  job = next;
  return true;
}

function tile(name, value) {
  const el = document.querySelector(`[data-tile="${name}"]`);
  if (el) el.textContent = value;
}

function render() {
  if (!job) return;
  document.title = `eTAMP · job ${job.id} (${job.state})`;
  $("job-id").textContent = job.id;
  if ($("job-state").dataset.state !== job.state) {
    $("job-state").dataset.state = job.state;
    $("job-state").replaceChildren(badge(job.state));
  }
  $("job-task").textContent = taskLabel(job.spec?.task);
  $("job-json").href = job.links?.self ?? `/jobs/${job.id}`;
  const p = job.progress ?? {};
  tile("phase", FINISHED.has(job.state) ? job.state : job.state === "queued" ? "queued" : p.phase ?? "starting");
  tile("elapsed", fmtSeconds(elapsedNow()));
  tile("iterations", fmtNumber(p.iterations));
  tile("tree_nodes", fmtNumber(p.tree_nodes));
  tile("evaluations", fmtNumber(p.evaluations));
  tile("skeletons_tried", p.skeletons_tried === undefined || p.skeletons_tried === null ? "–" : `${fmtNumber(p.skeletons_tried)} / ${job.spec?.k ?? "?"}`);
  tile("best_reward", fmtNumber(p.best_reward));
  tile("best_cost", fmtNumber(job.result?.cost ?? p.best_cost));
  tile("busy_workers", FINISHED.has(job.state) ? "–" : fmtNumber(p.busy_workers));

  const cancel = $("cancel");
  cancel.hidden = FINISHED.has(job.state);
  cancel.disabled = Boolean(job.cancel_requested);
  cancel.textContent = job.cancel_requested ? "Stopping…" : "Cancel job";

  const reason = $("job-reason");
  if (job.reason && job.state !== "succeeded") {
    reason.replaceChildren(h("strong", {}, job.state === "cancelled" ? "Cancelled: " : "Failed: "), job.reason);
    reason.className = job.state === "cancelled" ? "alert info" : "alert error";
    reason.hidden = false;
  } else if (job.warning) {
    reason.replaceChildren(h("strong", {}, "Succeeded with a warning: "), job.warning);
    reason.className = "alert info";
    reason.hidden = false;
  } else {
    reason.hidden = true;
  }
  renderSkeletons();
  renderDetails();
}

function renderSkeletons() {
  const p = job.progress ?? {};
  const box = $("skeletons");
  const tried = p.skeletons_tried;
  $("skeletons-meta").textContent = tried === undefined || tried === null ? `k = ${job.spec?.k}` : `${tried} tried · k = ${job.spec?.k}`;
  const parts = [];
  if (Array.isArray(p.skeletons) && p.skeletons.length) parts.push(skeletonTable(p.skeletons));
  if (plan?.skeleton) {
    const s = plan.skeleton;
    const head = ["Skeleton of the plan"];
    if (typeof s.index === "number") head.push(`#${s.index}`);
    if (typeof s.cost === "number") head.push(`optimistic cost ${fmtNumber(s.cost)}`);
    parts.push(h("div", { class: "subhead" }, head.join(" · ")), skeletonSteps(s));
  }
  if (parts.length === 0) {
    const text = FINISHED.has(job.state)
      ? tried ? `${tried} skeleton${tried === 1 ? "" : "s"} tried.` : "No skeleton was tried."
      : "Skeletons appear as the planner finds them.";
    parts.push(h("div", { class: "empty" }, text));
  }
  box.replaceChildren(...parts);
}

function renderDetails() {
  const s = job.spec ?? {};
  const when = (iso) => (iso ? new Date(iso).toLocaleString() : "–");
  const rows = [
    ["Task", taskLabel(s.task)],
    ["Skeletons k", s.k],
    ["Budget", fmtSeconds(s.budget_s)],
    ["Stop", s.stop === "budget" ? "at the budget (improve cost)" : "at the first plan"],
    ["Search seed", s.seed],
    ["Playouts in flight", s.in_flight ?? "auto"],
    ["Submitted", when(job.created_at)],
    ["Started", when(job.started_at)],
    ["Finished", when(job.finished_at)],
    ["Attempts", job.attempts],
  ];
  for (const [k, v] of Object.entries(job.progress ?? {})) {
    if (!KNOWN.has(k)) rows.push([k.replaceAll("_", " "), typeof v === "object" ? JSON.stringify(v) : fmtNumber(v)]);
  }
  $("details").replaceChildren(...rows.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, v ?? "–")]));
}

async function onFinished() {
  if (finishedShown) return;
  finishedShown = true;
  addPoint(job.progress);
  if (chart.points.length < 3) {
    $("chart-note").textContent = "The chart shows the progress received while this page was open; the recording has the whole run.";
  }
  if (job.links?.plan) {
    try {
      plan = await api(job.links.plan);
      renderPlan($("plan"), $("plan-meta"), plan);
      renderSkeletons();
    } catch (err) {
      $("plan").replaceChildren(h("div", { class: "alert error", style: "margin: 12px 16px" }, `cannot load the plan: ${err.message}`));
    }
  } else {
    const text = job.state === "succeeded" ? "This job returned no plan file." : `No plan: the job ${job.state}.`;
    $("plan").replaceChildren(h("div", { class: "empty" }, text));
  }
  await showRecording();
}

async function showRecording() {
  const box = $("viewer");
  if (!job.links?.recording) {
    box.replaceChildren(h("div", { class: "viewer-placeholder" }, "This job has no recording (recording is off, or it ended before writing one)."));
    return;
  }
  const [cfg, status] = await Promise.all([config(), api("/ui/viewer.json").catch((err) => ({ available: false, detail: err.message }))]);
  $("recording-download").href = job.links.recording;
  $("recording-download").hidden = false;
  if (!status.available) {
    box.replaceChildren(
      h("div", { class: "viewer-placeholder" },
        h("div", {}, h("strong", {}, "The Rerun viewer is unavailable here. "), status.detail,
          h("br", {}), "Download the .rrd and open it with ", h("code", {}, "rerun <file>.rrd"), ".")),
    );
    return;
  }
  // the viewer needs an absolute URL that ends in .rrd: /viewer/recordings/{id}.rrd redirects to the recording
  const rrd = new URL(cfg.viewer_recording_url.replace("{id}", encodeURIComponent(job.id)), window.location.origin);
  const src = `${cfg.viewer_url}?url=${encodeURIComponent(rrd.href)}&persist=0&notebook=0&hide_welcome_screen=1`;
  const frame = h("iframe", { class: "viewer-frame", id: "viewer-frame", src, title: `Rerun recording of job ${job.id}`, allow: "fullscreen" });
  box.replaceChildren(frame);
  $("viewer-tab").href = src;
  $("viewer-tab").hidden = false;
  $("viewer-version").textContent = `Rerun viewer ${status.rerun_version}`;
}

function follow() {
  if (!window.EventSource) return poll();
  const source = new EventSource(job.links.events);
  const update = (data) => {
    setJob(data);
    render();
    addPoint(job.progress);
  };
  source.addEventListener("snapshot", (e) => update(JSON.parse(e.data)));
  source.addEventListener("state", (e) => {
    if (FINISHED.has(job.state)) return;
    Object.assign(job, JSON.parse(e.data));
    if (typeof job.started_at === "number") job.started_at = new Date(job.started_at * 1000).toISOString();
    render();
  });
  source.addEventListener("progress", (e) => {
    if (FINISHED.has(job.state)) return;
    job.progress = JSON.parse(e.data);
    if (job.state === "queued") job.state = "running";
    render();
    addPoint(job.progress);
  });
  source.addEventListener("end", (e) => {
    source.close(); // the stream ends here; without this the browser would reconnect
    update(JSON.parse(e.data));
    onFinished();
  });
  source.onerror = () => {
    if (job && FINISHED.has(job.state)) return;
    source.close();
    poll(); // a proxy that buffers or drops the stream: fall back to polling
  };
}

function poll() {
  const stop = every(1000, async () => {
    setJob(await api(`/jobs/${encodeURIComponent(jobId)}`));
    render();
    addPoint(job.progress);
    if (FINISHED.has(job.state)) {
      stop();
      onFinished();
    }
  });
}

$("cancel").addEventListener("click", async () => {
  $("cancel").disabled = true;
  try {
    setJob(await api(job.links.cancel, { method: "POST" }));
    render();
  } catch (err) {
    const notice = $("job-notice");
    notice.textContent = err instanceof ApiError && err.status === 409 ? err.message : `cancel failed: ${err.message}`;
    notice.hidden = false;
    $("cancel").disabled = false;
  }
});

async function start() {
  restoreChart();
  try {
    job = await api(`/jobs/${encodeURIComponent(jobId)}`);
  } catch (err) {
    $("load-error").textContent = err.status === 404 ? `No job ${jobId}: it may have been removed.` : err.message;
    $("load-error").hidden = false;
    return;
  }
  render();
  addPoint(job.progress);
  if (FINISHED.has(job.state)) onFinished();
  else follow();
  every(1000, () => tile("elapsed", fmtSeconds(elapsedNow())));
  every(5000, () => refreshHealth($("service-status")));
  window.addEventListener("resize", () => chart.draw());
}

start();
