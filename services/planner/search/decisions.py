"""NEW-CHILD at a decision node (Alg. 5): the next value of its free generator stream.

A discrete decision takes an untried choice of its whole output space, at random from a generator seeded
by the node's address (so the choice does not depend on what other playouts created first). A continuous
one asks its stream for ``voronoi_candidates`` samples and keeps the one farthest from its siblings'
decisions (Voronoi bias); a generator that ended gives a finite pool, each output taken once.
"""

from __future__ import annotations

import random
from collections.abc import Generator
from concurrent.futures import Future
from typing import Any

from ..evaluation import EvalResult
from ..skeleton import StreamStep
from .builder import Expander
from .cache import canonical, derive_seed
from .result import ConcreteStep
from .samples import instance_key
from .tree import TRANSITION, Node


class DecisionExpander(Expander):
    def new_child(self, node: Node, n: int) -> Generator[Future[EvalResult], EvalResult, Node | None]:
        """The ``n``-th child of decision ``node``; None when it would repeat a sibling (saturated)."""
        entry = node.entry
        assert entry is not None
        step = entry.segments[node.seg].steps[0]
        assert isinstance(step, StreamStep)
        inputs = tuple(self.view.value(x, node.bindings) for x in step.inputs)
        if self.view.kind(step.stream) == "discrete":
            choices = self.view.choices(node, step)
            tried = node.tried = node.tried or set()
            untried = [c for c in choices if canonical(c) not in tried]
            if not untried:
                return self.tree.fail(node, step.stream, node.reason or "no choices", node.cost, ())
            rng = random.Random(derive_seed(self.config.seed, "choice", entry.index, _path(node), n))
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
                    if not node.children:  # none at all (another node learnt it): a closed failure
                        reason = f"{step.stream} has no output"
                        return self.tree.fail(node, step.stream, reason, node.cost, ())
                    return None
                result = yield self.cache.request(step.stream, inputs, *where, n, samples)
                self.counts.learn(key, n * samples, result)
                if not result.ok or not result.outputs:
                    if result.exhausted and n > 0 and node.children:
                        node.saturated = True
                        return None
                    self.hints.learn(entry, step, result, inputs)
                    return self.tree.fail(node, step.stream, result.reason or "no output", node.cost, ())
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
            return self.tree.fail(
                node,
                step.stream,
                f"returned {len(chosen)} outputs, expected {len(step.outputs)}",
                node.cost,
                (),
            )
        bindings = dict(node.bindings)
        bindings.update(zip(step.outputs, chosen, strict=True))
        record = ConcreteStep("stream", step.stream, step.inputs, inputs, tuple(chosen), step.outputs, cost)
        child = self.tree.node(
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


def _path(node: Node) -> list[int]:
    """Child ranks from the root: a node's stable address, whatever the creation order elsewhere."""
    path: list[int] = []
    while node.parent is not None:
        path.append(node.rank)
        node = node.parent
    return path[::-1]
