"""Extract the web viewer's files from the wheel's ``rerun`` binary.

The binary embeds the viewer and serves it with ``rerun --serve-web``. We start it on free loopback ports
(no browser, telemetry off), download index.html and every file it references, check that the wasm is
wasm, and stop the process. The only edit is to index.html: its links to Google web fonts are removed, so
an offline page makes no failing requests (the viewer falls back to its own embedded fonts).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

# files the viewer cannot start without; anything else index.html references is fetched too
REQUIRED = ("index.html", "re_viewer.js", "re_viewer_bg.wasm")
WASM_MAGIC = b"\0asm"
_REF = re.compile(r"""(?:\b(?:src|href)\s*=\s*|\bfetch\(\s*)["']([^"'${}]+)["']""")
_WEB_FONTS = re.compile(r"<link\b[^>]*https://fonts\.(?:googleapis|gstatic)\.com[^>]*>\s*", re.IGNORECASE)
_VERSION = re.compile(r"\b(\d+\.\d+\.\d+(?:[-+.][0-9A-Za-z.]+)?)\b")


class ViewerUnavailable(RuntimeError):
    """The viewer's files cannot be prepared; the message says why and what to do."""


def find_rerun_binary() -> Path:
    """The ``rerun`` binary of the installed rerun-sdk wheel (package ``rerun_cli``), else one on PATH."""
    from services.recording.native import ViewerUnavailable as NoBinary
    from services.recording.native import rerun_binary

    try:
        return rerun_binary()
    except NoBinary as exc:
        raise ViewerUnavailable(str(exc)) from None


def binary_version(binary: Path) -> str:
    """The version the binary reports (``rerun-cli 0.41.0 (...)`` -> ``0.41.0``)."""
    try:
        out = subprocess.run(
            [str(binary), "--version"], capture_output=True, text=True, timeout=30, env=_env(), check=True
        ).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        raise ViewerUnavailable(f"`{binary} --version` failed: {exc}") from exc
    match = _VERSION.search(out)
    if match is None:
        raise ViewerUnavailable(f"cannot read a version from `{binary} --version`: {out.strip()[:200]!r}")
    return match.group(1)


def asset_refs(html: str) -> list[str]:
    """Relative files an index.html loads (src=, href=, fetch()), in order, without duplicates."""
    refs: list[str] = []
    for raw in _REF.findall(html):
        name = raw.split("#", 1)[0].split("?", 1)[0].removeprefix("./")
        if not name or "://" in raw or raw.startswith(("/", "#", "data:", "mailto:")) or ".." in name:
            continue
        if name not in refs:
            refs.append(name)
    return refs


# Answers the viewer's requests to other origins (telemetry, the update check, the examples list) at once
# with a 404, so an offline viewer makes no network errors; same-origin requests (the recording) go through.
OFFLINE_GUARD = """<script>
  /* added by eTAMP's dashboard: this viewer runs offline */
  (function () {
    const realFetch = window.fetch.bind(window);
    window.fetch = function (input, init) {
      const url = new URL(input instanceof Request ? input.url : String(input), location.href);
      if (url.origin !== location.origin) {
        return Promise.resolve(new Response(null, { status: 404, statusText: "offline" }));
      }
      return realFetch(input, init);
    };
  })();
</script>
"""


def patch_index(html: str) -> str:
    """index.html for offline use: no web-font links, and the offline fetch guard before any script."""
    html = _WEB_FONTS.sub("", html)
    head = re.search(r"<head[^>]*>", html, re.IGNORECASE)
    if head is None:
        raise ViewerUnavailable("the viewer's index.html has no <head>: this rerun version is not supported")
    return html[: head.end()] + "\n" + OFFLINE_GUARD + html[head.end() :]


def extract_viewer(dest: Path, *, binary: Path | None = None, timeout_s: float = 60.0) -> dict[str, int]:
    """Write the viewer's files into the empty directory ``dest``; returns {file name: size in bytes}."""
    binary = binary or find_rerun_binary()
    last_error = ""
    for _attempt in range(3):  # a free port can be taken between choosing it and the binary binding it
        from services.bus.config import free_port  # not at the top: the bus's module loads zenoh (0.2 s)

        web_port, grpc_port = free_port(), free_port()
        with tempfile.TemporaryFile() as log:
            proc = subprocess.Popen(
                [
                    str(binary),
                    "--serve-web",
                    "--bind",
                    "127.0.0.1",
                    "--web-viewer-port",
                    str(web_port),
                    "--port",
                    str(grpc_port),
                    "--hide-welcome-screen",
                ],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=_env(),
                start_new_session=True,
            )
            try:
                base = f"http://127.0.0.1:{web_port}/"
                index = _wait_for_index(proc, base, timeout_s)
                if index is None:
                    log.seek(0)
                    last_error = log.read().decode(errors="replace")[-2000:]
                    continue
                return _download_all(base, index, dest, timeout_s)
            finally:
                _stop(proc)
    raise ViewerUnavailable(
        f"`{binary} --serve-web` did not serve the web viewer (tried 3 times); its last output:\n{last_error}"
    )


def _download_all(base: str, index: bytes, dest: Path, timeout_s: float) -> dict[str, int]:
    html = index.decode("utf-8")
    names = [n for n in REQUIRED if n != "index.html"]
    names += [n for n in asset_refs(html) if n not in names]
    sizes: dict[str, int] = {}
    for name in names:
        try:
            body = _get(base + name, timeout_s)
        except urllib.error.HTTPError as exc:
            if name in REQUIRED:
                raise ViewerUnavailable(
                    f"the rerun binary's web server has no {name} (HTTP {exc.code})"
                ) from exc
            continue  # an optional reference (an icon) that this build lacks
        if name.endswith(".wasm") and not body.startswith(WASM_MAGIC):
            raise ViewerUnavailable(f"{name} from the rerun binary is not a WebAssembly module")
        _write(dest / name, body)
        sizes[name] = len(body)
    patched = patch_index(html).encode("utf-8")
    _write(dest / "index.html", patched)
    sizes["index.html"] = len(patched)
    return sizes


def _wait_for_index(proc: subprocess.Popen[bytes], base: str, timeout_s: float) -> bytes | None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return None  # exited: most likely the port was taken
        try:
            return _get(base, 5.0)
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            time.sleep(0.1)
    return None


def _get(url: str, timeout_s: float) -> bytes:
    # loopback only: never go through an HTTP proxy from the environment
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    with opener.open(url, timeout=timeout_s) as response:
        return response.read()


def _write(path: Path, body: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(body)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)  # its own session: only the binary and its children
        proc.wait(5)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["RERUN_TELEMETRY"] = "false"
    env.pop("DISPLAY", None)  # never open a window or a browser
    env.pop("WAYLAND_DISPLAY", None)
    env["BROWSER"] = "true"  # in case anything still tries to open one
    return env
