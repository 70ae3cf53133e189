// One job: live progress over server-sent events (resumed after a drop, polling if they fail), the whole
// progress curve from the stored history, skeletons, plan, failure reason, cancel, and the recording in
// the embedded Rerun web viewer: the live stream while the job runs, the finished file once it ends.

import { api, ApiError, badge, config, every, FINISHED, fmtNumber, fmtSeconds, h, refreshHealth, taskLabel } from "./api.js";
import { DualChart } from "./chart.js";
import { renderPlan, skeletonSteps, skeletonTable } from "./plan.js";

const $ = (id) => document.getElementById(id);
const jobId = decodeURIComponent(window.location.pathname.split("/").filter(Boolean).pop() ?? "");
const KNOWN = new Set(["phase", "iterations", "tree_nodes", "evaluations", "skeletons_tried", "best_cost", "best_reward", "elapsed_s", "busy_workers", "skeletons"]);

let job = null;
let plan = null;
let finishedShown = false;
let historyAfter = 0; // seq of the newest stored progress sample drawn
const chart = new DualChart($("chart"), [
  { key: "best_reward", name: "best reward", color: "#2f6fed" },
  { key: "tree_nodes", name: "tree nodes", color: "#e0892b" },
]);
// the embedded viewer: which stream it shows ("live" while the job runs, then "recording")
const viewer = { frame: null, source: null, queue: Promise.resolve() };

// The stored progress history (GET /jobs/{id}/progress): the whole curve, whenever the page is opened.
async function loadHistory() {
  const url = job.links?.progress ?? `/jobs/${encodeURIComponent(jobId)}/progress`;
  for (let page = 0; page < 20; page++) {
    const h = await api(`${url}?after=${historyAfter}`);
    for (const sample of h.samples) addPoint(sample, { draw: false });
    historyAfter = h.next_after;
    if (h.samples.length === 0 || h.complete) break;
  }
  chart.draw();
  const n = chart.points.length;
  $("chart-note").textContent = n ? "" : "No progress was recorded for this job.";
  $("chart").dataset.points = String(n);
}

function elapsedNow() {
  if (!job?.started_at) return null;
  if (FINISHED.has(job.state)) return job.elapsed_s;
  return Math.max(0, (Date.now() - new Date(job.started_at).getTime()) / 1000);
}

function addPoint(progress, { draw = true } = {}) {
  if (!progress) return;
  if (typeof progress.seq === "number") historyAfter = Math.max(historyAfter, progress.seq);
  const reward = progress.best_reward;
  const nodes = progress.tree_nodes;
  if (typeof reward !== "number" && typeof nodes !== "number") return;
  const x = typeof progress.elapsed_s === "number" ? progress.elapsed_s : elapsedNow() ?? 0;
  chart.add({ x, best_reward: reward ?? null, tree_nodes: nodes ?? null }, { draw });
  $("chart").dataset.points = String(chart.points.length);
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
  await loadHistory().catch(() => addPoint(job.progress)); // anything the events did not bring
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

let viewerStatus = null;
function viewerAvailable() {
  viewerStatus ??= api("/ui/viewer.json").catch((err) => ({ available: false, detail: err.message }));
  return viewerStatus;
}

// The viewer needs an absolute URL whose path ends in .rrd: the live stream's, or
// /viewer/recordings/{id}.rrd (which redirects to the finished recording).
async function streamUrl(source) {
  const cfg = await config();
  const path = source === "live" ? job.links.live : cfg.viewer_recording_url.replace("{id}", encodeURIComponent(job.id));
  return new URL(path, window.location.origin).href;
}

function setSource(source, url, src) {
  viewer.source = source;
  $("viewer").dataset.source = source;
  $("viewer").dataset.url = url;
  $("viewer-live").hidden = source !== "live";
  $("viewer-tab").href = src ?? $("viewer-tab").href;
  $("viewer-tab").hidden = false;
}

// Open the embedded viewer on the live stream (a running job) or on the finished recording. A viewer
// already showing the live stream switches to the file in place: the same viewer opens the file as a
// second source (it already holds most of its chunks and skips those), so nothing reloads. Calls run one
// after the other (the page may ask for the live view and, the job ending meanwhile, for the file).
function showRecording() {
  viewer.queue = viewer.queue.then(openViewer).catch((err) => console.warn("the viewer could not be opened", err));
  return viewer.queue;
}

async function openViewer() {
  const box = $("viewer");
  const source = !FINISHED.has(job.state) && job.links?.live ? "live" : job.links?.recording ? "recording" : null;
  if (source === null) {
    if (FINISHED.has(job.state)) {
      box.replaceChildren(h("div", { class: "viewer-placeholder" }, "This job has no recording (recording is off, or it ended before writing one)."));
    }
    return;
  }
  if (source === "recording") {
    $("recording-download").href = job.links.recording;
    $("recording-download").hidden = false;
  }
  if (viewer.source === source) return;
  const status = await viewerAvailable();
  if (!status.available) {
    box.replaceChildren(
      h("div", { class: "viewer-placeholder" },
        h("div", {}, h("strong", {}, "The Rerun viewer is unavailable here. "), status.detail,
          h("br", {}), "Download the .rrd and open it with ", h("code", {}, "rerun <file>.rrd"), ".")),
    );
    return;
  }
  const cfg = await config();
  const url = await streamUrl(source);
  const src = `${cfg.viewer_url}?url=${encodeURIComponent(url)}&persist=0&notebook=0&hide_welcome_screen=1`;
  const handle = viewer.frame?.contentWindow?._handle;
  if (viewer.source === "live" && source === "recording" && handle) {
    try {
      handle.add_receiver(url); // switch in place: no reload, the view the user set up stays
      setSource(source, url, src);
      return;
    } catch (err) {
      console.warn("the viewer could not open the recording in place; reloading it", err);
    }
  }
  if (viewer.frame) {
    viewer.frame.src = src; // the viewer had not started yet: load the file instead
  } else {
    viewer.frame = h("iframe", { class: "viewer-frame", id: "viewer-frame", src, title: `Rerun recording of job ${job.id}`, allow: "fullscreen" });
    box.replaceChildren(viewer.frame);
  }
  setSource(source, url, src);
  $("viewer-version").textContent = `Rerun viewer ${status.rerun_version}`;
}

function follow() {
  if (!window.EventSource) return poll();
  // on a dropped connection the browser reconnects by itself with Last-Event-ID: the service then sends
  // the stored samples this page missed, so the curve has no gap
  const source = new EventSource(job.links.events);
  const update = (data) => {
    setJob(data);
    render();
    addPoint(job.progress);
  };
  source.addEventListener("open", () => {
    $("chart-note").textContent = "";
  });
  source.addEventListener("snapshot", (e) => update(JSON.parse(e.data)));
  source.addEventListener("state", (e) => {
    if (FINISHED.has(job.state)) return;
    Object.assign(job, JSON.parse(e.data));
    if (typeof job.started_at === "number") job.started_at = new Date(job.started_at * 1000).toISOString();
    render();
  });
  source.addEventListener("progress", (e) => {
    if (FINISHED.has(job.state)) return;
    const data = JSON.parse(e.data);
    if (typeof data.seq === "number") {
      addPoint(data); // a stored sample sent again after a reconnect: a point of the curve
      return;
    }
    job.progress = data;
    if (job.state === "queued") {
      job.state = "running";
      showRecording();
    }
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
    if (source.readyState === EventSource.CONNECTING) {
      $("chart-note").textContent = "Connection lost; reconnecting…";
      return;
    }
    source.close();
    poll(); // the stream was refused (a proxy that buffers or drops it): fall back to polling
  };
}

function poll() {
  const stop = every(1000, async () => {
    setJob(await api(`/jobs/${encodeURIComponent(jobId)}`));
    render();
    await loadHistory().catch(() => addPoint(job.progress));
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
  try {
    job = await api(`/jobs/${encodeURIComponent(jobId)}`);
  } catch (err) {
    $("load-error").textContent = err.status === 404 ? `No job ${jobId}: it may have been removed.` : err.message;
    $("load-error").hidden = false;
    return;
  }
  render();
  if (FINISHED.has(job.state)) {
    onFinished();
  } else {
    showRecording(); // the live stream, at once
    await loadHistory().catch((err) => console.warn("no progress history", err));
    follow();
  }
  every(1000, () => tile("elapsed", fmtSeconds(elapsedNow())));
  every(5000, () => refreshHealth($("service-status")));
  window.addEventListener("resize", () => chart.draw());
}

start();
