"""The validator shares no code with what it checks: no import of the planner, the worker, the domain
models or pybullet, neither in its source nor at run time."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SOURCE = REPO / "services" / "validator"
FORBIDDEN = ("worker", "services.planner", "services.coordinator", "services.bus", "domains", "pybullet")


def _forbidden(name: str) -> bool:
    return any(name == f or name.startswith(f + ".") for f in FORBIDDEN) and name != "pybullet_data"


def test_no_forbidden_import_in_the_source() -> None:
    found = []
    for path in SOURCE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else ([node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            )
            found += [f"{path.name}: {n}" for n in names if _forbidden(n)]
    assert not found, found


_CHILD = """
import json, sys
from services.validator import validate_plan
report = validate_plan(json.load(open(sys.argv[1])))
print(json.dumps({"ok": report.ok, "modules": sorted(sys.modules)}))
"""


def test_no_forbidden_module_is_loaded_while_validating() -> None:
    plan = REPO / "tests" / "validator" / "fixtures" / "cook1.json"
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(plan)],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["ok"]
    assert not [m for m in result["modules"] if _forbidden(m)]
