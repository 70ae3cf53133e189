"""``etamp bench arm_split``: where a fixed-base arm motion's CPU goes, the figures behind not adopting VAMP.

VAMP (issue 23's optional item) would replace the planner's own work: RRTConnect's edge checks and the
shortcutting. Its sphere model disagrees with pybullet's meshes on some configurations, so the straight line
tried first and the dense re-check of the returned path stay with the full check, and so does a fallback for
the paths that re-check rejects. This benchmark plans the motions of ``etamp bench motion`` (the same
problems: IK stops for every body, carried to every region) with the streams as they are and splits each
one's thread CPU into: RRTConnect's edges (``_DenseMotions.checkMotion``), shortcutting (``_shortcut``,
whose tries are whole-path checks), the other whole-path checks (the straight line, the candidates, the
final dense re-check) and the rest (OMPL's own search, set-up). Writes ``arm_split.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bench import report

PARTS = ("edges", "shortcut", "paths", "rest")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench arm_split", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["transport-3", "regrasp"], metavar="TASK")
    p.add_argument("--seeds", type=int, default=5, help="scene seeds per task (default 5)")
    p.add_argument("--out", type=Path, default=None, help="results folder (default today's)")
    return p


@contextmanager
def _timed(spent: Counter[str]) -> Iterator[None]:
    """Thread CPU per part while the block runs (the functions wrapped, then put back)."""
    from domains.pybullet import motion

    def wrap(owner: Any, name: str, part: str) -> Callable[..., Any]:
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[part] += time.thread_time() - t0

        setattr(owner, name, timed)
        return fn

    saved = [
        (motion._DenseMotions, "checkMotion", wrap(motion._DenseMotions, "checkMotion", "edges")),
        (motion, "_shortcut", wrap(motion, "_shortcut", "shortcut")),
        (motion, "first_invalid", wrap(motion, "first_invalid", "paths+shortcut")),
    ]
    try:
        yield
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)


def measure(task: str, seeds: int) -> list[dict[str, Any]]:
    import numpy as np

    from bench.motion import _problems
    from bench.runs import parse_task
    from domains.pybullet.backend import PybulletBackend
    from domains.registry import make_model, make_scene
    from domains.scene import scene_to_json
    from services.planner.evaluation import EvalRequest

    t = parse_task(task)
    backend = PybulletBackend()
    rows = []
    for seed in range(seeds):
        scene = make_scene(t.family, t.bodies, 100 + seed)  # the scenes of etamp bench motion
        world = backend.build_world(scene_to_json(scene))
        rng = np.random.default_rng(seed)
        for k, prob in enumerate(_problems(backend, world, make_model(scene), rng, seed)):
            stream = "plan-holding-motion" if prob["held"] else "plan-free-motion"
            inputs = (prob["q1"], prob["q2"], *(prob["held"] or ()))
            req = EvalRequest(stream, inputs, prob["state"], 1000 * seed + k, 1)
            spent: Counter[str] = Counter()
            with _timed(spent):
                t0 = time.thread_time()
                ok = backend.evaluate(world, req).ok
                total = time.thread_time() - t0
            paths = spent["paths+shortcut"] - spent["shortcut"]  # the shortcut's tries are path checks
            parts = {"edges": spent["edges"], "shortcut": spent["shortcut"], "paths": paths}
            parts["rest"] = max(0.0, total - sum(parts.values()))
            rows.append(
                {"task": task, "kind": stream, "ok": ok, "cpu_ms": total * 1000}
                | {f"{p}_ms": v * 1000 for p, v in parts.items()}
            )
        backend.close_world(world)
    return rows


def table(rows: list[dict[str, Any]], command: str) -> str:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["task"], []).append(r)
        groups.setdefault("all", []).append(r)
    cells = []
    for task, grp in groups.items():
        total = sum(r["cpu_ms"] for r in grp)
        shares = [f"{sum(r[f'{p}_ms'] for r in grp) / max(total, 1e-9):.0%}" for p in PARTS]
        median = statistics.median(r["cpu_ms"] for r in grp)
        cells.append([task, len(grp), sum(r["ok"] for r in grp), f"{median:.2f}", f"{total:.0f}", *shares])
    header = ["task", "motions", "solved", "CPU median ms", "CPU total ms"]
    header += ["RRTConnect's edges", "shortcutting", "other whole-path checks", "the rest"]
    return (
        "# Where an arm motion's CPU goes\n\n"
        f"Command: `{command}`\n\n"
        "Shares of the motions' summed thread CPU. VAMP would take over the edges and the shortcutting; the "
        "other whole-path checks (the straight line, the final dense re-check) stay with the full check.\n\n"
        + report.markdown_table(header, cells, "lrrrrrrrr")
        + "\n"
    )


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench arm_split " + " ".join(argv if argv is not None else sys.argv[1:])
    from bench.motion import refused

    if refused(args.tasks, ("transport", "regrasp"), args.seeds):
        return 2
    rows = [r for t in args.tasks for r in measure(t, args.seeds)]
    report.write_table(args.out, "arm_split", table(rows, command), {"command": command, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
