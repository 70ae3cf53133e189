"""Shared by the search tests: a tree walker (the toy set-up is ``domains.toy.in_process.toy``)."""

from __future__ import annotations

from collections.abc import Iterator

from services.planner.search.tree import Node


def walk(node: Node) -> Iterator[Node]:
    yield node
    for child in node.children:
        yield from walk(child)
