"""Top-k action plans (paper eq. 9) with SymK (default) or K*, each call a subprocess in its own temp dir.

The planners' drivers (``fast-downward.py``, ``kstar_planner.planners``) run a translator and a search
binary; we run the two directly, which saves a Python start per call and lets the skeleton stage hand
over a SAS+ task it grounded itself (:mod:`.sas`). Both write fixed file names into their working
directory, so every call gets a fresh temporary directory and a time limit. Both translators drop
variables the goal does not mention unless told otherwise, which would lose every "move the blocker
first" plan: SymK's translator runs with ``--keep-unimportant-variables --keep-no-ops`` (and no h2
preprocessing), K*'s with ``--keep-unimportant-variables``. Exit code 12 means no plan.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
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


def _search_env() -> dict[str, str]:
    # SymK's CUDD initialises a 16M-node table (~450 MB) on every call: with transparent huge pages
    # (glibc's malloc asks for them when told to) that costs a fraction of the page faults.
    import os

    return {**os.environ, "GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"}


GREEDY = "greedy"  # not a top-k planner: greedy best-first search on shuffled operators, one plan per call
# Greedy best-first search with FF, most eager first. Lazy GBFS finds cook 8's first plan in 0.1 s but is
# brittle: with the operators in another order it timed out on 5 of 6 shuffles of cook 6 and 8; eager GBFS
# with FF and the context-enhanced additive heuristic solved every shuffle in 0.3-2.2 s. Each try gets the
# time cap beside it (None: whatever is left).
FIRST_PLAN_PORTFOLIO: tuple[tuple[str, float | None], ...] = (
    ("lazy_greedy([ff()], preferred=[ff()])", 1.0),
    ("eager_greedy([ff()], preferred=[ff()])", 2.0),
    ("eager_greedy([ff(), cea()], preferred=[ff(), cea()])", None),
)


def _binary(planner: str) -> Path:
    if planner == "kstar":
        return _package_dir("kstar_planner") / "builds" / "release" / "bin" / "downward"
    return _package_dir("up_symk") / "symk" / "builds" / "release" / "bin" / "downward"


def shuffle_operators(sas: str, seed: int) -> str:
    """The same SAS+ task with its operators in a seeded random order: greedy search breaks ties by
    operator order, so each order may give another plan (FD's own ``randomize_successors`` made lazy
    GBFS 700x slower on cook 6)."""
    import random

    head, sep, rest = sas.partition("begin_operator\n")
    if not sep:
        return sas
    blocks = (sep + rest).split("end_operator\n")
    ops, tail = [b + "end_operator\n" for b in blocks[:-1]], blocks[-1]
    random.Random(seed).shuffle(ops)
    return head + "".join(ops) + tail


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _child_setup(nice: int) -> Callable[[], None]:
    """Runs in the search/translator child before exec: it dies with the thread that started it (a
    ``kill -9`` of the service must not leave a SymK search running for its whole timeout) and, for a
    background batch, runs at lower CPU priority (it must not slow the tree search)."""
    import ctypes
    import os
    import signal

    def setup() -> None:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if nice > 0:
            os.nice(nice)

    return setup


def run_sas(planner: str, sas: str, k: int, timeout_s: float, *, nice: int = 0) -> TopKOutcome:
    """Run the search binary alone on a ready SAS+ task (see :mod:`.sas`): no driver, no translator.
    ``nice`` lowers the subprocess's CPU priority (a background batch must not slow the tree search)."""
    if planner == "symk":
        search = f"symk_bd(plan_selection=top_k(num_plans={k}))"
    else:
        search = f"kstar(blind(), k={k}, dump_plan_files=false, json_file_to_dump=plans.json)"
    return _run(
        planner,
        search,
        sas,
        timeout_s,
        nice,
        lambda d: _read_symk_plans(d, k) if planner == "symk" else _read_kstar_plans(d),
    )


def first_plan(sas: str, timeout_s: float, *, seed: int | None = None, nice: int = 0) -> TopKOutcome:
    """One plan, fast: greedy best-first search (SymK's Fast Downward build, :data:`FIRST_PLAN_PORTFOLIO`).
    Not cost-optimal; a complete search of a finite state space also proves that no plan exists (status
    ``unsolvable``). ``seed`` shuffles the operators first (another plan, maybe)."""
    task = sas if seed is None else shuffle_operators(sas, seed)
    start = time.perf_counter()
    out = TopKOutcome("timeout", [], 0.0, "no time left for a first plan")
    for search, cap in FIRST_PLAN_PORTFOLIO:
        left = timeout_s - (time.perf_counter() - start)
        if left <= 0:
            break
        out = _run(
            "symk",
            search,
            task,
            left if cap is None else min(cap, left),
            nice,
            lambda d: _read_symk_plans(d, 1),
        )
        if out.status != "timeout":
            break
    out.elapsed_s = time.perf_counter() - start
    return out


def _run(
    planner: str, search: str, sas: str, timeout_s: float, nice: int, read: Callable[[Path], list[ActionPlan]]
) -> TopKOutcome:
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"etamp-{planner}-") as tmp:
        d = Path(tmp)
        cmd = [str(_binary(planner)), "--search", search, "--internal-plan-file", "sas_plan"]
        try:
            proc = subprocess.run(
                cmd,
                cwd=d,
                input=sas,
                capture_output=True,
                text=True,
                timeout=max(timeout_s, 0.1),
                env=_search_env(),
                preexec_fn=_child_setup(nice),
            )
        except subprocess.TimeoutExpired:
            # SymK writes each plan as it finds it: keep what it had (cost order, a prefix of the top k)
            partial = read(d) if planner == "symk" else []
            return TopKOutcome(
                "timeout", partial, time.perf_counter() - start, f"{planner} ran past {timeout_s:.1f} s"
            )
        plans = read(d)
        elapsed = time.perf_counter() - start
        if plans:
            return TopKOutcome("ok", plans, elapsed)
        if proc.returncode in (SYMK_UNSOLVABLE, 0):
            return TopKOutcome("unsolvable", [], elapsed, f"{planner}: the symbolic problem has no plan")
        return TopKOutcome(
            "error",
            [],
            elapsed,
            f"{planner} search exited {proc.returncode}: {_tail(proc.stdout + proc.stderr)}",
        )


def _read_kstar_plans(d: Path) -> list[ActionPlan]:
    pfile = d / "plans.json"
    plans: list[ActionPlan] = []
    if pfile.is_file() and pfile.stat().st_size > 0:
        for p in json.loads(pfile.read_text())["plans"]:
            acts = tuple(
                (a.split()[0].lower(), tuple(x.lower() for x in a.split()[1:])) for a in p["actions"]
            )
            plans.append(ActionPlan(acts, float(p["cost"])))
    return plans


def _read_symk_plans(d: Path, k: int) -> list[ActionPlan]:
    files = [d / "sas_plan"] if k == 1 else [d / f"sas_plan.{i}" for i in range(1, k + 1)]
    plans = []
    for f in files:
        if f.is_file():
            plans.append(parse_plan_text(f.read_text()))
    if not plans and (d / "sas_plan").is_file():
        plans.append(parse_plan_text((d / "sas_plan").read_text()))
    return plans


def translate(planner: str, domain: str, problem: str, timeout_s: float) -> tuple[str | None, str]:
    """The planner's own PDDL -> SAS+ translator, run directly (not through the driver) in a temp dir,
    keeping every variable. Returns (SAS text or None, message)."""
    import os

    pkg = ("up_symk", "symk") if planner == "symk" else ("kstar_planner",)
    bin_dir = _package_dir(pkg[0]).joinpath(*pkg[1:], "builds", "release", "bin")
    opts = ["--keep-unimportant-variables"] + (["--keep-no-ops"] if planner == "symk" else [])
    with tempfile.TemporaryDirectory(prefix=f"etamp-translate-{planner}-") as tmp:
        d = Path(tmp)
        (d / "domain.pddl").write_text(domain)
        (d / "problem.pddl").write_text(problem)
        if (bin_dir / "translate" / "translate.py").is_file():  # K*'s older layout: a script
            env, entry = dict(os.environ), [str(bin_dir / "translate" / "translate.py")]
        else:  # SymK's: a package run with -m
            env, entry = {**os.environ, "PYTHONPATH": str(bin_dir)}, ["-m", "translate"]
        cmd = [sys.executable, "-B", *entry, "domain.pddl", "problem.pddl", *opts, "--sas-file", "output.sas"]
        try:
            proc = subprocess.run(
                cmd,
                cwd=d,
                capture_output=True,
                text=True,
                timeout=max(timeout_s, 0.1),
                env=env,
                preexec_fn=_child_setup(0),
            )
        except subprocess.TimeoutExpired:
            return None, "timeout"
        out = d / "output.sas"
        if proc.returncode != 0 or not out.is_file():
            return None, f"translator exited {proc.returncode}: {_tail(proc.stdout + proc.stderr)}"
        return out.read_text(), ""
