"""The toy family's :class:`DomainModel` and an independent plan checker.

``ToyModel`` tells the search how actions change the state and which streams are decisions;
``check_plan`` replays a concrete plan's actions and re-checks every geometric condition in the state the
action really runs in, so a test can tell a valid plan from a lucky one.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

from services.planner.domain_model import DecisionKind

from .world import GRASPS, ToyWorld, clearance_needed, overlapping, reach_failure, supported

_EPS = 1e-6


class ToyModel:
    """Concrete semantics of the toy family (see ``world.py`` for the value shapes)."""

    def __init__(self, world: ToyWorld) -> None:
        self.world = world

    def initial_state(self) -> Any:
        return self.world.initial_state()

    def initial_values(self) -> dict[str, Any]:
        values: dict[str, Any] = {f"p_{b.name}": b.x for b in self.world.bodies}
        values["q0"] = self.world.q0
        return values

    def world_key(self, state: Any) -> str:
        """What stream results depend on besides their inputs: where the bodies are."""
        return repr(sorted(state["poses"].items()))

    def decision_kind(self, stream: str) -> DecisionKind | None:
        kinds: dict[str, DecisionKind] = {"sample-pose": "continuous", "sample-grasp": "discrete"}
        return kinds.get(stream)

    def discrete_choices(self, stream: str, inputs: Sequence[Any], state: Any) -> Sequence[Any]:
        if stream != "sample-grasp":
            raise ValueError(f"{stream!r} is not a discrete decision stream of the toy family")
        return [[g] for g in GRASPS]

    def distance(self, stream: str, a: Sequence[Any], b: Sequence[Any]) -> float:
        return abs(float(a[0]) - float(b[0]))

    def apply_action(self, state: Any, action: str, args: Sequence[Any]) -> Any:
        new = {
            "poses": dict(state["poses"]),
            "conf": state["conf"],
            "holding": copy.deepcopy(state["holding"]),
        }
        if action in ("move_free", "move_holding"):
            new["conf"] = args[1]
        elif action == "pick":
            body, _p, grasp = args[0], args[1], args[2]
            new["poses"][body] = None
            new["holding"] = {"body": body, "grasp": grasp}
        elif action == "place":
            body, pose = args[0], args[1]
            new["poses"][body] = pose
            new["holding"] = None
        else:
            raise ValueError(f"unknown toy action {action!r}")
        return new


def check_plan(world: ToyWorld, actions: Sequence[tuple[str, Sequence[Any]]]) -> list[str]:
    """Replay ``(action, concrete args)`` pairs from the initial state; return every violation found."""
    model, state = ToyModel(world), world.initial_state()
    problems: list[str] = []

    def bad(i: int, msg: str) -> None:
        problems.append(f"step {i} {actions[i][0]}: {msg}")

    for i, (name, args) in enumerate(actions):
        if name in ("move_free", "move_holding"):
            q1, q2, traj = args[0], args[1], args[-1]
            held = args[2] if name == "move_holding" else None
            if abs(state["conf"] - q1) > _EPS:
                bad(i, f"starts at {q1} but the hand is at {state['conf']}")
            if (state["holding"] or {}).get("body") != held:
                bad(i, f"expects to hold {held}, holds {state['holding']}")
            path = traj["path"]
            if abs(path[0][0] - q1) > _EPS or abs(path[-1][0] - q2) > _EPS:
                bad(i, "trajectory does not join its confs")
            via = min(p[1] for p in path[1:-1]) if len(path) > 2 else path[0][1]
            if via + _EPS < clearance_needed(world, state, q1, q2, held):
                bad(i, f"via height {via} hits a body")
        elif name in ("pick", "place"):
            body, pose, grasp, q = args[0], float(args[1]), args[2], float(args[3])
            if abs(q - pose) > _EPS or abs(state["conf"] - q) > _EPS:
                bad(i, f"hand at {state['conf']}, conf {q}, body pose {pose}")
            why = reach_failure(world, state, body, pose, grasp)
            if why:
                bad(i, why)
            if name == "pick":
                if state["holding"] is not None:
                    bad(i, "hand not empty")
                if state["poses"].get(body) is None or abs(state["poses"][body] - pose) > _EPS:
                    bad(i, f"{body} is not at {pose}")
            else:
                if state["holding"] != {"body": body, "grasp": grasp}:
                    bad(i, f"not holding {body} with {grasp}")
                other = overlapping(world, state, body, pose)
                if other:
                    bad(i, f"{body} overlaps {other}")
                if not any(supported(world, body, pose, r.name) for r in world.regions):
                    bad(i, f"{body} at {pose} is on no region")
        else:
            bad(i, "unknown action")
            continue
        state = model.apply_action(state, name, args)
    final = state["poses"].get(world.goal_body)
    if final is None or not supported(world, world.goal_body, final, world.goal_region):
        problems.append(f"goal not reached: {world.goal_body} at {final}, not on {world.goal_region}")
    return problems
