"""The Hello Robot Stretch SE3 (DW3 dex wrist, SG3 gripper) with the Dobb-E iPhone: what the robot *is*,
with no simulator and no driver in it. ``joints``: the 7 commanded quantities, their URDF joints, limits
(the original's narrower wrist limits too), gripper range and home pose; ``motion``: a move's result and
when it has arrived; ``urdf``: the Stretch-with-iPhone URDF (imported on its own: it needs yourdfpy).
"""

from .joints import (
    ARM_JOINTS,
    ARM_RANGE,
    BASE_X_RANGE,
    COMMAND_JOINTS,
    COMMANDS,
    FINGER_JOINTS,
    GRIPPER_CLOSED,
    GRIPPER_CTRL_RANGE,
    GRIPPER_OPEN,
    GRIPPER_RANGE,
    HOME,
    LIFT_RANGE,
    PRISMATIC_COMMANDS,
    WRIST_COMMANDS,
    StretchJointState,
    WristLimits,
    command_values,
)
from .motion import ArrivalTolerance, MoveResult, arrived, within

__all__ = [
    "ARM_JOINTS",
    "ARM_RANGE",
    "BASE_X_RANGE",
    "COMMAND_JOINTS",
    "COMMANDS",
    "FINGER_JOINTS",
    "GRIPPER_CLOSED",
    "GRIPPER_CTRL_RANGE",
    "GRIPPER_OPEN",
    "GRIPPER_RANGE",
    "HOME",
    "LIFT_RANGE",
    "PRISMATIC_COMMANDS",
    "WRIST_COMMANDS",
    "ArrivalTolerance",
    "MoveResult",
    "StretchJointState",
    "WristLimits",
    "arrived",
    "command_values",
    "within",
]
