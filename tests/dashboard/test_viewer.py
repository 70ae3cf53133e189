"""The Rerun web viewer's extraction from the wheel's binary, and its versioned cache."""

from __future__ import annotations

import pytest

from dashboard.viewer import ViewerUnavailable, ensure_viewer, load_manifest, rerun_version, viewer_dir
from dashboard.viewer.__main__ import main as viewer_cli
from dashboard.viewer.extract import OFFLINE_GUARD, REQUIRED, asset_refs, patch_index

INDEX = """<!doctype html><html><head>
<link rel="icon" href="favicon.ico" />
<link rel="preconnect" href="https://fonts.googleapis.com" />
<link
  href="https://fonts.googleapis.com/css2?family=Inter&display=swap"
  rel="stylesheet"
/>
<script src="re_viewer.js"></script>
<script src="./re_viewer.js?v=2"></script>
<a href="${urlWebGl}">x</a><a href="#top">y</a><a href="/signed-in">z</a><a href="../escape.js">e</a>
<script>const r = await fetch("./re_viewer_bg.wasm");</script>
</head><body></body></html>"""


def test_asset_refs_are_the_relative_files_index_loads() -> None:
    assert asset_refs(INDEX) == ["favicon.ico", "re_viewer.js", "re_viewer_bg.wasm"]


def test_patch_index_drops_web_fonts_and_guards_fetch_first() -> None:
    patched = patch_index(INDEX)
    assert "fonts.googleapis.com" not in patched
    assert 'href="favicon.ico"' in patched and 'src="re_viewer.js"' in patched
    assert patched.index(OFFLINE_GUARD) < patched.index("re_viewer.js")  # before the viewer's own script


def test_patch_index_without_head_is_a_clear_error() -> None:
    with pytest.raises(ViewerUnavailable, match="no <head>"):
        patch_index("<html><body></body></html>")


def test_viewer_dir_is_keyed_by_version_and_overridable(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    monkeypatch.delenv("ETAMP_VIEWER_DIR", raising=False)
    monkeypatch.setenv("ETAMP_DATA_DIR", str(tmp_path))
    assert viewer_dir("0.41.0") == tmp_path / "cache" / "rerun-web-viewer" / "0.41.0"
    assert (
        viewer_dir("0.41.0", data_dir=tmp_path / "d")
        == tmp_path / "d" / "cache" / "rerun-web-viewer" / "0.41.0"
    )
    monkeypatch.setenv("ETAMP_VIEWER_DIR", str(tmp_path / "v"))
    assert viewer_dir() == tmp_path / "v"


def test_extracts_the_viewer_once_and_repairs_a_broken_cache(tmp_path) -> None:
    target = tmp_path / "viewer"
    manifest = ensure_viewer(target)
    assert manifest.rerun_version == rerun_version() == "0.41.0"
    for name in REQUIRED:
        assert (target / name).stat().st_size == manifest.files[name]
    assert (target / "re_viewer_bg.wasm").read_bytes()[:4] == b"\0asm"
    assert manifest.files["re_viewer_bg.wasm"] > 5_000_000  # the real viewer, not a stub
    index = (target / "index.html").read_text()
    assert OFFLINE_GUARD in index and "fonts.googleapis.com" not in index

    stamp = (target / "manifest.json").stat().st_mtime_ns
    assert ensure_viewer(target).extracted_at == manifest.extracted_at  # cached: not extracted again
    assert (target / "manifest.json").stat().st_mtime_ns == stamp

    (target / "re_viewer.js").write_text("truncated")  # a damaged cache is detected and extracted again
    assert load_manifest(target) is None
    repaired = ensure_viewer(target)
    assert repaired.extracted_at > manifest.extracted_at
    assert (target / "re_viewer.js").stat().st_size == manifest.files["re_viewer.js"]
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name]


def test_cli_fetch_and_unwritable_cache_message(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    assert viewer_cli(["fetch", "--dir", str(tmp_path / "v")]) == 0
    assert "Rerun web viewer 0.41.0" in capsys.readouterr().out
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    # a directory under a regular file cannot be created, even by root
    assert viewer_cli(["fetch", "--dir", str(blocked / "sub" / "v")]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "ETAMP_VIEWER_DIR" in err
