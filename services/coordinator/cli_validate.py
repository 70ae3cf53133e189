"""``etamp validate plan.json``: check a plan file with the independent validator (``services/validator``).

Exit status: 0 valid, 1 invalid, 2 a usage error (no such file, not JSON, a bad flag). With ``--pybullet``
the plan is also replayed in the planner's own pybullet world (``domains/pybullet/replay.py``) as a second
opinion; when the two disagree that is a bug in one of them, reported on stderr with exit status 3.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from domains.verdict import verdict
from services.errors import CliError

EXIT_DISAGREE = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", help="plan file written by `etamp plan --out`")
    parser.add_argument(
        "--step", type=float, default=0.01, help="interpolation step in rad / m (default 0.01)"
    )
    parser.add_argument(
        "--pybullet",
        action="store_true",
        help="also replay the plan in the planner's pybullet world (a second opinion); "
        "exit 3 when the two disagree",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    path = Path(args.plan)
    if not path.is_file():
        raise CliError(f"no such plan file: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CliError(f"{path} is not JSON: {exc}") from None
    except UnicodeDecodeError:
        raise CliError(f"{path} is not a text file") from None
    if not args.step > 0:
        raise CliError("--step must be positive")
    scene = data.get("scene") if isinstance(data, dict) else None
    if isinstance(scene, dict) and scene.get("package") is not None:  # replayed by the package it names
        return _package_plan(data, args)
    from services.validator import validate_plan

    report = validate_plan(data, step=args.step)
    second = None
    if args.pybullet:
        from domains.pybullet.replay import validate_plan as replay_in_pybullet

        second = replay_in_pybullet(data, step=args.step)
    if args.json:
        out = report.to_json()
        if second is not None:
            out["pybullet"] = {
                "ok": second.ok,
                "issues": list(second.issues),
                "states_checked": second.states_checked,
            }
        print(json.dumps(out, indent=1))
    else:
        print(report.text())
        if second is not None:
            checked = f"{second.states_checked} states checked"
            print("second opinion (pybullet replay): " + verdict(second.ok, checked, second.issues, sep=", "))
    if second is not None and second.ok != report.ok:
        found = "valid" if report.ok else "invalid"
        print(
            f"etamp validate: the independent validator finds the plan {found}, the pybullet replay does "
            "not: one of them has a bug; please report it with this plan file",
            file=sys.stderr,
        )
        return EXIT_DISAGREE
    return 0 if report.ok else 1


def _package_plan(data: dict[str, Any], args: argparse.Namespace) -> int:
    """A domain package's plan: replayed with the package's semantics (domains/package_replay.py) and
    checked by its ``validate`` hook, when it has one."""
    from domains.package import PackageError
    from domains.package_eval import StreamBroken
    from domains.package_replay import replay

    if args.pybullet:
        raise CliError(
            "--pybullet replays the built-in families' plans; a domain package's plan is checked by its "
            "own semantics and validate hook"
        )
    try:
        issues = replay(data)
    except (PackageError, StreamBroken, KeyError, TypeError, ValueError) as exc:
        raise CliError(
            f"cannot replay the plan of domain package {data['scene'].get('package')!r}: {exc}"
        ) from None
    ok = not issues
    if args.json:
        print(
            json.dumps(
                {
                    "ok": ok,
                    "issues": issues,
                    "actions": len(data.get("actions", [])),
                    "package": data["scene"].get("package"),
                },
                indent=1,
            )
        )
    else:
        package = data["scene"].get("package")
        checked = f"{len(data.get('actions', []))} actions of domain package {package} replayed"
        print(verdict(ok, checked, issues))
    return 0 if ok else 1
