"""Where the extracted viewer lives, and extracting it at most once (across threads and processes).

Directory: ``$ETAMP_VIEWER_DIR`` if set, else ``<data dir>/cache/rerun-web-viewer/<rerun version>`` with the
data dir from ``$ETAMP_DATA_DIR`` (the service's own setting, default ``data``). A ``manifest.json`` written
last marks a complete extraction; a directory without one (a crash mid-way) is extracted again.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import threading
import time
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as dist_version
from pathlib import Path

from pydantic import BaseModel, ValidationError

from dashboard.viewer.extract import ViewerUnavailable, binary_version, extract_viewer, find_rerun_binary

MANIFEST = "manifest.json"
_local_lock = threading.Lock()  # flock is per open file: threads of one process need their own lock


class Manifest(BaseModel):
    rerun_version: str
    binary: str
    files: dict[str, int]  # name -> size in bytes
    extracted_at: float


def rerun_version() -> str:
    """The installed rerun-sdk's version: the viewer must be the one that reads its recordings."""
    try:
        return dist_version("rerun-sdk")
    except PackageNotFoundError as exc:
        raise ViewerUnavailable("rerun-sdk is not installed; pip install rerun-sdk==0.41.0") from exc


def viewer_dir(version: str | None = None, *, data_dir: Path | None = None) -> Path:
    """``$ETAMP_VIEWER_DIR``, else ``<data dir>/cache/rerun-web-viewer/<version>`` (data dir: ``data_dir``,
    else ``$ETAMP_DATA_DIR``, else ``data``)."""
    explicit = os.environ.get("ETAMP_VIEWER_DIR")
    if explicit:
        return Path(explicit)
    data = data_dir or Path(os.environ.get("ETAMP_DATA_DIR") or "data")
    return data / "cache" / "rerun-web-viewer" / (version or rerun_version())


def load_manifest(directory: Path) -> Manifest | None:
    """The manifest of a complete extraction in ``directory`` whose files are all there, else None."""
    try:
        manifest = Manifest.model_validate_json((directory / MANIFEST).read_bytes())
    except (OSError, ValidationError):
        return None
    for name, size in manifest.files.items():
        path = directory / name
        if not path.is_file() or path.stat().st_size != size:
            return None
    return manifest


def ensure_viewer(directory: Path | None = None, *, force: bool = False, timeout_s: float = 60.0) -> Manifest:
    """The viewer's files in ``directory`` (default ``viewer_dir()``), extracted first if missing."""
    version = rerun_version()
    directory = directory or viewer_dir(version)
    if not force:
        manifest = load_manifest(directory)
        if manifest is not None and manifest.rerun_version == version:
            return manifest
    try:
        directory.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ViewerUnavailable(
            f"cannot create {directory.parent} for the viewer cache ({exc}); "
            "set ETAMP_VIEWER_DIR to a writable directory"
        ) from exc
    with _local_lock, open(directory.parent / f".{directory.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be extracting the same version right now
        manifest = None if force else load_manifest(directory)
        if manifest is not None and manifest.rerun_version == version:
            return manifest
        return _extract_into(directory, version, timeout_s)


def _extract_into(directory: Path, version: str, timeout_s: float) -> Manifest:
    binary = find_rerun_binary()
    found = binary_version(binary)
    if found != version:
        raise ViewerUnavailable(
            f"the rerun binary {binary} is version {found} but rerun-sdk is {version}: the viewer must match "
            "the SDK that writes the recordings; reinstall rerun-sdk so both come from one wheel"
        )
    staging = directory.parent / f".{directory.name}.partial-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    try:
        files = extract_viewer(staging, binary=binary, timeout_s=timeout_s)
        manifest = Manifest(rerun_version=version, binary=str(binary), files=files, extracted_at=time.time())
        (staging / MANIFEST).write_text(manifest.model_dump_json(indent=1))
        shutil.rmtree(directory, ignore_errors=True)
        staging.rename(directory)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return manifest
