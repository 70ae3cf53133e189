"""A contract type for ``lint-imports`` (import-linter): a package that may import only what a list allows.

import-linter's own contracts forbid named modules; the planner's rule is an allow-list instead ("the
standard library, numpy and pydantic, and itself"), so that a new dependency breaks the contract rather
than slipping past a list of forbidden ones. Registered in pyproject.toml's ``[tool.importlinter]``::

    contract_types = ["allowed_imports: tests.lint_support.AllowedImportsContract"]

It needs ``include_external_packages = true``: third-party and standard-library imports are then in the
graph (as top-level names), and function-level imports are seen like any other.
"""

from __future__ import annotations

import sys
from typing import Any

from grimp import ImportGraph
from importlinter import Contract, ContractCheck, fields, output


def _within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


class AllowedImportsContract(Contract):
    """``source_modules`` (and everything in them) import only the standard library, ``allowed_modules``
    and modules inside the same source package."""

    type_name = "allowed_imports"

    source_modules = fields.ListField(subfield=fields.ModuleField())
    allowed_modules = fields.ListField(subfield=fields.ModuleField(), required=False)

    def check(self, graph: ImportGraph, verbose: bool) -> ContractCheck:
        allowed = [m.name for m in self.allowed_modules or []]
        illegal: list[dict[str, Any]] = []
        for source in self.source_modules:
            if source.name not in graph.modules:
                raise ValueError(f"Module '{source.name}' does not exist.")
            for importer in sorted({source.name} | graph.find_descendants(source.name)):
                for imported in sorted(graph.find_modules_directly_imported_by(importer)):
                    if _within(imported, source.name) or imported.split(".")[0] in sys.stdlib_module_names:
                        continue
                    if any(_within(imported, a) for a in allowed):
                        continue
                    lines = sorted(
                        d["line_number"]
                        for d in graph.get_import_details(importer=importer, imported=imported)
                    )
                    illegal.append(
                        {"source": source.name, "importer": importer, "imported": imported, "lines": lines}
                    )
        return ContractCheck(kept=not illegal, metadata={"illegal": illegal, "allowed": allowed})

    def render_broken_contract(self, check: ContractCheck) -> None:
        allowed = ", ".join(["the standard library", *check.metadata["allowed"]])
        for item in check.metadata["illegal"]:
            where = ", ".join(f"l.{n}" for n in item["lines"]) or "l.?"
            output.print_error(
                f"{item['importer']} imports {item['imported']} ({where}): {item['source']} may "
                f"import only {allowed} and itself",
                bold=False,
            )
        output.new_line()
