"""``python -m dashboard.viewer fetch [--dir D] [--force]``: extract the Rerun web viewer into its cache
ahead of the first request (CI, image builds). ``python -m dashboard.viewer path`` prints the directory."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dashboard.viewer.cache import ensure_viewer, viewer_dir
from dashboard.viewer.extract import ViewerUnavailable


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dashboard.viewer", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    fetch = sub.add_parser(
        "fetch", help="extract the viewer's files from the rerun binary (once per version)"
    )
    fetch.add_argument("--dir", type=Path, default=None, help="target directory (default: the cache)")
    fetch.add_argument("--force", action="store_true", help="extract again even if the cache is complete")
    sub.add_parser("path", help="print the cache directory of the installed rerun version")
    args = parser.parse_args(argv)
    try:
        if args.command == "path":
            print(viewer_dir())
            return 0
        directory = args.dir or viewer_dir()
        manifest = ensure_viewer(directory, force=args.force)
    except ViewerUnavailable as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    total = sum(manifest.files.values())
    print(
        f"Rerun web viewer {manifest.rerun_version}: {len(manifest.files)} files, "
        f"{total / 2**20:.1f} MiB in {directory}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
