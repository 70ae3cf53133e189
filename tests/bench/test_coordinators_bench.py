"""``etamp bench coordinators`` end to end on small numbers: a private cluster, real processes, a report."""

from __future__ import annotations

import pytest

from bench import coordinators


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_store_and_failover_parts_report(capsys) -> None:
    assert (
        coordinators.main(
            [
                "--parts",
                "store",
                "failover",
                "--store-jobs",
                "8",
                "--repeats",
                "1",
                "--lease-s",
                "1",
                "--job-s",
                "3",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "| PostgreSQL - SQLite |" in out and "## Failover" in out
    row = next(line for line in out.splitlines() if line.startswith("| 0 |"))
    assert "succeeded" in row, row
