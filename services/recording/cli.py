"""``etamp record PLAN.json [-o OUT.rrd]``: a Rerun recording of an existing plan file (world + plan).

For a plan written by ``etamp plan --out`` (or fetched from ``GET /jobs/{id}/plan``): the scene and the
animated plan, without the search (which only a live run can record). Open the result with
``rerun OUT.rrd``. (Register it in ``services/cli.py``'s ``COMMANDS`` as
``"record": ("services.recording.cli", "write a Rerun recording of a plan file")``.)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", type=Path, help="plan file (JSON, as written by `etamp plan --out`)")
    parser.add_argument(
        "-o", "--out", type=Path, help="recording to write (default: the plan's name with .rrd)"
    )
    parser.add_argument("--job-id", help="recording id (default: the plan file's stem)")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="joint speed of the animation, rad/s (default 1)"
    )


def _load(path: Path) -> dict[str, Any]:
    from services.errors import CliError

    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise CliError(f"no plan file at {path}: pass the JSON that `etamp plan --out` wrote") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CliError(f"cannot read {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise CliError(f"{path} is not JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("scene"), dict)
        or not isinstance(data.get("actions", []), list)
    ):
        raise CliError(f"{path} is not a plan file: it needs a 'scene' object and an 'actions' list")
    return data


def run(args: argparse.Namespace) -> int:
    from services.errors import CliError
    from services.recording import JobRecording

    plan = _load(args.plan)
    if not args.speed > 0:
        raise CliError(f"--speed must be > 0, got {args.speed}")
    out = args.out or args.plan.with_suffix(".rrd")
    rec = JobRecording(out, args.job_id or args.plan.stem)
    rec.plan(plan, speed=args.speed)
    rec.close()
    if rec.errors:
        raise CliError(
            f"the recording {out} is incomplete: {rec.errors} step(s) failed (see the warning above)"
        )
    print(f"wrote {out} ({len(plan.get('actions', []))} actions); open it with: rerun {out}")
    return 0
