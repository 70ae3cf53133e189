"""A user's PDDLStream checkout, for the ports of PDDLStream's examples (examples/pddlstream_*).

A port reads the example's files from the checkout and imports its Python modules from there, unchanged:
nothing of PDDLStream is copied into this tree. Where: ``$ETAMP_PDDLSTREAM_HOME``, by default
``~/.cache/etamp/pddlstream/pddlstream``, a clone of caelan/pddlstream (2c7d6f5 is the commit the ports
were tried with; ``bash bench/pddlstream_setup.sh`` sets one up there). Its Python examples import each
other as ``examples.<name>...`` (PDDLStream's own ``examples`` package), so the checkout's ``examples``
folder is added to this package's ``__path__``, after ours (our ``examples.kitchen`` stays ours), and the
checkout to ``sys.path`` (after everything else) for its ``pddlstream`` package.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType

ENV = "ETAMP_PDDLSTREAM_HOME"
DEFAULT = "~/.cache/etamp/pddlstream/pddlstream"


def home() -> Path:
    """The checkout's root (the folder with ``pddlstream/`` and ``examples/``)."""
    return Path(os.environ.get(ENV) or DEFAULT).expanduser()


def missing(example: str = "continuous_tamp") -> str | None:
    """Why the checkout cannot serve ``example`` (None when it can): for a test's skip and an error."""
    root = home()
    folder = example.replace(".", "/")  # a nested example: "pybullet.kuka"
    for need in ("pddlstream/__init__.py", f"examples/{folder}/run.py"):
        if not (root / need).is_file():
            return (
                f"no PDDLStream checkout at {root} ({need} is missing): run `bash bench/pddlstream_setup.sh` "
                f"or set {ENV} to a checkout"
            )
    return None


def example_file(example: str, name: str) -> Path:
    """A file of a PDDLStream example, e.g. ``example_file("continuous_tamp", "domain.pddl")``."""
    _require(example)
    return home() / "examples" / example.replace(".", "/") / name


def example_module(example: str, module: str) -> ModuleType:
    """``examples.<example>.<module>`` of the checkout, imported as PDDLStream's own code imports it."""
    _require(example)
    root = home()
    if str(root) not in sys.path:
        sys.path.append(str(root))
    import examples

    theirs = str(root / "examples")
    if theirs not in examples.__path__:
        examples.__path__.append(theirs)
    return importlib.import_module(f"examples.{example}.{module}")


def _require(example: str) -> None:
    why = missing(example)
    if why is not None:
        raise ImportError(why)
