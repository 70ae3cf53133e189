"""Wavefront OBJ meshes made small enough to ship in every recording.

The Panda's visual meshes in ``pybullet_data`` hold 52k vertices (9 MB of text). Each job's recording
carries them once, so they are simplified by vertex clustering (vertices within ``cell`` metres merge,
collapsed triangles are dropped), coloured per vertex from the ``.mtl`` diffuse colours, and given
area-weighted normals so the viewer shades them. An 8 mm cell keeps the silhouette and the Panda's
white/grey bands with about a fifth of the 52k vertices; small parts get finer cells (about 0.6 MB of a
recording instead of 4.5 MB as OBJ assets).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

DEFAULT_CELL = 0.008  # metres
MIN_CELLS = 20  # a mesh spans at least this many cells along its longest side


@dataclass(frozen=True)
class Mesh:
    positions: np.ndarray  # (n, 3) float32
    triangles: np.ndarray  # (m, 3) uint32
    normals: np.ndarray  # (n, 3) float32
    colors: np.ndarray  # (n, 3) float32 in [0, 1]


def _read_mtl(path: Path) -> dict[str, tuple[float, float, float]]:
    colors: dict[str, tuple[float, float, float]] = {}
    if not path.exists():
        return colors
    current = None
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "newmtl" and len(parts) > 1:
            current = parts[1]
        elif parts[0] == "Kd" and current is not None and len(parts) >= 4:
            colors[current] = (float(parts[1]), float(parts[2]), float(parts[3]))
    return colors


def read_obj(path: Path, default_color: tuple[float, float, float] = (0.9, 0.9, 0.9)) -> Mesh:
    """Positions, triangles (polygons fanned) and per-vertex diffuse colours of an OBJ file."""
    positions: list[list[float]] = []
    triangles: list[tuple[int, int, int]] = []
    face_material: list[str | None] = []
    materials: dict[str, tuple[float, float, float]] = {}
    material: str | None = None
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            positions.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
            idx = [i - 1 if i > 0 else len(positions) + i for i in idx]  # OBJ: 1-based, negatives count back
            for k in range(1, len(idx) - 1):
                triangles.append((idx[0], idx[k], idx[k + 1]))
                face_material.append(material)
        elif line.startswith("usemtl"):
            material = line.split(maxsplit=1)[1].strip() if len(line.split()) > 1 else None
        elif line.startswith("mtllib"):
            materials.update(_read_mtl(path.parent / line.split(maxsplit=1)[1].strip()))
    pos = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
    tri = np.asarray(triangles, dtype=np.uint32).reshape(-1, 3)
    colors = np.tile(np.asarray(default_color, np.float32), (len(pos), 1))
    for m, rgb in materials.items():
        sel = np.fromiter((fm == m for fm in face_material), bool, len(face_material))
        if sel.any():
            colors[tri[sel].ravel()] = rgb
    return Mesh(pos, tri, vertex_normals(pos, tri), colors)


def simplify(mesh: Mesh, cell: float) -> Mesh:
    """Vertex clustering: merge vertices that fall into the same ``cell``-sized grid cube."""
    if cell <= 0 or len(mesh.positions) == 0:
        return mesh
    keys = np.floor(mesh.positions / cell).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    tri = inverse[mesh.triangles]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = tri[keep].astype(np.uint32)
    pos = mesh.positions[first]
    return Mesh(pos, tri, vertex_normals(pos, tri), mesh.colors[first])


def vertex_normals(pos: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit length; zero-area leftovers point up)."""
    normals = np.zeros_like(pos, dtype=np.float32)
    if len(tri):
        a, b, c = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
        face = np.cross(b - a, c - a)
        for k in range(3):
            np.add.at(normals, tri[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.where(length > 1e-12, normals / np.maximum(length, 1e-12), np.array([0, 0, 1], np.float32))
    return normals.astype(np.float32)


@lru_cache(maxsize=64)
def load_mesh(path: str, cell: float = DEFAULT_CELL) -> Mesh:
    """Read and simplify an OBJ, cached in memory and on disk (parsing the Panda's meshes takes about a
    second; loading the simplified arrays a few milliseconds)."""
    from services.recording.robot import cache_dir

    src = Path(path)
    stat = src.stat()
    key = hashlib.sha1(
        f"{src.resolve()}|{stat.st_size}|{stat.st_mtime_ns}|{cell}|{MIN_CELLS}".encode()
    ).hexdigest()[:16]
    cached = cache_dir() / f"mesh-{src.stem}-{key}.npz"
    if cached.exists():
        try:
            with np.load(cached) as z:
                return Mesh(z["positions"], z["triangles"], z["normals"], z["colors"])
        except (OSError, KeyError, ValueError):  # a damaged cache file: rebuild it
            pass
    full = read_obj(src)
    extent = float(np.ptp(full.positions, axis=0).max()) if len(full.positions) else 0.0
    mesh = simplify(full, min(cell, extent / MIN_CELLS))  # small parts (fingers) keep their shape
    tmp = cached.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(
        tmp, positions=mesh.positions, triangles=mesh.triangles, normals=mesh.normals, colors=mesh.colors
    )
    os.replace(tmp, cached)
    return mesh


def box_mesh(size: tuple[float, float, float]) -> Mesh:
    """An axis-aligned box centred at the origin (for tests and as a fallback shape)."""
    h = np.asarray(size, np.float32) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float32) * h
    faces = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ],
        np.uint32,
    )
    return Mesh(corners, faces, vertex_normals(corners, faces), np.full((8, 3), 0.8, np.float32))
