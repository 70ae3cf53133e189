"""One job's Rerun recording, written while the job runs.

:class:`JobRecording` is the only thing the coordinator needs: it is a search observer (pass it as
``observer=`` to :func:`services.planner.search.search`) and has verbs for the world, the skeletons, the
metrics, the failures and the plan. It knows the entity paths (:mod:`.paths`); its callers do not. The
verbs are guarded here; what they log is in :mod:`.search_log` (the search) and :mod:`.plan_log` (the
world and the plans, on the recording's own thread: :mod:`.tasks`).
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar, cast

import rerun as rr

from services.recording import paths
from services.recording.blueprint import LEGEND, default_blueprint
from services.recording.plan_log import PlanLog
from services.recording.search_log import SNAPSHOT_DUTY, SearchLog
from services.recording.tasks import TaskQueue
from services.recording.timelines import SearchTimelines

log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])
CLOSE_WAIT_S = 60.0  # how long close() waits for queued world/plan logging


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

    return cast(F, wrapper)


def _grpc_server_sink(memory_limit: str) -> rr.GrpcServerSink:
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


def _to_dict(obj: Any) -> dict[str, Any]:
    if isinstance(obj, dict):
        return obj
    if hasattr(obj, "model_dump"):  # pydantic models (Scene, PlanFile)
        return cast(dict[str, Any], obj.model_dump(mode="json"))
    if hasattr(obj, "to_json"):
        return cast(dict[str, Any], obj.to_json())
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

    def __init__(
        self,
        path: Path | str | None,
        job_id: str,
        *,
        application_id: str = "etamp",
        tree_interval_s: float = 0.1,
        max_graph_nodes: int = 5000,
        snapshot_duty: float = SNAPSHOT_DUTY,
        background: bool = True,
        live: bool = False,
        live_memory_limit: str = "1GiB",
    ) -> None:
        if path is None and not live:
            raise ValueError("a recording needs a path, or live=True to be served without a file")
        self.path = Path(path) if path is not None else Path(f"<live {job_id}>")
        self.live_url: str | None = None
        self.job_id = job_id
        self.errors = 0
        self._warned: set[str] = set()
        self._lock = threading.RLock()
        self._closed = False
        self._plan_builder: Callable[[Any], Any] | None = None
        self._tasks = TaskQueue(f"etamp-recording-{job_id}", self._failed, background=background)
        # creating the stream does no I/O; the sinks below can fail (then the verbs do nothing)
        self.rec = rr.RecordingStream(application_id, recording_id=job_id)
        self._timelines = SearchTimelines(self.rec)
        self._search = SearchLog(
            self._timelines,
            tree_interval_s=tree_interval_s,
            max_graph_nodes=max_graph_nodes,
            snapshot_duty=snapshot_duty,
        )
        self._plans = PlanLog(self._timelines, self._lock)
        self.tree = self._search.tree
        self.skeleton_table = self._search.skeleton_table
        try:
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
            log.warning(
                "recording %s: %s failed (%s: %s); the job goes on, further errors of this verb are silent",
                self.path,
                verb,
                type(exc).__name__,
                exc,
                exc_info=True,
            )
        self.errors += 1

    def wait(self) -> None:
        """Block until the world and plan logging queued so far is written (``close`` waits too)."""
        self._tasks.wait()

    def __enter__(self) -> JobRecording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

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
        self._world(_to_dict(scene))

    def _world(self, scene: dict[str, Any]) -> None:
        self._plans.scene = scene
        self._tasks.submit("world", lambda: self._plans.world(scene))

    @_guarded
    def skeletons(self, skeletons: Iterable[Any]) -> None:
        """Log the skeletons the search will try (``services.planner.skeleton.Skeleton``), with their costs:
        a Markdown table under ``search/skeletons`` and a bar chart of the costs::

            rec.skeletons(top_k_skeletons)  # str(skeleton) gives each row's steps

        Skeletons that arrive one by one go through :meth:`on_skeleton_added` instead; both fill one table.
        """
        self._search.skeletons(list(skeletons))

    # ------------------------------------------------------------------ the search observer

    @_guarded
    def on_node_added(self, node_id: int, parent_id: int | None, kind: str, label: str) -> None:
        """A tree node appeared (``kind``: root | decision | transition | success | failure)."""
        self._search.node_added(node_id, parent_id, kind, label)

    # visits and backups come several times per playout: they only touch the mirror (no lock, no Rerun
    # call; the search calls its observer from one thread) and are logged with the next snapshot
    def on_visit(self, node_id: int, visits: int, value: float) -> None:
        if not self._search.visit(node_id, visits, value) and not self._closed:
            self._update_unknown(node_id, visits, value)

    on_backup = on_visit

    @_guarded
    def _update_unknown(self, node_id: int, visits: int, value: float) -> None:
        self._search.tree.update(node_id, visits, value)

    @_guarded
    def on_iteration(self, iteration: int, stats: dict[str, Any]) -> None:
        """A playout finished: advance the ``iteration`` timeline, log the search's numbers (throttled)."""
        self._search.iteration(iteration, stats)

    @_guarded
    def on_skeleton_added(self, index: int, skeleton: Any) -> None:
        """Skeleton ``index`` entered the search (the root's progressive widening admitted it, or a streaming
        skeleton stage delivered it): its row joins the skeletons table, or is marked as searched."""
        self._search.skeleton_added(index, skeleton)

    @_guarded
    def on_failure(self, stream: str, reason: str) -> None:
        """A stream evaluation failed. Every failure is counted (``metrics/failures/<stream>``); the log
        gets at most ``FAILURE_LINES_PER_S`` lines a second, then a line saying how many it left out."""
        self._search.failure(stream, reason)

    @_guarded
    def on_improved(self, cost: float, plan: Any) -> None:
        """A cheaper concrete plan was found. With :meth:`plans_from` set, it is animated at once (on the
        recording's thread), replacing the previous plan's animation."""
        self._search.improved(cost)
        builder = self._plan_builder
        if builder is not None:
            found_at = self._timelines.elapsed()
            self._tasks.submit(
                "plan",
                lambda: self._plans.plan(_to_dict(builder(plan)), None, 1.0, final=False, found_at=found_at),
            )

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
        self._timelines.now()
        self._timelines.scalar(entity, value)

    @_guarded
    def failure(self, stage: str, reason: str) -> None:
        """A job-level failure (``stage``: skeletons, search, plan, ...) for the log, as an error::

        rec.failure("skeletons", "the symbolic problem is unsolvable")
        """
        self._timelines.text(paths.LOG_JOB, f"{stage}: {reason}", "ERROR")

    @_guarded
    def event(self, text: str, level: str = "INFO") -> None:
        """A line in the job's log (``level``: TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL)::

        rec.event("job started with 4 workers")
        """
        self._timelines.text(paths.LOG_JOB, text, level)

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
        scene = plan.get("scene") or self._plans.scene
        if scene is None:
            raise ValueError("the plan file has no scene and world() was not called")
        if self._plans.scene is None:
            self._world(scene)
        self._tasks.submit("plan", lambda: self._plans.plan(plan, scene, speed, final=True))

    def close(self) -> None:
        """Wait for queued world/plan logging, write the last tree snapshot and the file's footer.
        Safe to call twice, and from another thread than the search's (a cancelled job)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True  # from now on the verbs do nothing
        try:
            # not under the lock: the queue's thread takes it to log its last line
            if not self._tasks.stop(CLOSE_WAIT_S):
                log.warning(
                    "recording %s: world/plan logging still running after %.0f s; closing without it",
                    self.path,
                    CLOSE_WAIT_S,
                )
            with self._lock:
                self._search.finish()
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
