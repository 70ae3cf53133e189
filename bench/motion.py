"""``etamp bench motion``: one motion plan, the stream against the old path, in one process.

The problems are realistic: base poses and arm configurations that the inverse-kinematics stream finds
for every body of each scene (at its pose, and at a sampled placement in every region, with the same
grasp), paired the way a plan pairs them: from the previous stop to the body, and carrying it from its
pose to each placement. For each problem, the stream (``plan-base-motion`` / ``plan-holding-base-motion``
on cook, ``plan-free-motion`` / ``plan-holding-motion`` on transport) against the path before issue 23,
run right after it on the same problem: the straight line, else RRTConnect, shortcutting and the dense
re-check, every state checked by the full pybullet check (``World.collision``). Times are this
thread's CPU (robust to a loaded machine) and wall. Every path the stream returns is checked again
densely by the full check (``rejected``: must be 0). Writes ``motion.md`` and ``.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from bench import report

TARGET_BASE_MS = 2.0  # issue 23: base motion median
GRASPS = 4  # grasps tried per body until one reaches it


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="etamp bench motion", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["cook-3", "cook-6", "transport-3"], metavar="TASK")
    p.add_argument("--seeds", type=int, default=5, help="scene seeds per task (default 5)")
    p.add_argument("--out", type=Path, default=None, help="results folder (default today's)")
    return p


def _problems(backend: Any, world: Any, model: Any, rng: Any, seed: int) -> list[dict[str, Any]]:
    """Pairs of configurations the streams produce, each with the state it is planned in."""
    from services.planner.evaluation import EvalRequest

    state = model.initial_state()
    start = list(world.initial_conf()[:3]) if world.mobile else list(world.initial_conf())
    stream = "sample-grasp-direction" if world.scene.family == "regrasp" else "sample-grasp"
    out: list[dict[str, Any]] = []
    prev = start
    for k, body in enumerate(sorted(state["bodies"])):
        pose = state["bodies"][body]
        grasps = [c[0] for c in model.discrete_choices(stream, [body, pose], state)]
        order = rng.permutation(len(grasps))[:GRASPS]
        for n, g in enumerate(grasps[i] for i in order):
            seed_ik = seed * 1000 + k * 37 + n * 7
            here = backend.evaluate(
                world, EvalRequest("inverse-kinematics", (body, pose, g), state, seed_ik, 1)
            )
            if not here.ok:
                continue
            conf = here.outputs[0][0]
            out.append({"state": state, "q1": prev, "q2": conf, "held": None})  # drive or reach to it
            prev = conf
            held_state = {**state, "held": {"body": body, "grasp": g}}
            for m, region in enumerate(r.name for r in world.scene.regions):
                place = backend.evaluate(
                    world, EvalRequest("sample-pose", (body, region), state, seed_ik + m, 1)
                )
                if not place.ok:
                    continue
                req = EvalRequest("inverse-kinematics", (body, place.outputs[0][0], g), state, seed_ik + m, 1)
                there = backend.evaluate(world, req)
                if there.ok:  # carry the body from its pose to the placement
                    out.append(
                        {"state": held_state, "q1": conf, "q2": there.outputs[0][0], "held": (body, g)}
                    )
            break  # one grasp that reaches the body is enough
    return out


def _old(world: Any, problem: dict[str, Any], seed: int) -> Any:
    """The motion as planned before issue 23: every state checked in full, no broad phase, no memo."""
    from domains.pybullet import motion
    from domains.pybullet.streams.motions import ARM_TIMEOUT_S, _floor_bounds

    world.set_state(problem["state"])
    world.attach(*problem["held"]) if problem["held"] else world.attach(None)
    if world.mobile:
        arm = list(problem["state"]["robot"][3:])
        lo, hi = _floor_bounds(world)

        def valid(b):
            world.set_conf([*b, *arm])
            return world.collision() is None

        return motion.plan(problem["q1"], problem["q2"], lo, hi, valid, seed, ARM_TIMEOUT_S)[0]

    def valid_arm(q):
        world.set_conf(q)
        return world.collision() is None

    return motion.plan(
        problem["q1"], problem["q2"], world.lower, world.upper, valid_arm, seed, ARM_TIMEOUT_S
    )[0]


def _rejected(world: Any, problem: dict[str, Any], path: list[list[float]]) -> bool:
    """Whether the full check finds a colliding state on ``path`` (densified)."""
    from domains.pybullet import motion

    world.set_state(problem["state"])
    world.attach(*problem["held"]) if problem["held"] else world.attach(None)

    def valid(q):
        world.set_conf(q)
        return world.collision() is None

    return motion.first_invalid(path, valid) is not None


def _timed(fn: Any) -> tuple[Any, float, float]:
    c, w = time.thread_time(), time.perf_counter()
    out = fn()
    return out, (time.thread_time() - c) * 1000, (time.perf_counter() - w) * 1000


def measure(task: str, seeds: int) -> list[dict[str, Any]]:
    import numpy as np

    from bench.runs import parse_task
    from domains.pybullet.backend import PybulletBackend
    from domains.registry import make_model, make_scene
    from domains.scene import scene_to_json
    from services.planner.evaluation import EvalRequest

    t = parse_task(task)
    backend = PybulletBackend()
    rows = []
    for seed in range(seeds):
        scene = make_scene(t.family, t.bodies, 100 + seed)  # scene seeds the plan benchmark does not use
        world = backend.build_world(scene_to_json(scene))
        model = make_model(scene)
        rng = np.random.default_rng(seed)
        for k, prob in enumerate(_problems(backend, world, model, rng, seed)):
            kind = ("base" if world.mobile else "arm") + ("-holding" if prob["held"] else "")
            stream = {
                "base": "plan-base-motion",
                "base-holding": "plan-holding-base-motion",
                "arm": "plan-free-motion",
                "arm-holding": "plan-holding-motion",
            }[kind]
            inputs = (prob["q1"], prob["q2"], *(prob["held"] or ()))
            req = EvalRequest(stream, inputs, prob["state"], 1000 * seed + k, 1)
            new, new_cpu, new_wall = _timed(lambda req=req, world=world: backend.evaluate(world, req))
            old, old_cpu, old_wall = _timed(lambda prob=prob, world=world, s=req.seed: _old(world, prob, s))
            path = new.outputs[0][0]["path"] if new.ok else None
            if path is not None and world.mobile:
                path = [q[:3] for q in path]
                arm = list(prob["state"]["robot"][3:])
                full = [[*q, *arm] for q in path]
            else:
                full = path
            rows.append(
                {
                    "task": task,
                    "seed": 100 + seed,
                    "kind": kind,
                    "new_ok": new.ok,
                    "old_ok": old is not None,
                    "new_cpu_ms": new_cpu,
                    "old_cpu_ms": old_cpu,
                    "new_wall_ms": new_wall,
                    "old_wall_ms": old_wall,
                    "rejected": bool(full is not None and _rejected(world, prob, full)),
                    "waypoints": len(path) if path else 0,
                }
            )
        backend.close_world(world)
    return rows


def table(rows: list[dict[str, Any]], command: str) -> str:
    cells: list[list[Any]] = []
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["kind"]), []).append(r)
        groups.setdefault(("all", r["kind"].split("-")[0]), []).append(r)
    for (task, kind), grp in groups.items():
        med = {k: statistics.median(r[f"{k}_cpu_ms"] for r in grp) for k in ("new", "old")}
        p90 = {k: report.percentile([r[f"{k}_cpu_ms"] for r in grp], 90) for k in ("new", "old")}
        wall = {k: statistics.median(r[f"{k}_wall_ms"] for r in grp) for k in ("new", "old")}
        solved = f"{sum(r['new_ok'] for r in grp)} / {sum(r['old_ok'] for r in grp)}"
        cells.append(
            [
                task,
                kind,
                len(grp),
                solved,
                f"{med['new']:.2f} / {med['old']:.2f}",
                f"x{med['old'] / max(med['new'], 1e-9):.1f}",
                f"{p90['new']:.2f} / {p90['old']:.2f}",
                f"{wall['new']:.2f} / {wall['old']:.2f}",
                sum(r["rejected"] for r in grp),
            ]
        )
    header = ["task", "kind", "problems", "solved (new / old)", "CPU median ms (new / old)", "ratio"]
    header += ["CPU p90 ms (new / old)", "wall median ms (new / old)", "rejected by the full check"]
    lines = [report.markdown_table(header, cells, "llrrrrrrr")]
    base = [r["new_cpu_ms"] for r in rows if r["kind"].startswith("base")]
    verdict = ""
    if base:
        m = statistics.median(base)
        met = "met" if m < TARGET_BASE_MS else "MISSED"
        verdict = f"\nBase motion median (CPU): {m:.2f} ms (target < {TARGET_BASE_MS:g} ms: {met}).\n"
    return (
        f"# One motion plan: the stream against the path before issue 23\n\nCommand: `{command}`\n\n"
        "Each problem is planned by the stream, then by the old path right after it (same process, same "
        "problem); times are the thread's CPU and wall, in milliseconds. Rows 'all' pool the tasks.\n\n"
        + "\n".join(lines)
        + "\n"
        + verdict
    )


def refused(tasks: list[str], families: tuple[str, ...], seeds: int) -> bool:
    """Whether ``--tasks`` names a task outside ``families`` or ``--seeds`` is below 1 (said on stderr)."""
    from bench.runs import parse_task

    try:
        for t in tasks:
            if parse_task(t).family not in families:
                raise ValueError(f"{t} (one of the families {', '.join(families)})")
    except ValueError as exc:
        print(f"error: --tasks: {exc}", file=sys.stderr)
        return True
    if seeds < 1:
        print("error: --seeds must be >= 1", file=sys.stderr)
        return True
    return False


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    command = "etamp bench motion " + " ".join(argv if argv is not None else sys.argv[1:])
    if refused(args.tasks, ("cook", "transport", "regrasp"), args.seeds):
        return 2
    rows = [r for t in args.tasks for r in measure(t, args.seeds)]
    report.write_table(args.out, "motion", table(rows, command), {"command": command, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
