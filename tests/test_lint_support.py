"""The allow-list contract behind ``lint-imports``' "the planner is pure" rule, on small import graphs."""

from __future__ import annotations

from grimp import ImportGraph

from tests.lint_support import AllowedImportsContract


def graph(*imports: tuple[str, str, int]) -> ImportGraph:
    g = ImportGraph()
    for name in ("pure", "pure.search", "pure.search.tree", "other", "other.cli"):
        g.add_module(name)
    for external in ("numpy", "zenoh", "os", "__future__"):
        g.add_module(external, is_squashed=True)
    for importer, imported, line in imports:
        g.add_import(
            importer=importer, imported=imported, line_number=line, line_contents=f"import {imported}"
        )
    return g


def contract() -> AllowedImportsContract:
    return AllowedImportsContract(
        name="pure is pure",
        session_options={"root_packages": ["pure", "other"]},
        contract_options={"source_modules": ["pure"], "allowed_modules": ["numpy"]},
    )


def test_the_standard_library_the_allowed_packages_and_itself_are_kept() -> None:
    check = contract().check(
        graph(
            ("pure.search.tree", "os", 3),
            ("pure.search.tree", "__future__", 1),
            ("pure.search", "numpy", 5),
            ("pure.search", "pure.search.tree", 6),
            ("other.cli", "zenoh", 2),
        ),
        verbose=False,
    )  # other may import anything
    assert check.kept


def test_a_third_party_or_sibling_import_breaks_it_naming_the_module_and_line() -> None:
    check = contract().check(
        graph(
            ("pure.search.tree", "zenoh", 12), ("pure.search", "other.cli", 40), ("pure.search", "numpy", 3)
        ),
        verbose=False,
    )
    assert not check.kept
    assert [(i["importer"], i["imported"], i["lines"]) for i in check.metadata["illegal"]] == [
        ("pure.search", "other.cli", [40]),
        ("pure.search.tree", "zenoh", [12]),
    ]
