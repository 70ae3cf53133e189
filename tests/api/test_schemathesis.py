"""Property-based tests of the live service from its own OpenAPI document (schemathesis 4): no request,
however odd, gets a server error, and every answer matches the document. Bounded in examples and time."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.api.runner_support import ScriptedRunner

# Checks that do not apply here: the API has no auth (ignored_auth, object_level_authorization); a job's
# plan and recording exist only once it finished, so "created resource not found" right after POST /jobs
# is the documented 404 (ensure_resource_availability); a custom scene's semantic checks (e.g. overlapping
# bodies) reject some schema-valid scenes by design (positive_data_acceptance).
EXCLUDED = [
    "ignored_auth",
    "object_level_authorization",
    "ensure_resource_availability",
    "positive_data_acceptance",
]


@pytest.mark.timeout(180)
def test_schemathesis_finds_no_server_error(make_service, tmp_path: Path):
    cli = shutil.which("schemathesis", path=str(Path(sys.executable).parent))
    if cli is None:
        pytest.skip("schemathesis is not installed next to this Python")
    live = make_service(ScriptedRunner(steps=2, step_s=0.005), max_running=4)
    cmd = [
        cli, "run", f"{live.url}/openapi.json",
        "--checks", "all", "--exclude-checks", ",".join(EXCLUDED),
        "--max-examples", "8", "--max-time", "45", "--workers", "1", "--seed", "7",
        "--request-timeout", "10",
    ]  # fmt: skip
    result = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=150)
    tail = result.stdout[-6000:] + result.stderr[-2000:]
    assert result.returncode == 0, tail
    jobs = live.client.get("/jobs", params={"limit": 1}).json()
    assert jobs["total"] > 0, "schemathesis submitted jobs"
