"""Skeletons on demand: Alg. 2 made incremental, run in the background while the tree search runs.

The search asks; the producer answers in the order asked (one request at a time, on its own thread), so
the sequence of skeletons is a function of the task and of the requests, never of timing:

- ``first``: one plan, fast (greedy best-first search with FF, :func:`.topk.first_plan`): the time a job
  waits before searching. It also picks the planner of the later batches (``planner="auto"``, see
  :func:`choose_planner`).
- ``more``: the next batch: top-k with k, 2k, 4k... at the current expansion level (only skeletons not
  produced before come back); when a level has no more plans, the next level; once the expansion is
  complete (every stream instance fired once), fresh outputs of the continuous decision streams per level
  (a body may then take two poses in one region), so that every skeleton is produced eventually as the
  batches grow (the paper's Property 1). With the greedy planner a batch is a few randomized greedy plans.
  One request makes at most ``CALLS_PER_REQUEST`` top-k calls (the requests queued behind it are served),
  and a top-k planner whose batches are nearly all loops (reversible moves) gives way to greedy plans.
- ``directed``: skeletons that obey failure hints (:mod:`.hints`): "touch body2 and body3 before picking
  body1", planned under that constraint.
- ``dead``: a stream instance over original objects can never succeed (a certain failure, e.g. a body
  larger than the region): it is removed from the expansion; when the goal becomes unreachable without
  it, the answer is ``unsolvable`` with that reason.

Each request gives one :class:`Batch`. ``exhausted`` is true once nothing more can come (a cap, a proof
that no plan exists, the expansion limit).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from services.planner.checkpoint import Checkpoint, Interrupted
from services.planner.pddl.ground import FactIndex, Relaxed
from services.planner.pddl.model import Domain
from services.planner.pddl.writer import stop_at_goal
from services.planner.skeleton import Skeleton
from services.planner.skeletons.collect import Collector
from services.planner.skeletons.expansion import Expansion
from services.planner.skeletons.grounding import Grounded, ground
from services.planner.skeletons.hints import Hint, constrained, merge, touch_positions, weak_goal
from services.planner.skeletons.topk import GREEDY, PLANNERS, TopKOutcome, first_plan, run_sas

if TYPE_CHECKING:
    from services.planner.skeletons import SymbolicTask

log = logging.getLogger(__name__)

CHOICES = ("auto", *PLANNERS, GREEDY)
KSTAR_MAX_STEPS = 20  # auto: K* (blind) while the first plan has at most this many actions ...
SYMK_MAX_STEPS = 36  # ... SymK up to this many, randomized greedy search beyond (see choose_planner)
DIRECTED_K = 16  # top-k size of a directed batch
GREEDY_BATCH = 4  # plans per greedy batch at first (it doubles)
GREEDY_TRIES = 4  # randomized greedy calls per wanted plan before the level counts as exhausted
CALLS_PER_REQUEST = 3  # top-k calls one "more" may make: the requests queued behind it must not wait long
LOW_YIELD = 0.05  # a top-k batch of at least k new plans nearly all of which revisit a state (loops of
# reversible moves: all but this share) switches the batches to randomized greedy plans, which never do;
# orders of independent steps do not count (a bigger top-k batch still brings new arrangements)
NICE = 10  # background planner calls yield the CPU to the search and the local workers


def choose_planner(first_plan_steps: int) -> str:
    """``auto``: the top-k planner for a task, from the length of its first (greedy) plan.

    Measured on this machine (`etamp bench planner_choice`, bench/results/2026-12-15/planner_choice.md):
    K*'s blind search is 4-20x faster
    than SymK while plans are short (transport 1-6: 4-16 actions, regrasp: 5; cook 2: 18) and hopeless
    once they are long (cook 3, 27 actions: 3.8 s against SymK's 1.2 s; cook 4: no answer in 60 s).
    SymK's top-50 grows from 1.2 s (27 actions) to 4.7 s (36) and 15-35 s (45-54); beyond 36 actions
    (cook 5 and up, where the cheapest skeletons are permutations of one arrangement) randomized greedy
    plans (0.05-0.1 s each) give the alternatives instead of a cost-ordered top-k.
    """
    if first_plan_steps <= KSTAR_MAX_STEPS:
        return "kstar"
    if first_plan_steps <= SYMK_MAX_STEPS:
        return "symk"
    return GREEDY


@dataclass
class Batch:
    request: int
    kind: str  # first | more | directed | dead
    skeletons: list[Skeleton] = field(default_factory=list)
    status: str = "ok"  # ok | exhausted | unsolvable | timeout | error | closed
    message: str = ""
    planner: str = ""
    level: int = 0
    seconds: float = 0.0


class SkeletonProducer:
    """``producer = SkeletonProducer(task, k=50); producer.start(); rid = producer.request("first");
    batch = producer.take(rid, timeout=5)``. Close it when the search ends (stops a running planner)."""

    def __init__(
        self,
        task: SymbolicTask,
        *,
        k: int = 50,
        planner: str = "auto",
        max_skeletons: int | None = None,
        max_level: int = 24,
        grounder: str = "auto",
        fresh_streams: Sequence[str] | None = None,
        budget_s: float = 60.0,
        nice: int = NICE,
    ) -> None:
        if planner not in CHOICES:
            raise ValueError(f"unknown planner {planner!r}; choose from {', '.join(CHOICES)}")
        if k < 1:
            raise ValueError(f"k must be at least 1, got {k}")
        self.task = task
        self.k = k
        self.requested_planner = planner
        self.planner = planner if planner != "auto" else ""
        self.max_skeletons = max_skeletons
        self.max_level = max_level
        self.grounder = grounder
        self.fresh_streams = frozenset(fresh_streams) if fresh_streams is not None else None
        self.nice = nice
        self.deadline = time.perf_counter() + budget_s
        self._closed = False
        # the expansion, closure and grounding loops stop at the deadline or on close (Interrupted)
        self._check = Checkpoint(self.deadline, lambda: self._closed)
        self.touch = touch_positions(task.domain)
        self.collector = Collector(task.domain)
        self.produced = 0
        self.exhausted = False
        self.exhausted_reason = ""
        self.refreshable = False  # the plain expansion is complete and exhausted: a refresh round may follow
        self.interrupted_at: str | None = None  # what the deadline (or close) stopped half way, if anything
        self.dead: dict[tuple[str, tuple[str, ...]], str] = {}
        self.hints: list[Hint] = []
        self.stats: dict[str, float | int | str] = {
            "planner_calls": 0,
            "levels": 0,
            "batches": 0,
            "first_skeleton_s": -1.0,
            "planner_s": 0.0,
        }
        self._started = time.perf_counter()
        self._exp = self._expansion()
        self._complete_at: int | None = None  # level at which the single-output expansion completed
        self._size = k  # next top-k request at this level
        self._greedy_seed = 0
        self._greedy_batches = 0
        self._grounded: dict[tuple[Any, ...], Grounded] = {}
        self._guard: tuple[Expansion, tuple[int, int], Domain, set[str], FactIndex] | None = None
        self._requests: queue.SimpleQueue[tuple[int, str, tuple[Any, ...]]] = queue.SimpleQueue()
        self._results: dict[int, Batch] = {}
        self._done = threading.Condition()
        self._ids = 0
        self._asked_first: int | None = None  # the id of a "first" asked at start, not yet claimed
        self._thread = threading.Thread(target=self._loop, name="etamp-skeletons", daemon=True)

    # ---- the search's side --------------------------------------------------------------------------
    def start(self, *, first: bool = False) -> SkeletonProducer:
        """Start the producer's thread. ``first``: ask for the first skeleton now, so that it is planned
        while the caller sets up its search (a search's first request is ``first``: it gets this one,
        which is what it would have asked for, so nothing it receives changes)."""
        if first:
            self._asked_first = self.request("first")
        self._thread.start()
        return self

    def request(self, kind: str, *args: object) -> int:
        """Queue a request (``first``, ``more``, ``directed`` hints, ``dead`` stream inputs reason)."""
        if kind == "first" and self._asked_first is not None:  # asked at start: the same request
            rid, self._asked_first = self._asked_first, None
            return rid
        with self._done:
            self._ids += 1
            rid = self._ids
        self._requests.put((rid, kind, args))
        return rid

    def take(self, rid: int, timeout: float | None = None) -> Batch | None:
        """The batch of request ``rid`` (waiting up to ``timeout``); None if it is not done yet."""
        end = None if timeout is None else time.monotonic() + timeout
        with self._done:
            while rid not in self._results:
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._done.wait(left)
            return self._results.pop(rid)

    def close(self) -> None:
        self._closed = True
        self._requests.put((0, "close", ()))

    # ---- the producer's thread ------------------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            rid, kind, args = self._requests.get()
            if kind == "close":
                with self._done:
                    self._done.notify_all()
                return
            start = time.perf_counter()
            if self._closed:
                batch = Batch(rid, kind, status="closed", message="the search has ended")
            else:
                try:
                    batch = self._serve(rid, kind, args)
                except Interrupted as stop:
                    batch = self._interrupted(rid, kind, stop)
                except Exception as exc:  # a planner or grounding bug ends this request, with its cause
                    log.exception("skeleton request %s failed", kind)
                    batch = Batch(rid, kind, status="error", message=f"{type(exc).__name__}: {exc}")
            batch.seconds = time.perf_counter() - start
            batch.planner = batch.planner or self.planner
            batch.level = batch.level or self._exp.level
            self.stats["batches"] = int(self.stats["batches"]) + 1
            with self._done:
                self._results[rid] = batch
                self._done.notify_all()

    def _interrupted(self, rid: int, kind: str, stop: Interrupted) -> Batch:
        """A request whose expansion, closure or grounding was stopped half way: nothing more can come (the
        expansion is left incomplete), so the producer is exhausted with the reason."""
        exp = self._exp
        self.interrupted_at = (
            f"expanding and grounding the symbolic task at expansion level {exp.level} "
            f"({len(exp.objects)} objects, {len(exp.facts.order)} facts)"
        )
        if stop.why == "closed":
            self._exhaust("the search has ended")
            return Batch(rid, kind, status="closed", message=f"stopped {self.interrupted_at}")
        why = f"the skeleton stage ran out of time {self.interrupted_at}"
        self._exhaust(why)
        return Batch(rid, kind, status="timeout", message=why)

    def _serve(self, rid: int, kind: str, args: tuple[Any, ...]) -> Batch:
        if kind == "first":
            return self._first(rid)
        if kind in ("more", "refresh"):
            return self._more(rid, kind)
        if kind == "directed":
            return self._directed(rid, list(args[0]))
        if kind == "dead":
            return self._mark_dead(rid, *args)
        raise ValueError(f"unknown skeleton request {kind!r}")

    def _batch(
        self, rid: int, kind: str, skeletons: list[Skeleton], status: str = "ok", message: str = ""
    ) -> Batch:
        if self.max_skeletons is not None:
            skeletons = skeletons[: max(0, self.max_skeletons - self.produced)]
        ranked = []
        for sk in skeletons:
            ranked.append(Skeleton(sk.steps, sk.cost, self.produced, sk.level, {**sk.extra, "source": kind}))
            self.produced += 1
        if ranked and float(self.stats["first_skeleton_s"]) < 0:
            self.stats["first_skeleton_s"] = round(time.perf_counter() - self._started, 4)
        if self.max_skeletons is not None and self.produced >= self.max_skeletons:
            self._exhaust(f"the cap of {self.max_skeletons} skeletons is reached")
        return Batch(rid, kind, ranked, status, message)

    def _exhaust(self, reason: str) -> None:
        if not self.exhausted:
            self.exhausted, self.exhausted_reason = True, reason

    # ---- expansion levels -------------------------------------------------------------------------------
    def _expansion(self) -> Expansion:
        return self.task.expansion(
            fresh_streams=self.fresh_streams, dead=frozenset(self.dead), check=self._check
        )

    def _relaxed(self, exp: Expansion) -> Relaxed:
        """The delete relaxation of the task's domain over the objects ``exp`` has now."""
        return Relaxed(self.task.domain, exp.objects, self._check)

    def _reachable(self) -> bool:
        guarded, _, closure = self._guarded()
        return Relaxed(guarded, self._exp.objects, self._check).holds(self.task.problem.goal, closure)

    def _guarded(self) -> tuple[Domain, set[str], FactIndex]:
        """The domain the planners see at this expansion (:func:`stop_at_goal`) and its delete-relaxed
        closure, computed once per expansion state: the goal test of every level and the grounding of the
        level planned at share it (the guard's negated preconditions hold in the relaxation, so the goal is
        reachable in it exactly when it is in the task's own domain)."""
        exp = self._exp
        state = (exp.level, len(exp.facts.order))  # the expansion only grows; a rebuild is a new object
        if self._guard is None or self._guard[0] is not exp or self._guard[1] != state:
            guarded, consts = stop_at_goal(
                self.task.domain, self.task.problem.goal, exp.objects, exp.uncertain
            )
            closure = Relaxed(guarded, exp.objects, self._check).closure(exp.facts.order)
            self._guard = (exp, state, guarded, consts, closure)
        return self._guard[2], self._guard[3], self._guard[4]

    def _raise_level(self, *, refresh: bool = False) -> bool:
        """One level up. Once the plain expansion is complete, ``refreshable`` turns true and only
        ``refresh=True`` goes on: a round of new outputs of the continuous decision streams, expanded until
        complete again (each round lets a body take one more pose per region; it grows the task a lot:
        regrasp 1,491 -> 20,118 objects). False at the level limit or with nothing to refresh."""
        exp = self._exp
        if exp.level >= self.max_level:
            return False
        if not refresh:
            if exp.next_layer() > 0:
                return self._new_level()
            exp.level -= 1
            if self._complete_at is None:
                self._complete_at = exp.level
            self.refreshable = self.fresh_streams is None or bool(self.fresh_streams)
            return False
        if exp.refresh(self.fresh_streams) == 0:
            exp.level -= 1
            return False
        self.stats["rounds"] = int(self.stats.get("rounds", 0)) + 1
        while exp.level < self.max_level:
            if exp.next_layer() == 0:
                exp.level -= 1
                break
        return self._new_level()

    def _new_level(self) -> bool:
        self.stats["levels"] = self._exp.level
        self._grounded.clear()
        self.collector.forget_plans()  # the top-k of a higher level includes the earlier plans: keep the size
        return True

    def _rebuild(self) -> None:
        """The expansion again from scratch (without the dead instances), as far as it had come."""
        level, rounds = self._exp.level, int(self.stats.get("rounds", 0))
        self._exp, self._complete_at = self._expansion(), None
        self.stats["rounds"] = 0
        while self._exp.level < level and self._raise_level():
            pass
        while int(self.stats["rounds"]) < rounds and self._raise_level(refresh=True):
            pass
        self._new_level()

    def _to_planning_level(self) -> str | None:
        """Raise the level until the goal is reachable (delete relaxation) and at least ``min_level``;
        a reason when it never is (fresh copies of stream outputs never help a relaxed plan)."""
        while not (self._exp.level >= self.task.min_level and self._reachable()):
            if self._complete_at is not None and not self._reachable():
                return self._unreachable_reason()
            if not self._raise_level():
                if not self._reachable():
                    return self._unreachable_reason()
                return f"the goal is not reachable with streams expanded to level {self.max_level}"
        return None

    def _unreachable_reason(self) -> str:
        if self.dead:
            why = "; ".join(
                f"{s}({', '.join(i)}), which can never succeed: {r}" for (s, i), r in self.dead.items()
            )
            return f"the goal cannot be reached without {why}"
        return (
            "the goal is unreachable: no sequence of actions achieves it even with every stream's "
            "optimistic outputs (delete relaxation)"
        )

    def _sas(self, hints: Sequence[Hint] = (), weak: Sequence[Hint] = ()) -> Grounded:
        """The SAS+ task at this level; with ``hints`` (obeyed) and ``weak`` ones (freed by the end, see
        :func:`~services.planner.skeletons.hints.constrained`)."""
        key = (self._exp.level, self.planner, tuple(hints), tuple(weak))
        if key not in self._grounded:
            guarded, consts, closure = self._guarded()
            consts = set(consts)
            task = self.task
            init = task.problem.init
            if weak:  # the translator reads the goal from the problem, our grounder from the guard
                goal = ("and", task.problem.goal, weak_goal(weak))
                task = replace(task, problem=replace(task.problem, goal=goal))
            if hints or weak:  # another domain: its own closure
                guarded, more = constrained(guarded, hints, self._exp.objects, init, weak)
                consts |= more
            self._grounded[key] = ground(
                task,
                self._exp,
                guarded,
                consts,
                planner=self.planner or GREEDY,
                grounder=self.grounder,
                deadline=self.deadline,
                closure=None if hints or weak else closure,
                check=self._check,
            )
        return self._grounded[key]

    def _left(self) -> float:
        return self.deadline - time.perf_counter()

    def _call(self, fn: Callable[..., TopKOutcome], *args: Any, **kw: Any) -> TopKOutcome:
        t = time.perf_counter()
        out = fn(*args, **kw)
        self.stats["planner_calls"] = int(self.stats["planner_calls"]) + 1
        self.stats["planner_s"] = round(float(self.stats["planner_s"]) + time.perf_counter() - t, 4)
        return out

    # ---- requests -------------------------------------------------------------------------------------
    def _first(self, rid: int) -> Batch:
        while True:
            why = self._to_planning_level()
            if why is not None:
                self._exhaust(why)
                return Batch(rid, "first", status="unsolvable", message=why)
            sas = self._sas()
            if sas.sas is None:
                return self._ground_failure(rid, "first", sas)
            out = self._call(first_plan, sas.sas, self._left())
            if out.status == "ok":
                if not self.planner:
                    self.planner = choose_planner(len(out.plans[0].actions))
                new = self.collector.add(out.plans, self._exp)
                if new:
                    return self._batch(rid, "first", new)
                return self._more(rid)  # the greedy plan had a loop: ask the top-k planner
            if out.status == "unsolvable":  # at this level; a higher one, then one refresh round, may help
                if self._raise_level():
                    continue
                if self.refreshable and not self.stats.get("rounds") and self._raise_level(refresh=True):
                    self.refreshable = False
                    continue
                why = (
                    "the symbolic task has no plan: greedy search exhausted every state with every stream's "
                    f"optimistic outputs (the complete expansion at level {self._complete_at}"
                    + (
                        ", and a fresh copy of every continuous decision)"
                        if self.stats.get("rounds")
                        else ")"
                    )
                )
                self._exhaust(why)
                return Batch(rid, "first", status="unsolvable", message=why)
            return Batch(rid, "first", status=out.status, message=out.message)

    def _ground_failure(self, rid: int, kind: str, sas: Grounded) -> Batch:
        if sas.error == "timeout":
            return Batch(rid, kind, status="timeout", message="ran out of time grounding the symbolic task")
        return Batch(rid, kind, status="error", message=f"grounding failed: {sas.error}")

    def _more(self, rid: int, kind: str = "more") -> Batch:
        """The next batch at this level, or the next level; ``refresh``: start a refresh round first."""
        if self.exhausted:
            return Batch(rid, kind, status="exhausted", message=self.exhausted_reason)
        if not self.planner:  # "more" before "first": resolve the planner by a first plan
            first = self._first(rid)
            if first.skeletons or first.status != "ok":
                return Batch(rid, kind, first.skeletons, first.status, first.message)
        if kind == "more" and self.refreshable:
            return Batch(rid, kind, status="ok", message=self._refreshable_message())
        if kind == "refresh":
            if not self.refreshable or not self._raise_level(refresh=True):
                self._exhaust(
                    f"every skeleton of the complete expansion has been produced ({self.produced}) "
                    "and no stream output can be refreshed"
                )
                return Batch(rid, kind, status="exhausted", message=self.exhausted_reason)
            self.refreshable = False
        calls = 0
        while self._left() > 0:
            why = self._to_planning_level()
            if why is not None:
                self._exhaust(why)
                return Batch(rid, kind, status="exhausted", message=why)
            sas = self._sas()
            if sas.sas is None:
                return self._ground_failure(rid, kind, sas)
            if self.planner == GREEDY:
                new, level_done = self._greedy(sas.sas)
            else:
                if calls >= CALLS_PER_REQUEST:  # nothing new yet: answer, and go on at the next request
                    return Batch(rid, kind, status="ok", message="no new skeleton in this batch yet")
                calls += 1
                out = self._call(run_sas, self.planner, sas.sas, self._size, self._left(), nice=self.nice)
                if out.status == "error" or (out.status == "timeout" and not out.plans):
                    return Batch(rid, kind, status=out.status, message=out.message)
                fresh = sum(1 for p in out.plans if p.actions not in self.collector.plans_seen)
                loops = self.collector.counts["loops"]
                new = self.collector.add(out.plans, self._exp)
                loops = self.collector.counts["loops"] - loops
                level_done = out.status == "unsolvable" or (
                    out.status == "ok" and len(out.plans) < self._size
                )
                if out.status == "timeout":
                    return self._batch(rid, kind, new, "timeout", out.message)
                if fresh >= self.k and loops > (1 - LOW_YIELD) * fresh and not level_done:
                    self.stats["switched_to_greedy"] = f"{loops} of {fresh} new plans had loops"
                    self.planner = GREEDY
                self._size *= 2
            if new:
                return self._batch(rid, kind, new)
            if level_done and not self._raise_level():
                if self.refreshable:  # a refresh round is the search's call: it costs a bigger task
                    return Batch(rid, kind, status="ok", message=self._refreshable_message())
                why = (
                    f"every skeleton up to expansion level {self._exp.level} has been produced "
                    f"({self.produced}); raise the level limit for more"
                )
                self._exhaust(why)
                return Batch(rid, kind, status="exhausted", message=why)
        return Batch(rid, kind, status="timeout", message="the skeleton producer ran out of time")

    def _refreshable_message(self) -> str:
        return (
            f"every skeleton of the complete expansion (level {self._exp.level}) has been produced "
            f"({self.produced}); fresh copies of the continuous decisions can be asked for"
        )

    def _greedy(self, sas: str) -> tuple[list[Skeleton], bool]:
        wanted = GREEDY_BATCH * 2 ** min(4, self._greedy_batches)
        self._greedy_batches += 1
        new: list[Skeleton] = []
        tries = 0
        # the batch returns once it has something after as many tries as it wants plans: the search is
        # waiting, and the next batch goes on from here (the seeds continue)
        while len(new) < wanted and tries < wanted * GREEDY_TRIES and self._left() > 0:
            if new and tries >= wanted:
                break
            self._greedy_seed += 1
            tries += 1
            out = self._call(first_plan, sas, self._left(), seed=self._greedy_seed, nice=self.nice)
            if out.status != "ok":
                return new, True
            new += self.collector.add(out.plans, self._exp)
        return new, len(new) < wanted

    def _directed(self, rid: int, hints: list[Hint]) -> Batch:
        self.hints = merge([*self.hints, *hints])
        why = self._to_planning_level()
        if why is not None:
            return Batch(rid, "directed", status="exhausted", message=why)
        sas = self._sas(tuple(self.hints))
        if sas.sas is None:
            return self._ground_failure(rid, "directed", sas)
        out = self._call(first_plan, sas.sas, self._left(), nice=self.nice)
        weakened = False
        if out.status == "unsolvable" and len(self.hints) > 1:
            # hints at odds with each other: the newest obeyed and the older ones weakly (an older hint
            # blocks every step of its name, not only the one it was learnt at; weakly, only the last such
            # step waits for its blockers), else the newest alone; later requests build on the newest
            older = [h for h in self.hints if (h.action, h.fixed) not in {(n.action, n.fixed) for n in hints}]
            self.hints = merge(hints)
            for weak in (older, []):
                sas = self._sas(tuple(self.hints), tuple(weak))
                if sas.sas is None:
                    return self._ground_failure(rid, "directed", sas)
                out = self._call(first_plan, sas.sas, self._left(), nice=self.nice)
                if out.status != "unsolvable":
                    weakened = bool(weak)
                    break
        new = self.collector.add(out.plans, self._exp) if out.status == "ok" else []
        # a greedy plan of weak hints may take the blocked step twice (blocked, then freed): the cheapest
        # plans do not, so a top-k batch follows it even where the batches are greedy
        planner = self.planner if self.planner in PLANNERS else ("kstar" if weakened else "")
        if out.status == "ok" and planner:
            top = self._call(run_sas, planner, sas.sas, DIRECTED_K, self._left(), nice=self.nice)
            new += self.collector.add(top.plans, self._exp)
        message = "; ".join(str(h) for h in self.hints)
        if out.status == "unsolvable":
            return Batch(rid, "directed", status="ok", message=f"no plan obeys the hints ({message})")
        return self._batch(rid, "directed", new, message=message)

    def _mark_dead(self, rid: int, stream: str, inputs: tuple[str, ...], reason: str) -> Batch:
        key = (stream, tuple(inputs))
        if key in self.dead:
            return Batch(rid, "dead")
        self.dead[key] = reason
        self._rebuild()
        # the goal must stay reachable in the complete expansion (copies do not help a relaxed plan)
        probe = self._expansion()
        while probe.next_layer():
            if self._relaxed(probe).reachable(probe.facts.order, self.task.problem.goal):
                return Batch(rid, "dead")
        if self._relaxed(probe).reachable(probe.facts.order, self.task.problem.goal):
            return Batch(rid, "dead")
        why = self._unreachable_reason()
        self._exhaust(why)
        return Batch(rid, "dead", status="unsolvable", message=why)
