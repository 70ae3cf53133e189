"""``etamp bench startup``: the whole ``etamp plan`` process on a tiny domain package (its start-up).

The package (bench/packages/tiny: one stream, one action) plans in a few milliseconds, so the process's
wall time is what the command costs before and after planning: the interpreter, the imports, reading the
package, the first skeleton, the output. Each row is the median of ``--repeats`` fresh processes, with
``python -c pass`` (the interpreter alone) measured in the same rounds as the floor; ``--against SRC``
runs another source tree of the project too (e.g. ``git archive main | tar -x -C /tmp/main``), ABAB, for
the ratio this / SRC. One more process of each tree runs under ``python -X importtime`` for the import
time and the heaviest top-level imports. Bytecode is cached first (a run with ``PYTHONDONTWRITEBYTECODE``
unset), as in any installation. Target (issue 28): under 0.4 s. ``--port`` adds, for this tree, the port of
PDDLStream's continuous_tamp (``--problem-name mirror``; it needs a PDDLStream checkout) with the share of
its imports that is numpy's and PDDLStream's own modules'. Writes ``startup.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench import report

HERE = Path(__file__).resolve().parents[1]
TINY = HERE / "bench" / "packages" / "tiny"
MODULE = "etamp_startup_tiny"  # the tiny package under a name both trees can import
TARGET_S = 0.4


def _env(tree: Path, extra: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = os.pathsep.join([str(extra), str(tree)])
    return env


def _plan_args(pkg: Path) -> list[str]:
    return [
        "-m",
        "services.cli",
        "plan",
        "--package",
        MODULE,
        "--problem",
        str(pkg / "problem.pddl"),
        "--values",
        str(pkg / "values.json"),
    ]


PORT_ARGS = [
    "-m",
    "services.cli",
    "plan",
    "--package",
    "examples.pddlstream_tamp",
    "--problem-name",
    "mirror",
]
THEIRS = ("pddlstream", "examples.continuous_tamp")  # PDDLStream's own modules, imported by the port


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one process: CPU is user + system of it and its children (the planner's
    subprocess), which a loaded machine inflates far less than the wall time."""
    c0, t0 = _children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {cwd}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}")
    return wall, cpu


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def importtime(tree: Path, extra: Path, args: list[str]) -> dict[str, Any]:
    """Total import time, the heaviest top-level imports and numpy's and PDDLStream's shares (their own
    time, wherever they were imported from) of one ``etamp plan`` process."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", *args],
        cwd=tree,
        env=_env(tree, extra),
        capture_output=True,
        text=True,
        timeout=120,
    )
    rows: list[tuple[int, int, str]] = []  # (depth, cumulative us, module), children before parents
    for line in proc.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \|( *)(\S+)", line)
        if m:
            rows.append((len(m.group(2)) // 2, int(m.group(1)), m.group(3)))
    top = [(us, name) for depth, us, name in rows if depth == 0]
    own = {"numpy": _outermost(rows, ("numpy",)), "pddlstream": _outermost(rows, THEIRS)}
    top.sort(reverse=True)
    return {
        "imports_s": round(sum(us for us, _ in top) / 1e6, 3),
        "numpy_s": round(own["numpy"] / 1e6, 3),
        "pddlstream_s": round(own["pddlstream"] / 1e6, 3),
        "heaviest": [{"module": name, "s": round(us / 1e6, 3)} for us, name in top[:8]],
        "numpy": "numpy" in proc.stderr,
        "pybullet": "pybullet" in proc.stderr,
        "rerun": re.search(r"\| +rerun$", proc.stderr, re.M) is not None,
    }


def _outermost(rows: list[tuple[int, int, str]], prefixes: tuple[str, ...]) -> int:
    """The cumulative import time of the modules named ``prefixes``, counted where the first of them
    was imported (whatever they import is theirs; nested ones are not counted twice)."""
    total, open_depth = 0, None  # walking backwards: parents come before their children
    for depth, us, name in reversed(rows):
        if open_depth is not None and depth <= open_depth:
            open_depth = None
        if open_depth is None and name.startswith(prefixes):
            total, open_depth = total + us, depth
    return total


def measure(repeats: int, against: Path | None, port: bool = False) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="etamp-startup-") as tmp:
        extra = Path(tmp)
        pkg = extra / MODULE
        shutil.copytree(TINY, pkg)
        # row -> (source tree, etamp arguments)
        rows = {"this": (HERE, _plan_args(pkg))}
        if against is not None:
            rows["against"] = (against, _plan_args(pkg))
        if port:
            rows["port"] = (HERE, PORT_ARGS)
        for tree, args in rows.values():  # cache the bytecode, as an installation has it
            _run([sys.executable, *args], tree, _env(tree, extra))
        walls: dict[str, list[float]] = {"python -c pass": [], **{name: [] for name in rows}}
        cpus: dict[str, list[float]] = {name: [] for name in walls}
        for i in range(repeats):
            order = list(rows) if i % 2 == 0 else list(reversed(rows))
            runs = [("python -c pass", HERE, ["-c", "pass"]), *((n, *rows[n]) for n in order)]
            for name, tree, args in runs:
                wall, cpu = _run([sys.executable, *args], tree, _env(tree, extra))
                walls[name].append(wall)
                cpus[name].append(cpu)
        imports = {name: importtime(tree, extra, args) for name, (tree, args) in rows.items()}
    data: dict[str, Any] = {
        "repeats": repeats,
        "median_s": {k: round(statistics.median(v), 3) for k, v in walls.items()},
        "median_cpu_s": {k: round(statistics.median(v), 3) for k, v in cpus.items()},
        "walls_s": {k: [round(x, 3) for x in v] for k, v in walls.items()},
        "imports": imports,
        "load_average": list(os.getloadavg()),
    }
    if against is not None:
        data["ratio"] = round(data["median_s"]["this"] / data["median_s"]["against"], 3)
        data["cpu_ratio"] = round(data["median_cpu_s"]["this"] / data["median_cpu_s"]["against"], 3)
    return data


def table(data: dict[str, Any], command: str, against: Path | None) -> str:
    med, cpu = data["median_s"], data["median_cpu_s"]
    lines = [
        f"# `etamp plan` on a tiny domain package, whole process (median of {data['repeats']})",
        "",
        f"Command: `{command}`",
        "",
        f"Load average during the run: {', '.join(f'{x:.2f}' for x in data['load_average'])} (2 cores: "
        "above 2, every process waits for a core, and the wall times grow with it; the CPU times much less).",
        "",
    ]
    cells = [["`python -c pass` (the floor)", med["python -c pass"], cpu["python -c pass"], "", "", ""]]
    labels = {
        "this": "etamp plan, this tree",
        "against": f"etamp plan, `{against}`",
        "port": "etamp plan, this tree: continuous_tamp's mirror through the port (not tiny)",
    }
    for name in ("this", "against", "port"):
        if name not in med:
            continue
        imp = data["imports"][name]
        loaded = " / ".join("yes" if imp[k] else "no" for k in ("numpy", "pybullet", "rerun"))
        met = "yes" if med[name] < TARGET_S else "no"
        if name == "port":
            met = f"(numpy {imp['numpy_s']} s, PDDLStream's modules {imp['pddlstream_s']} s of the imports)"
        cells.append([labels[name], med[name], cpu[name], imp["imports_s"], loaded, met])
    header = [
        "process",
        "wall (s)",
        "CPU (s)",
        "imports (s)",
        "numpy / pybullet / rerun loaded",
        "wall < 0.4 s",
    ]
    lines.append(report.markdown_table(header, cells, "lrrrll"))
    if "ratio" in data:
        lines += [
            "",
            f"Ratio this / against: wall x{data['ratio']:.2f}, CPU x{data['cpu_ratio']:.2f} (same rounds, "
            "alternating).",
        ]
    lines += ["", "Heaviest top-level imports of this tree (`python -X importtime`, cumulative):", ""]
    lines += [f"- {h['module']}: {h['s']} s" for h in data["imports"]["this"]["heaviest"]]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench startup", description=__doc__.splitlines()[0])
    report.comparison_arguments(p, 9, "fresh processes per row")
    p.add_argument("--port", action="store_true", help="also the continuous_tamp port's mirror (a checkout)")
    args = p.parse_args(argv)
    report.check_comparison(p, args)
    if args.port:
        from examples.pddlstream_checkout import missing

        if missing() is not None:
            p.error(f"--port: {missing()}")
    data = measure(args.repeats, args.against, args.port)
    command = "etamp bench startup " + " ".join(argv if argv is not None else sys.argv[1:])
    report.write_table(args.out, "startup", table(data, command.strip(), args.against), data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
