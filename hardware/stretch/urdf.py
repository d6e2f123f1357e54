"""The Stretch-with-iPhone URDF (formats.md section 6): Hello Robot's published URDF of the robot model
(``ROBOT_URDFS``: a Stretch 3 with the SG3, or a Stretch 2 with the Dex Wrist and standard gripper) plus the
two additions the original Dobb-E made, a virtual prismatic ``joint_base_x`` (the mobile base driving
straight) under a new root ``base_x_root``, and a fixed ``joint_iphone`` to the phone's camera link S at
that model's mount variant (``hardware.MOUNTS``), the one place the mount pose lives. The simulator builds its MuJoCo model from the same
package file (``urdf_path``); the robot server's kinematics run on ``build_urdf``. Meshes are never loaded
(0.01 s vs 0.9 s); their file names are made absolute so that the written URDF renders from any directory.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hardware import IPhoneMount, mount_for
from hardware.design import DEFAULT_ROBOT

from .joints import BASE_X_EFFORT, BASE_X_MAX_SPEED, BASE_X_RANGE

if TYPE_CHECKING:
    import yourdfpy

URDF_PACKAGE = "stretch_urdf"  # PyPI hello-robot-stretch-urdf
ROBOT_URDFS = {
    "stretch3": "SE3/stretch_description_SE3_eoa_wrist_dw3_tool_sg3.urdf",
    "stretch2": "RE2V0/stretch_description_RE2V0_tool_stretch_dex_wrist.urdf",
}
URDF_FILE = ROBOT_URDFS[DEFAULT_ROBOT]  # the simulated Stretch's

ROOT_LINK = "base_x_root"
BASE_LINK = "base_link"
BASE_X_JOINT = "joint_base_x"
CAMERA_LINK = "iphone_camera"
CAMERA_JOINT = "joint_iphone"


def urdf_path(robot: str = DEFAULT_ROBOT) -> Path:
    """Where the installed package URDF of robot model ``robot`` lives."""
    if robot not in ROBOT_URDFS:
        raise ValueError(f"robot model must be one of {sorted(ROBOT_URDFS)}, got {robot!r}")
    return Path(str(files(URDF_PACKAGE) / ROBOT_URDFS[robot]))


def build_urdf(mount: IPhoneMount | None = None, robot: str = DEFAULT_ROBOT) -> str:
    """The URDF text: the package's Stretch of model ``robot`` plus the base-x slide and the iPhone camera link
    at ``mount`` (default: the model's printed mount)."""
    import yourdfpy

    mount = mount_for(robot) if mount is None else mount
    source = urdf_path(robot)
    robot = yourdfpy.URDF.load(str(source), build_scene_graph=False, load_meshes=False).robot
    _absolute_meshes(robot, source.parent)
    for joint in robot.joints:
        if joint.type == "fixed":
            joint.axis = None  # the package gives fixed joints an axis, which the URDF spec does not allow
    robot.links += [yourdfpy.Link(name=ROOT_LINK), yourdfpy.Link(name=CAMERA_LINK)]
    robot.joints += [_base_x_joint(), _camera_joint(mount)]
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    return urdf.write_xml_string().decode()


def write_urdf(path: str | Path, mount: IPhoneMount | None = None, robot: str = DEFAULT_ROBOT) -> Path:
    """Write :func:`build_urdf` to ``path`` (parents created) and return it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(build_urdf(mount, robot))
    return path


def _base_x_joint() -> yourdfpy.Joint:
    import yourdfpy

    lower, upper = BASE_X_RANGE
    return yourdfpy.Joint(
        name=BASE_X_JOINT,
        type="prismatic",
        parent=ROOT_LINK,
        child=BASE_LINK,
        origin=np.eye(4),
        axis=np.array([1.0, 0.0, 0.0]),
        limit=yourdfpy.Limit(effort=BASE_X_EFFORT, velocity=BASE_X_MAX_SPEED, lower=lower, upper=upper),
    )


def _camera_joint(mount: IPhoneMount) -> yourdfpy.Joint:
    import yourdfpy

    return yourdfpy.Joint(
        name=CAMERA_JOINT, type="fixed", parent=mount.parent_link, child=CAMERA_LINK, origin=mount.transform()
    )


def _absolute_meshes(robot: yourdfpy.Robot, directory: Path) -> None:
    """Resolve the package's relative mesh names (``./meshes/...``) against its directory."""
    for link in robot.links:
        for element in [*link.visuals, *link.collisions]:
            mesh = element.geometry.mesh if element.geometry is not None else None
            if mesh is not None and not Path(mesh.filename).is_absolute():
                mesh.filename = str((directory / mesh.filename).resolve())
