"""``etamp bench package``: what a domain package's stream costs on a worker beyond the function itself.

Each row evaluates one stream of ``examples.blocks1d`` through the worker's package layer
(``domains/package_eval.py``: seeding, generator resumption, output checks) ``--n`` times, against calling
the stream's function directly the same number of times in the same process: the difference per evaluation
is the layer's overhead (target: under 1 ms). Rows: a test stream; a generator's first sample of new
instances; the n-th sample of one instance resumed (the live generator); a deterministic generator.
Writes ``package.md`` and ``.json`` to ``--out`` (default bench/results/<date>/).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from itertools import islice
from pathlib import Path
from typing import Any

from bench import report


def _time(fn, n: int) -> float:
    start = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - start) / n


def measure(n: int, repeats: int) -> list[dict[str, Any]]:
    import examples.blocks1d as pkg
    from domains.package_eval import PackageWorld
    from services.planner.evaluation import EvalRequest

    values = json.loads((Path(pkg.__file__).parent / "problems" / "blocked.json").read_text())
    world = PackageWorld({"family": "package", "package": "examples.blocks1d", "values": values})
    a, b, grey = values["a"], values["b"], values["grey"]
    rows = []
    cases = {
        "test-cfree (a test)": (
            lambda i: pkg.test_cfree(a, 0.1 + i * 1e-6, b, 0.675),
            lambda i: world.evaluate(
                EvalRequest("test-cfree", (a, 0.1 + i * 1e-6, b, 0.675), None, seed=i, instance_seed=i)
            ),
        ),
        "sample-pose, first sample of a new instance": (
            lambda i: next(iter(pkg.sample_pose({**a, "width": 0.1 + i * 1e-9}, grey))),
            lambda i: world.evaluate(
                EvalRequest(
                    "sample-pose", ({**a, "width": 0.1 + i * 1e-9}, grey), None, seed=i, instance_seed=i
                )
            ),
        ),
        "sample-pose, next sample of one instance": (
            _resumed_direct(pkg, a, grey),
            lambda i: world.evaluate(
                EvalRequest("sample-pose", (a, grey), None, seed=i, index=i, instance_seed=7)
            ),
        ),
        "inverse-kinematics (deterministic)": (
            lambda i: next(iter(pkg.inverse_kinematics(a, 0.1 + i * 1e-6))),
            lambda i: world.evaluate(
                EvalRequest("inverse-kinematics", (a, 0.1 + i * 1e-6), None, seed=i, instance_seed=i)
            ),
        ),
    }
    for name, (direct, layered) in cases.items():
        d, w = [], []
        for _ in range(repeats):  # interleaved, so drifts of the machine hit both alike
            d.append(_time(direct, n))
            w.append(_time(layered, n))
        dm, wm = statistics.median(d), statistics.median(w)
        rows.append(
            {
                "stream": name,
                "direct_us": round(dm * 1e6, 2),
                "package_us": round(wm * 1e6, 2),
                "overhead_us": round((wm - dm) * 1e6, 2),
            }
        )
    return rows


def _resumed_direct(pkg: Any, block: Any, region: Any):
    gen = pkg.sample_pose(block, region)
    return lambda i: next(islice(gen, 1))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="etamp bench package", description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=2000, help="evaluations per timing (default 2000)")
    p.add_argument("--repeats", type=int, default=5, help="interleaved timings per row (default 5)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    rows = measure(args.n, args.repeats)
    command = "etamp bench package " + " ".join(argv if argv is not None else sys.argv[1:])
    text = (
        f"# The package layer's cost per evaluation (medians of {args.repeats} x {args.n})\n\n"
        f"Command: `{command}`\n\n"
        + report.markdown_table(
            ["stream", "function alone (us)", "through the package layer (us)", "overhead (us)"],
            ([r["stream"], r["direct_us"], r["package_us"], r["overhead_us"]] for r in rows),
            "lrrr",
        )
        + "\n\nTarget: under 1 ms (1000 us) of overhead per evaluation.\n"
    )
    report.write_table(args.out, "package", text, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
