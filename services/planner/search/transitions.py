"""NEW-CHILD at a transition node (Alg. 5): its segment's streams and actions, run in order.

Each stream takes the sample :mod:`.samples` says (a new one where it may still vary, never a test twice);
each action first has the stream results it reuses from another world verified again, then changes the
state. A failure ends the branch in a failure leaf (and teaches :mod:`.failure_hints`); a child whose
streams took nothing new would repeat a sibling, so none is made and the node is saturated. The child is
the next decision, or a success leaf at the skeleton's end.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from concurrent.futures import Future
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple

from ..evaluation import EvalResult
from ..skeleton import ActionStep, StreamStep
from .builder import Expander
from .cache import digest
from .result import ConcreteStep
from .reward import reward
from .samples import Draws, instance_key, next_sample
from .tree import DECISION, SUCCESS, Node, SkeletonEntry

Steps = Generator[Future[EvalResult], EvalResult, "Ended | None"]


class Ended(NamedTuple):
    """A segment that ended before its last step: in this failure leaf, or None (saturated)."""

    child: Node | None


@dataclass
class _Walk:
    """The child being built, step by step: the state reached and what its steps bound."""

    state: Any
    state_digest: str | None  # None: the state changed since it was last digested
    bindings: dict[str, Any]
    origins: dict[str, Any]  # placeholder -> where its stream ran (see Node.origins)
    cost: float
    records: list[ConcreteStep] = field(default_factory=list)
    copied: bool = False  # bindings and origins are the child's own (the parent's are shared until then)
    varied: bool = False  # did a stream take a sample no sibling took? If not, this child repeats one

    def own(self) -> None:
        """Copy on first write: the child's bindings and origins become its own."""
        if not self.copied:
            self.bindings, self.origins, self.copied = dict(self.bindings), dict(self.origins), True


class TransitionExpander(Expander):
    @cached_property
    def _action_cost(self) -> Callable[[str, tuple[Any, ...]], float] | None:
        """Action costs on concrete values (a domain package's total-cost); the families price motions
        instead."""
        return getattr(self.model, "action_cost", None)

    def new_child(self, node: Node, n: int) -> Generator[Future[EvalResult], EvalResult, Node | None]:
        """The next child of transition ``node``; None when it would repeat a sibling (saturated)."""
        entry = node.entry
        assert entry is not None
        if entry.problem:
            return self.tree.fail(node, "skeleton", entry.problem, node.cost, ())
        segment = entry.segments[node.seg]
        walk = _Walk(node.state, node.state_digest, node.bindings, node.origins, node.cost)
        draws = node.draws = node.draws or Draws()
        for step in segment.steps:
            if walk.state_digest is None:
                walk.state_digest = digest(walk.state)
            if isinstance(step, StreamStep):
                ended = yield from self._stream(node, entry, step, walk, walk.state_digest, draws)
            else:
                assert isinstance(step, ActionStep)
                ended = yield from self._action(node, entry, step, walk, walk.state_digest)
            if ended is not None:
                return ended.child
        if segment.streams and not walk.varied:
            node.saturated = True
            return None
        return self._child(node, entry, walk)

    def _stream(
        self, node: Node, entry: SkeletonEntry, step: StreamStep, walk: _Walk, state_digest: str, draws: Draws
    ) -> Steps:
        """One stream of the segment: its sample bound on ``walk``, or the branch ended (see Ended)."""
        inputs = tuple(self.view.value(x, walk.bindings) for x in step.inputs)
        where = self.worlds.where(step.stream, walk.state, state_digest)
        key = instance_key(step.stream, inputs, where[1])
        result, fresh = yield from next_sample(self.cache, self.counts, draws, key, step, inputs, where)
        walk.varied = walk.varied or fresh
        if not result.ok or not result.outputs:
            if not walk.varied:
                node.saturated = True
                # a child would repeat this known failure; with no child yet it is the one child (a
                # saturated node without children would close with nothing to walk to, and its parent's
                # widening, which counts walks, would never grow: the search spun)
                if node.children:
                    return Ended(None)
            self.hints.learn(entry, step, result, inputs)
            reason = result.reason or "no output"
            return Ended(self.tree.fail(node, step.stream, reason, walk.cost, tuple(walk.records)))
        out = result.outputs[0]
        if len(out) != len(step.outputs):
            reason = f"returned {len(out)} outputs, expected {len(step.outputs)}"
            return Ended(self.tree.fail(node, step.stream, reason, walk.cost, tuple(walk.records)))
        if self.hints.hints:
            self.hints.hint(entry, step, None)
        walk.own()
        walk.bindings.update(zip(step.outputs, out, strict=True))
        world = self.worlds.world_key(step.stream, walk.state, state_digest)
        walk.origins.update(dict.fromkeys(step.outputs, (step, inputs, world)))
        walk.cost += result.cost
        walk.records.append(
            ConcreteStep("stream", step.stream, step.inputs, inputs, tuple(out), step.outputs, result.cost)
        )
        return None

    def _action(
        self, node: Node, entry: SkeletonEntry, step: ActionStep, walk: _Walk, state_digest: str
    ) -> Steps:
        """One action: what it reuses from another world verified again, then the state it leads to."""
        for ostep, oinputs, world in self.worlds.reused(step, walk.origins, walk.state, state_digest):
            outs = tuple(walk.bindings[o] for o in ostep.outputs)
            where = self.worlds.where(ostep.stream, walk.state, state_digest)
            result = yield self.cache.request(ostep.stream, oinputs, *where, 0, verify=outs)
            if not result.ok:
                if result.blockers and self.config.directed:
                    self.hints.hint(entry, ostep, result.blockers)
                why = f"reused in a changed world: {result.reason or 'no longer valid'}"
                return Ended(self.tree.fail(node, ostep.stream, why, walk.cost, tuple(walk.records)))
            walk.own()
            walk.origins.update(dict.fromkeys(ostep.outputs, (ostep, oinputs, world)))
        args = tuple(self.view.value(x, walk.bindings) for x in step.args)
        try:
            walk.state = self.model.apply_action(walk.state, step.action, args)
            step_cost = self._action_cost(step.action, args) if self._action_cost else 0.0
        except Exception as exc:  # an inapplicable action ends this branch, with its reason
            reason = f"{type(exc).__name__}: {exc}"
            return Ended(self.tree.fail(node, step.action, reason, walk.cost, tuple(walk.records)))
        walk.state_digest = None
        walk.cost += step_cost
        walk.records.append(ConcreteStep("action", step.action, step.args, args, cost=step_cost))
        return None

    def _child(self, node: Node, entry: SkeletonEntry, walk: _Walk) -> Node:
        """The segment's child: the next decision, or a success leaf after the skeleton's last segment."""
        state_digest = walk.state_digest if walk.state_digest is not None else digest(walk.state)
        cost = walk.cost
        if node.seg == len(entry.segments) - 1:
            child = self.tree.node(
                SUCCESS,
                parent=node,
                entry=entry,
                seg=node.seg,
                state=walk.state,
                state_digest=state_digest,
                bindings=walk.bindings,
                cost=cost,
                depth=node.depth,
                label=lambda: f"plan, cost {cost:.3f}",
            )
            child.reward = reward(entry.decisions, entry.decisions, cost, True, self.config.motion_scale)
        else:
            nxt = entry.segments[node.seg + 1].steps[0]
            child = self.tree.node(
                DECISION,
                parent=node,
                entry=entry,
                seg=node.seg + 1,
                state=walk.state,
                state_digest=state_digest,
                bindings=walk.bindings,
                cost=cost,
                depth=node.depth,
                label=lambda: str(nxt),
            )
        child.records = tuple(walk.records)
        child.origins = walk.origins
        return child
