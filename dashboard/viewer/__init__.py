"""The Rerun web viewer, of the same version as the installed rerun-sdk, served by the app itself.

The viewer's files (index.html, re_viewer.js, re_viewer_bg.wasm, icons) live inside the wheel's ``rerun``
binary. ``ensure_viewer()`` extracts them once, by starting that binary's web server on a free loopback
port and downloading every file its index.html references, into a cache directory keyed by the version
(``viewer_dir()``); later calls only check the cache. No internet is needed, at fetch time or after.
"""

from dashboard.viewer.cache import Manifest, ensure_viewer, load_manifest, rerun_version, viewer_dir
from dashboard.viewer.extract import ViewerUnavailable, extract_viewer, find_rerun_binary

__all__ = [
    "Manifest",
    "ViewerUnavailable",
    "ensure_viewer",
    "extract_viewer",
    "find_rerun_binary",
    "load_manifest",
    "rerun_version",
    "viewer_dir",
]
