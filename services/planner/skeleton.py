"""Skeletons: ordered stream and action steps with placeholders (paper eq. 12, Table IV).

This is the contract between the skeleton stage (Alg. 1-2) and the tree search (Alg. 3-6).
Object names that start with ``#`` are optimistic placeholders produced by a stream step earlier in the
same skeleton; every other name is an object of the original problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

OPTIMISTIC_PREFIX = "#"


def is_optimistic(name: str) -> bool:
    return name.startswith(OPTIMISTIC_PREFIX)


@dataclass(frozen=True)
class StreamStep:
    """One stream instance: ``stream(inputs) -> outputs``; outputs are optimistic placeholders."""

    stream: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def __str__(self) -> str:
        outs = ", ".join(self.outputs)
        return (
            f"{self.stream}({', '.join(self.inputs)}) -> {outs}"
            if outs
            else f"{self.stream}({', '.join(self.inputs)})"
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "type": "stream",
            "name": self.stream,
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
        }


@dataclass(frozen=True)
class ActionStep:
    """One action of the plan with its arguments (original objects or placeholders)."""

    action: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return f"{self.action}({', '.join(self.args)})"

    def to_json(self) -> dict[str, Any]:
        return {"type": "action", "name": self.action, "args": list(self.args)}


Step = StreamStep | ActionStep


@dataclass(frozen=True)
class Skeleton:
    """A retraced action plan: each placeholder is produced by a stream step before its first consumer."""

    steps: tuple[Step, ...]
    cost: float
    index: int = 0  # rank in cost order among the distinct skeletons (0 = cheapest)
    level: int = 0  # optimistic-expansion level at which its action plan was found
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    @property
    def actions(self) -> tuple[ActionStep, ...]:
        return tuple(s for s in self.steps if isinstance(s, ActionStep))

    @property
    def streams(self) -> tuple[StreamStep, ...]:
        return tuple(s for s in self.steps if isinstance(s, StreamStep))

    def __str__(self) -> str:
        return "<" + ", ".join(str(s) for s in self.steps) + ">"

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "cost": self.cost,
            "level": self.level,
            "steps": [s.to_json() for s in self.steps],
        }

    @staticmethod
    def from_json(data: dict[str, Any]) -> Skeleton:
        steps: list[Step] = []
        for s in data["steps"]:
            if s["type"] == "stream":
                steps.append(StreamStep(s["name"], tuple(s["inputs"]), tuple(s["outputs"])))
            else:
                steps.append(ActionStep(s["name"], tuple(s["args"])))
        return Skeleton(
            tuple(steps), float(data["cost"]), int(data.get("index", 0)), int(data.get("level", 0))
        )
