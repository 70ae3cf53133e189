"""Top-k action plans (paper eq. 9) with SymK (default) or K*, each call a subprocess in its own temp dir.

Both planners write fixed file names into their working directory, so every call gets a fresh temporary
directory. Both prune variables the goal does not mention unless told otherwise, which would drop every
"move the blocker first" plan: SymK runs with ``--keep-unimportant-variables --keep-no-ops`` and without
the h2 preprocessor, K* with ``--keep-unimportant-variables``.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

PLANNERS = ("symk", "kstar")
SYMK_UNSOLVABLE = 12  # Fast Downward's exit code for "search space exhausted, no plan"
_COST = re.compile(r";\s*cost\s*=\s*([0-9.]+)")


@dataclass(frozen=True)
class ActionPlan:
    actions: tuple[tuple[str, tuple[str, ...]], ...]
    cost: float


@dataclass
class TopKOutcome:
    status: str  # "ok" | "unsolvable" | "timeout" | "error"
    plans: list[ActionPlan]
    elapsed_s: float
    message: str = ""


def _package_dir(name: str) -> Path:
    # find_spec without importing: up_symk's __init__ imports unified_planning, which we do not need
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise RuntimeError(f"the {name} package is not installed; pip install it (see pyproject.toml)")
    return Path(spec.origin).parent


def symk_driver() -> Path:
    return _package_dir("up_symk") / "symk" / "fast-downward.py"


def parse_plan_text(text: str) -> ActionPlan:
    actions: list[tuple[str, tuple[str, ...]]] = []
    cost = None
    for line in text.splitlines():
        line = line.strip()
        if line.startswith(";"):
            m = _COST.search(line)
            if m:
                cost = float(m.group(1))
        elif line.startswith("("):
            parts = line.strip("()").split()
            actions.append((parts[0].lower(), tuple(p.lower() for p in parts[1:])))
    return ActionPlan(tuple(actions), float(len(actions)) if cost is None else cost)


def _tail(text: str, n: int = 300) -> str:
    text = text.strip().replace("\n", " | ")
    return text[-n:]


def run_symk(domain: str, problem: str, k: int, timeout_s: float) -> TopKOutcome:
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="etamp-symk-") as tmp:
        d = Path(tmp)
        (d / "domain.pddl").write_text(domain)
        (d / "problem.pddl").write_text(problem)
        cmd = [
            sys.executable, str(symk_driver()), "--plan-file", "sas_plan",
            "domain.pddl", "problem.pddl",
            "--translate-options", "--keep-unimportant-variables", "--keep-no-ops",
            "--search-options", "--search", f"symk_bd(plan_selection=top_k(num_plans={k}))",
        ]  # fmt: skip
        try:
            proc = subprocess.run(cmd, cwd=d, capture_output=True, text=True, timeout=max(timeout_s, 0.1))
        except subprocess.TimeoutExpired:
            return TopKOutcome("timeout", [], time.perf_counter() - start, f"SymK ran past {timeout_s:.1f} s")
        plans = _read_symk_plans(d, k)
        elapsed = time.perf_counter() - start
        if plans:
            return TopKOutcome("ok", plans, elapsed)
        if proc.returncode == SYMK_UNSOLVABLE:
            return TopKOutcome("unsolvable", [], elapsed, "SymK: the symbolic problem has no plan")
        return TopKOutcome("error", [], elapsed, f"SymK exited {proc.returncode}: {_tail(proc.stdout + proc.stderr)}")


def _read_symk_plans(d: Path, k: int) -> list[ActionPlan]:
    files = [d / "sas_plan"] if k == 1 else [d / f"sas_plan.{i}" for i in range(1, k + 1)]
    plans = []
    for f in files:
        if f.is_file():
            plans.append(parse_plan_text(f.read_text()))
    if not plans and (d / "sas_plan").is_file():
        plans.append(parse_plan_text((d / "sas_plan").read_text()))
    return plans


def run_kstar(domain: str, problem: str, k: int, timeout_s: float) -> TopKOutcome:
    """K* through kstar_planner's own driver (what ``kstar_planner.planners.plan_topk`` runs), with the
    translator told to keep unimportant variables and a working directory of its own. Blind search: the
    default lmcut heuristic does not support derived predicates (``On``)."""
    start = time.perf_counter()
    build = _package_dir("kstar_planner") / "builds" / "release" / "bin"
    with tempfile.TemporaryDirectory(prefix="etamp-kstar-") as tmp:
        d = Path(tmp)
        (d / "domain.pddl").write_text(domain)
        (d / "problem.pddl").write_text(problem)
        cmd = [
            sys.executable, "-B", "-m", "kstar_planner.driver.main", "--build", str(build),
            "domain.pddl", "problem.pddl",
            "--translate-options", "--keep-unimportant-variables",
            "--search-options", "--search",
            f"kstar(blind(), k={k}, dump_plan_files=false, json_file_to_dump=plans.json)",
        ]  # fmt: skip
        try:
            proc = subprocess.run(cmd, cwd=d, capture_output=True, text=True, timeout=max(timeout_s, 0.1))
        except subprocess.TimeoutExpired:
            return TopKOutcome("timeout", [], time.perf_counter() - start, f"K* ran past {timeout_s:.1f} s")
        elapsed = time.perf_counter() - start
        pfile = d / "plans.json"
        plans: list[ActionPlan] = []
        if pfile.is_file() and pfile.stat().st_size > 0:
            for p in json.loads(pfile.read_text())["plans"]:
                acts = tuple((a.split()[0].lower(), tuple(x.lower() for x in a.split()[1:])) for a in p["actions"])
                plans.append(ActionPlan(acts, float(p["cost"])))
        if plans:
            return TopKOutcome("ok", plans, elapsed)
        if proc.returncode in (SYMK_UNSOLVABLE, 0):
            return TopKOutcome("unsolvable", [], elapsed, "K*: the symbolic problem has no plan")
        return TopKOutcome("error", [], elapsed, f"K* exited {proc.returncode}: {_tail(proc.stdout + proc.stderr)}")


def run_topk(planner: str, domain: str, problem: str, k: int, timeout_s: float) -> TopKOutcome:
    if planner == "symk":
        return run_symk(domain, problem, k, timeout_s)
    if planner == "kstar":
        return run_kstar(domain, problem, k, timeout_s)
    raise ValueError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")
