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

import threading
import time
from collections.abc import Generator, Iterable
from concurrent.futures import Future
from typing import Any, cast

from ..domain_model import DomainModel
from ..evaluation import EvalResult, EvaluatorUnavailable, StreamEvaluator
from ..skeleton import Skeleton
from .admission import RootWork
from .answer import Incumbent, build_result
from .builder import TreeBuilder
from .cache import EvalCache, digest
from .config import SearchConfig
from .decisions import DecisionExpander
from .failure_hints import FailureHints
from .feed import SkeletonFeed
from .inflight import Playout, drive
from .model_view import ModelView
from .observer import Notifier, SearchObserver
from .outcome import skeleton_reports
from .policy import TreePolicy, live_skeletons
from .result import SearchResult
from .samples import OutputCounts
from .source import SkeletonSource, StaticSource
from .transitions import TransitionExpander
from .tree import DECISION, ROOT, SUCCESS, Node, SkeletonEntry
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
        self.view = ModelView(model)  # decision kinds and objects' values, asked once
        self.policy = TreePolicy(config, self.view, self.root_work)
        # dead stream instances and blocker hints (see .failure_hints)
        self.failure_hints = FailureHints(
            config.directed, self.source, self.view.kind, self._ask, self._drop_dead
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
        # the tree's nodes, and the children NEW-CHILD makes of evaluations
        self.tree = TreeBuilder(config, self.notify, self.view.kind)
        parts = (config, model, self.view, self.worlds, self.cache, self.counts)
        self.decisions = DecisionExpander(*parts, self.failure_hints, self.tree)
        self.transitions = TransitionExpander(*parts, self.failure_hints, self.tree)
        state = model.initial_state()
        self.root = self.tree.node(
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
        self._start = time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self._start

    @property
    def nodes(self) -> int:
        """Nodes in the tree."""
        return self.tree.nodes

    @property
    def entries(self) -> list[SkeletonEntry]:
        """The skeletons admitted at the root, in order."""
        return self.tree.entries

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

    # ---- NEW-CHILD (Alg. 5: see .builder, .decisions, .transitions) -------------------------------
    def _new_child(self, node: Node) -> Generator[Future[EvalResult], EvalResult, Node | None]:
        """A new child of ``node``; None when it would repeat an existing one (the node is saturated)."""
        n = node.expansions
        node.expansions += 1
        if node.kind == ROOT:
            return self.tree.admit(self.feed.take(), node)
        if node.kind == DECISION:
            return (yield from self.decisions.new_child(node, n))
        child = yield from self.transitions.new_child(node, n)
        if child is not None and child.kind == SUCCESS:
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
            failures=self.tree.failures,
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
