"""Failure-directed skeletons: "move these obstacles before that step", as a hard constraint for the
top-k planner and as a score for skeletons already found.

A stream failure may name its blockers (IK of body1 blocked by body2 and body3). That is evidence for the
skeletons that *touch* the blockers before the blocked step: an action touches an object when the object
is one of its arguments and appears in one of its effects (``pick body2`` deletes ``AtPose body2 ...``;
``move_holding`` carries body2 but changes only the robot's facts, so it does not). A :class:`Hint` names
the blocked action (its schema and the original objects among its arguments) and its alternatives: one
set of blockers per discrete choice the failures were seen with (the top grasp turned one way is blocked
by the bodies on the flanks, turned the other way by those in front and behind): touching every blocker
of one alternative frees the action.

``constrained(domain, hints, objects, init)`` is a copy of the domain whose plans obey every hint: each
action records what it touched in ``etamp-touched``, and the blocked action may only apply once every
blocker has been touched; where blockers together are the arguments of a fluent fact of the initial state
(a collision test that failed against block ``b`` at its initial pose ``p1`` names both), that fact must no
longer hold either: picking ``b`` and putting it back on ``p1`` touches both and frees nothing. Its plans
are plans of the original domain (the added facts only restrict), so the skeletons they retrace to are
ordinary skeletons of the task.

A ``weak`` hint asks for less: the last step of its name taken freed (the earlier ones as they come). A hint
names its blocked step by the original objects among its arguments, so it blocks every step of that name:
"move b before place(a)", learnt where ``a`` goes onto the table, also blocks placing ``a`` on the stove.
Two such hints can be at odds ("move a before place(b)" as well, with one hand: b would be held until a is
picked), while the plan they point to (a to the stove, b away, a to the table) obeys the newest strictly and
the older weakly. The latest such step sets or clears a flag (conditional effects) that the goal needs.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from services.planner.pddl.certainty import fluent_predicates
from services.planner.pddl.model import Action, Axiom, Domain, Formula, Predicate
from services.planner.pddl.writer import GOAL_MAYBE, GOAL_REACHED
from services.planner.skeleton import ActionStep, Skeleton, is_optimistic

TOUCHED = "etamp-touched"
FREED = "etamp-freed"  # FREED-k: the k-th weak hint's step was taken freed


@dataclass(frozen=True)
class Hint:
    action: str  # the blocked action's schema
    fixed: tuple[tuple[int, str], ...]  # (argument position, original object) that identify it
    alternatives: frozenset[frozenset[str]]  # touch every blocker of one of these sets first

    @property
    def blockers(self) -> frozenset[str]:
        return frozenset().union(*self.alternatives) if self.alternatives else frozenset()

    def matches(self, step: ActionStep) -> bool:
        return step.action == self.action and all(
            i < len(step.args) and step.args[i] == obj for i, obj in self.fixed
        )

    def freed_by(self, touched: set[str]) -> bool:
        return any(alt <= touched for alt in self.alternatives)

    def __str__(self) -> str:
        args = ", ".join(obj for _, obj in self.fixed)
        alts = " or ".join(", ".join(sorted(a)) for a in sorted(self.alternatives, key=sorted))
        return f"move {alts} before {self.action}({args})"


def minimal(alternatives: Iterable[Iterable[str]]) -> frozenset[frozenset[str]]:
    """Drop alternatives that contain another (touching the smaller set is enough). An empty alternative
    means the action was seen to work with nothing touched first: the hint then asks for nothing."""
    alts = {frozenset(a) for a in alternatives}
    return frozenset(a for a in alts if not any(b < a for b in alts))


def _effect_terms(effect: Formula | str) -> set[str]:
    out: set[str] = set()
    if not isinstance(effect, tuple) or not effect:
        return out
    head = effect[0]
    if head == "and":
        for e in effect[1:]:
            out |= _effect_terms(e)
    elif head == "not":
        out |= _effect_terms(effect[1])
    elif head in ("forall", "when"):
        out |= _effect_terms(effect[2])
    elif head in ("increase", "decrease", "assign", "scale-up", "scale-down"):
        return out
    else:
        out |= {t for t in effect[1:] if isinstance(t, str) and t.startswith("?")}
    return out


def touch_positions(domain: Domain) -> dict[str, tuple[int, ...]]:
    """Per action, the argument positions whose objects the action changes (they occur in an effect)."""
    out = {}
    for act in domain.actions.values():
        terms = _effect_terms(act.effect)
        out[act.name] = tuple(i for i, (v, _) in enumerate(act.params) if v in terms)
    return out


def touched_by(step: ActionStep, touch: dict[str, tuple[int, ...]]) -> set[str]:
    return {
        step.args[i]
        for i in touch.get(step.action, ())
        if i < len(step.args) and not is_optimistic(step.args[i])
    }


def satisfied(skeleton: Skeleton, hint: Hint, touch: dict[str, tuple[int, ...]]) -> bool:
    """Does the skeleton touch every blocker before its first action that the hint blocks (if it has one)?"""
    done: set[str] = set()
    for step in skeleton.actions:
        if hint.matches(step):
            return hint.freed_by(done)
        done |= touched_by(step, touch)
    return False


def score(skeleton: Skeleton, hints: Iterable[tuple[Hint, int]], touch: dict[str, tuple[int, ...]]) -> int:
    """Evidence in favour of a skeleton: the weights of the hints it satisfies."""
    return sum(weight for hint, weight in hints if satisfied(skeleton, hint, touch))


def merge(hints: Sequence[Hint]) -> list[Hint]:
    """One hint per blocked action: the later hint of an action replaces the earlier (it has seen more)."""
    by_key: dict[tuple[Any, ...], Hint] = {}
    for h in hints:
        by_key[(h.action, h.fixed)] = h
    return list(by_key.values())


def constrained(
    domain: Domain,
    hints: Sequence[Hint],
    objects: dict[str, str],
    init: Iterable[tuple[str, ...]] = (),
    weak: Sequence[Hint] = (),
) -> tuple[Domain, set[str]]:
    """A copy of ``domain`` whose plans obey every hint; returns it and the objects it made constants.
    ``init``: the problem's initial facts (the fluent ones among a blocker set's objects must be gone).
    ``weak``: hints whose last blocked step must be taken freed before the goal holds (the goal of the
    planners must then add :func:`weak_goal`; ``domain`` comes from
    :func:`~services.planner.pddl.writer.stop_at_goal`, whose goal guard gets it too)."""
    touch = touch_positions(domain)
    fluent = fluent_predicates(domain)
    initial = [f for f in init if f[0] in fluent and len(f) > 1]
    hints, weak = merge(hints), merge(weak)
    names = {obj for h in hints for _, obj in h.fixed} | {b for h in (*hints, *weak) for b in h.blockers}
    consts = dict(domain.constants)
    added = {n for n in names if n not in consts and n in objects}
    for n in sorted(added):
        consts[n] = objects[n]
    actions: dict[str, Action] = {}
    for name, act in domain.actions.items():
        marks: tuple[Formula, ...] = tuple((TOUCHED, act.params[i][0]) for i in touch.get(name, ()))
        for flag, h in zip(_flags(weak), weak, strict=True):
            if h.action == name:  # the flag: the latest such step was taken freed
                same = tuple(("=", act.params[i][0], obj) for i, obj in h.fixed if i < len(act.params))
                freed = ("or", *_freed(h, initial))
                marks += (
                    ("when", ("and", *same, freed), (flag,)),
                    ("when", ("and", *same, ("not", freed)), ("not", (flag,))),
                )
        effect = ("and", act.effect, *marks) if marks else act.effect
        pre = act.precondition
        for h in hints:
            if h.action != name:
                continue
            escape = tuple(("not", ("=", act.params[i][0], obj)) for i, obj in h.fixed if i < len(act.params))
            pre = ("and", pre, ("or", *escape, *_freed(h, initial)))
        actions[name] = Action(act.name, act.params, pre, effect)
    preds = {**domain.predicates, TOUCHED: Predicate(TOUCHED, (("?o", "object"),))}
    preds.update({flag: Predicate(flag, ()) for flag in _flags(weak)})
    axioms = domain.axioms
    if weak:  # the goal holds (for certain or optimistically) only once every weak hint was freed
        freed = weak_goal(weak)
        guards = (GOAL_REACHED, GOAL_MAYBE)
        axioms = tuple(
            Axiom(ax.name, ax.params, ("and", ax.body, freed)) if ax.name in guards else ax for ax in axioms
        )
    return (
        replace(domain, constants=tuple(consts.items()), predicates=preds, actions=actions, axioms=axioms),
        added,
    )


def weak_goal(weak: Sequence[Hint]) -> Formula:
    """What the planners' goal adds for ``weak`` hints (:func:`constrained`): each one's last step freed."""
    return ("and", *((flag,) for flag in _flags(merge(weak))))


def _flags(weak: Sequence[Hint]) -> list[str]:
    return [f"{FREED}-{k}" for k in range(len(weak))]


def _freed(hint: Hint, initial: Sequence[tuple[str, ...]]) -> tuple[Formula, ...]:
    """One condition per alternative of ``hint``: its blockers touched and their initial facts gone."""
    return tuple(
        (
            "and",
            *((TOUCHED, b) for b in sorted(alt)),
            *(("not", f) for f in initial if set(f[1:]) <= alt),
        )
        for alt in sorted(hint.alternatives, key=sorted)
    )
