"""``etamp bench search_wait``: what the tree search's own wait for a finished evaluation costs.

The search (services/planner/search/engine.py) keeps every in-flight evaluation's future and, after each
wake-up, calls ``concurrent.futures.wait(in_flight, return_when=FIRST_COMPLETED)``, which takes each
future's lock: its CPU per call grows with the number in flight. This measures that call alone (one future
finished, the rest pending) for the in-flight counts a fleet means (2 per slot): the ceiling it puts on one
job's evaluation rate, beside the bus's own cost (``etamp bench dispatch``), for docs/capacity.md.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path
from typing import Any

from bench import report


def cost_us(in_flight: int, calls: int) -> float:
    """CPU microseconds per wait() call over ``in_flight`` futures, one of them finished."""
    futures: list[Future[int]] = [Future() for _ in range(in_flight)]
    t0 = time.thread_time()
    for _ in range(calls):
        done: Future[int] = Future()
        done.set_result(1)
        futures[0] = done
        wait(futures, timeout=0, return_when=FIRST_COMPLETED)
    return (time.thread_time() - t0) / calls * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="etamp bench search_wait", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--in-flight", default="2,16,64,128,512", help="in-flight counts (default 2,16,64,128,512)"
    )
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--out", type=Path, help="results folder (default bench/results/<today>)")
    args = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for n in (int(x) for x in args.in_flight.split(",")):
        us = cost_us(n, args.calls)
        rows.append({"in_flight": n, "us_per_wait": us, "max_wakeups_per_s": 1e6 / us})
    load = os.getloadavg()
    lines = [
        "## The tree search's wait over its in-flight futures (CPU per call, one finished)",
        "",
        f"`etamp bench search_wait --calls {args.calls}`; {os.cpu_count()} cores, load average "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}",
        "",
        report.markdown_table(
            ["in flight", "CPU us per wait()", "wake-ups/s one core allows"],
            ([r["in_flight"], f"{r['us_per_wait']:.1f}", f"{r['max_wakeups_per_s']:.0f}"] for r in rows),
            "rrr",
        ),
        "",
    ]
    report.write_table(args.out, "search_wait", "\n".join(lines), {"rows": rows, "load": load})
    return 0
