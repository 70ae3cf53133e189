"""Is a job's recording file whole, and closing the ones a killed service left open.

A Rerun file is complete once its writer wrote the footer (``RecordingStream.disconnect()`` or a clean
exit). A service killed with ``kill -9`` leaves the running job's file without one: the viewer still reads
the chunks, ``rerun rrd verify`` rejects it. :func:`is_complete` looks at the file's last bytes (cheap, for
every download); :func:`close_partial` rewrites such a file with ``rerun rrd merge``, which reads what the
writer got out and writes it back with a footer.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import subprocess
from pathlib import Path

log = logging.getLogger(__name__)

FOOTER_MAGIC = b"RRF2FOOT"  # rerun 0.41: the file ends with this marker and a 4-byte version
TAIL = 64


def is_complete(path: Path) -> bool:
    """Whether the .rrd at ``path`` ends with Rerun's footer
    (a file still being written or cut off does not)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - TAIL))
            tail = f.read()
    except OSError:
        return False
    return len(tail) >= len(FOOTER_MAGIC) + 4 and tail[-len(FOOTER_MAGIC) - 4 : -4] == FOOTER_MAGIC


def rerun_binary() -> Path | None:
    """The ``rerun`` executable inside the rerun-sdk wheel, if installed."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or not spec.submodule_search_locations:
        return None
    binary = Path(next(iter(spec.submodule_search_locations))) / "rerun"
    return binary if binary.is_file() else None


def close_partial(path: Path, timeout_s: float = 60.0) -> bool:
    """Give a recording without its footer one (in place, atomically); True if the file is complete now."""
    if not path.is_file() or is_complete(path):
        return path.is_file()
    binary = rerun_binary()
    if binary is None:
        log.warning("cannot close %s: the rerun binary is not installed; it stays partial", path)
        return False
    tmp = path.with_name(f".{path.name}.closing")
    try:
        proc = subprocess.run(
            [str(binary), "rrd", "merge", str(path), "-o", str(tmp)],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            env={**os.environ, "RERUN_TELEMETRY": "false"},
        )
        if proc.returncode != 0 or not is_complete(tmp):
            log.warning(
                "cannot close %s: rerun rrd merge failed (%s); it stays partial",
                path,
                (proc.stderr or "").strip().splitlines()[-1:] or proc.returncode,
            )
            return False
        os.replace(tmp, path)
        return True
    except (OSError, subprocess.TimeoutExpired) as exc:
        log.warning("cannot close %s: %s; it stays partial", path, exc)
        return False
    finally:
        tmp.unlink(missing_ok=True)
