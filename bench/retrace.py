"""``etamp bench retrace``: the skeleton stage's Python side on axiom-heavy tasks, top-k of a package problem.

Per row, ``top_k_skeletons(task, k)`` in a fresh process: the planner's share ("topk"), and retracing with
everything around it ("retrace": loop and equivalence checks, retracing through the axioms, canonical
names), per plan the planner returned. Rows: the fill1d example (a universal precondition over the blocks
standing, PDDLStream's place) and the kitchen example (a negated derived predicate), and continuous_tamp's
dual and cook through the port when a PDDLStream checkout is there (examples/pddlstream_checkout.py).
``--against SRC`` runs the same rows in another source tree of the project (alternating, this tree first),
for before/after. Writes ``retrace.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench import report

HERE = Path(__file__).resolve().parents[1]
ROWS = {  # name -> (package, problem file or PROBLEMS name)
    "fill1d/fill": ("examples.fill1d", "examples/fill1d/problems/fill.pddl"),
    "kitchen/cook2": ("examples.kitchen", "examples/kitchen/problems/cook2.pddl"),
    "continuous_tamp/dual": ("examples.pddlstream_tamp", "dual"),
    "continuous_tamp/cook": ("examples.pddlstream_tamp", "cook"),
}
ONE = """
import json, sys, time
from pathlib import Path
from domains.package import load
from services.planner.skeletons import SymbolicTask, top_k_skeletons
package, problem, k = sys.argv[1], sys.argv[2], int(sys.argv[3])
pkg = load(package)
if problem.endswith(".pddl"):
    text = Path(problem).read_text()
else:
    from domains.package_problem import python_problem
    text = python_problem(pkg, problem, 1)[0]
task = SymbolicTask.from_texts(pkg.domain_text, pkg.stream_text, text)
t = time.perf_counter()
r = top_k_skeletons(task, k=k, planner="kstar")
total = time.perf_counter() - t
print(json.dumps({"total": total, "topk": r.timings["topk"], "retrace": r.timings["retrace"],
                  "plans": r.stats["plans"], "plans_total": r.stats.get("plans_total", r.stats["plans"]),
                  "skeletons": len(r.skeletons), "status": r.status}))
"""


def one(tree: Path, package: str, problem: str, k: int) -> dict[str, Any] | str:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(
        [sys.executable, "-c", ONE, package, problem, str(k)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    lines = [x for x in proc.stdout.splitlines() if x.startswith("{")]
    return json.loads(lines[-1]) if proc.returncode == 0 and lines else proc.stderr.strip()[-200:]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench retrace", description=__doc__.splitlines()[0])
    p.add_argument("--k", type=int, default=75, help="skeletons asked for (default 75)")
    p.add_argument("--repeats", type=int, default=3, help="fresh processes per row and tree (default 3)")
    p.add_argument("--against", type=Path, help="another source tree to run the same rows in")
    p.add_argument("--out", type=Path, help="results folder (default bench/results/<date>/)")
    args = p.parse_args(argv)
    trees = [("this", HERE)] + ([("against", args.against.resolve())] if args.against else [])
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    notes: list[str] = []
    for name, (package, problem) in ROWS.items():
        for _ in range(args.repeats):
            for label, tree in trees:
                r = one(
                    tree, package, problem if not problem.endswith(".pddl") else str(HERE / problem), args.k
                )
                if isinstance(r, str):
                    notes.append(f"{name} ({label}): not run: {r}")
                    break
                results.setdefault(name, {}).setdefault(label, []).append(r)
    lines = [
        "# Retracing on axiom-heavy tasks: top-k of a package problem (K*)",
        "",
        "Command: `etamp bench retrace " + " ".join(argv if argv is not None else sys.argv[1:]) + "`",
        "",
        f"Medians of {args.repeats} fresh processes per row and tree; 'retrace' is everything the skeleton",
        "stage does with the planner's plans (loop and equivalence checks, retracing through the axioms,",
        "canonical names), 'per plan' divides it by the plans the planner returned over all its requests",
        "(a bigger request returns the earlier plans again and the stage collects afresh).",
        f"Machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end.",
        "",
    ]
    cells = []
    for name, by_tree in results.items():
        for label, runs in by_tree.items():

            def med(key: str, runs: list[dict[str, Any]] = runs) -> float:
                return statistics.median(float(r.get(key, r["plans"])) for r in runs)

            per = 1000 * med("retrace") / max(1.0, med("plans_total"))
            cells.append(
                [
                    name,
                    label,
                    f"{med('plans'):.0f}",
                    f"{med('skeletons'):.0f}",
                    f"{med('topk'):.3f}",
                    f"{med('retrace'):.3f}",
                    f"{per:.2f}",
                    f"{med('total'):.3f}",
                ]
            )
    header = ["task", "tree", "plans", "skeletons", "top-k (s)", "retrace (s)", "per plan (ms)", "total (s)"]
    lines.append(report.markdown_table(header, cells, "llrrrrrr"))
    if args.against:
        lines += ["", f"'against': {args.against}"]
    text = "\n".join(lines + ([""] + [f"- {n}" for n in notes] if notes else [])) + "\n"
    report.write_table(args.out, "retrace", text, {"results": results, "notes": notes, "k": args.k})
    return 0
