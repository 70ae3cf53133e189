"""The extended tree search (Alg. 6) with playouts in flight.

Each playout is a generator that walks from the root to a terminal node (RECEIVE-VISIT, EXPAND-TEST,
NEW-CHILD or CHILD-SELECT at every node) and yields a future whenever it needs a stream evaluated. The
loop below owns the tree: only it touches nodes, so no locks. Visits are counted on the way down and
rewards on the way up, so a playout in flight is a virtual loss (a visit with reward 0 so far) that
steers concurrent playouts elsewhere. With one playout in flight every step happens in a fixed order,
and every random choice derives from the seed and the node, so the search is deterministic.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable, Generator, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from typing import Any

from ..domain_model import DomainModel
from ..evaluation import EvalResult, EvaluatorUnavailable, StreamEvaluator
from ..skeleton import ActionStep, Skeleton, StreamStep, is_optimistic
from .cache import EvalCache, canonical, derive_seed, digest
from .config import SearchConfig
from .observer import Notifier, SearchObserver
from .result import ConcretePlan, ConcreteStep, SearchResult, SkeletonReport
from .reward import reward
from .segments import split, unbound_placeholder
from .tree import DECISION, FAILURE, ROOT, SUCCESS, TRANSITION, Node, SkeletonEntry

CANCEL_POLL_S = 0.05  # while every playout waits on a worker, look at the budget and cancel this often
Playout = Generator[Future[EvalResult], EvalResult, bool]  # yields futures; returns False if it stalled


def _result_of(future: Future[EvalResult]) -> EvalResult:
    try:
        return future.result()
    except EvaluatorUnavailable:
        raise  # nothing can be evaluated any more: the search ends (see Search.run)
    except Exception as exc:  # an evaluator that breaks its contract still only fails this stream
        return EvalResult(ok=False, reason=f"evaluator error {type(exc).__name__}: {exc}")


class Search:
    def __init__(self, skeletons: Iterable[Skeleton], model: DomainModel, evaluator: StreamEvaluator,
                 config: SearchConfig, observer: object | None = None, cancel: threading.Event | None = None) -> None:
        config.validate()
        self.unavailable: str | None = None  # why the evaluator stopped serving, if it did
        self.config = config
        self.model = model
        self.cache = EvalCache(evaluator, config.seed)
        self.notify = Notifier(observer)
        self.cancel = cancel
        self.in_flight = config.in_flight or max(1, evaluator.capacity)
        self._skeletons: Iterator[Skeleton] = iter(skeletons)
        self._next_skeleton: Skeleton | None = None
        self._skeletons_done = False
        self._values = dict(model.initial_values())
        self._decision_kinds: dict[str, Any] = {}
        self.entries: list[SkeletonEntry] = []
        self.nodes = 0
        state = model.initial_state()
        self.root = self._node(ROOT, None, None, -1, state, digest(state), {}, 0.0, 0, lambda: "skeletons")
        self.iterations = 0
        self.stalls = 0
        self.best: ConcretePlan | None = None
        self.best_reward: float | None = None
        self.best_over_time: list[tuple[float, float]] = []
        self.failures: dict[tuple[str, str], int] = {}
        self._start = time.monotonic()

    # ---- helpers --------------------------------------------------------------------------------
    def _node(self, kind: str, parent: Node | None, entry: SkeletonEntry | None, seg: int, state: Any,
              state_digest: str, bindings: dict[str, Any], cost: float, depth: int, label: Callable[[], str]) -> Node:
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

    def _fail(self, parent: Node, stream: str, reason: str, cost: float, records: tuple[ConcreteStep, ...]) -> Node:
        entry = parent.entry
        assert entry is not None
        entry.note_failure(stream, reason)
        self.failures[(stream, reason)] = self.failures.get((stream, reason), 0) + 1
        self.notify("on_failure", stream, reason)
        node = self._node(FAILURE, parent, entry, parent.seg, parent.state, parent.state_digest, parent.bindings,
                          cost, parent.depth, lambda: f"{stream}: {reason}")
        node.reason = f"{stream}: {reason}"
        node.records = records
        node.reward = reward(parent.depth, entry.decisions, cost, False, self.config.motion_scale)
        return node

    # ---- EXPAND-TEST (Alg. 3, Alg. 8) -------------------------------------------------------------
    def _expand_test(self, node: Node) -> bool:
        alpha = self.config.alpha
        if node.kind == ROOT:
            return node.widening_allows(self.config.root_alpha) and self._peek_skeleton() is not None
        entry = node.entry
        assert entry is not None
        segment = entry.segments[node.seg]
        if node.kind == DECISION:
            step = segment.steps[0]
            if self._kind(step.stream) == "discrete":
                choices = self._choices(node, step)
                # untried choices left; an empty output space still gets one (failure) child
                return len(node.tried or ()) < len(choices) or not (node.children or node.pending)
            return node.widening_allows(alpha)
        if not segment.streams:  # only actions: deterministic, one child
            return not node.children and not node.pending
        return node.widening_allows(self.config.transition_alpha)

    def _peek_skeleton(self) -> Skeleton | None:
        if self._next_skeleton is None and not self._skeletons_done:
            try:
                self._next_skeleton = next(self._skeletons)
            except StopIteration:
                self._skeletons_done = True
        return self._next_skeleton

    def _choices(self, node: Node, step: StreamStep) -> list[Any]:
        if node.choices is None:
            inputs = tuple(self._value(n, node.bindings) for n in step.inputs)
            try:
                node.choices = [list(c) for c in self.model.discrete_choices(step.stream, inputs, node.state)]
            except Exception as exc:  # a model bug fails this decision, with its cause, not the search
                node.choices = []
                node.reason = f"discrete_choices raised {type(exc).__name__}: {exc}"
        return node.choices

    # ---- CHILD-SELECT (Alg. 4, eq. 14) ------------------------------------------------------------
    def _select(self, node: Node) -> Node | None:
        children = node.children
        if not children:
            return None
        if node.kind == TRANSITION:  # LEAST-SELECT
            return min(children, key=lambda c: c.visits)
        log_n = math.log(max(1, node.visits))
        c = self.config.ucb_c
        best, best_score = None, -math.inf
        for child in children:
            v = child.visits
            score = math.inf if v == 0 else child.value_sum / v + c * math.sqrt(log_n / v)
            if score > best_score:
                best, best_score = child, score
        return best

    # ---- NEW-CHILD (Alg. 5) -----------------------------------------------------------------------
    def _new_child(self, node: Node) -> Generator[Future[EvalResult], EvalResult, Node]:
        n = node.expansions
        node.expansions += 1
        if node.kind == ROOT:
            return self._new_skeleton(node)
        if node.kind == DECISION:
            return (yield from self._new_decision(node, n))
        return (yield from self._new_transition(node, n))

    def _new_skeleton(self, root: Node) -> Node:
        skeleton = self._peek_skeleton()
        assert skeleton is not None
        self._next_skeleton = None
        index = len(self.entries)
        segments = split(skeleton, lambda s: self._kind(s) is not None)
        report = SkeletonReport(index=index, cost=skeleton.cost, decisions=len(segments) // 2)
        entry = SkeletonEntry(index, skeleton, segments, report, problem=unbound_placeholder(segments))
        self.entries.append(entry)
        self.notify("on_skeleton_added", index, skeleton)
        return self._node(TRANSITION, root, entry, 0, root.state, root.state_digest, {}, 0.0, 0,
                          lambda: f"skeleton {index} (cost {skeleton.cost:g})")

    def _new_decision(self, node: Node, n: int) -> Generator[Future[EvalResult], EvalResult, Node]:
        entry = node.entry
        assert entry is not None
        step = entry.segments[node.seg].steps[0]
        assert isinstance(step, StreamStep)
        inputs = tuple(self._value(x, node.bindings) for x in step.inputs)
        if self._kind(step.stream) == "discrete":
            choices = self._choices(node, step)
            tried = node.tried = node.tried or set()
            untried = [c for c in choices if canonical(c) not in tried]
            if not untried:
                return self._fail(node, step.stream, node.reason or "no choices", node.cost, ())
            rng = random.Random(derive_seed(self.config.seed, "choice", entry.index, self._path(node), n))
            chosen = rng.choice(untried)
            tried.add(canonical(chosen))
            cost = 0.0
        else:
            samples = self.config.voronoi_candidates
            result = yield self.cache.request(step.stream, inputs, node.state, node.state_digest, n, samples)
            if not result.ok or not result.outputs:
                return self._fail(node, step.stream, result.reason or "no output", node.cost, ())
            chosen = self._farthest(node, step.stream, result.outputs)
            cost = result.cost
        if len(chosen) != len(step.outputs):
            return self._fail(node, step.stream, f"returned {len(chosen)} outputs, expected {len(step.outputs)}",
                              node.cost, ())
        bindings = dict(node.bindings)
        bindings.update(zip(step.outputs, chosen, strict=True))
        record = ConcreteStep("stream", step.stream, step.inputs, inputs, tuple(chosen), step.outputs, cost)
        child = self._node(TRANSITION, node, entry, node.seg + 1, node.state, node.state_digest, bindings,
                           node.cost + cost, node.depth + 1, lambda: f"{step.stream} = {canonical(chosen)[:60]}")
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

    def _new_transition(self, node: Node, n: int) -> Generator[Future[EvalResult], EvalResult, Node]:
        entry = node.entry
        assert entry is not None
        if entry.problem:
            return self._fail(node, "skeleton", entry.problem, node.cost, ())
        segment = entry.segments[node.seg]
        state, state_digest = node.state, node.state_digest
        bindings = node.bindings
        cost = node.cost
        records: list[ConcreteStep] = []
        copied = False
        for step in segment.steps:
            if isinstance(step, StreamStep):
                inputs = tuple(self._value(x, bindings) for x in step.inputs)
                if state_digest is None:
                    state_digest = digest(state)
                result = yield self.cache.request(step.stream, inputs, state, state_digest, n)
                if not result.ok or not result.outputs:
                    return self._fail(node, step.stream, result.reason or "no output", cost, tuple(records))
                out = result.outputs[0]
                if len(out) != len(step.outputs):
                    return self._fail(node, step.stream, f"returned {len(out)} outputs, expected {len(step.outputs)}",
                                      cost, tuple(records))
                if not copied:
                    bindings, copied = dict(bindings), True
                bindings.update(zip(step.outputs, out, strict=True))
                cost += result.cost
                records.append(ConcreteStep("stream", step.stream, step.inputs, inputs, tuple(out), step.outputs,
                                            result.cost))
            else:
                assert isinstance(step, ActionStep)
                args = tuple(self._value(x, bindings) for x in step.args)
                try:
                    state = self.model.apply_action(state, step.action, args)
                except Exception as exc:  # an inapplicable action ends this branch, with its reason
                    return self._fail(node, step.action, f"{type(exc).__name__}: {exc}", cost, tuple(records))
                state_digest = None
                records.append(ConcreteStep("action", step.action, step.args, args))
        if state_digest is None:
            state_digest = digest(state)
        last = node.seg == len(entry.segments) - 1
        if last:
            child = self._node(SUCCESS, node, entry, node.seg, state, state_digest, bindings, cost, node.depth,
                               lambda: f"plan, cost {cost:.3f}")
            child.reward = reward(entry.decisions, entry.decisions, cost, True, self.config.motion_scale)
        else:
            nxt = entry.segments[node.seg + 1].steps[0]
            child = self._node(DECISION, node, entry, node.seg + 1, state, state_digest, bindings, cost, node.depth,
                               lambda: str(nxt))
        child.records = tuple(records)
        if last:
            self._found(child)
        return child

    def _found(self, leaf: Node) -> None:
        entry = leaf.entry
        assert entry is not None
        entry.report.solved = True
        if self.best is not None and leaf.cost >= self.best.cost:
            return
        steps: list[ConcreteStep] = []
        node: Node | None = leaf
        while node is not None:
            steps[:0] = node.records
            node = node.parent
        self.best = ConcretePlan(entry.index, tuple(steps), leaf.cost)
        self.best_reward = leaf.reward
        self.best_over_time.append((self.elapsed(), leaf.cost))
        self.notify("on_improved", leaf.cost, self.best)

    # ---- one playout (the inner loop of Alg. 6) ---------------------------------------------------
    def _playout(self) -> Playout:
        path: list[Node] = []
        node = self.root
        notify = self.notify.active
        while True:
            node.visits += 1  # RECEIVE-VISIT (the state travels with the node)
            path.append(node)
            if notify:
                self.notify("on_visit", node.id, node.visits, node.value)
            if node.terminal:
                break
            if self._expand_test(node):
                node.pending += 1
                try:
                    child = yield from self._new_child(node)
                finally:
                    node.pending -= 1
            else:
                selected = self._select(node)
                if selected is None:  # every child is still being created by other playouts
                    for p in path:
                        p.visits -= 1
                    self.stalls += 1
                    return False
                child = selected
            node = child
        r = node.reward
        for p in path:  # backup of mean values (eq. 15): value = value_sum / visits
            p.value_sum += r
            if notify:
                self.notify("on_backup", p.id, p.visits, p.value)
        self.iterations += 1
        if notify:
            self.notify("on_iteration", self.iterations, self.stats())
        return True

    # ---- the loop ---------------------------------------------------------------------------------
    def _should_stop(self) -> str | None:
        if self.cancel is not None and self.cancel.is_set():
            return "cancelled"
        if self.config.stop == "first" and self.best is not None:
            return "first"
        if self.elapsed() >= self.config.budget_s:
            return "budget"
        if self.config.max_iterations is not None and self.iterations >= self.config.max_iterations:
            return "iterations"
        if self._skeletons_done and not self.entries:
            return "no skeletons"
        if self.nodes >= self.config.max_nodes:
            return "node limit"
        return None

    def _advance(self, playout: Playout, value: EvalResult | None, waiting: dict[Future[EvalResult], list[Playout]]) -> str:
        """Run ``playout`` until it waits on an unfinished future (registered in ``waiting``) or ends.
        Returns "waiting", "done" or "stalled"."""
        try:
            future = playout.send(value) if value is not None else next(playout)
            while future.done():
                future = playout.send(_result_of(future))
        except StopIteration as stop:
            return "done" if stop.value else "stalled"
        waiting.setdefault(future, []).append(playout)
        return "waiting"

    def run(self) -> SearchResult:
        try:
            return self._run()
        except EvaluatorUnavailable as exc:
            self.unavailable = str(exc)
            for future in self.cache.pending():
                future.cancel()
            return self._result("evaluator unavailable")

    def _run(self) -> SearchResult:
        waiting: dict[Future[EvalResult], list[Playout]] = {}
        active = 0  # playouts waiting on a future
        while True:
            why = self._should_stop()
            while why is None and active < self.in_flight:
                outcome = self._advance(self._playout(), None, waiting)
                if outcome == "waiting":
                    active += 1
                elif outcome == "stalled":
                    if not waiting:  # nothing in flight can unblock it: a bug, never spin on it
                        why = "no progress"
                    break  # wait for a creation in flight to finish before starting more
                why = self._should_stop()
            if why is not None:
                break
            if not waiting:
                continue
            timeout = min(CANCEL_POLL_S, max(0.0, self.config.budget_s - self.elapsed()))
            done, _ = wait(list(waiting), timeout=timeout, return_when=FIRST_COMPLETED)
            for future in done:
                for playout in waiting.pop(future):
                    active -= 1
                    if self._advance(playout, _result_of(future), waiting) == "waiting":
                        active += 1
        for future in waiting:
            future.cancel()
        for playouts in waiting.values():
            for playout in playouts:
                playout.close()
        return self._result(why)

    # ---- the answer -------------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        return {
            "iterations": self.iterations,
            "tree_nodes": self.nodes,
            "evaluations": self.cache.evaluations,
            "cache_hits": self.cache.hits,
            "skeletons_tried": len(self.entries),
            "stalls": self.stalls,
            "in_flight": self.in_flight,
            "elapsed_s": round(self.elapsed(), 6),
        }

    def _reports(self) -> list[SkeletonReport]:
        reports = []
        for child in self.root.children:
            entry = child.entry
            assert entry is not None
            entry.report.visits = child.visits
            entry.report.failures = sum(entry.failure_counts.values())
            if entry.failure_counts:
                stream = max(entry.failure_counts, key=lambda s: entry.failure_counts[s])
                reason = max((k for k in entry.reason_counts if k[0] == stream), key=lambda k: entry.reason_counts[k])
                entry.report.top_stream, entry.report.top_reason = stream, reason[1]
            reports.append(entry.report)
        return reports

    def _result(self, why: str) -> SearchResult:
        reports = self._reports()
        stats = self.stats()
        stats["stopped_by"] = why
        if self.unavailable:
            stats["unavailable"] = self.unavailable  # why the evaluator gave up (the job's warning says it)
        status = "cancelled" if why == "cancelled" else "succeeded" if self.best is not None else "failed"
        result = SearchResult(status=status, plan=self.best, cost=self.best.cost if self.best else None,
                              reward=self.best_reward, best_over_time=list(self.best_over_time), stats=stats,
                              skeletons=reports)
        if status == "cancelled":
            result.reason = "cancelled" + (" (the best plan so far is kept)" if self.best else "")
        elif status == "failed":
            result.reason = self._explain(why, reports)
        return result

    def _explain(self, why: str, reports: list[SkeletonReport]) -> str:
        if why == "evaluator unavailable":
            return f"stream evaluation stopped: {self.unavailable}"
        if not reports:
            return "no skeleton to search: the skeleton stage found no symbolic plan (check the goal and the PDDL)"
        limit = {"budget": f"within {self.config.budget_s:g} s", "iterations": f"in {self.iterations} playouts",
                 "node limit": f"before the tree reached max_nodes={self.config.max_nodes}"}.get(why, f"({why})")
        more = (" (all that were given: a larger k may offer other strategies)" if self._skeletons_done
                else " (more were available: a longer budget widens further)")
        deepest = max(reports, key=lambda r: (r.deepest / max(1, r.decisions), r.visits))
        line = (f"no concrete plan {limit}: tried {len(reports)} skeleton(s){more}; the deepest, skeleton "
                f"{deepest.index}, bound {deepest.deepest} of {deepest.decisions} decisions")
        if self.failures:
            (stream, reason), count = max(self.failures.items(), key=lambda kv: kv[1])
            line += f"; most failures at {stream}: {reason} ({count}x)"
        return line


def search(skeletons: Iterable[Skeleton], model: DomainModel, evaluator: StreamEvaluator, config: SearchConfig,
           *, observer: SearchObserver | None = None, cancel: threading.Event | None = None) -> SearchResult:
    """Bind ``skeletons`` (read lazily, cheapest first) to a concrete plan within ``config.budget_s``.

    ``observer`` may implement any subset of :class:`SearchObserver`; ``cancel`` stops the search within
    ``CANCEL_POLL_S`` (status ``cancelled``, best plan kept). The caller owns and closes ``evaluator``.
    Deterministic for one playout in flight and a fixed seed (up to where the time budget cuts it: use
    ``max_iterations`` for a time-independent run).
    """
    return Search(skeletons, model, evaluator, config, observer, cancel).run()
