"""Robot models for checking: the Franka Panda from ``pybullet_data`` with its visual meshes stripped.

Stripping ``<visual>`` elements into a cached copy of the URDF makes a Panda load in about 11 ms instead of
59 ms and costs a third of the memory; worlds built for stream evaluation never render the robot.

The mobile manipulator for ``cook`` is the same Panda mounted on a box platform (generated URDF, fixed
joint). Its planar base (x, y, yaw) is moved with ``resetBasePositionAndOrientation`` rather than with
prismatic/revolute joints: the base and the arm never move at the same time (the base drives with the arm
tucked, the arm works with the base parked), so the 10-DOF configuration splits into an SE(2) pose set by
one call and the 7 arm joints, and the arm's IK stays the ordinary fixed-base 7-DOF IK.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pybullet_data

from domains.panda import PLATFORM, ROBOT_KINDS

PANDA_URDF = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
FINGER_JOINTS = (9, 10)
HAND_LINK = 8
GRASP_LINK = 11  # panda_grasptarget: between the fingertips


@dataclass(frozen=True)
class RobotSpec:
    kind: str
    urdf: str
    arm_joints: tuple[int, ...]
    fingers: tuple[int, ...]
    grasp_link: int
    hand_links: tuple[int, ...]  # the hand assembly (flange, palm, fingers, grasp frame): touch each other
    mobile: bool
    hand_link: int = HAND_LINK  # the palm; its y axis is the fingers' closing axis


def cache_dir() -> Path:
    """Where derived robot files live (``ETAMP_CACHE``, else the temporary directory): URDFs, tables."""
    path = Path(os.environ.get("ETAMP_CACHE", Path(tempfile.gettempdir()) / "etamp-urdf"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def _write_cached(name: str, text: str) -> str:
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    path = cache_dir() / f"{name}-{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)  # atomic: concurrent workers never read half a file
    return str(path)


def _stripped_panda_text() -> str:
    text = Path(PANDA_URDF).read_text()
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    # mesh paths are relative to pybullet_data/franka_panda: make them absolute for the cached copy
    base = os.path.dirname(PANDA_URDF)
    return re.sub(
        r'filename="(?:package://)?(?!/)([^"]+)"',
        lambda m: f'filename="{os.path.join(base, m.group(1))}"',
        text,
    )


def panda_urdf() -> str:
    """Path of the Panda URDF without visual elements (cached)."""
    return _write_cached("panda-novisual", _stripped_panda_text())


def mobile_panda_urdf() -> str:
    """Path of the Panda on a box platform: root link ``mobile_base``, fixed joint to ``panda_link0``."""
    text = _stripped_panda_text()
    lx, ly, lz = PLATFORM
    platform = (
        '<link name="mobile_base"><inertial><mass value="50"/><origin xyz="0 0 0"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>'
        f'<collision><origin xyz="0 0 {lz / 2}"/>'
        f'<geometry><box size="{lx} {ly} {lz}"/></geometry></collision>'
        "</link>"
        '<joint name="mobile_mount" type="fixed"><parent link="mobile_base"/><child link="panda_link0"/>'
        f'<origin xyz="0 0 {lz}" rpy="0 0 0"/></joint>'
    )
    text = re.sub(r"(<robot[^>]*>)", lambda m: m.group(1) + platform, text, count=1)
    return _write_cached("mobile-panda-novisual", text)


def robot_spec(kind: str) -> RobotSpec:
    if kind == "panda":
        return RobotSpec(
            kind, panda_urdf(), tuple(range(7)), FINGER_JOINTS, GRASP_LINK, (7, 8, 9, 10, 11), False
        )
    if kind == "mobile_panda":
        # the fixed mount joint comes first: every Panda joint index shifts by one
        return RobotSpec(
            kind,
            mobile_panda_urdf(),
            tuple(range(1, 8)),
            (10, 11),
            12,
            (8, 9, 10, 11, 12),
            True,
            HAND_LINK + 1,
        )
    raise ValueError(f"unknown robot {kind!r}; known: {', '.join(ROBOT_KINDS)}")
