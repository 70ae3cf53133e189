"""Helpers of the domain-package tests: ``etamp`` as a subprocess, a package written to a temporary folder."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ETAMP = [sys.executable, "-c", "import sys; from services.cli import main; sys.exit(main())"]


def etamp(
    *args: str, pythonpath: Path | None = None, timeout: float = 180
) -> subprocess.CompletedProcess[str]:
    """``etamp ARGS`` in the repository, with ``pythonpath`` (a folder of test packages) importable."""
    path = os.pathsep.join(str(p) for p in (REPO, pythonpath) if p is not None)
    env = {**os.environ, "PYTHONPATH": path}
    return subprocess.run([*ETAMP, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)


def write_package(root: Path, name: str, example: Path, body: str) -> Path:
    """``root/name`` with ``example``'s domain.pddl and stream.pddl and ``body`` as its __init__.py;
    returns ``root`` (for sys.path or PYTHONPATH)."""
    pkg = root / name
    pkg.mkdir(parents=True)
    for f in ("domain.pddl", "stream.pddl"):
        (pkg / f).write_text((example / f).read_text())
    (pkg / "__init__.py").write_text(textwrap.dedent(body))
    return root
