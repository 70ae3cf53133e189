"""A small URDF reader: links with their collision geometry, joints with origin, axis and limits.

Read with ``xml.etree`` from the file itself (the validator never asks a physics engine what the robot is).
Mesh paths (``package://meshes/...`` or relative) resolve against the URDF's folder.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from services.validator import spatial


class UrdfError(ValueError):
    """A URDF the validator cannot read; the message names the file and the element."""


@dataclass(frozen=True)
class Collision:
    origin: np.ndarray  # 4x4, in the link frame
    kind: str  # "mesh" | "box" | "cylinder" | "sphere"
    mesh: str | None = None  # absolute path
    size: tuple[float, ...] = ()  # box: x, y, z; cylinder: radius, length; sphere: radius
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass
class Link:
    name: str
    collisions: list[Collision] = field(default_factory=list)


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # "revolute" | "continuous" | "prismatic" | "fixed"
    parent: str
    child: str
    origin: np.ndarray  # 4x4, child's frame in the parent's at zero motion
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    lower: float = -np.inf
    upper: float = np.inf


@dataclass
class Urdf:
    name: str
    links: dict[str, Link]
    joints: list[Joint]  # in file order

    @property
    def root(self) -> str:
        children = {j.child for j in self.joints}
        roots = [n for n in self.links if n not in children]
        if len(roots) != 1:
            raise UrdfError(f"URDF {self.name!r} has {len(roots)} root links ({roots}); expected one")
        return roots[0]

    def chain_order(self) -> list[Joint]:
        """Joints ordered so that every parent link is placed before its children."""
        placed, order, rest = {self.root}, [], list(self.joints)
        while rest:
            ready = [j for j in rest if j.parent in placed]
            if not ready:
                raise UrdfError(f"URDF {self.name!r}: joints {[j.name for j in rest]} hang off unknown links")
            for j in ready:
                order.append(j)
                placed.add(j.child)
                rest.remove(j)
        return order


def _floats(text: str | None, n: int, default: float, where: str) -> tuple[float, ...]:
    if text is None:
        return (default,) * n
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise UrdfError(f"{where}: {text!r} is not {n} numbers") from None
    if len(values) != n:
        raise UrdfError(f"{where}: {text!r} is not {n} numbers")
    return values


def _floats3(text: str | None, default: float, where: str) -> tuple[float, float, float]:
    x, y, z = _floats(text, 3, default, where)
    return x, y, z


def _origin(elem: ET.Element | None, where: str) -> np.ndarray:
    if elem is None:
        return np.eye(4)
    return spatial.from_xyz_rpy(
        _floats(elem.get("xyz"), 3, 0.0, where), _floats(elem.get("rpy"), 3, 0.0, where)
    )


def _mesh_path(filename: str, base: str) -> str:
    name = filename.removeprefix("package://")
    return name if os.path.isabs(name) else os.path.join(base, name)


def _collision(elem: ET.Element, base: str, where: str) -> Collision:
    origin = _origin(elem.find("origin"), where)
    geom = elem.find("geometry")
    if geom is None or len(geom) == 0:
        raise UrdfError(f"{where}: <collision> without <geometry>")
    shape = geom[0]
    if shape.tag == "mesh":
        scale = _floats3(shape.get("scale"), 1.0, where)
        mesh = _mesh_path(shape.get("filename", ""), base)
        return Collision(origin, "mesh", mesh=mesh, scale=scale)
    if shape.tag == "box":
        return Collision(origin, "box", size=_floats(shape.get("size"), 3, 0.0, where))
    if shape.tag == "cylinder":
        return Collision(
            origin, "cylinder", size=(float(shape.get("radius", 0)), float(shape.get("length", 0)))
        )
    if shape.tag == "sphere":
        return Collision(origin, "sphere", size=(float(shape.get("radius", 0)),))
    raise UrdfError(f"{where}: unsupported geometry <{shape.tag}>")


def parse_urdf(text: str, base: str, name: str = "robot") -> Urdf:
    """Parse URDF ``text``; relative mesh paths resolve against the folder ``base``."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"URDF {name!r} is not XML: {exc}") from None
    links: dict[str, Link] = {}
    for le in root.findall("link"):
        link = Link(le.get("name", ""))
        for k, ce in enumerate(le.findall("collision")):
            link.collisions.append(_collision(ce, base, f"{name}: link {link.name} collision {k}"))
        links[link.name] = link
    joints = []
    for je in root.findall("joint"):
        jname = je.get("name", "")
        where = f"{name}: joint {jname}"
        parent, child = je.find("parent"), je.find("child")
        if parent is None or child is None:
            raise UrdfError(f"{where}: needs <parent> and <child>")
        kind = je.get("type", "fixed")
        limit = je.find("limit")
        lower = float(limit.get("lower", "-inf")) if limit is not None and kind != "continuous" else -np.inf
        upper = float(limit.get("upper", "inf")) if limit is not None and kind != "continuous" else np.inf
        axis = je.find("axis")
        joints.append(
            Joint(
                jname,
                kind,
                parent.get("link", ""),
                child.get("link", ""),
                _origin(je.find("origin"), where),
                _floats3(axis.get("xyz"), 0.0, where) if axis is not None else (1.0, 0.0, 0.0),
                lower,
                upper,
            )
        )
    for j in joints:
        for end in (j.parent, j.child):
            if end not in links:
                raise UrdfError(f"{name}: joint {j.name} names unknown link {end!r}")
    return Urdf(root.get("name", name), links, joints)


def load_urdf(path: str) -> Urdf:
    try:
        with open(path) as f:
            text = f.read()
    except OSError as exc:
        raise UrdfError(f"cannot read URDF {path}: {exc}") from None
    return parse_urdf(text, os.path.dirname(os.path.abspath(path)), os.path.basename(path))
