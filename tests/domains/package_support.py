"""Helpers of the domain-package tests: ``etamp`` as a subprocess, a package written to a temporary folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]


def etamp(
    *args: str,
    pythonpath: Path | None = None,
    timeout: float = 180,
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """``etamp ARGS`` in the repository, with ``pythonpath`` (a folder of test packages) importable and
    ``env`` added to the environment."""
    path = os.pathsep.join(str(p) for p in (REPO, pythonpath) if p is not None)
    full = {**os.environ, "PYTHONPATH": path, **(env or {})}
    return subprocess.run(
        [*ETAMP, *args], cwd=REPO, env=full, capture_output=True, text=True, timeout=timeout
    )


def write_package(root: Path, name: str, example: Path, body: str) -> Path:
    """``root/name`` with ``example``'s domain.pddl and stream.pddl and ``body`` as its __init__.py;
    returns ``root`` (for sys.path or PYTHONPATH)."""
    pkg = root / name
    pkg.mkdir(parents=True)
    for f in ("domain.pddl", "stream.pddl"):
        (pkg / f).write_text((example / f).read_text())
    (pkg / "__init__.py").write_text(textwrap.dedent(body))
    return root


def plan_and_validate(tmp_path: Path, port: str, problem: str, *args: str, **kw: Any) -> dict[str, Any]:
    """``etamp plan --package port --problem-name problem ARGS`` succeeds and ``etamp validate`` replays the
    plan as valid (``kw``: for :func:`etamp`); returns the plan file."""
    out = tmp_path / "plan.json"
    plan_args = ("--package", port, "--problem-name", problem, "--budget", "120", "--out", str(out), *args)
    res = etamp("plan", *plan_args, **kw)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    plan = json.loads(out.read_text())
    assert plan["status"] == "succeeded" and plan["actions"]
    res = etamp("validate", str(out), **kw)
    assert res.returncode == 0 and res.stdout.startswith("VALID"), res.stdout + res.stderr
    return plan
