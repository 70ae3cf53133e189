"""What failed evaluations teach the search: stream instances that can never succeed, and hints naming
what blocks an action, which turn into directed requests to the skeleton source.

A certain failure over original objects kills every skeleton with that stream instance (the source is
told, so it plans no more of them). Blockers a stream names, or the unmoved objects of a test that keeps
failing (see :mod:`.blocking_tests`), are evidence that moving them first would free the blocked action:
each observation is an alternative, the smallest ones make the hint (see :mod:`..skeletons.hints`), and
a hint that changed asks the source for skeletons that follow it (at most ``MAX_DIRECTED`` per search).
Pending skeletons are then taken in order of the evidence in their favour.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..evaluation import EvalResult
from ..skeleton import ActionStep, Skeleton, StreamStep, is_optimistic
from ..skeletons.hints import Hint, minimal, score, touched_by
from .blocking_tests import FailingTests, action_after
from .source import SkeletonSource
from .tree import SkeletonEntry

MAX_DIRECTED = 16  # failure-directed requests per search (each one plans under the hints so far)
HintKey = tuple[str, tuple[tuple[int, str], ...]]  # (blocked action, its fixed (position, object) arguments)
Instance = tuple[str, tuple[str, ...]]  # (stream, its inputs as the skeleton names them)


class FailureHints:
    def __init__(
        self,
        directed: bool,
        source: SkeletonSource,
        kind: Callable[[str], Any],
        ask: Callable[..., None],
        on_dead: Callable[[], None],
    ) -> None:
        self.directed = directed  # learn hints and ask for skeletons under them (SearchConfig.directed)
        self.source = source
        self.kind = kind  # a stream's decision kind
        self.ask = ask  # a request to the skeleton source: (kind, *args)
        self.on_dead = on_dead  # a stream instance died: the search drops the skeletons that use it
        self.dead_instances: dict[Instance, str] = {}
        self.hints: dict[
            HintKey, tuple[Hint, int]
        ] = {}  # (action, fixed) -> (hint with all blockers, failures)
        self._alternatives: dict[
            HintKey, set[frozenset[str]]
        ] = {}  # hint key -> sets seen to free the action
        self._sites: dict[tuple[int, StreamStep], tuple[HintKey, frozenset[str]] | None] = {}
        self._blocker_names: set[str] = set()  # every object a failure was blocked by
        self._test_evidence = FailingTests()  # failing tests whose unmoved objects may be blockers
        self.directed_requests = 0

    def dead_reason(self, skeleton: Skeleton) -> str | None:
        """Why ``skeleton`` can never succeed (it uses a dead stream instance), else None."""
        for step in skeleton.streams:
            reason = self.dead_instances.get((step.stream, step.inputs))
            if reason is not None:
                return f"{step} can never succeed: {reason}"
        return None

    def pick(self, pending: list[tuple[int, Skeleton]]) -> int:
        """Which of the ``pending`` (arrival, skeleton) to admit: the most failure evidence in its favour,
        earliest first."""
        if not self.hints:
            return 0
        weighted = list(self.hints.values())
        scores = [score(sk, weighted, self.source.touch) for _, sk in pending]
        return max(range(len(pending)), key=lambda i: (scores[i], -pending[i][0]))

    def learn(
        self, entry: SkeletonEntry, step: StreamStep, result: EvalResult, inputs: tuple[Any, ...]
    ) -> None:
        """A certain failure over original objects kills every skeleton with that stream instance; named
        blockers become a hint for skeletons that move them first."""
        if result.certain and not any(is_optimistic(x) for x in step.inputs):
            self._kill((step.stream, step.inputs), result.reason or "no output exists")
        if result.blockers and self.directed:
            self.hint(entry, step, result.blockers)
        elif not step.outputs and self.directed:
            self._test_hint(entry, step, inputs)

    def _test_hint(self, entry: SkeletonEntry, step: StreamStep, inputs: tuple[Any, ...]) -> None:
        """A test that keeps failing against objects that have not moved names them (see .blocking_tests)."""
        action = action_after([s for seg in entry.segments for s in seg.steps], step)
        if action is None:
            return
        unmoved = FailingTests.unmoved(step, action)
        site = self._site_of(entry, action)
        if unmoved and self._test_evidence.add((site[0], unmoved), inputs):
            self.hint(entry, step, list(unmoved), site=site)

    def _kill(self, instance: Instance, reason: str) -> None:
        if instance in self.dead_instances:
            return
        self.dead_instances[instance] = reason
        self.on_dead()
        self.ask("dead", instance[0], instance[1], reason)

    def hint(
        self,
        entry: SkeletonEntry,
        step: StreamStep,
        blockers: list[str] | None,
        site: tuple[HintKey, frozenset[str]] | None = None,
    ) -> None:
        """Evidence about the action ``step`` serves: touching ``blockers`` (as well as what the skeleton
        touched before the step) would free it; ``None``: the step worked with just what was touched before.
        Each observation is an alternative; the smallest ones make the hint. Only a step pinned down by the
        original objects and discrete choices is evidence about the skeleton: IK of body1 at its initial
        pose, not IK of body3 at a sampled placement (another sample may be free); ``site``: the blocked
        action's, given (a test's unmoved objects are evidence whatever was sampled)."""
        site = site or self._hint_site(entry, step)
        if site is None:
            return
        key, touched = site
        if blockers is None:
            if key not in self.hints:
                return
            named: set[str] = set()
        else:
            objects = getattr(self.source, "objects", None)
            named = {b for b in blockers if objects is None or b in objects} - {a for _, a in key[1]}
            self._blocker_names |= named
        before = touched & self._blocker_names  # what was moved out of the way (not the robot's own moves)
        if blockers is not None and not named - before:
            return
        alternative = frozenset(before | named)
        seen = self._alternatives.setdefault(key, set())
        if alternative in seen:
            return
        seen.add(alternative)
        old, weight = self.hints.get(key, (None, 0))
        hint = Hint(key[0], key[1], minimal(seen))
        self.hints[key] = (hint, weight + 1)
        if old is None and frozenset() in hint.alternatives:
            return  # nothing was ever in the way
        if (old is None or hint.alternatives != old.alternatives) and self.directed_requests < MAX_DIRECTED:
            self.directed_requests += 1  # also when it became free: the source must forget what it asked
            self.ask("directed", [hint])

    def _hint_site(self, entry: SkeletonEntry, step: StreamStep) -> tuple[HintKey, frozenset[str]] | None:
        """(hint key, the original objects the skeleton touched before ``step``), cached per skeleton step."""
        cache_key = (entry.index, step)
        if cache_key not in self._sites:
            action = self._blocked_action(entry, step)
            self._sites[cache_key] = None if action is None else self._site_of(entry, action)
        return self._sites[cache_key]

    def _site_of(self, entry: SkeletonEntry, action: ActionStep) -> tuple[HintKey, frozenset[str]]:
        """(the hint key of ``action``, the original objects the skeleton touched before it)."""
        fixed = tuple((i, a) for i, a in enumerate(action.args) if not is_optimistic(a))
        before: set[str] = set()
        for s in entry.skeleton.actions:
            if s is action or s == action:
                break
            before |= touched_by(s, self.source.touch)
        return (action.action, fixed), frozenset(before - {a for _, a in fixed})

    def _blocked_action(self, entry: SkeletonEntry, step: StreamStep) -> ActionStep | None:
        """The action the failed stream was for: the first to use its outputs and every original object among
        its inputs; None when an input is a continuous decision (the failure is about that sample)."""
        steps = [s for seg in entry.segments for s in seg.steps]
        if step not in steps:
            return None
        producer = {o: s for s in steps if isinstance(s, StreamStep) for o in s.outputs}
        for x in step.inputs:
            if is_optimistic(x) and (x not in producer or self.kind(producer[x].stream) != "discrete"):
                return None
        originals = {x for x in step.inputs if not is_optimistic(x)}
        outputs = set(step.outputs)
        for s in steps[steps.index(step) + 1 :]:
            if (
                isinstance(s, ActionStep)
                and (outputs & set(s.args) or not outputs)
                and originals <= set(s.args)
            ):
                return s
        return None
