"""Benchmarks: ``etamp bench NAME`` runs ``main(argv)`` of ``bench/<name>.py`` (bench/cli.py)."""

from __future__ import annotations

import sys
from pathlib import Path

SOURCE_TREE = Path(__file__).resolve().parents[1]


def use_test_helpers() -> None:
    """Make the test suite's helpers importable (``tests/`` is not an installed package): a few benchmarks
    compose plans or toy searches with them, so they run from a source tree only."""
    if not (SOURCE_TREE / "tests" / "__init__.py").is_file():
        raise RuntimeError(
            f"this benchmark uses the test suite's helpers: run it from a source tree ({SOURCE_TREE} "
            "has no tests/)"
        )
    if str(SOURCE_TREE) not in sys.path:
        sys.path.append(str(SOURCE_TREE))
