"""S-expressions with line numbers: the lexical layer of the PDDL and stream parsers.

Why our own: PyPI's ``pddl`` package parses domains and problems but not PDDLStream's ``stream.pddl``
(``:stream``, ``:inputs``, ``:outputs``, ``:certified``), and its errors do not say which line failed. PDDL's
syntax is tiny, so a tokenizer plus a tree of :class:`SList` / :class:`Sym` that remember their line is
enough, and every error can name the file, the line and what was expected.
"""

from __future__ import annotations

from collections.abc import Iterator


class PddlSyntaxError(ValueError):
    """Malformed PDDL: ``file:line: message``."""

    def __init__(self, file: str, line: int, message: str) -> None:
        super().__init__(f"{file}:{line}: {message}")
        self.file, self.line, self.message = file, line, message


class Sym(str):
    """A symbol (lower-cased, PDDL is case-insensitive) that remembers its source line."""

    line: int

    def __new__(cls, text: str, line: int = 0) -> Sym:
        obj = super().__new__(cls, text)
        obj.line = line
        return obj


class SList(list):
    """A parenthesised list that remembers the line of its opening parenthesis."""

    def __init__(self, items: list | None = None, line: int = 0) -> None:
        super().__init__(items or [])
        self.line = line


SExpr = Sym | SList


def _tokens(text: str) -> Iterator[tuple[str, int]]:
    line, i, n = 1, 0, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            i += 1
        elif c.isspace():
            i += 1
        elif c == ";":
            while i < n and text[i] != "\n":
                i += 1
        elif c in "()":
            yield c, line
            i += 1
        else:
            j = i
            while j < n and not text[j].isspace() and text[j] not in "();":
                j += 1
            yield text[i:j], line
            i = j


def parse_sexprs(text: str, file: str = "<string>") -> list[SExpr]:
    """All top-level expressions of ``text``; raises :class:`PddlSyntaxError` on unbalanced parentheses."""
    stack: list[SList] = [SList([], 1)]
    for tok, line in _tokens(text):
        if tok == "(":
            stack.append(SList([], line))
        elif tok == ")":
            if len(stack) == 1:
                raise PddlSyntaxError(file, line, "unexpected ')': no '(' is open here")
            done = stack.pop()
            stack[-1].append(done)
        else:
            stack[-1].append(Sym(tok.lower(), line))
    if len(stack) > 1:
        opened = stack[-1].line
        raise PddlSyntaxError(file, opened, "expected ')' to close the '(' opened on this line, found end of file")
    return list(stack[0])


def to_text(expr: object) -> str:
    """Serialise a tree (SList / list / tuple of str) back to PDDL text."""
    if isinstance(expr, list | tuple):
        return "(" + " ".join(to_text(e) for e in expr) + ")"
    return str(expr)


def line_of(expr: object, default: int = 0) -> int:
    return getattr(expr, "line", default)
