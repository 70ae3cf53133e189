"""The task families' symbolic side: their packages' PDDL files with a generated problem.

``symbolic_task("transport", 2)`` parses ``domains/transport/domain.pddl`` and ``stream.pddl`` and the
problem that ``domains/transport/problem.py``'s ``problem_pddl(bodies, ...)`` generates. Bodies are named
``body1 .. bodyN``; ``body1`` is the target (domains/CONTRACT.md).
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from domains.families import FAMILIES

if TYPE_CHECKING:
    from services.planner.skeletons import SymbolicTask

HERE = Path(__file__).resolve().parent
_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")


def symbolic_task(family: str, bodies: Sequence[str] | int | None = None, **kw: object) -> SymbolicTask:
    """Parse ``family``'s domain and streams with a generated problem for ``bodies`` (count or names)."""
    from services.planner.skeletons import SymbolicTask

    fam = FAMILIES.get(family)
    if fam is None:
        raise KeyError(f"unknown task family {family!r}; choose from {', '.join(FAMILIES)}")
    bodies = fam.default_bodies if bodies is None else bodies
    problem = importlib.import_module(fam.problem_module).problem_pddl(bodies, **kw)
    package = importlib.import_module(fam.package)
    domain, stream = (HERE / fam.name / package.DOMAIN_PDDL), (HERE / fam.name / package.STREAM_PDDL)
    n = bodies if isinstance(bodies, int) else len(bodies)
    task = SymbolicTask.from_texts(domain.read_text(), stream.read_text(), problem, name=f"{family}-{n}")
    task.files = (str(domain), str(stream), f"<{fam.problem_module}.problem_pddl({bodies!r})>")
    task.min_level = fam.min_level
    return task


# ---- helpers for the families' problem generators ---------------------------------------------------------


def body_names(bodies: Sequence[str] | int) -> list[str]:
    """``3`` -> ``[body1, body2, body3]``;
    a list of names is checked and returned (the first is the target)."""
    if isinstance(bodies, int):
        if bodies < 1:
            raise ValueError(f"bodies must be at least 1, got {bodies}")
        return [f"body{i}" for i in range(1, bodies + 1)]
    names = [str(b).lower() for b in bodies]
    if not names:
        raise ValueError("bodies must name at least one body")
    for n in names:
        if not _NAME.match(n):
            raise ValueError(
                f"body name {n!r} is not a PDDL name (letters, digits, '_' or '-', starting with a letter)"
            )
    if len(set(names)) != len(names):
        raise ValueError(f"body names must be distinct, got {names}")
    return names


def pick_place_problem(
    domain: str,
    bodies: Sequence[str] | int,
    regions: Sequence[str],
    *,
    supports: Mapping[str, str | None] | str,
    goal: Sequence[Sequence[str]],
    extra_init: Sequence[str] = (),
    name: str | None = None,
) -> str:
    """The problem of a pick-and-place family: each body at its initial pose ``p_<body>`` (supported by
    ``supports[body]``, or by one region for all; None: on no region), the robot at ``q0``, hand empty."""
    bs = body_names(bodies)
    objects = [f"{b} - body" for b in bs] + [f"p_{b} - pose" for b in bs]
    objects += [" ".join(regions) + " - region", "q0 - conf"]
    init = [f"(Region {r})" for r in regions] + [
        *extra_init,
        "(Conf q0)",
        "(AtConf q0)",
        "(HandEmpty)",
        "(CanMove)",
    ]
    for b in bs:
        init += [f"(Graspable {b})", f"(Pose {b} p_{b})", f"(AtPose {b} p_{b})"]
        region = supports if isinstance(supports, str) else supports.get(b)
        if region is not None:
            init.append(f"(Supported {b} p_{b} {region})")
    if not goal:
        raise ValueError('the goal is empty; give atoms such as [["On", "body1", "region2"]]')
    atoms = " ".join("(" + " ".join(atom) + ")" for atom in goal)
    return facts_block(name or f"{domain}-{len(bs)}", domain, objects, init, f"(and {atoms})")


def facts_block(name: str, domain: str, objects: list[str], init: list[str], goal: str) -> str:
    """A PDDL problem with action costs from its parts (strings)."""
    lines = [
        f"(define (problem {name}) (:domain {domain})",
        "  (:objects " + " ".join(objects) + ")",
        "  (:init",
    ]
    lines += [f"    {f}" for f in init]
    lines += ["    (= (total-cost) 0))", f"  (:goal {goal})", "  (:metric minimize (total-cost)))"]
    return "\n".join(lines) + "\n"
