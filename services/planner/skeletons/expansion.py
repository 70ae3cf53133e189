"""Optimistic expansion (paper Alg. 1, OPTMS-EXPD), incremental by level, with a provenance record.

Level 0 is the original objects and initial facts. NEXT-LAYER fires, at once, every stream instance whose
``:domain`` holds in the facts of the previous level and that has not fired yet; each instance creates
one optimistic object per output and adds its ``:certified`` facts. Raising the level extends the same
expansion (no rebuild). Every optimistic object remembers the instance that produced it, and every
certified fact the first instance that certified it: retracing (eq. 10-11) reads the skeleton's stream
steps from this record instead of solving another planning problem.

Rules (``(:rule ...)``: streams without outputs that always hold) fire like streams; retracing never makes
them steps. For goals that may rest on a test stream's facts (:mod:`services.planner.pddl.certainty`),
the expansion also asserts ``etamp-sure-P`` for each fact of such a predicate that is certain.

``fresh_per_level=True`` is the paper's variant (eq. 8: ``#pose11a`` and ``#pose11b``): an instance fires
again at every level with new outputs. It multiplies plans that are equal up to renaming, so it is off by
default; the skeleton stage removes those duplicates either way. ``fresh_streams`` limits the refiring to
some streams (the skeleton producer turns it on for the continuous decision streams once the single-output
expansion is complete, so that a body may again take two poses in one region). ``dead`` names stream
instances (stream, inputs) known never to produce anything (a certain failure), or already evaluated
(a PDDLStream eager test, whose answer is in the problem's facts): they never fire. ``concrete_only``
names streams never assumed on optimistic inputs (PDDLStream's ``p_success=0``): only instances over
original objects fire.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from services.planner.checkpoint import never
from services.planner.pddl.certainty import dependencies, sure_predicate, uncertain_predicates
from services.planner.pddl.ground import Fact, FactIndex, match_conjunction
from services.planner.pddl.model import Domain, Problem, Stream
from services.planner.skeletons.costs import CostModel, CostSpec

OPT_PREFIX = "opt-"  # PDDL name prefix of optimistic objects (the planners' lexers dislike '#')


@dataclass(frozen=True)
class StreamInstance:
    stream: str
    inputs: tuple[str, ...]  # PDDL object names
    outputs: tuple[str, ...]  # PDDL names of the optimistic objects it produced
    certified: tuple[Fact, ...]
    level: int
    is_rule: bool = False  # a rule: holds whenever its domain does, never a skeleton step


def stem(var: str) -> str:
    """``?q2`` -> ``q``: the display stem of a stream output (placeholders become ``#q1``, ``#q2``...)."""
    s = re.sub(r"\d+$", "", var.lstrip("?")) or "o"
    return re.sub(r"[^a-z0-9_]", "_", s.lower())


@dataclass
class Expansion:
    domain: Domain
    streams: list[Stream]
    problem: Problem
    fresh_per_level: bool = False
    fresh_streams: frozenset[str] | None = None  # with fresh_per_level: which streams refire (None: all)
    dead: frozenset[tuple[str, tuple[str, ...]]] = frozenset()
    concrete_only: frozenset[str] = frozenset()
    cost_spec: CostSpec | None = None  # external functions, their values and optimistic values
    check: Callable[[], None] = never  # called per stream binding: a checkpoint stops a long level
    level: int = 0
    objects: dict[str, str] = field(default_factory=dict)  # name -> type
    facts: FactIndex = field(default_factory=FactIndex)
    instances: list[StreamInstance] = field(default_factory=list)
    producer: dict[str, StreamInstance] = field(default_factory=dict)  # optimistic object -> instance
    certifier: dict[Fact, StreamInstance] = field(default_factory=dict)  # certified fact -> first instance
    display: dict[str, str] = field(default_factory=dict)  # optimistic object -> stem
    uncertain: set[str] = field(default_factory=set)  # predicates a test may certify (certainty module)
    sure_predicates: set[str] = field(default_factory=set)  # those the goal depends on: etamp-sure-P facts
    sure: set[Fact] = field(default_factory=set)  # certain facts of sure_predicates (and rules' inputs)
    _tracked: set[str] = field(default_factory=set)
    costs: CostModel = field(init=False)
    _fired: set[tuple[Any, ...]] = field(default_factory=set)
    _counter: int = 0
    _rounds: int = 0

    def __post_init__(self) -> None:
        self.objects = {n: t for n, t in (*self.domain.constants, *self.problem.objects)}
        self.facts = FactIndex(self.problem.init)
        self._out_types = {s.name: tuple(self._output_type(s, o) for o in s.outputs) for s in self.streams}
        self._by_name = {s.name: s for s in self.streams}
        self.uncertain = uncertain_predicates(self.domain, self.streams)
        self.sure_predicates = self.uncertain & dependencies(self.domain, self.problem.goal)
        self._tracked = set(self.sure_predicates)  # and what rules deriving them depend on
        changed = True
        while changed:
            changed = False
            for s in self.streams:
                if s.is_rule and any(a[0] in self._tracked for a in s.certified):
                    for a in s.domain:
                        if a[0] in self.uncertain and a[0] not in self._tracked:
                            self._tracked.add(a[0])
                            changed = True
        for f in self.problem.init:
            if f[0] in self._tracked:
                self._add_sure(f)
        self.costs = CostModel(self.domain, self.problem, self.cost_spec, self.is_optimistic)

    def _output_type(self, stream: Stream, var: str) -> str:
        """The type of an output in a typed domain: the declared type of a certified predicate's slot."""
        if not self.domain.typed:
            return "object"
        for atom in stream.certified:
            pred = self.domain.predicates.get(atom[0])
            if pred is None:
                continue
            for arg, (_, typ) in zip(atom[1:], pred.params, strict=False):
                if arg == var and typ != "object":
                    return typ
        return "object"

    @property
    def optimistic(self) -> int:
        return len(self.producer)

    def next_layer(self) -> int:
        """Expand one level; returns how many stream instances fired (0: the expansion is complete)."""
        self.level += 1
        pending: list[tuple[Stream, tuple[str, ...]]] = []
        for s in self.streams:
            free = [v for v in s.inputs if not any(v in a[1:] for a in s.domain)]
            for env in match_conjunction(tuple(s.domain), self.facts):
                for full in self._complete(free, env):
                    self.check()
                    inputs = tuple(full[v] for v in s.inputs)
                    if (s.name, inputs) in self.dead:
                        continue
                    if s.name in self.concrete_only and any(x in self.producer for x in inputs):
                        continue
                    key = (s.name, inputs, self.level if self._refires(s) else 0)
                    if key not in self._fired:
                        self._fired.add(key)
                        pending.append((s, inputs))
        for s, inputs in pending:  # all at once: this layer only sees the previous one
            self._fire(s, inputs)
        return len(pending)

    def refresh(self, streams: frozenset[str] | None = None) -> int:
        """One level at which every instance of ``streams`` (None: all with outputs) that has fired fires
        again with new outputs; the next ``next_layer`` calls then build on them as usual. Returns how many
        instances fired."""
        self.level += 1
        self._rounds += 1
        pending = []
        for inst in list(self.instances):
            self.check()
            s = self._by_name[inst.stream]
            if not s.outputs or (streams is not None and s.name not in streams):
                continue
            key = (s.name, inst.inputs, "round", self._rounds)
            if key not in self._fired:
                self._fired.add(key)
                pending.append((s, inst.inputs))
        for s, inputs in pending:
            self._fire(s, inputs)
        return len(pending)

    def _refires(self, s: Stream) -> bool:
        return (
            self.fresh_per_level
            and bool(s.outputs)
            and (self.fresh_streams is None or s.name in self.fresh_streams)
        )

    def _complete(self, free: list[str], env: dict[str, str]) -> Iterator[dict[str, str]]:
        if not free:
            yield env
            return
        for o in self.objects:
            yield from self._complete(free[1:], {**env, free[0]: o})

    def _fire(self, s: Stream, inputs: tuple[str, ...]) -> None:
        env = dict(zip(s.inputs, inputs, strict=True))
        outs = []
        for var, typ in zip(s.outputs, self._out_types[s.name], strict=True):
            self._counter += 1
            name = f"{OPT_PREFIX}{self._counter}"
            env[var] = name
            self.objects[name] = typ
            self.display[name] = stem(var)
            outs.append(name)
        certified = tuple((a[0], *(env.get(t, t) for t in a[1:])) for a in s.certified)
        inst = StreamInstance(s.name, inputs, tuple(outs), certified, self.level, s.is_rule)
        self.instances.append(inst)
        for o in outs:
            self.producer[o] = inst
        for f in certified:
            if self.facts.add(f):
                self.certifier[f] = inst
            if f[0] in self._tracked and f not in self.sure and self._certain(s, inst, env, f):
                self._add_sure(f)

    def _certain(self, s: Stream, inst: StreamInstance, env: dict[str, str], fact: Fact) -> bool:
        """Is ``fact`` certain once ``inst`` ran? A generator's facts about its outputs are; a rule's are when
        its domain's are; a test's are not."""
        if s.is_rule:
            domain = [(a[0], *(env.get(t, t) for t in a[1:])) for a in s.domain]
            return all(d[0] not in self.uncertain or d in self.sure for d in domain)
        return any(o in fact[1:] for o in inst.outputs)

    def _add_sure(self, fact: Fact) -> None:
        self.sure.add(fact)
        if fact[0] in self.sure_predicates:
            self.facts.add((sure_predicate(fact[0]), *fact[1:]))

    def is_optimistic(self, name: str) -> bool:
        return name in self.producer
