"""``etamp bench streams``: stream evaluation times, world build time and memory per cached world.

Run: ``etamp bench streams [--n 15]`` (pybullet + OMPL in this process; the plans are composed by hand,
domains/pybullet/compose.py, no search). Figures are medians on this machine;
compare them as ratios within one run.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from domains.pybullet.backend import PybulletBackend
from domains.pybullet.compose import Composer, StreamFailed
from domains.registry import make_scene
from domains.scene import scene_to_json


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


_RSS_CHILD = """
import sys
from domains.registry import make_scene
from domains.scene import scene_to_json
from bench.streams import rss_mb
from domains.pybullet.backend import PybulletBackend
from domains.pybullet.compose import Composer, StreamFailed
be = PybulletBackend()
scene = scene_to_json(make_scene(sys.argv[1], int(sys.argv[2]), 0))
be.build_world(scene)  # the first world pays for imports and shared caches
before = rss_mb()
worlds = [be.build_world(scene) for _ in range(10)]
print((rss_mb() - before) / 10)
"""


def _rss_per_world(family: str, bodies: int) -> float:
    """Resident memory each further cached world adds, measured in a fresh process (MB)."""
    out = subprocess.run(
        [sys.executable, "-c", _RSS_CHILD, family, str(bodies)], capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def build_figures(n: int) -> None:
    be = PybulletBackend()
    for family, bodies in [("transport", 2), ("regrasp", 1), ("cook", 3)]:
        scene = scene_to_json(make_scene(family, bodies, 0))
        be.close_world(be.build_world(scene))  # warm: URDF cache, imports
        times, cpus = [], []
        for _ in range(n):
            t, c = time.perf_counter(), time.process_time()
            w = be.build_world(scene)
            times.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
            be.close_world(w)
        per_world = _rss_per_world(family, bodies)
        print(
            f"{family}-{bodies}: world build median {statistics.median(times) * 1000:.1f} ms wall, "
            f"{statistics.median(cpus) * 1000:.1f} ms CPU, RSS per cached world {per_world:.1f} MB"
        )


def stream_figures(n: int) -> None:
    times: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    fails: dict[str, int] = {}

    def record(c: Composer) -> None:
        for (stream, res), cpu_s in zip(c.calls, c.cpu_s, strict=True):
            key = f"{c.scene.family}:{stream}"
            times.setdefault(key, []).append(res.elapsed_s)
            cpu.setdefault(key, []).append(cpu_s)
            fails[key] = fails.get(key, 0) + (not res.ok)

    for seed in range(n):
        for family, bodies in [("transport", 2), ("cook", 2)]:
            c = Composer(make_scene(family, bodies, seed), seed=seed)
            try:
                for b in [f"body{k}" for k in range(bodies, 0, -1)]:
                    c.transfer(b, "region2" if family == "transport" else "sink")
            except StreamFailed:
                pass
            c.eval("sample-grasp", "body1")
            record(c)
            c.close()
        c = Composer(make_scene("regrasp", 1, seed), seed=seed)
        p = c.state["bodies"]["body1"]
        c.eval("test-visible", "body1", p, "camera")
        c.eval("sample-grasp-direction", "body1", p)
        try:
            g, _ = c.pick("body1")
            c.place("body1", "table", g)
        except StreamFailed:
            pass
        record(c)
        c.close()
    head = (
        f"{'family:stream':36s} {'calls':>5s} {'fail':>5s} {'wall med ms':>11s} {'wall p90':>9s} "
        f"{'cpu med ms':>10s}"
    )
    print(head)
    for key in sorted(times):
        ts = sorted(times[key])
        p90 = ts[min(len(ts) - 1, int(0.9 * len(ts)))] * 1000
        med, cmed = statistics.median(ts) * 1000, statistics.median(cpu[key]) * 1000
        print(f"{key:36s} {len(ts):5d} {fails[key]:5d} {med:11.2f} {p90:9.2f} {cmed:10.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="etamp bench streams", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10, help="seeds / repetitions")
    args = parser.parse_args(argv)
    build_figures(args.n)
    stream_figures(args.n)
    return 0


if __name__ == "__main__":
    sys.exit(main())
