"""Tables and plots from benchmark rows (see ``bench/runs.py``): summaries, markdown, the Fig. 6 plot."""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import platform
import statistics
import subprocess
from collections.abc import Iterable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"

# The paper's reported eTAMP figures (Table II / III, seconds) and its Adaptive PDDLStream baseline.
PAPER_ETAMP: dict[str, str] = {
    "transport-1": "3.94",
    "transport-2": "11.95",
    "transport-3": "157.70",
    "regrasp-1": "235.63",
    **{f"cook-{n}": "see Fig. 6" for n in range(1, 7)},
}
PAPER_ADAPTIVE: dict[str, str] = {
    "transport-1": "0.44",
    "transport-2": "fails (700 s)",
    "transport-3": "fails (700 s)",
    "regrasp-1": "fails (700 s)",
}
PACKAGES = ("pybullet", "ompl", "up-symk", "eclipse-zenoh", "rerun-sdk")
TASK_ORDER = {"transport": 0, "cook": 1, "regrasp": 2}


def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolated percentile (q in [0, 100]) of a non-empty sequence."""
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def summarize(
    rows: list[dict[str, Any]], keys: Sequence[str] = ("task", "planner", "workers")
) -> list[dict[str, Any]]:
    """One summary per group of ``keys``: runs, success rate, and time statistics.

    Times are over *successful* runs (time to a plan); ``median_all_s`` counts a failure at its budget,
    the paper's convention for its plots, so a planner that fails cannot look fast.
    """
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    out = []
    for key, grp in groups.items():
        ok = [float(r["time_s"]) for r in grp if r["success"]]
        capped = [float(r["time_s"]) if r["success"] else float(r["budget_s"]) for r in grp]
        reasons = sorted({short_reason(r["reason"]) for r in grp if not r["success"] and r.get("reason")})
        out.append(
            {
                **dict(zip(keys, key, strict=True)),
                "family": grp[0]["family"],
                "bodies": int(grp[0]["bodies"]),
                "runs": len(grp),
                "success_rate": len(ok) / len(grp),
                "median_s": statistics.median(ok) if ok else None,
                "mean_s": statistics.fmean(ok) if ok else None,
                "p90_s": percentile(ok, 90) if ok else None,
                "median_all_s": statistics.median(capped),
                "budget_s": max(float(r["budget_s"]) for r in grp),
                "failures": reasons,
            }
        )
    out.sort(key=lambda s: (TASK_ORDER.get(s["family"], 9), s["bodies"], *(str(s[k]) for k in keys[1:])))
    return out


def invalid_note(rows: list[dict[str, Any]]) -> str:
    """How many returned plans the validator checked and rejected, in words."""
    checked = [r for r in rows if r.get("valid") is not None]
    if not checked:
        return "no plan of these rows went through the validator"
    bad = sum(1 for r in checked if not r["valid"])
    return f"{len(checked)} plans checked, {bad} rejected"


def short_reason(reason: str) -> str:
    """The kind of failure without what differs per instance (times, counts, objects).

    ``no concrete plan within 19.7 s: ...; most failures at inverse-kinematics: inverse-kinematics(body1):
    grasp: in collision: robot link 4 collides with body2 (481x)`` ->
    ``no concrete plan; most at inverse-kinematics: grasp: in collision``.
    """
    kind = reason.split(" within ")[0].split(":")[0].strip()
    _, found, tail = reason.partition("most failures at ")
    if not found:
        return reason.split(" within ")[0].strip()[:80]
    parts = [x.strip() for x in tail.split(": ")]
    detail = ": ".join(p.split(" (")[0] for p in [parts[0], *parts[2:4]] if p)
    return f"{kind}; most at {detail}"[:120]


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def paper_table(summaries: list[dict[str, Any]]) -> str:
    """The paper-suite table: ours per task/planner/workers, the paper's eTAMP and Adaptive figures beside."""
    header = ["task", "planner", "workers", "runs", "success", "median (s)", "mean (s)", "p90 (s)"]
    cells = [
        [
            *(s["task"], s["planner"], s["workers"], s["runs"], f"{s['success_rate']:.0%}"),
            *(_fmt(s["median_s"]), _fmt(s["mean_s"]), _fmt(s["p90_s"])),
            PAPER_ETAMP.get(s["task"], "") if s["planner"] == "eTAMP" else "",
            PAPER_ADAPTIVE.get(s["task"], "") if s["planner"] == "eTAMP" else "",
        ]
        for s in summaries
    ]
    header += ["paper eTAMP (s)", "paper Adaptive PDDLStream (s)"]
    return markdown_table(header, cells, "llrrrrrrrr") + "\n"


def failure_notes(summaries: list[dict[str, Any]]) -> str:
    """Bullet list of the kinds of failure per row (empty when every run succeeded)."""
    lines = [
        f"- {s['task']} {s['planner']}"
        + (f" w={s['workers']}" if "workers" in s else "")
        + ": "
        + "; ".join(s["failures"])
        for s in summaries
        if s["failures"]
    ]
    return "\n".join(lines)


def plot_fig6(summaries: list[dict[str, Any]], path: Path) -> Path:
    """Time (median, failures at the budget) against number of bodies for cook and transport (Fig. 6)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    families = [f for f in ("transport", "cook") if any(s["family"] == f for s in summaries)]
    fig, axes = plt.subplots(
        1, max(1, len(families)), figsize=(5.5 * max(1, len(families)), 4.2), squeeze=False
    )
    for ax, family in zip(axes[0], families, strict=False):
        fam = [s for s in summaries if s["family"] == family]
        for planner, workers in sorted({(s["planner"], s.get("workers", 0)) for s in fam}):
            pts = sorted(
                (s["bodies"], s["median_all_s"], s["success_rate"])
                for s in fam
                if s["planner"] == planner and s.get("workers", 0) == workers
            )
            xs = [p[0] for p in pts]
            ax.plot(
                xs,
                [p[1] for p in pts],
                marker="o" if planner == "eTAMP" else "s",
                linestyle="-" if planner == "eTAMP" else "--",
                label=f"{planner} (workers {workers})",
            )
            for x, y, rate in pts:
                if rate < 1:
                    ax.annotate(f"{rate:.0%}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        budget = max(s["budget_s"] for s in fam)
        ax.axhline(budget, color="grey", linewidth=0.8, linestyle=":")
        ax.set_yscale("log")
        ax.set_xlabel("number of bodies")
        ax.set_ylabel("time to plan (s), median")
        ax.set_title(family)
        ax.set_xticks(sorted({s["bodies"] for s in fam}))
        ax.legend(fontsize=7)
    fig.suptitle(
        "Time against number of bodies (cf. paper Fig. 6); failed runs counted at the budget "
        "(dotted line), success rate annotated below 100%",
        fontsize=8,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def machine() -> dict[str, Any]:
    """Where the numbers were measured: cores, CPU model, Python, package versions, git commit."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "cores": os.cpu_count(),
        "cpu_model": model or platform.processor(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "packages": versions,
        "commit": _git_commit(),
        "load_average": list(os.getloadavg()),
    }


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "") if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def write_machine(path: Path) -> dict[str, Any]:
    info = machine()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(info, indent=1) + "\n")
    return info


def comparison_arguments(parser: Any, repeats: int, what: str) -> None:
    """``--repeats`` (``what`` per row, default ``repeats``), ``--against SRC`` and ``--out`` of a benchmark
    that may run another source tree beside this one."""
    parser.add_argument("--repeats", type=int, default=repeats, help=f"{what} (default {repeats})")
    parser.add_argument("--against", type=Path, default=None, help="another source tree to compare with")
    parser.add_argument("--out", type=Path, default=None)


def check_comparison(parser: Any, args: Any) -> None:
    """At least one repeat; ``--against SRC`` a source tree of this project (argparse errors otherwise)."""
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    if args.against is not None and not (args.against / "services" / "planner").is_dir():
        parser.error(f"--against {args.against}: not a source tree of this project (no services/planner)")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]], align: str) -> str:
    """A markdown table (no trailing newline): the ``header`` cells, then a line per row, each cell as
    ``str``; ``align`` has a letter per column, ``l`` (left) or ``r`` (right, for numbers)."""
    if len(align) != len(header) or set(align) - {"l", "r"}:
        raise ValueError(f"align {align!r}: one l or r for each of the {len(header)} columns")
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|",
    ]
    for row in rows:
        cells = [str(c) for c in row]
        if len(cells) != len(header):
            raise ValueError(f"a row of {len(cells)} cells in a table of {len(header)} columns: {cells}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def columns_table(rows: Iterable[dict[str, Any]], cols: Sequence[tuple[str, str, str]]) -> str:
    """A markdown table of ``rows`` by column specs ``(key, title, format spec)``, all right-aligned; a
    missing or None value reads ``-``."""
    cells = (["-" if r.get(k) is None else format(r[k], f) for k, _, f in cols] for r in rows)
    return markdown_table([t for _, t, _ in cols], cells, "r" * len(cols))


def ratio(this: float, other: float) -> str:
    """``this / other`` to two decimals: the cell of a comparison table (this tree against another)."""
    return f"{this / other:.2f}"


def write_table(
    out: Path | None, name: str, text: str, data: Any = None, *, data_name: str | None = None
) -> Path:
    """``NAME.md`` (the table, also printed) and ``DATA_NAME.json`` (the data, ``NAME`` by default; none
    when ``data`` is None) in ``out``, by default today's folder of bench/results; returns the folder."""
    folder = out or RESULTS / dt.date.today().isoformat()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.md").write_text(text)
    if data is not None:
        text_of = json.dumps(data, indent=1, default=str)  # default: paths and the like among the arguments
        (folder / f"{data_name or name}.json").write_text(text_of + "\n")
    print(text)
    return folder
