"""What the Stretch SE3 (DW3 dex wrist, SG3 gripper) is, as the loop commands it: seven quantities, the URDF
joints behind them, their limits and the home pose. No simulator and no driver: ``sim`` builds its MuJoCo
model from these, ``robot_server`` plans and drives with them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

ARM_JOINTS = ("joint_arm_l3", "joint_arm_l2", "joint_arm_l1", "joint_arm_l0")
FINGER_JOINTS = ("joint_gripper_finger_right", "joint_gripper_finger_left")
# The 7 commands (StretchJointState fields) and the URDF joints behind each: ``arm`` is the sum of the 4
# telescoping segments, the fingers mirror each other.
COMMAND_JOINTS: dict[str, tuple[str, ...]] = {
    "base_x": ("joint_base_x",),
    "lift": ("joint_lift",),
    "arm": ARM_JOINTS,
    "wrist_yaw": ("joint_wrist_yaw",),
    "wrist_pitch": ("joint_wrist_pitch",),
    "wrist_roll": ("joint_wrist_roll",),
    "gripper": FINGER_JOINTS,
}
COMMANDS = tuple(COMMAND_JOINTS)
PRISMATIC_COMMANDS = ("base_x", "lift", "arm")  # metres; the others are radians
WRIST_COMMANDS = ("wrist_yaw", "wrist_pitch", "wrist_roll")

# The mobile base driving straight, as a virtual prismatic joint (formats.md section 6).
BASE_X_RANGE = (-1.0, 1.1)
# Hello Robot's URDFs (SE3 and RE2V0 alike): joint_lift 0..1.1 m, each of the 4 arm segments 0..0.13 m.
LIFT_RANGE = (0.0, 1.1)
ARM_RANGE = (0.0, 4 * 0.13)
# stretch_body's SE3 base 'max' motion profile (robot_params_SE3.py: base.motion.max.vel_m 0.3) and the
# effort written into the URDF's virtual joint (the wheels' combined push, N; nothing reads it as a limit).
BASE_X_MAX_SPEED = 0.3
BASE_X_EFFORT = 1000.0

# The SG3 finger angle (rad, the URDF's ``joint_gripper_finger_right``): 0 = the rubber pads touch
# (0.4 mm gap), 0.3 = ~11 cm apart and still inside the 16:9 iPhone view, as the Stick opens. The URDF
# gives the fingers a degenerate 0..0 limit; commands reach below 0 to squeeze what the pads hold.
GRIPPER_RANGE = (0.0, 0.3)
GRIPPER_CTRL_RANGE = (-0.1, 0.3)
GRIPPER_OPEN = GRIPPER_RANGE[1]  # commanded for "open"
GRIPPER_CLOSED = GRIPPER_CTRL_RANGE[0]  # commanded for "closed": past touching, so a grasp holds


@dataclass(frozen=True)
class WristLimits:
    """The wrist ranges the original Dobb-E applied (rad), narrower than the URDF's and intersected with it:
    the phone on the wrist must not swing into the mast or face the robot."""

    yaw: tuple[float, float] = (-0.4, 1.7)
    pitch: tuple[float, float] = (-0.8, 0.2)
    roll: tuple[float, float] = (-np.pi / 2, np.pi / 2)  # the original's +-1.57, exactly a quarter turn

    def of(self, name: str) -> tuple[float, float]:
        """The range of ``wrist_yaw`` / ``wrist_pitch`` / ``wrist_roll``."""
        return getattr(self, name.removeprefix("wrist_"))


@dataclass(frozen=True)
class StretchJointState:
    """The robot's 7 commanded quantities (m, rad); ``arm`` is the total of the 4 telescoping segments
    and ``gripper`` the right finger's angle (0 = pads touching, 0.3 = open)."""

    base_x: float = 0.0
    lift: float = 0.6
    arm: float = 0.1
    wrist_yaw: float = 0.0
    wrist_pitch: float = 0.0
    wrist_roll: float = 0.0
    gripper: float = GRIPPER_OPEN

    @classmethod
    def from_joint_positions(cls, q: Mapping[str, float]) -> StretchJointState:
        """From URDF joint positions by name (``arm`` summed over its segments, the right finger's angle)."""
        return cls(**{name: float(sum(q[j] for j in joints)) if name == "arm" else float(q[joints[0]])
                      for name, joints in COMMAND_JOINTS.items()})  # fmt: skip

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


# The operator's home pose on the real robot (lift 0.8 m, arm 0.05 m, wrist straight, gripper open); each
# home sets its own in configs/robot (``stretch.home``). Homing never drives the base.
HOME = StretchJointState(base_x=0.0, lift=0.8, arm=0.05)


def command_values(targets: StretchJointState | Mapping[str, float]) -> dict[str, float]:
    """The named commands as a dict; a mapping may name a subset of ``COMMANDS``, anything else is refused."""
    values = targets.as_dict() if isinstance(targets, StretchJointState) else dict(targets)
    unknown = set(values) - set(COMMANDS)
    if unknown:
        raise KeyError(f"unknown Stretch command(s) {sorted(unknown)}; expected a subset of {COMMANDS}")
    return values
