"""The robot as the validator sees it: forward kinematics from the URDF (numpy, batched over states), one
convex hull per link from the URDF's collision meshes (trimesh), joint limits, and the links that touch by
construction (adjacent in the kinematic tree).

Robots: ``panda`` (pybullet_data's ``franka_panda/panda.urdf``, read as a file) on a fixed base, and
``mobile_panda``: the same Panda on a 0.5 x 0.4 x 0.3 m box platform whose planar pose ``[x, y, yaw]``
leads the configuration (``[x, y, yaw, 7 arm joints]``). The gripper stays open: each finger at its upper
limit (grasps are kinematic).
"""

from __future__ import annotations

import functools
import importlib.util
import os
from dataclasses import dataclass
from typing import cast

import fcl
import numpy as np
import trimesh

from services.validator import spatial
from services.validator.urdf import Joint, Link, Urdf, UrdfError, load_urdf

PLATFORM_SIZE = (0.5, 0.4, 0.3)  # the mobile Panda's box platform (x, y, z), the arm mounted on its top
GRASP_FRAME = "panda_grasptarget"  # the grasp frame: between the fingertips, z out of the hand
HAND = "panda_hand"
FINGERS = ("panda_leftfinger", "panda_rightfinger")
ROBOT_KINDS = ("panda", "mobile_panda")


def panda_urdf_path() -> str:
    """pybullet_data's Panda URDF, located as a file (the package is not imported)."""
    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or not spec.submodule_search_locations:
        raise UrdfError("pybullet_data is not installed: the validator reads its franka_panda/panda.urdf")
    return os.path.join(next(iter(spec.submodule_search_locations)), "franka_panda", "panda.urdf")


@dataclass(frozen=True)
class Part:
    """One convex piece of a link: vertices in the link frame, an FCL object for narrow-phase queries."""

    link: str
    vertices: np.ndarray  # (V, 3) in the link frame
    geometry: fcl.CollisionGeometry


def _convex(vertices: np.ndarray) -> tuple[fcl.Convex, np.ndarray]:
    """An FCL convex of the hull of ``vertices``, and the hull's vertices."""
    hull = trimesh.Trimesh(vertices=vertices, process=True).convex_hull
    faces = np.hstack([np.full((len(hull.faces), 1), 3), hull.faces]).astype(np.int32).ravel()
    return fcl.Convex(np.asarray(hull.vertices, float), len(hull.faces), faces), np.asarray(
        hull.vertices, float
    )


@functools.lru_cache(maxsize=32)
def _mesh_hull(path: str, scale: tuple[float, float, float]) -> np.ndarray:
    mesh = cast(trimesh.Trimesh, trimesh.load(path, force="mesh", process=False))  # force="mesh": one Trimesh
    vertices: np.ndarray = np.asarray(mesh.convex_hull.vertices, dtype=np.float64) * np.asarray(scale)
    return vertices


def _box_corners(size: tuple[float, ...]) -> np.ndarray:
    h = np.asarray(size, float) / 2
    return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def _link_parts(link: Link) -> list[Part]:
    parts = []
    for c in link.collisions:
        if c.kind == "mesh":
            if not c.mesh or not os.path.isfile(c.mesh):
                raise UrdfError(f"link {link.name}: collision mesh {c.mesh} not found")
            local = _mesh_hull(c.mesh, c.scale)
        elif c.kind == "box":
            local = _box_corners(c.size)
        else:
            raise UrdfError(
                f"link {link.name}: {c.kind} collision geometry is not supported by the validator"
            )
        verts = local @ c.origin[:3, :3].T + c.origin[:3, 3]
        geometry, hull = _convex(verts)
        parts.append(Part(link.name, hull, geometry))
    return parts


def _mobile(urdf: Urdf) -> Urdf:
    """The Panda on its platform: a new root link ``mobile_base`` with the box, a fixed joint to link0."""
    from services.validator.urdf import Collision

    lx, ly, lz = PLATFORM_SIZE
    base = Link("mobile_base", [Collision(spatial.transform(None, (0, 0, lz / 2)), "box", size=(lx, ly, lz))])
    mount = Joint("mobile_mount", "fixed", "mobile_base", urdf.root, spatial.transform(None, (0, 0, lz)))
    return Urdf(urdf.name + "_mobile", {"mobile_base": base, **urdf.links}, [mount, *urdf.joints])


class RobotModel:
    """Kinematics and geometry of one robot kind."""

    def __init__(self, kind: str):
        if kind not in ROBOT_KINDS:
            raise UrdfError(f"unknown robot {kind!r}; the validator knows {', '.join(ROBOT_KINDS)}")
        self.kind = kind
        self.mobile = kind == "mobile_panda"
        urdf = load_urdf(panda_urdf_path())
        self.urdf = _mobile(urdf) if self.mobile else urdf
        self.root = self.urdf.root
        self.chain = self.urdf.chain_order()
        self.arm_joints = [j for j in self.chain if j.kind in ("revolute", "continuous")]
        if len(self.arm_joints) != 7:
            raise UrdfError(f"expected a 7-joint arm, the URDF has {len(self.arm_joints)} revolute joints")
        # the gripper is open: prismatic joints at their upper limit
        self.fixed_motion = {j.name: j.upper for j in self.chain if j.kind == "prismatic"}
        self.joint_names = (["base_x", "base_y", "base_yaw"] if self.mobile else []) + [
            j.name for j in self.arm_joints
        ]
        arm_lo = [j.lower for j in self.arm_joints]
        arm_hi = [j.upper for j in self.arm_joints]
        self.lower = np.array(([-np.inf] * 3 if self.mobile else []) + arm_lo)
        self.upper = np.array(([np.inf] * 3 if self.mobile else []) + arm_hi)
        self.dof = len(self.joint_names)
        self.parts: list[Part] = []
        for link in self.urdf.links.values():
            self.parts.extend(_link_parts(link))
        self.geometric_links = sorted({p.link for p in self.parts}, key=self.link_order)
        self.adjacent = self._adjacent_pairs()
        if GRASP_FRAME not in self.urdf.links:
            raise UrdfError(f"the URDF has no {GRASP_FRAME} link (the grasp frame)")

    def link_order(self, name: str) -> int:
        order = [self.root] + [j.child for j in self.chain]
        return order.index(name)

    def _adjacent_pairs(self) -> frozenset[tuple[str, str]]:
        """Each link with geometry and its nearest ancestor with geometry (links without geometry, such as
        ``panda_link8``, are skipped over): the pairs that touch by construction at their joint."""
        parent = {j.child: j.parent for j in self.chain}
        geometric = set(self.geometric_links)
        pairs: set[tuple[str, str]] = set()
        for link in geometric:
            up = parent.get(link)
            while up is not None and up not in geometric:
                up = parent.get(up)
            if up is not None:
                pairs.add((min(link, up), max(link, up)))
        return frozenset(pairs)

    def self_pairs(self) -> list[tuple[int, int]]:
        """Indices into ``parts`` of the pairs checked for self-collision (other links, not adjacent)."""
        out = []
        for i, a in enumerate(self.parts):
            for k in range(i + 1, len(self.parts)):
                b = self.parts[k]
                if a.link != b.link and tuple(sorted((a.link, b.link))) not in self.adjacent:
                    out.append((i, k))
        return out

    # ------------------------------------------------------------ kinematics

    def base_transforms(self, confs: np.ndarray, base: tuple[float, float, float, float]) -> np.ndarray:
        """(N, 4, 4) world pose of the root link: the scene's base pose, or the mobile base's [x, y, yaw]."""
        n = len(confs)
        if not self.mobile:
            return np.tile(spatial.from_pose4(base), (n, 1, 1))
        out = spatial.axis_rotation((0, 0, 1), confs[:, 2])
        out[:, 0, 3], out[:, 1, 3], out[:, 2, 3] = confs[:, 0], confs[:, 1], base[2]
        return out

    def forward(self, confs: np.ndarray, base: tuple[float, float, float, float]) -> dict[str, np.ndarray]:
        """World transform of every link, (N, 4, 4) each, for N configurations (N, dof)."""
        confs = np.atleast_2d(np.asarray(confs, float))
        if confs.shape[1] != self.dof:
            raise ValueError(f"{self.kind} configurations have {self.dof} values, got {confs.shape[1]}")
        arm = confs[:, 3:] if self.mobile else confs
        frames = {self.root: self.base_transforms(confs, base)}
        k = 0
        n = len(confs)
        for j in self.chain:
            t = frames[j.parent] @ j.origin
            if j.kind in ("revolute", "continuous"):
                t = t @ spatial.axis_rotation(j.axis, arm[:, k])
                k += 1
            elif j.kind == "prismatic":
                t = t @ spatial.axis_translation(j.axis, np.full(n, self.fixed_motion[j.name]))
            frames[j.child] = t
        return frames
