"""One job's Rerun recording, written while the job runs.

:class:`JobRecording` is the only thing the coordinator needs: it is a search observer (pass it as
``observer=`` to :func:`services.planner.search.search`) and has verbs for the world, the skeletons, the
metrics, the failures and the plan. It knows the entity paths (:mod:`.paths`); its callers do not.
"""

from __future__ import annotations

import functools
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import rerun as rr

from services.recording import paths
from services.recording.blueprint import default_blueprint
from services.recording.skeletons import SkeletonTable
from services.recording.tree import TreeMirror
from services.recording.world import HOME, log_robot_meshes, log_world, robot_pose_columns

log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])
FAILURE_LINES_PER_S = 20.0  # stream failures can come by the thousand: log a sample, count them all
METRIC_INTERVAL_S = 0.1
LABELLED_NODES = 60
CLOSE_WAIT_S = 60.0  # how long close() waits for queued world/plan logging
SNAPSHOT_DUTY = 20.0  # tree snapshots take at most about 1/20 of the search's wall time
SKELETON_TABLE_INTERVAL_S = 0.25  # the skeletons table is re-logged whole: at most this often

LEGEND = """**Reading this recording**

- **Search tree** (graph): one node per tree node, in its kind's colour: grey the root (one child per
  skeleton), blue decisions (a sampled placement or grasp), orange transitions (inverse kinematics and
  motions between decisions), green a playout that reached the goal, red one that failed. The shade is the
  node's mean reward: pale when playouts through it failed early, full colour when they got deep (reward
  up to 0.2), dark when a plan was found below it (reward above 1). Bigger nodes had more visits; hover a
  node for its label, visits N and value V.
- **Skeletons**: the table grows as skeletons arrive and enter the search (the root widens over them).
- **Plan**: the newest plan's steps; in anytime mode each cheaper plan replaces the previous one.
- **Timelines**: `search_time` (seconds since the job started) and `iteration` (playouts done) show the
  search as it went; `plan` plays the newest plan's motion (pick it in the time panel and press play).
"""


def _guarded(fn: F) -> F:
    """Instrumentation never hurts the host: an exception is logged once per verb and swallowed."""

    @functools.wraps(fn)
    def wrapper(self: JobRecording, *args: Any, **kwargs: Any) -> Any:
        if self._closed:
            return None
        try:
            with self._lock:
                return fn(self, *args, **kwargs)
        except Exception as exc:
            self._failed(fn.__name__, exc)
            return None

    return wrapper  # type: ignore[return-value]


def _grpc_server_sink(memory_limit: str) -> Any:
    """Rerun's gRPC server sink on a free loopback port (port 0 is not resolved by the SDK: pick one)."""
    import socket

    last: Exception | None = None
    for _ in range(3):  # the port can be taken between choosing it and the server binding it
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        try:
            return rr.GrpcServerSink(bind_ip="127.0.0.1", port=port, server_memory_limit=memory_limit)
        except Exception as exc:  # the SDK raises its own types
            last = exc
    raise RuntimeError(f"cannot serve the recording live: {last}")


def _plan_key(plan: dict[str, Any]) -> str:
    """What makes two plan files the same motion: their actions (names, arguments, trajectories)."""
    import json

    return json.dumps([[a.get("name"), a.get("args"), a.get("trajectory")] for a in plan.get("actions", [])],
                      sort_keys=True, default=str)


def _to_dict(obj: Any) -> dict[str, Any]:
    if isinstance(obj, dict):
        return obj
    if hasattr(obj, "model_dump"):  # pydantic models (Scene, PlanFile)
        return obj.model_dump(mode="json")
    if hasattr(obj, "to_json"):
        return obj.to_json()
    raise TypeError(f"expected a dict or a pydantic model, got {type(obj).__name__}")


class JobRecording:
    """The Rerun recording of one planning job, streamed to ``path`` as the job runs.

    Everything is written through a file sink while the job runs, so a job that fails, is cancelled or
    is killed still leaves a readable ``.rrd`` (without its footer if the process died; ``close()``
    writes it). Open it with ``rerun path.rrd``.

    Example, the whole life of a job::

        from services.recording import JobRecording

        rec = JobRecording(Path("recordings/job42.rrd"), "job42")
        rec.world(scene)                    # a domains.scene.Scene or its JSON dict
        rec.skeletons(skeletons)            # list[Skeleton] from the skeleton stage
        result = search(skeletons, model, evaluator, config, observer=rec)  # the tree grows live
        rec.metric("busy_workers", 3)       # any scalar, on the search timelines
        rec.plan(plan_file)                 # a domains.plan_file.PlanFile or its JSON dict
        rec.close()

    or as a context manager (``with JobRecording(path, job_id) as rec: ...``), which closes it.

    Timelines: ``iteration`` (playouts finished) and ``search_time`` (seconds since the recording
    opened) for the search, metrics and logs; ``plan`` (seconds) for the animated plan.

    Misuse or a Rerun failure never reaches the caller: each verb catches its own exceptions, logs a
    warning the first time, counts it in :attr:`errors`, and the job goes on. Verbs after
    :meth:`close` do nothing. The verbs are thread-safe.

    ``tree_interval_s`` is the shortest gap between two snapshots of the search tree (see
    :class:`~services.recording.tree.TreeMirror`); the gap also grows to ``snapshot_duty`` times the
    last snapshot's own cost (0 turns that off), so that snapshots of a big tree stay under about 5% of
    the search's time; ``max_graph_nodes`` caps the nodes a snapshot shows.

    ``live=True`` also serves the recording from this process as it is written (Rerun's gRPC server sink
    on a free loopback port, :attr:`live_url`): ``rerun <live_url>`` watches the job, and a viewer that
    connects late gets everything from the start (the server keeps it, up to ``live_memory_limit``).
    ``path`` may then be None (nothing written to disk). The job service does not use this: it relays
    the file itself (``api.live``), so the planner's process pays for no second sink.
    """

    def __init__(self, path: Path | str | None, job_id: str, *, application_id: str = "etamp",
                 tree_interval_s: float = 0.1, max_graph_nodes: int = 5000,
                 snapshot_duty: float = SNAPSHOT_DUTY, background: bool = True, live: bool = False,
                 live_memory_limit: str = "1GiB") -> None:
        if path is None and not live:
            raise ValueError("a recording needs a path, or live=True to be served without a file")
        self.path = Path(path) if path is not None else Path(f"<live {job_id}>")
        self.live_url: str | None = None
        self.job_id = job_id
        self.errors = 0
        self._warned: set[str] = set()
        self._lock = threading.RLock()
        self._closed = False
        self._t0 = time.monotonic()
        self._iteration = 0
        self._tree_interval_s = tree_interval_s
        self._snapshot_duty = snapshot_duty
        self.tree = TreeMirror(min_interval_s=tree_interval_s, max_nodes=max_graph_nodes)
        self._scene: dict[str, Any] | None = None
        self._last_metric_t = float("-inf")
        self._last_stats: tuple[float, float, float] | None = None  # (t, iterations, evaluations)
        self._failures: dict[str, int] = {}
        self._failure_tokens = FAILURE_LINES_PER_S
        self._failure_t = self._t0
        self._failures_untold = 0
        self._background = background
        self.skeleton_table = SkeletonTable()
        self._skeletons_logged_t = float("-inf")
        self._plan_builder: Callable[[Any], Any] | None = None
        self._plans = 0  # plans animated so far
        self._plan_key: str | None = None  # the animated plan's actions, to skip animating it twice
        self._robot_times: np.ndarray | None = None  # plan-timeline times the robot was logged at so far
        self._body_times: dict[str, np.ndarray] = {}  # the same per body
        self._last_anim: Any = None
        self._tasks: queue.Queue[tuple[str, Callable[[], None]] | None] = queue.Queue()
        self._worker: threading.Thread | None = None
        self.rec: rr.RecordingStream | None = None
        try:
            self.rec = rr.RecordingStream(application_id, recording_id=job_id)
            sinks: list[Any] = []
            if path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                sinks.append(rr.FileSink(str(self.path)))
            if live:
                server = _grpc_server_sink(live_memory_limit)
                self.live_url = server.uri
                sinks.append(server)
            self.rec.set_sinks(*sinks)
            self.rec.send_blueprint(default_blueprint())
            self.rec.log(paths.LEGEND, rr.TextDocument(LEGEND, media_type="text/markdown"), static=True)
        except Exception as exc:  # a recording that cannot open must not stop the job
            log.warning("recording %s could not be opened (%s); the job runs without it", self.path, exc)
            self._closed = True

    # ------------------------------------------------------------------ plumbing

    def _failed(self, verb: str, exc: BaseException) -> None:
        if verb not in self._warned:
            self._warned.add(verb)
            log.warning("recording %s: %s failed (%s: %s); the job goes on, further errors of this verb are silent",
                        self.path, verb, type(exc).__name__, exc, exc_info=True)
        self.errors += 1

    def _submit(self, verb: str, task: Callable[[], None]) -> None:
        """Run ``task`` on the recording's own thread (in order), or now when ``background=False``."""
        if not self._background:
            try:
                task()
            except Exception as exc:
                self._failed(verb, exc)
            return
        if self._worker is None:
            self._worker = threading.Thread(target=self._run_tasks, name=f"etamp-recording-{self.job_id}", daemon=True)
            self._worker.start()
        self._tasks.put((verb, task))

    def _run_tasks(self) -> None:
        while (item := self._tasks.get()) is not None:
            verb, task = item
            try:
                task()
            except Exception as exc:
                self._failed(verb, exc)
            finally:
                self._tasks.task_done()
        self._tasks.task_done()

    def wait(self) -> None:
        """Block until the world and plan logging queued so far is written (``close`` waits too)."""
        if self._worker is not None:
            self._tasks.join()

    def __enter__(self) -> JobRecording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _elapsed(self) -> float:
        return time.monotonic() - self._t0

    def _search_time(self) -> None:
        """Put the next logs on the search timelines only (and not on ``plan``)."""
        assert self.rec is not None
        self.rec.reset_time()
        self.rec.set_time(paths.ITERATION, sequence=self._iteration)
        self.rec.set_time(paths.SEARCH_TIME, duration=self._elapsed())

    def _text(self, entity: str, text: str, level: str = "INFO") -> None:
        self._search_time()
        self.rec.log(entity, rr.TextLog(text, level=level))  # type: ignore[union-attr]

    def _flush_tree(self, force: bool = False) -> None:
        now = time.monotonic()
        if not (force and self.tree.dirty) and not self.tree.due(now):
            return
        snap = self.tree.snapshot(now)
        self._search_time()
        # nodes as column arrays and edges as an (n, 2) string array take the SDK's vectorised paths
        # (a list of edge pairs costs about 30 us per edge)
        self.rec.log(  # type: ignore[union-attr]
            paths.TREE,
            rr.GraphNodes(snap.node_ids, labels=snap.labels, colors=np.asarray(snap.colors, np.uint8).reshape(-1, 3),
                          radii=np.asarray(snap.radii, np.float32),
                          # beyond a few dozen nodes the labels overlap into a blur: hover shows them
                          show_labels=len(snap.node_ids) <= LABELLED_NODES),
            rr.GraphEdges(np.asarray(snap.edges, dtype=str).reshape(-1, 2), graph_type="directed"),
        )
        self.rec.log("metrics/progress/tree_nodes", rr.Scalars(float(snap.total_nodes)))  # type: ignore[union-attr]
        # adaptive throttle: a big tree's snapshot costs milliseconds; keep snapshots under 1/snapshot_duty
        # of the search's time by spacing them at least snapshot_duty times their own cost apart
        cost = time.monotonic() - now
        self.tree.min_interval_s = max(self._tree_interval_s, self._snapshot_duty * cost)

    # ------------------------------------------------------------------ world and skeletons

    @_guarded
    def world(self, scene: Any) -> None:
        """Log the scene: surfaces, regions, bodies with their colours, the robot's meshes at its initial
        configuration, the camera.

        ``scene`` is a ``domains.scene.Scene`` or its JSON dict::

            rec.world({"family": "transport", "bodies": [{"name": "body1", "size": [0.05, 0.05, 0.1],
                       "pose": [0.5, 0.0, 0.05, 0.0], "color": [1, 0, 0, 1]}], "goal": [...], ...})

        Geometry is static; the moving parts' poses (bodies, robot links) are logged at time 0 of every
        timeline so that the plan's animation can move them later. The logging itself (meshes, forward
        kinematics: tens of milliseconds) runs on the recording's own thread; the call returns at once.
        """
        scene = _to_dict(scene)
        self._scene = scene
        self._submit("world", lambda: self._world_now(scene))

    def _world_now(self, scene: dict[str, Any]) -> None:
        log_world(self.rec, scene)
        log_robot_meshes(self.rec, scene)
        q0 = HOME[(scene.get("robot") or {}).get("kind", "panda")](scene)
        self._log_robot_at_zero(scene, q0)

    def _log_robot_at_zero(self, scene: dict[str, Any], q0: list[float]) -> None:
        from services.recording.robot import Kinematics

        robot = scene.get("robot", {}) or {}
        with Kinematics(robot.get("kind", "panda"), tuple(robot.get("base", (0, 0, 0, 0)))) as kin:
            names, pos, quat = kin.link_poses(q0)
            plat = kin.platform_pose(np.asarray(q0)) if kin.mobile else None
        zero = self._zero_indexes()
        for i, name in enumerate(names):
            self.rec.send_columns(paths.link(name), indexes=zero,  # type: ignore[union-attr]
                                  columns=rr.Transform3D.columns(translation=pos[i : i + 1], quaternion=quat[i : i + 1]))
        if plat is not None:
            self.rec.send_columns(paths.link("platform"), indexes=zero,  # type: ignore[union-attr]
                                  columns=rr.Transform3D.columns(translation=plat[0][None], quaternion=plat[1][None]))

    def _zero_indexes(self) -> list[rr.TimeColumn]:
        return [rr.TimeColumn(paths.PLAN, duration=[0.0]), rr.TimeColumn(paths.SEARCH_TIME, duration=[0.0]),
                rr.TimeColumn(paths.ITERATION, sequence=[0])]

    @_guarded
    def skeletons(self, skeletons: Iterable[Any]) -> None:
        """Log the skeletons the search will try (``services.planner.skeleton.Skeleton``), with their costs:
        a Markdown table under ``search/skeletons`` and a bar chart of the costs::

            rec.skeletons(top_k_skeletons)  # str(skeleton) gives each row's steps

        Skeletons that arrive one by one go through :meth:`on_skeleton_added` instead; both fill one table.
        """
        skels = list(skeletons)
        self.skeleton_table.found(skels)
        self._flush_skeletons(force=True)
        self._text(paths.LOG_SEARCH, f"{len(skels)} skeletons from the skeleton stage")

    def _flush_skeletons(self, force: bool = False) -> None:
        """Re-log the skeletons table and the cost chart when they changed (throttled: the table is whole)."""
        table = self.skeleton_table
        now = time.monotonic()
        if not table.dirty or (not force and now - self._skeletons_logged_t < SKELETON_TABLE_INTERVAL_S):
            return
        table.dirty = False
        self._skeletons_logged_t = now
        self._search_time()
        self.rec.log(paths.SKELETONS, rr.TextDocument(table.markdown(), media_type="text/markdown"))  # type: ignore[union-attr]
        if len(table):
            self.rec.log(paths.SKELETON_COSTS, rr.BarChart(table.costs()))  # type: ignore[union-attr]

    # ------------------------------------------------------------------ the search observer

    @_guarded
    def on_node_added(self, node_id: int, parent_id: int | None, kind: str, label: str) -> None:
        """A tree node appeared (``kind``: root | decision | transition | success | failure)."""
        self.tree.add(node_id, parent_id, kind, label)
        self._flush_tree()

    # visits and backups come several times per playout: they only touch the mirror (no lock, no Rerun
    # call; the search calls its observer from one thread) and are logged with the next snapshot
    def on_visit(self, node_id: int, visits: int, value: float) -> None:
        node = self.tree.nodes.get(node_id)
        if node is not None:
            node.visits, node.value = visits, value
            self.tree.changed.add(node_id)
            self.tree.dirty = True
        elif not self._closed:
            self._update_unknown(node_id, visits, value)

    on_backup = on_visit

    @_guarded
    def _update_unknown(self, node_id: int, visits: int, value: float) -> None:
        self.tree.update(node_id, visits, value)

    @_guarded
    def on_iteration(self, iteration: int, stats: dict[str, Any]) -> None:
        """A playout finished: advance the ``iteration`` timeline, log the search's numbers (throttled)."""
        self._iteration = int(iteration)
        self._flush_tree()
        now = time.monotonic()
        if now - self._last_metric_t < METRIC_INTERVAL_S:
            return
        self._last_metric_t = now
        self._search_time()
        for key, value in stats.items():
            if isinstance(value, bool) or not isinstance(value, int | float) or key == "tree_nodes":
                continue
            entity = paths.metric(key, default_group="progress")
            if entity is not None:
                self.rec.log(entity, rr.Scalars(float(value)))  # type: ignore[union-attr]
        evaluations = float(stats.get("evaluations", 0) or 0)
        if self._last_stats is not None and now > self._last_stats[0]:
            t, it, ev = self._last_stats
            self.rec.log("metrics/rates/iterations_per_s", rr.Scalars((self._iteration - it) / (now - t)))  # type: ignore[union-attr]
            self.rec.log("metrics/rates/evaluations_per_s", rr.Scalars((evaluations - ev) / (now - t)))  # type: ignore[union-attr]
        self._last_stats = (now, float(self._iteration), evaluations)
        root = self.tree.nodes.get(0)
        if root is not None:
            self.rec.log("metrics/quality/root_value", rr.Scalars(float(root.value)))  # type: ignore[union-attr]
        self._flush_skeletons()

    @_guarded
    def on_skeleton_added(self, index: int, skeleton: Any) -> None:
        """Skeleton ``index`` entered the search (the root's progressive widening admitted it, or a streaming
        skeleton stage delivered it): its row joins the skeletons table, or is marked as searched."""
        cost = getattr(skeleton, "cost", math.nan)
        self._text(paths.LOG_SEARCH, f"skeleton {index} admitted (cost {float(cost):g}): {skeleton}")
        self._search_time()
        self.rec.log("metrics/progress/skeletons_admitted", rr.Scalars(float(index + 1)))  # type: ignore[union-attr]
        self.skeleton_table.searched(int(index), skeleton, self._elapsed())
        self._flush_skeletons()

    @_guarded
    def on_failure(self, stream: str, reason: str) -> None:
        """A stream evaluation failed. Every failure is counted (``metrics/failures/<stream>``); the log
        gets at most ``FAILURE_LINES_PER_S`` lines a second, then a line saying how many it left out."""
        self._failures[stream] = self._failures.get(stream, 0) + 1
        now = time.monotonic()
        self._failure_tokens = min(FAILURE_LINES_PER_S, self._failure_tokens + (now - self._failure_t) * FAILURE_LINES_PER_S)
        self._failure_t = now
        if self._failure_tokens < 1.0:
            self._failures_untold += 1
            return
        self._failure_tokens -= 1.0
        if self._failures_untold:
            self._text(paths.LOG_FAILURES, f"({self._failures_untold} more failures not shown)", "DEBUG")
            self._failures_untold = 0
        self._text(paths.LOG_FAILURES, f"{stream}: {reason}", "WARN")
        self.rec.log(paths.metric(f"failures/{stream}"), rr.Scalars(float(self._failures[stream])))  # type: ignore[union-attr]

    @_guarded
    def on_improved(self, cost: float, plan: Any) -> None:
        """A cheaper concrete plan was found. With :meth:`plans_from` set, it is animated at once (on the
        recording's thread), replacing the previous plan's animation."""
        self._text(paths.LOG_SEARCH, f"plan found, cost {float(cost):.3f}")
        self.rec.log("metrics/quality/best_cost", rr.Scalars(float(cost)))  # type: ignore[union-attr]
        builder = self._plan_builder
        if builder is not None:
            found_at = self._elapsed()
            self._submit("plan", lambda: self._plan_now(_to_dict(builder(plan)), None, 1.0, final=False, found_at=found_at))

    def plans_from(self, builder: Callable[[Any], Any]) -> None:
        """Animate every plan the search finds as soon as it is found: ``builder`` turns the search's
        ``ConcretePlan`` (what :meth:`on_improved` receives) into a plan file (a ``PlanFile`` or its dict).
        It runs on the recording's thread, not the search's. The coordinator sets it::

            rec.plans_from(lambda plan: build_plan_file(scene, plan.actions, cost=plan.cost))
        """
        self._plan_builder = builder

    # ------------------------------------------------------------------ the coordinator's verbs

    @_guarded
    def metric(self, name: str, value: float) -> None:
        """Log one scalar on the search timelines, under ``metrics/<group>/<name>``. Known names find their
        group (``best_reward`` -> quality, ``busy_workers`` -> workers, ``*_per_s`` -> rates), others go to
        ``job``; ``"group/name"`` picks the group (one plot per group in the default layout)::

            rec.metric("busy_workers", 3)
            rec.metric("best_reward", 1.07)
            rec.metric("workers/queue_depth", 12)
        """
        entity = paths.metric(name)
        if entity is None:
            return
        self._search_time()
        self.rec.log(entity, rr.Scalars(float(value)))  # type: ignore[union-attr]

    @_guarded
    def failure(self, stage: str, reason: str) -> None:
        """A job-level failure (``stage``: skeletons, search, plan, ...) for the log, as an error::

            rec.failure("skeletons", "the symbolic problem is unsolvable")
        """
        self._text(paths.LOG_JOB, f"{stage}: {reason}", "ERROR")

    @_guarded
    def event(self, text: str, level: str = "INFO") -> None:
        """A line in the job's log (``level``: TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL)::

            rec.event("job started with 4 workers")
        """
        self._text(paths.LOG_JOB, text, level)

    @_guarded
    def plan(self, plan_file: Any, *, speed: float = 1.0) -> None:
        """Animate a plan file (``domains.plan_file.PlanFile`` or its JSON dict) on the ``plan`` timeline:
        every link of the robot along every trajectory (forward kinematics, one transform per link per
        frame), the held body following the hand, and each action's name as it starts (``log/plan``).

        ``speed`` is in radians (base: metres) per second. Calls :meth:`world` first if the scene was not
        logged yet (the plan file carries the scene). Like :meth:`world`, the work (forward kinematics of
        every frame) runs on the recording's own thread; :meth:`close` (or :meth:`wait`) waits for it::

            rec.plan(PlanFile.load("plan.json"))
        """
        plan = _to_dict(plan_file)
        scene = plan.get("scene") or self._scene
        if scene is None:
            raise ValueError("the plan file has no scene and world() was not called")
        if self._scene is None:
            self.world.__wrapped__(self, scene)  # type: ignore[attr-defined]
        self._submit("plan", lambda: self._plan_now(plan, scene, speed, final=True))

    def _plan_now(self, plan: dict[str, Any], scene: dict[str, Any] | None, speed: float, *, final: bool,
                  found_at: float | None = None) -> None:
        """Animate ``plan`` on the ``plan`` timeline, replacing any earlier plan's animation; the final plan
        also gets its action lines (``log/plan``) and the job's closing line. The final plan is usually the
        last one animated already (the search found it): then only its lines are logged."""
        scene = scene or plan.get("scene") or self._scene
        if scene is None:
            raise ValueError("the plan file has no scene and world() was not called")
        key = _plan_key(plan)
        if key != self._plan_key:
            anim = self._animate(plan, scene, speed)
            self._plan_key = key
            self._plans += 1
            self._log_plan_steps(plan, anim, found_at)
        elif not final:
            return
        else:
            anim = self._last_anim
        if not final:
            return
        if anim.actions:
            starts = [t for t, _ in anim.actions]
            self.rec.send_columns(paths.LOG_PLAN, indexes=[rr.TimeColumn(paths.PLAN, duration=starts)],  # type: ignore[union-attr]
                                  columns=rr.TextLog.columns(text=[s for _, s in anim.actions], level=["INFO"] * len(starts)))
        status = plan.get("status", "succeeded")
        why = f" ({plan['reason']})" if plan.get("reason") else ""
        with self._lock:
            self._text(paths.LOG_JOB, f"plan {status}{why}: {len(anim.actions)} actions, {anim.duration:.1f} s of motion, "
                                      f"cost {float(plan.get('cost', 0.0)):.3f}", "INFO" if status == "succeeded" else "WARN")

    def _animate(self, plan: dict[str, Any], scene: dict[str, Any], speed: float) -> Any:
        """Log the robot's links and the moved bodies along ``plan``, at its own frame times and at every
        frame time of earlier plans (there the new pose hides the old one: see ``replacement_grid``)."""
        from services.recording.plan import animate, replacement_grid, step_index
        from services.recording.robot import Kinematics, yaw_quat

        robot = scene.get("robot", {}) or {}
        q0 = HOME[robot.get("kind", "panda")](scene)
        with Kinematics(robot.get("kind", "panda"), tuple(robot.get("base", (0, 0, 0, 0)))) as kin:
            anim = animate({**plan, "scene": scene}, kin, q0, speed=speed)
            grid = replacement_grid(anim.times, self._robot_times)
            robot_pose_columns(self.rec, kin, anim, times=grid, frames=step_index(anim.times, grid))
        self._robot_times = grid
        start = {b["name"]: b["pose"] for b in scene.get("bodies", [])}
        for name in sorted(set(anim.bodies) | set(self._body_times)):
            track = anim.bodies.get(name)
            times = np.asarray(track.times if track else [], float)
            positions = np.asarray(track.positions, float).reshape(-1, 3) if track else np.zeros((0, 3))
            quats = np.asarray(track.quats, float).reshape(-1, 4) if track else np.zeros((0, 4))
            body_grid = replacement_grid(times, self._body_times.get(name))
            if len(body_grid) == 0:
                continue
            if name in start and (len(times) == 0 or times[0] > 0.0):  # before it moves: where it started
                x, y, z, yaw = (float(v) for v in start[name])
                times = np.concatenate([[0.0], times])
                positions = np.concatenate([[[x, y, z]], positions])
                quats = np.concatenate([[yaw_quat(yaw)], quats])
            frames = step_index(times, body_grid)
            self.rec.send_columns(paths.body(name), indexes=[rr.TimeColumn(paths.PLAN, duration=body_grid)],  # type: ignore[union-attr]
                                  columns=rr.Transform3D.columns(translation=positions[frames], quaternion=quats[frames]))
            self._body_times[name] = body_grid
        self._last_anim = anim
        return anim

    def _log_plan_steps(self, plan: dict[str, Any], anim: Any, found_at: float | None) -> None:
        """The plan's steps as a document on the search timelines (the plan known at that time) and at 0 on
        the ``plan`` timeline (the newest one wins there)."""
        cost = float(plan.get("cost", math.nan))
        when = f", found at {found_at:.2f} s" if found_at is not None else ""
        lines = [f"**Plan {self._plans}**: cost {cost:.3f}, {len(anim.actions)} actions, {anim.duration:.1f} s of motion{when}",
                 "", *(f"{i + 1}. {text.split(': ', 1)[-1]}" for i, (_, text) in enumerate(anim.actions))]
        with self._lock:
            self._search_time()
            self.rec.set_time(paths.PLAN, duration=0.0)  # type: ignore[union-attr]
            self.rec.log(paths.PLAN_STEPS, rr.TextDocument("\n".join(lines), media_type="text/markdown"))  # type: ignore[union-attr]
            if self._plans > 1:
                self._text(paths.LOG_SEARCH, f"plan {self._plans} (cost {cost:.3f}) replaces the animation of plan {self._plans - 1}")

    def close(self) -> None:
        """Wait for queued world/plan logging, write the last tree snapshot and the file's footer.
        Safe to call twice, and from another thread than the search's (a cancelled job)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True  # from now on the verbs do nothing
        if self.rec is None:
            return
        try:
            if self._worker is not None:  # not under the lock: the worker takes it to log its last line
                self._tasks.put(None)
                self._worker.join(timeout=CLOSE_WAIT_S)
                if self._worker.is_alive():
                    log.warning("recording %s: world/plan logging still running after %.0f s; closing without it",
                                self.path, CLOSE_WAIT_S)
            with self._lock:
                if len(self.tree):
                    self._flush_tree(force=True)
                self._flush_skeletons(force=True)
                if self._failures_untold:
                    self._text(paths.LOG_FAILURES, f"({self._failures_untold} more failures not shown)", "DEBUG")
        except Exception as exc:
            self._failed("close", exc)
        finally:
            try:
                self.rec.flush()
                self.rec.disconnect()
            except Exception as exc:
                self._failed("close", exc)

    @property
    def closed(self) -> bool:
        return self._closed
