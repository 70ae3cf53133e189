"""The native Rerun viewer (the ``rerun`` binary of the rerun-sdk wheel), opened on a live stream by
``etamp plan --view`` and ``etamp submit --view``::

    with watch(url, viewer=args.viewer) as viewer:  # None when there is no display to open a window on
        ...                                         # plan, or follow the job
        if viewer is not None:
            viewer.wait()                           # until the user closes it

:func:`watch` starts ``rerun URL`` (a ``rerun+http://.../proxy`` gRPC URL or an ``http://.../x.rrd``
stream) and owns the process: Ctrl-C or SIGTERM of the command stops it, and it dies with the command
(``setpriv --pdeathsig``). Without a display (no ``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux) the default
viewer cannot open a window: ``watch`` then prints the URL for a viewer elsewhere and yields None.
``viewer=`` replaces the command (``"rerun --memory-limit 2GB"``; ``"rerun --save copy.rrd"`` receives the
stream without a window).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import TextIO


class ViewerUnavailable(RuntimeError):
    """No viewer can be started; the message says why and what to do."""


def rerun_binary() -> Path:
    """The ``rerun`` binary of the installed rerun-sdk wheel (package ``rerun_cli``), else one next to
    Python or on PATH."""
    candidates: list[Path] = []
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        candidates.append(Path(spec.origin).parent / "rerun")
    candidates.append(Path(sys.executable).parent / "rerun")
    found = shutil.which("rerun")
    if found:
        candidates.append(Path(found))
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise ViewerUnavailable(
        "no `rerun` binary found (looked in the rerun_cli package, next to Python, and on PATH); "
        "install the rerun-sdk wheel (pip install rerun-sdk==0.41.0)"
    )


def has_display(environ: dict[str, str] | None = None) -> bool:
    env = os.environ if environ is None else environ
    if not sys.platform.startswith("linux"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY") or env.get("WAYLAND_SOCKET"))


def viewer_command(url: str, viewer: str | None = None) -> list[str]:
    """The command that opens ``url``: ``viewer`` (split like a shell would) or the wheel's ``rerun``.
    The viewer's own server listens on loopback only (``--bind 127.0.0.1``) unless ``viewer`` says where."""
    base = shlex.split(viewer) if viewer else [str(rerun_binary())]
    if not base:
        raise ViewerUnavailable("--viewer is empty: give a command, e.g. --viewer 'rerun --memory-limit 2GB'")
    bind = [] if "--bind" in base else ["--bind", "127.0.0.1"]
    return [*base, *bind, url]


def _with_parent(command: list[str]) -> list[str]:
    """The command, made to get SIGTERM when this process dies (Linux's setpriv; a no-op elsewhere)."""
    setpriv = shutil.which("setpriv") if sys.platform.startswith("linux") else None
    return [setpriv, "--pdeathsig", "TERM", *command] if setpriv else command


class NativeViewer:
    """A running viewer process on one URL."""

    def __init__(self, command: list[str]) -> None:
        env = dict(os.environ)
        env.setdefault("RERUN_TELEMETRY", "false")
        self.command = command
        try:  # its own session: a Ctrl-C in the terminal reaches the command, which then stops it
            self.proc = subprocess.Popen(
                _with_parent(command), stdin=subprocess.DEVNULL, env=env, start_new_session=True
            )
        except OSError as exc:
            raise ViewerUnavailable(
                f"cannot start the viewer `{shlex.join(command)}`: {exc.strerror or exc}"
            ) from None

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait(self, *, out: TextIO | None = None) -> int:
        """Until the user closes the viewer (Ctrl-C or SIGTERM stop it: see :func:`watch`)."""
        if self.alive:
            print(
                "the Rerun viewer stays open; close it (or press Ctrl-C) to finish",
                file=out or sys.stderr,
                flush=True,
            )
        return self.proc.wait()

    def stop(self, timeout_s: float = 5.0) -> None:
        if self.proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGTERM)  # its own session: the viewer and its children only
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout_s)


@contextlib.contextmanager
def watch(url: str, viewer: str | None = None, *, out: TextIO | None = None) -> Iterator[NativeViewer | None]:
    """A viewer on ``url`` for the duration of the block (None, said on ``out``, when there is no display
    and no ``viewer`` command). SIGTERM acts as Ctrl-C inside the block; either one stops the viewer."""
    out = out or sys.stderr
    with _sigterm_as_interrupt():
        if viewer is None and not has_display():
            print(
                f"no display to open the Rerun viewer on; watch from another machine with: rerun {url}",
                file=out,
            )
            yield None
            return
        command = viewer_command(url, viewer)
        print(f"opening the Rerun viewer on the live stream: {shlex.join(command)}", file=out, flush=True)
        native = NativeViewer(command)
        try:
            yield native
        except BaseException:
            native.stop()
            raise


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM behaves like Ctrl-C while the viewer is waited for (so it gets stopped too)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(_signum: int, _frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
