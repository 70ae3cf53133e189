"""PDDLStream's eager tests: evaluated before planning on the concrete inputs of the problem.

A test stream that a domain package's ``STREAM_INFO`` marks ``eager=True`` is evaluated here, once, on
every input its ``:domain`` allows in the problem's ``:init`` (original objects only). What it certifies
there becomes a fact of the problem; every instance evaluated is *settled*: the optimistic expansion never
fires it again, so a test that refused its inputs is not assumed for them either, and one that held is no
step of any skeleton (the fact is simply there, as in PDDLStream, whose eager streams add facts before
each search).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from services.planner.evaluation import EvalRequest


def evaluate_eager(task: Any, world: Any, streams: Sequence[str], values: dict[str, Any]) -> None:
    """Evaluate ``streams`` (eager tests) of ``task`` in ``world`` (a PackageWorld) on their concrete
    inputs; adds the facts they certify to ``task.problem.init`` and the instances to ``task.settled``."""
    from services.planner.generic_model import GenericModel
    from services.planner.pddl.ground import FactIndex, match_conjunction

    facts = FactIndex(task.problem.init)
    objects = [name for name, _ in (*task.domain.constants, *task.problem.objects)]
    by_name = {s.name: s for s in task.streams}
    state = GenericModel(task, values, {}).initial_state()
    settled: set[tuple[str, tuple[str, ...]]] = set()
    added: list[tuple[str, ...]] = []
    for name in streams:
        stream = by_name[name]
        free = [v for v in stream.inputs if not any(v in atom[1:] for atom in stream.domain)]
        for env in match_conjunction(tuple(stream.domain), facts):
            for full in _complete(free, dict(env), objects):
                inputs = tuple(full[v] for v in stream.inputs)
                if (name, inputs) in settled:
                    continue
                settled.add((name, inputs))
                request = EvalRequest(name, tuple(values.get(x, x) for x in inputs), state, seed=0)
                if world.evaluate(request).ok:
                    added += [(a[0], *(full.get(t, t) for t in a[1:])) for a in stream.certified]
    known = set(task.problem.init)
    task.problem.init = (*task.problem.init, *(f for f in dict.fromkeys(added) if f not in known))
    task.settled = frozenset(settled) | task.settled


def _complete(free: list[str], env: dict[str, str], objects: list[str]) -> Iterator[dict[str, str]]:
    if not free:
        yield env
        return
    for obj in objects:
        yield from _complete(free[1:], {**env, free[0]: obj}, objects)
