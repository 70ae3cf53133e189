"""The extended tree search (Alg. 6) with playouts in flight.

Each playout is a generator that walks from the root to a terminal node (RECEIVE-VISIT, EXPAND-TEST,
NEW-CHILD or CHILD-SELECT at every node) and yields a future whenever it needs a stream evaluated. The
loop that drives them (:mod:`.inflight`) owns the tree: only it touches nodes, so no locks. Visits are
counted on the way down and rewards on the way up, so a playout in flight is a virtual loss (a visit with
reward 0 so far) that steers concurrent playouts elsewhere. With one playout in flight every step happens
in a fixed order, and every random choice derives from the seed and the node, so the search is
deterministic.
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable, Generator, Iterable
from concurrent.futures import Future
from typing import Any, cast

from ..domain_model import DomainModel
from ..evaluation import EvalResult, EvaluatorUnavailable, StreamEvaluator
from ..skeleton import ActionStep, Skeleton, StreamStep, is_optimistic
from .admission import RootWork
from .answer import Incumbent, build_result
from .cache import EvalCache, canonical, derive_seed, digest
from .config import SearchConfig
from .failure_hints import FailureHints
from .feed import SkeletonFeed
from .inflight import Playout, drive
from .observer import Notifier, SearchObserver
from .outcome import skeleton_reports
from .policy import TreePolicy, live_skeletons
from .result import ConcreteStep, SearchResult, SkeletonReport
from .reward import reward
from .samples import Draws, OutputCounts, instance_key, next_sample
from .segments import split, unbound_placeholder
from .source import SkeletonSource, StaticSource
from .tree import DECISION, FAILURE, ROOT, SUCCESS, TRANSITION, Node, SkeletonEntry
from .worlds import StreamWorlds

CANCEL_POLL_S = 0.05  # while every playout waits on a worker, look at the budget and cancel this often


class Search:
    def __init__(
        self,
        skeletons: Iterable[Skeleton] | SkeletonSource,
        model: DomainModel,
        evaluator: StreamEvaluator,
        config: SearchConfig,
        observer: object | None = None,
        cancel: threading.Event | None = None,
    ) -> None:
        config.validate()
        self.unavailable: str | None = None  # why the evaluator stopped serving, if it did
        self.config = config
        self.model = model
        # action costs on concrete values (a domain package's total-cost); the families price motions instead
        self._action_cost = getattr(model, "action_cost", None)
        self.cache = EvalCache(evaluator, config.seed)
        self.worlds = StreamWorlds(model)  # which world a stream's result belongs to
        self.counts = OutputCounts()  # outputs of stream instances whose generators ended (see .samples)
        self.notify = Notifier(observer)
        self.cancel = cancel
        self.in_flight = config.in_flight or max(1, evaluator.capacity)
        self.source: SkeletonSource = (
            cast(SkeletonSource, skeletons) if hasattr(skeletons, "take") else StaticSource(skeletons)
        )
        self.root_work = RootWork()  # what widens the root (see .admission)
        self.policy = TreePolicy(config, model, self._kind, self._value, self.root_work)
        # dead stream instances and blocker hints (see .failure_hints)
        self.failure_hints = FailureHints(
            config.directed, self.source, self._kind, self._ask, self._drop_dead
        )
        self.feed = SkeletonFeed(  # the source's answers and the skeletons waiting to be admitted
            self.source,
            self.root_work,
            self.cache,
            deterministic=self.in_flight == 1,
            poll_s=CANCEL_POLL_S,
            interrupted=self._interrupted,
            elapsed=self.elapsed,
            dead_reason=self.failure_hints.dead_reason,
            pick=self.failure_hints.pick,
        )
        self.feed.ask("first")
        self._values = dict(model.initial_values())
        self._decision_kinds: dict[str, Any] = {}
        self.entries: list[SkeletonEntry] = []
        self.nodes = 0
        state = model.initial_state()
        self.root = self._node(
            ROOT,
            parent=None,
            entry=None,
            seg=-1,
            state=state,
            state_digest=digest(state),
            bindings={},
            cost=0.0,
            depth=0,
            label=lambda: "skeletons",
        )
        self.iterations = 0
        self.stalls = 0
        self.closed_walks = 0  # playouts that found their path closed and ended without a leaf
        self.incumbent = Incumbent(self.elapsed)  # the best plan so far (see .answer)
        self.failures: dict[tuple[str, str], int] = {}
        self._start = time.monotonic()

    # ---- helpers --------------------------------------------------------------------------------
    def _node(
        self,
        kind: str,
        *,
        parent: Node | None,
        entry: SkeletonEntry | None,
        seg: int,
        state: Any,
        state_digest: str,
        bindings: dict[str, Any],
        cost: float,
        depth: int,
        label: Callable[[], str],
    ) -> Node:
        """A new node below ``parent`` at segment ``seg`` of ``entry``'s skeleton, in ``state``, with what
        its path bound (``bindings``, motion ``cost``, ``depth`` decisions); ``label`` runs when observed."""
        node = Node(self.nodes, kind, parent, entry, seg, state, state_digest, bindings, cost, depth)
        self.nodes += 1
        if parent is not None:
            node.rank = len(parent.children)
            parent.children.append(node)
        if entry is not None and depth > entry.report.deepest:
            entry.report.deepest = depth
        if self.notify.active:
            self.notify("on_node_added", node.id, parent.id if parent else None, kind, label())
        return node

    def _kind(self, stream: str) -> Any:
        if stream not in self._decision_kinds:
            self._decision_kinds[stream] = self.model.decision_kind(stream)
        return self._decision_kinds[stream]

    def _value(self, name: str, bindings: dict[str, Any]) -> Any:
        if is_optimistic(name):
            return bindings[name]
        return self._values.get(name, name)

    def elapsed(self) -> float:
        return time.monotonic() - self._start

    def _fail(
        self, parent: Node, stream: str, reason: str, cost: float, records: tuple[ConcreteStep, ...]
    ) -> Node:
        entry = parent.entry
        assert entry is not None
        entry.note_failure(stream, reason)
        self.failures[(stream, reason)] = self.failures.get((stream, reason), 0) + 1
        self.notify("on_failure", stream, reason)
        node = self._node(
            FAILURE,
            parent=parent,
            entry=entry,
            seg=parent.seg,
            state=parent.state,
            state_digest=parent.state_digest,
            bindings=parent.bindings,
            cost=cost,
            depth=parent.depth,
            label=lambda: f"{stream}: {reason}",
        )
        node.reason = f"{stream}: {reason}"
        node.records = records
        node.reward = reward(parent.depth, entry.decisions, cost, False, self.config.motion_scale)
        return node

    # ---- the skeleton source (see .feed) ----------------------------------------------------------
    @property
    def source_log(self) -> list[dict[str, Any]]:
        """What every answer of the skeleton source brought (for the job's statistics)."""
        return self.feed.log

    def _ask(self, kind: str, *args: Any) -> None:
        self.feed.ask(kind, *args)

    def _interrupted(self) -> bool:
        return (self.cancel is not None and self.cancel.is_set()) or self.elapsed() >= self.config.budget_s

    def _drop_dead(self) -> None:
        """A stream instance died (see .failure_hints): every skeleton that uses it is dead."""
        for entry in self.entries:
            if entry.dead is None:
                entry.dead = self.failure_hints.dead_reason(entry.skeleton)
        self.feed.drop_dead()

    # ---- EXPAND-TEST (the tree policy: see .policy) ---------------------------------------------
    def _expand_test(self, node: Node) -> bool:
        if node.kind == ROOT:
            return self.policy.root_may_widen(node) and self.feed.widen(not live_skeletons(node))
        return self.policy.expand_test(node)

    # ---- NEW-CHILD (Alg. 5) -----------------------------------------------------------------------
    def _new_child(self, node: Node) -> Generator[Future[EvalResult], EvalResult, Node | None]:
        """A new child of ``node``; None when it would repeat an existing one (the node is saturated)."""
        n = node.expansions
        node.expansions += 1
        if node.kind == ROOT:
            return self._new_skeleton(node)
        if node.kind == DECISION:
            return (yield from self._new_decision(node, n))
        return (yield from self._new_transition(node, n))

    def _new_skeleton(self, root: Node) -> Node:
        skeleton = self.feed.take()
        index = len(self.entries)
        segments = split(skeleton, lambda s: self._kind(s) is not None)
        report = SkeletonReport(index=index, cost=skeleton.cost, decisions=len(segments) // 2)
        entry = SkeletonEntry(index, skeleton, segments, report, problem=unbound_placeholder(segments))
        self.entries.append(entry)
        self.notify("on_skeleton_added", index, skeleton)
        return self._node(
            TRANSITION,
            parent=root,
            entry=entry,
            seg=0,
            state=root.state,
            state_digest=root.state_digest,
            bindings={},
            cost=0.0,
            depth=0,
            label=lambda: f"skeleton {index} (cost {skeleton.cost:g})",
        )

    def _new_decision(self, node: Node, n: int) -> Generator[Future[EvalResult], EvalResult, Node | None]:
        entry = node.entry
        assert entry is not None
        step = entry.segments[node.seg].steps[0]
        assert isinstance(step, StreamStep)
        inputs = tuple(self._value(x, node.bindings) for x in step.inputs)
        if self._kind(step.stream) == "discrete":
            choices = self.policy.choices(node, step)
            tried = node.tried = node.tried or set()
            untried = [c for c in choices if canonical(c) not in tried]
            if not untried:
                return self._fail(node, step.stream, node.reason or "no choices", node.cost, ())
            rng = random.Random(derive_seed(self.config.seed, "choice", entry.index, self._path(node), n))
            chosen = rng.choice(untried)
            tried.add(canonical(chosen))
            cost = 0.0
        else:
            if node.pool is None:
                samples = self.config.voronoi_candidates
                where = self.worlds.where(step.stream, node.state, node.state_digest)
                key = instance_key(step.stream, inputs, where[1])
                known = self.counts.get(key)
                if known is not None and n * samples >= known:
                    node.saturated = True  # its generator ended: every output it has is a sibling
                    return None
                result = yield self.cache.request(step.stream, inputs, *where, n, samples)
                self.counts.learn(key, n * samples, result)
                if not result.ok or not result.outputs:
                    if result.exhausted and n > 0:
                        node.saturated = True
                        return None
                    self.failure_hints.learn(entry, step, result, inputs)
                    return self._fail(node, step.stream, result.reason or "no output", node.cost, ())
                if result.exhausted:  # a finite output space: the choices are these, each taken once
                    node.pool = (result.cost, [list(c) for c in result.outputs])
                candidates, cost = result.outputs, result.cost
            else:
                cost, candidates = node.pool
            chosen = self._farthest(node, step.stream, candidates)
            if node.pool is not None:
                node.pool[1].remove(chosen)
                node.saturated = not node.pool[1]
        if len(chosen) != len(step.outputs):
            return self._fail(
                node,
                step.stream,
                f"returned {len(chosen)} outputs, expected {len(step.outputs)}",
                node.cost,
                (),
            )
        bindings = dict(node.bindings)
        bindings.update(zip(step.outputs, chosen, strict=True))
        record = ConcreteStep("stream", step.stream, step.inputs, inputs, tuple(chosen), step.outputs, cost)
        child = self._node(
            TRANSITION,
            parent=node,
            entry=entry,
            seg=node.seg + 1,
            state=node.state,
            state_digest=node.state_digest,
            bindings=bindings,
            cost=node.cost + cost,
            depth=node.depth + 1,
            label=lambda: f"{step.stream} = {canonical(chosen)[:60]}",
        )
        child.decision = chosen
        child.records = (record,)
        return child

    def _farthest(self, node: Node, stream: str, candidates: list[list[Any]]) -> list[Any]:
        """Voronoi-style choice (Alg. 5): the candidate whose nearest sibling decision is farthest."""
        siblings = [c.decision for c in node.children if c.decision is not None]
        if not siblings:
            return list(candidates[0])
        best, best_d = candidates[0], -1.0
        for cand in candidates:
            d = min(self.model.distance(stream, cand, s) for s in siblings)
            if d > best_d:
                best, best_d = cand, d
        return list(best)

    def _path(self, node: Node) -> list[int]:
        """Child ranks from the root: a node's stable address, whatever the creation order elsewhere."""
        path: list[int] = []
        while node.parent is not None:
            path.append(node.rank)
            node = node.parent
        return path[::-1]

    def _new_transition(self, node: Node, n: int) -> Generator[Future[EvalResult], EvalResult, Node | None]:
        entry = node.entry
        assert entry is not None
        if entry.problem:
            return self._fail(node, "skeleton", entry.problem, node.cost, ())
        segment = entry.segments[node.seg]
        state = node.state
        state_digest: str | None = node.state_digest
        bindings, origins = node.bindings, node.origins
        cost = node.cost
        records: list[ConcreteStep] = []
        copied = False
        draws = node.draws = node.draws or Draws()
        varied = False  # did a stream take a sample no sibling took? If not, this child repeats one
        for step in segment.steps:
            if state_digest is None:
                state_digest = digest(state)
            if isinstance(step, StreamStep):
                inputs = tuple(self._value(x, bindings) for x in step.inputs)
                where = self.worlds.where(step.stream, state, state_digest)
                key = instance_key(step.stream, inputs, where[1])
                result, fresh = yield from next_sample(
                    self.cache, self.counts, draws, key, step, inputs, where
                )
                varied = varied or fresh
                if not result.ok or not result.outputs:
                    if not varied:
                        node.saturated = True
                        return None
                    self.failure_hints.learn(entry, step, result, inputs)
                    return self._fail(node, step.stream, result.reason or "no output", cost, tuple(records))
                out = result.outputs[0]
                if len(out) != len(step.outputs):
                    return self._fail(
                        node,
                        step.stream,
                        f"returned {len(out)} outputs, expected {len(step.outputs)}",
                        cost,
                        tuple(records),
                    )
                if self.failure_hints.hints:
                    self.failure_hints.hint(entry, step, None)
                if not copied:
                    bindings, origins, copied = dict(bindings), dict(origins), True
                bindings.update(zip(step.outputs, out, strict=True))
                origins.update(
                    dict.fromkeys(
                        step.outputs, (step, inputs, self.worlds.world_key(step.stream, state, state_digest))
                    )
                )
                cost += result.cost
                records.append(
                    ConcreteStep(
                        "stream", step.stream, step.inputs, inputs, tuple(out), step.outputs, result.cost
                    )
                )
            else:
                assert isinstance(step, ActionStep)
                for ostep, oinputs, world in self.worlds.reused(step, origins, state, state_digest):
                    outs = tuple(bindings[o] for o in ostep.outputs)
                    where = self.worlds.where(ostep.stream, state, state_digest)
                    result = yield self.cache.request(ostep.stream, oinputs, *where, 0, verify=outs)
                    if not result.ok:
                        if result.blockers and self.config.directed:
                            self.failure_hints.hint(entry, ostep, result.blockers)
                        why = f"reused in a changed world: {result.reason or 'no longer valid'}"
                        return self._fail(node, ostep.stream, why, cost, tuple(records))
                    if not copied:
                        bindings, origins, copied = dict(bindings), dict(origins), True
                    origins.update(dict.fromkeys(ostep.outputs, (ostep, oinputs, world)))
                args = tuple(self._value(x, bindings) for x in step.args)
                try:
                    state = self.model.apply_action(state, step.action, args)
                    step_cost = self._action_cost(step.action, args) if self._action_cost else 0.0
                except Exception as exc:  # an inapplicable action ends this branch, with its reason
                    return self._fail(node, step.action, f"{type(exc).__name__}: {exc}", cost, tuple(records))
                state_digest = None
                cost += step_cost
                records.append(ConcreteStep("action", step.action, step.args, args, cost=step_cost))
        if segment.streams and not varied:
            node.saturated = True
            return None
        if state_digest is None:
            state_digest = digest(state)
        last = node.seg == len(entry.segments) - 1
        if last:
            child = self._node(
                SUCCESS,
                parent=node,
                entry=entry,
                seg=node.seg,
                state=state,
                state_digest=state_digest,
                bindings=bindings,
                cost=cost,
                depth=node.depth,
                label=lambda: f"plan, cost {cost:.3f}",
            )
            child.reward = reward(entry.decisions, entry.decisions, cost, True, self.config.motion_scale)
        else:
            nxt = entry.segments[node.seg + 1].steps[0]
            child = self._node(
                DECISION,
                parent=node,
                entry=entry,
                seg=node.seg + 1,
                state=state,
                state_digest=state_digest,
                bindings=bindings,
                cost=cost,
                depth=node.depth,
                label=lambda: str(nxt),
            )
        child.records = tuple(records)
        child.origins = origins
        if last:
            self._found(child)
        return child

    def _found(self, leaf: Node) -> None:
        if self.incumbent.offer(leaf):
            self.notify("on_improved", leaf.cost, self.incumbent.plan)

    # ---- one playout (the inner loop of Alg. 6) ---------------------------------------------------
    def _playout(self) -> Playout:
        path: list[Node] = []
        node = self.root
        notify = self.notify.active
        evaluations = self.cache.evaluations
        deepest = -1  # how deep the skeleton had been bound before this playout
        while True:
            node.visits += 1  # RECEIVE-VISIT (the state travels with the node)
            path.append(node)
            if len(path) == 2 and node.entry is not None:
                deepest = node.entry.report.deepest if node.visits > 1 else 0
            if notify:
                self.notify("on_visit", node.id, node.visits, node.value)
            if node.terminal:
                break
            child: Node | None = None
            if self._expand_test(node):
                node.pending += 1
                try:
                    child = yield from self._new_child(node)  # None: it would repeat a sibling
                finally:
                    node.pending -= 1
            if child is None:
                child = self.policy.select(node)
            if child is None:  # no open child: all in creation by other playouts, or all closed
                for p in path:
                    p.visits -= 1
                self.policy.close(path)
                if node.pending or node.kind == ROOT:
                    self.stalls += 1
                    return False
                self.closed_walks += 1
                return None
            node = child
        r = node.reward
        for p in path:  # backup of mean values (eq. 15): value = value_sum / visits
            p.value_sum += r
            if notify:
                self.notify("on_backup", p.id, p.visits, p.value)
        self.policy.close(path)
        self.iterations += 1
        evaluated = self.cache.evaluations > evaluations  # else every result came from the cache
        self.root_work.count(evaluated, node.entry is not None and node.depth > deepest >= 0)
        if notify:
            self.notify("on_iteration", self.iterations, self.stats())
        return True

    # ---- the loop ---------------------------------------------------------------------------------
    def _should_stop(self) -> str | None:
        if self.cancel is not None and self.cancel.is_set():
            return "cancelled"
        if self.config.stop == "first" and self.incumbent.plan is not None:
            return "first"
        if self.elapsed() >= self.config.budget_s:
            return "budget"
        if self.config.max_iterations is not None and self.iterations >= self.config.max_iterations:
            return "iterations"
        if self.feed.idle and not live_skeletons(self.root):
            return "unsolvable" if self.feed.unsolvable else "exhausted" if self.entries else "no skeletons"
        if self.nodes >= self.config.max_nodes:
            return "node limit"
        return None

    def run(self) -> SearchResult:
        try:
            return self._run()
        except EvaluatorUnavailable as exc:
            self.unavailable = str(exc)
            for future in self.cache.pending():
                future.cancel()
            return self._result("evaluator unavailable")

    def _run(self) -> SearchResult:
        return self._result(drive(self._playout, self._should_stop, self.in_flight, self._poll_s))

    def _poll_s(self) -> float:
        """How long to wait for an evaluation before looking at the budget and cancel again."""
        return min(CANCEL_POLL_S, max(0.0, self.config.budget_s - self.elapsed()))

    # ---- the answer -------------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        return {
            "iterations": self.iterations,
            "tree_nodes": self.nodes,
            "evaluations": self.cache.evaluations,
            "cache_hits": self.cache.hits,
            "stream_time": self.cache.stream_time(),
            "skeletons_tried": len(self.entries),
            "skeletons_received": self.feed.arrivals,
            "skeletons_dead": sum(1 for e in self.entries if e.dead is not None),
            "hints": [str(h) for h, _ in self.failure_hints.hints.values()],
            "stalls": self.stalls,
            "closed_walks": self.closed_walks,
            "root_work": self.root_work.work,
            "waiting_s": round(self.feed.waiting_s, 4),
            "idle_iterations": self.root_work.idle,
            "evaluations_per_iteration": round(self.cache.evaluations / max(1, self.iterations), 4),
            "skeletons_closed": sum(1 for c in self.root.children if c.closed),
            "in_flight": self.in_flight,
            "elapsed_s": round(self.elapsed(), 6),
        }

    def _result(self, why: str) -> SearchResult:
        reports = skeleton_reports(self.root)  # completes each skeleton's report from its tallies
        return build_result(
            why,
            reports,
            self.stats(),
            best=self.incumbent,
            searched=[e.skeleton for e in self.entries],
            dead=sorted({e.dead for e in self.entries if e.dead}),
            failures=self.failures,
            source=self.source,
            config=self.config,
            iterations=self.iterations,
            unavailable=self.unavailable,
            unsolvable=self.feed.unsolvable,
        )


def search(
    skeletons: Iterable[Skeleton] | SkeletonSource,
    model: DomainModel,
    evaluator: StreamEvaluator,
    config: SearchConfig,
    *,
    observer: SearchObserver | None = None,
    cancel: threading.Event | None = None,
) -> SearchResult:
    """Bind ``skeletons`` (a list, read lazily in order, or a :class:`SkeletonSource` that plans more on
    demand) to a concrete plan within ``config.budget_s``.

    ``observer`` may implement any subset of :class:`SearchObserver`; ``cancel`` stops the search within
    ``CANCEL_POLL_S`` (status ``cancelled``, best plan kept). The caller owns and closes ``evaluator``.
    Deterministic for one playout in flight and a fixed seed (up to where the time budget cuts it: use
    ``max_iterations`` for a time-independent run).
    """
    return Search(skeletons, model, evaluator, config, observer, cancel).run()
