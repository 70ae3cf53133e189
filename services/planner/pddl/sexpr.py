"""S-expressions with line numbers: the lexical layer of the PDDL and stream parsers.

Why our own: PyPI's ``pddl`` package parses domains and problems but not PDDLStream's ``stream.pddl``
(``:stream``, ``:inputs``, ``:outputs``, ``:certified``), and its errors do not say which line failed. PDDL's
syntax is tiny, so a tokenizer plus a tree of :class:`SList` / :class:`Sym` that remember their line is
enough, and every error can name the file, the line and what was expected.

Unbalanced parentheses are located with PDDL's one structural rule: a keyword (``:action``, ``:effect``,
``:inputs``...) only ever appears directly inside a section of the ``(define ...)`` form. A keyword found
deeper means the form around it was not closed; one found outside every section means a ``)`` too many
closed a form early. Either way the error names that form's line, not the end of the file.

Nesting deeper than :data:`MAX_DEPTH` is refused here, before any recursive reader or planner pass sees the
tree (a goal of 500 nested ``(and`` would otherwise end in Python's recursion limit).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path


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


class SList(list["Sym | SList"]):
    """A parenthesised list that remembers the lines of its opening and closing parentheses."""

    def __init__(self, items: list[Sym | SList] | None = None, line: int = 0) -> None:
        super().__init__(items or [])
        self.line = line
        self.end = line


SExpr = Sym | SList

_SECTION_DEPTH = 2  # (define ...) is depth 1; its sections, where keywords live, depth 2
# deepest nesting of parentheses accepted: real domains stay under 15; the readers and planner passes recurse
# a few frames per level, so this stays far below Python's recursion limit (1000)
MAX_DEPTH = 64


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


def _head(lst: SList) -> str:
    """How a form starts, for messages: ``(:action pick``, ``(and``."""
    words = [str(x) for x in lst[:2] if isinstance(x, Sym)] if lst and isinstance(lst[0], Sym) else []
    return "(" + " ".join(words[:2] if words and words[0].startswith(":") else words[:1])


def _misplaced_keyword(stack: list[SList], sym: Sym, file: str) -> PddlSyntaxError | None:
    """The error for a keyword at the wrong depth (see the module docstring), or None if it is in place."""
    starts_list = not stack[-1]  # '(:action ...' rather than ':effect' inside a section
    # the depth the keyword is at: a '(:section' list counts as the list itself,
    # a plain keyword as its container
    depth = len(stack) - 1
    if depth == _SECTION_DEPTH:
        return None
    if depth > _SECTION_DEPTH:  # inside a form that should have been closed before it
        open_form = stack[-2] if starts_list else stack[-1]
        return PddlSyntaxError(
            file,
            open_form.line,
            f"'{_head(open_form)}' opened on line {open_form.line} is not "
            f"closed before '{sym}' on line {sym.line}: a ')' is missing",
        )
    container = stack[-2] if starts_list else stack[-1]  # where the keyword's form ended up
    closed = next((x for x in reversed(container) if isinstance(x, SList)), None)
    if closed is None:
        return PddlSyntaxError(file, sym.line, f"'{sym}' outside any form: expected it inside '(define ...)'")
    return PddlSyntaxError(
        file,
        closed.end,
        f"a ')' too many: '{_head(closed)}' (opened on line {closed.line}) is "
        f"closed on line {closed.end}, before '{sym}' on line {sym.line}",
    )


def parse_sexprs(text: str, file: str = "<string>") -> list[SExpr]:
    """All top-level expressions of ``text``; raises :class:`PddlSyntaxError` on unbalanced parentheses."""
    stack: list[SList] = [SList([], 1)]
    last_line = 1
    for tok, line in _tokens(text):
        last_line = line
        if tok == "(":
            if len(stack) > MAX_DEPTH:
                outer = stack[min(2, len(stack) - 1)]  # the section: (:goal, (:action ...
                raise PddlSyntaxError(
                    file,
                    line,
                    f"parentheses nested more than {MAX_DEPTH} deep (inside '{_head(outer)}' opened on line "
                    f"{outer.line}); the limit is {MAX_DEPTH} levels: flatten the formula "
                    "(one (and ...) holds any number of conditions)",
                )
            stack.append(SList([], line))
        elif tok == ")":
            if len(stack) == 1:
                closed = next((x for x in reversed(stack[0]) if isinstance(x, SList)), None)
                where = (
                    f"; '{_head(closed)}' (opened on line {closed.line}) already closed on line {closed.end}"
                    if closed
                    else ""
                )
                raise PddlSyntaxError(file, line, f"unexpected ')': no '(' is open here{where}")
            done = stack.pop()
            done.end = line
            stack[-1].append(done)
        else:
            sym = Sym(tok.lower(), line)
            if sym.startswith(":"):
                err = _misplaced_keyword(stack, sym, file)
                if err is not None:
                    raise err
            stack[-1].append(sym)
    if len(stack) > 1:
        opened = stack[-1]
        raise PddlSyntaxError(
            file,
            opened.line,
            f"'{_head(opened)}' opened on line {opened.line} is not closed: "
            f"expected ')' before the end of the file (line {last_line})",
        )
    return list(stack[0])


def to_text(expr: object) -> str:
    """Serialise a tree (SList / list / tuple of str) back to PDDL text."""
    if isinstance(expr, list | tuple):
        return "(" + " ".join(to_text(e) for e in expr) + ")"
    return str(expr)


def line_of(expr: object, default: int = 0) -> int:
    return getattr(expr, "line", default) or default


def read_source(path: Path | str) -> str:
    """A PDDL file's text; unreadable or non-UTF-8 files raise :class:`PddlSyntaxError` naming the file."""
    name = str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise PddlSyntaxError(name, 0, f"cannot read the file: {exc.strerror}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise PddlSyntaxError(
            name,
            line,
            f"the file is not UTF-8 text: byte 0x{data[exc.start]:02x} at column {column}; "
            "save it as UTF-8 (PDDL needs only ASCII)",
        ) from None
