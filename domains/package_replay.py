"""Replaying a domain package's plan file: do its actions, in order, take the initial state to the goal?

``replay(plan)`` applies each action to the concrete state (the problem's fluent facts with their values)
after checking its precondition there: fluent facts must hold in the state, static facts in the problem's
``:init``, derived predicates by their definition, and facts that a *test* stream certifies (``CFree``,
``Contained``...) by evaluating that test on the concrete values, in the world the plan was made in (the
package's ``make_world`` on the plan's values, the state of that moment for ``:fluents`` tests: the
evaluation a worker makes, domains/package_eval.py). Facts certified by generators (a pose, the
configuration of an IK solution) are taken from the plan: only the package knows how to re-derive them,
and its ``validate(plan)`` hook, when it has one, adds its own checks. The goal must hold at the end.
Problems come back as messages naming the action and the fact.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from typing import Any

from domains.package import DomainPackage, load
from domains.package_eval import PackageBackend, PackageWorld
from services.planner.evaluation import EvalRequest


def _key(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=repr)


class Replay:
    def __init__(self, plan: Mapping[str, Any]) -> None:
        from services.planner.generic_model import GenericModel
        from services.planner.skeletons import SymbolicTask

        scene = plan["scene"]
        self.plan = plan
        self.package: DomainPackage = load(scene["package"])
        self.task = SymbolicTask.from_texts(
            self.package.domain_text, self.package.stream_text, scene["problem"], name="replay"
        )
        self.values = {str(k).lower(): v for k, v in (scene.get("values") or {}).items()}
        self.model = GenericModel(self.task, self.values, {})
        self.world: PackageWorld = PackageBackend().build_world(
            {"package": scene["package"], "values": self.values}
        )  # make_world on the plan's values; a failure is a PackageError naming the package
        self.domain = self.task.domain
        self.derived = {a.name: a for a in self.domain.axioms}
        self.tests: dict[str, tuple[Any, tuple[str, ...]]] = {}  # predicate -> (stream, its certified atom)
        self.generated: set[str] = set()
        for s in self.task.streams:
            for atom in s.certified:
                if s.is_test:
                    self.tests[atom[0]] = (s, tuple(atom))
                else:  # a generator's, or a rule's over what generators certified (Conf from Kin)
                    self.generated.add(atom[0])
        self.static = {
            _key(self.model._concrete(a)) for a in self.task.problem.init if a[0] not in self.model.fluent
        }
        self.static_facts = [
            self.model._concrete(a) for a in self.task.problem.init if a[0] not in self.model.fluent
        ]

    # ---- the replay -----------------------------------------------------------------------------------
    def run(self) -> list[str]:
        problems: list[str] = []
        state = self.model.initial_state()
        for i, action in enumerate(self.plan.get("actions", [])):
            act = self.domain.actions.get(action["name"])
            if act is None:
                return [*problems, f"action {i} ({action['name']}): the domain has no such action"]
            try:
                args = [action["values"][v.lstrip("?")] for v, _ in act.params]
            except KeyError as exc:
                return [*problems, f"action {i} ({action['name']}): no value for parameter {exc.args[0]!r}"]
            env = {v: a for (v, _), a in zip(act.params, args, strict=True)}
            for why in self._violations(act.precondition, env, state):
                problems.append(
                    f"action {i} ({action['name']} {' '.join(action.get('symbols') or [])}): {why}"
                )
            state = self.model.apply_action(state, act.name, args)
        for why in self._violations(self.task.problem.goal, {}, state):
            problems.append(f"the goal does not hold at the end: {why}")
        hook = self.package.hook("validate")
        if hook is not None:
            problems += [str(p) for p in hook(dict(self.plan))]
        self.world.close()
        return problems

    def _violations(self, formula: Any, env: dict[str, Any], state: Mapping[str, Any]) -> list[str]:
        """The conjuncts of ``formula`` that are false (each as text), or [] when it holds."""
        if formula and formula[0] == "and":
            return [w for part in formula[1:] for w in self._violations(part, env, state)]
        return [] if self._holds(formula, env, state) else [self._text(formula, env)]

    def _text(self, formula: Any, env: Mapping[str, Any]) -> str:
        def show(x: Any) -> str:
            if isinstance(x, tuple):
                return "(" + " ".join(show(y) for y in x) + ")"
            if isinstance(x, str) and x.startswith("?") and x in env:
                return json.dumps(env[x], default=repr)
            return str(x)

        return f"{show(formula)} is false"

    # ---- truth of a formula on concrete values ---------------------------------------------------------
    def _holds(self, f: Any, env: dict[str, Any], state: Mapping[str, Any], depth: int = 0) -> bool:
        if depth > 50:
            raise ValueError("derived predicates nest too deeply (a cycle?)")
        head = f[0] if f else "and"
        if head == "and":
            return all(self._holds(p, env, state, depth) for p in f[1:])
        if head == "or":
            return any(self._holds(p, env, state, depth) for p in f[1:])
        if head == "not":
            return not self._holds(f[1], env, state, depth)
        if head == "imply":
            return not self._holds(f[1], env, state, depth) or self._holds(f[2], env, state, depth)
        if head == "=":
            return _key(self._term(f[1], env)) == _key(self._term(f[2], env))
        if head in ("exists", "forall"):
            from services.planner.pddl.model import variables as typed_variables

            variables = [v for v, _ in typed_variables(f[1])]
            bindings = list(self._bind(f[2], variables, env, state))
            if head == "exists":
                return any(self._holds(f[2], e, state, depth + 1) for e in bindings)
            return all(self._holds(f[2], e, state, depth + 1) for e in bindings)
        return self._atom(f, env, state, depth)

    def _term(self, t: str, env: Mapping[str, Any]) -> Any:
        return env[t] if t.startswith("?") else self.values.get(t, t)

    def _atom(self, atom: Any, env: dict[str, Any], state: Mapping[str, Any], depth: int) -> bool:
        pred = atom[0]
        if any(t.startswith("?") and t not in env for t in atom[1:]):
            return True  # a variable only a generator's fact could bind: taken from the plan
        fact = [pred, *(self._term(t, env) for t in atom[1:])]
        if pred in self.derived:
            ax = self.derived[pred]
            inner = {v: fact[i + 1] for i, (v, _) in enumerate(ax.params)}
            return self._holds(ax.body, inner, state, depth + 1)
        if pred in self.model.fluent:
            return _key(fact) in {_key(x) for x in state["facts"]}
        if pred in self.tests:
            return self._test(pred, fact[1:], state)
        if pred in self.generated:
            return True  # a generator's fact: the plan's values came from it
        return _key(fact) in self.static

    def _test(self, pred: str, args: list[Any], state: Mapping[str, Any]) -> bool:
        stream, certified = self.tests[pred]
        slot = {v: args[i] for i, v in enumerate(certified[1:])}
        inputs = tuple(slot.get(v) for v in stream.inputs)
        return self.world.evaluate(EvalRequest(stream.name, inputs, dict(state), seed=0)).ok

    def _bind(
        self, body: Any, variables: list[str], env: dict[str, Any], state: Mapping[str, Any]
    ) -> Iterator[dict[str, Any]]:
        """Bindings of ``variables`` that the fluent and static facts of ``body``'s positive atoms allow."""
        atoms = [
            a
            for a in _positive_atoms(body)
            if any(t in variables for t in a[1:])
            and (
                a[0] in self.model.fluent
                or (a[0] not in self.derived and a[0] not in self.tests and a[0] not in self.generated)
            )
        ]
        facts = list(state["facts"]) + self.static_facts

        def extend(i: int, e: dict[str, Any]) -> Iterator[dict[str, Any]]:
            if i == len(atoms):
                if all(v in e for v in variables):
                    yield e
                return
            atom = atoms[i]
            for fact in facts:
                if fact[0] != atom[0] or len(fact) != len(atom):
                    continue
                new = dict(e)
                ok = True
                for t, value in zip(atom[1:], fact[1:], strict=True):
                    if t.startswith("?"):
                        if t in new and _key(new[t]) != _key(value):
                            ok = False
                            break
                        new[t] = value
                    elif _key(self._term(t, env)) != _key(value):
                        ok = False
                        break
                if ok:
                    yield from extend(i + 1, new)

        yield from extend(0, dict(env))


def _positive_atoms(f: Any) -> list[Any]:
    if not isinstance(f, tuple) or not f:
        return []
    if f[0] == "and":
        return [a for p in f[1:] for a in _positive_atoms(p)]
    if f[0] in ("not", "or", "imply", "exists", "forall", "="):
        return []
    return [f]


def replay(plan: Mapping[str, Any]) -> list[str]:
    """Problems of a domain package's plan file ([] when it is valid)."""
    return Replay(plan).run()
