"""A process loads a domain package once and parses its stream file once: the worlds a worker builds for
its jobs read the declarations parsed at load time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import services.planner.pddl.reader as reader
from domains.package import load
from domains.package_eval import PackageBackend

VALUES = json.loads(
    (Path(__file__).resolve().parents[2] / "examples" / "blocks1d" / "problems" / "blocked.json").read_text()
)


def test_worlds_reuse_the_stream_declarations_parsed_at_load(monkeypatch: pytest.MonkeyPatch) -> None:
    package = load("examples.blocks1d")
    assert load("examples.blocks1d") is package  # once per process
    parsed = package.declared.stream_file
    assert {s.name for s in parsed.streams} >= set(package.declared.streams)

    def parse_again(*_args: object, **_kw: object) -> None:
        raise AssertionError("a world parsed the stream file again")

    monkeypatch.setattr(reader, "parse_stream_file", parse_again)
    backend = PackageBackend()
    worlds = [backend.build_world({"package": "examples.blocks1d", "values": VALUES}) for _ in range(2)]
    try:
        for world in worlds:
            assert world.outputs == {s.name: len(s.outputs) for s in parsed.streams}
            assert world.fluents == {s.name: s.fluents for s in parsed.streams}
    finally:
        for world in worlds:
            backend.close_world(world)
