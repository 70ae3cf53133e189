"""Jobs of the blocks1d example package (examples/blocks1d), changed the way a test needs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

BLOCKS1D = Path(__file__).resolve().parents[2] / "examples" / "blocks1d" / "problems"


def package(goal: str | None = None, objects: int = 0, **values: Any) -> dict[str, Any]:
    """A job of the blocks1d example package, its goal, extra objects or values changed."""
    problem = (BLOCKS1D / "blocked.pddl").read_text()
    if goal is not None:
        problem = problem.replace("(:goal (In a red))", f"(:goal {goal})")
    if objects:
        extra = " ".join(f"x{i}" for i in range(objects))
        problem = problem.replace(
            "(:objects a b pa pb grey red q0)", f"(:objects a b pa pb grey red q0 {extra})"
        )
    given = {**json.loads((BLOCKS1D / "blocked.json").read_text()), **values}
    task = {"family": "package", "package": "examples.blocks1d", "problem": problem, "values": given}
    return {"task": task, "budget_s": 10}
