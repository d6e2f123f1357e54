"""The simulated Hello Robot Stretch (SE3, dex wrist) carrying the iPhone: see ``README.md`` here."""

from sim.stretch.model import (
    ACTUATORS,
    CAMERA,
    JOINTS,
    ROOT_BODY,
    StretchJointState,
    camera_pose,
    iphone_fovy,
    read_joints,
    set_joint_positions,
    set_physics_options,
    set_targets,
    stretch_spec,
)

__all__ = [
    "ACTUATORS",
    "CAMERA",
    "JOINTS",
    "ROOT_BODY",
    "StretchJointState",
    "camera_pose",
    "iphone_fovy",
    "read_joints",
    "set_joint_positions",
    "set_physics_options",
    "set_targets",
    "stretch_spec",
]
