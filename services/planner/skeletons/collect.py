"""From action plans to distinct skeletons: drop extensions, equivalents and loops, retrace, drop duplicates.

A plan that extends a cheaper plan already seen acts after the goal holds; a plan equal to one seen up to
the order of independent steps and the renaming of interchangeable optimistic objects is the same skeleton
(:mod:`.equivalence`, recognised before retracing); a plan that revisits a symbolic state is a costlier copy
of a loop-free one; two plans equal up to a renaming of optimistic objects retrace to the same canonical
skeleton. What survives is retraced (eq. 10-11) into a :class:`Skeleton`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from services.planner.pddl.ground import Relaxed
from services.planner.pddl.model import Domain
from services.planner.skeleton import Skeleton, Step
from services.planner.skeletons.equivalence import PlanKeys
from services.planner.skeletons.expansion import Expansion
from services.planner.skeletons.loops import is_loopless
from services.planner.skeletons.retrace import skeleton_of
from services.planner.skeletons.topk import ActionPlan


@dataclass
class Collector:
    """Remembers what it has seen: ``add`` returns only skeletons that are new to it."""

    domain: Domain
    merge_equivalent: bool = True  # plans equal up to independent order and renaming count once
    seen: set[tuple[Step, ...]] = field(default_factory=set)
    plans_seen: set[tuple[tuple[str, tuple[str, ...]], ...]] = field(default_factory=set)
    counts: dict[str, int] = field(
        default_factory=lambda: {"plans": 0, "duplicates": 0, "extensions": 0, "equivalent": 0, "loops": 0}
    )
    keys_seen: set[tuple[object, ...]] = field(default_factory=set)
    _keys: PlanKeys | None = None

    def add(self, plans: list[ActionPlan], exp: Expansion) -> list[Skeleton]:
        objs = Relaxed(self.domain, exp.objects)
        if self._keys is None and self.merge_equivalent:
            self._keys = PlanKeys(self.domain, exp.streams)
        new: list[Skeleton] = []
        for plan in plans:
            self.counts["plans"] += 1
            if plan.actions in self.plans_seen:
                self.counts["duplicates"] += 1
                continue
            self.plans_seen.add(plan.actions)
            if any(plan.actions[:i] in self.plans_seen for i in range(1, len(plan.actions))):
                self.counts["extensions"] += (
                    1  # a cheaper plan is a prefix: the rest acts after the goal holds
                )
                continue
            key = None
            if self._keys is not None:
                key, ordered = self._keys.key(plan, exp)
                if key in self.keys_seen:
                    self.counts["equivalent"] += 1
                    continue
            if not is_loopless(plan, self.domain, exp.facts.order, objs):
                self.counts["loops"] += 1
                continue
            if key is not None:
                self.keys_seen.add(key)
                plan = ordered  # retrace the class's normal form: the same skeleton whichever plan came first
            sk = skeleton_of(plan, exp, self.domain, exp.level)
            if sk.steps in self.seen:
                self.counts["duplicates"] += 1
                continue
            self.seen.add(sk.steps)
            new.append(sk)
        return new

    def forget_plans(self) -> None:
        """Raw plans name optimistic objects of one expansion: forget them when the expansion is rebuilt."""
        self.plans_seen.clear()
