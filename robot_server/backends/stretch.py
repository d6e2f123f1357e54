"""The real Stretch through Hello Robot's ``stretch_body`` (no ROS), as a ``Robot``.

Units follow ``StretchJointState``: metres for lift and arm, radians for the wrist, the SG3 finger angle
for the gripper (converted to ``stretch_gripper``'s percent scale), and ``base_x``: the base's signed
travel along its forward axis since ``startup``, read from odometry and commanded with
``base.translate_by(target - current)`` (the original drove an unsigned distance, so backward steps went
forward). ``home`` moves lift, arm, wrist and gripper only: it never drives the base, and it is not
stretch_body's calibration homing (run ``stretch_robot_home.py`` once after power-up for that).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from hardware.stretch import GRIPPER_RANGE, HOME, ArrivalTolerance, MoveResult, StretchJointState, arrived

from ..interfaces import hardware_module
from ..registry import RobotSetup

WRIST_JOINTS = ("wrist_yaw", "wrist_pitch", "wrist_roll")
GRIPPER_JOINT = "stretch_gripper"
TOLERANCE = ArrivalTolerance(position_m=0.005, angle_rad=0.03, still=1e-3)  # still: per status poll


@dataclass(frozen=True)
class StretchBodyConfig:
    home: StretchJointState = HOME  # operator-set per home
    gripper_open_pct: float = 50.0  # stretch_gripper position at the SG3's fully-open finger angle
    poll_s: float = 0.02
    # episode starts: (lateral m via the base, height m via the lift) offsets from ``home``
    start_offsets: tuple[tuple[float, float], ...] = ((0.0, 0.0),)


def make_robot(cfg: dict) -> RobotSetup:
    """``robot=stretch``: the real robot with the ``stretch:`` section of the config."""
    section = dict(cfg.get("stretch") or {})
    home = StretchJointState(base_x=0.0, **dict(section.get("home") or {}))
    offsets = tuple((float(a), float(b)) for a, b in section.get("start_offsets") or ((0.0, 0.0),))
    config = StretchBodyConfig(home=home, gripper_open_pct=float(section.get("gripper_open_pct", 50.0)),
                               start_offsets=offsets)  # fmt: skip
    return RobotSetup(StretchBodyRobot(config), default_camera="record3d")


class StretchBodyRobot:
    """``stretch_body.robot.Robot`` behind the loop's interface; pass ``robot=`` to reuse a started one."""

    def __init__(self, config: StretchBodyConfig = StretchBodyConfig(), robot: object | None = None):
        self.config = config
        if robot is None:
            robot_module = hardware_module("stretch_body.robot", "robot=stretch", "Hello Robot's stretch_body on "
                                           "the robot's computer (pip install hello-robot-stretch-body)")  # fmt: skip
            robot = robot_module.Robot()
            if not robot.startup():
                raise RuntimeError("stretch_body: robot startup failed (is another process using the robot?)")
        if hasattr(robot, "is_calibrated") and not robot.is_calibrated():
            raise RuntimeError("the Stretch is not homed: run stretch_robot_home.py first")
        self.robot = robot
        self._base_origin = self._odometry_x()

    # -- reading
    def _odometry_x(self) -> float:
        self.robot.pull_status()
        return float(self.robot.base.status["x"])

    def joints(self) -> StretchJointState:
        r = self.robot
        r.pull_status()
        eoa = r.end_of_arm
        return StretchJointState(
            base_x=float(r.base.status["x"]) - self._base_origin,
            lift=float(r.lift.status["pos"]),
            arm=float(r.arm.status["pos"]),
            wrist_yaw=float(eoa.get_joint("wrist_yaw").status["pos"]),
            wrist_pitch=float(eoa.get_joint("wrist_pitch").status["pos"]),
            wrist_roll=float(eoa.get_joint("wrist_roll").status["pos"]),
            gripper=self._pct_to_angle(float(eoa.get_joint(GRIPPER_JOINT).status["pos_pct"])),
        )

    def _angle_to_pct(self, angle: float) -> float:
        return angle / GRIPPER_RANGE[1] * self.config.gripper_open_pct

    def _pct_to_angle(self, pct: float) -> float:
        return pct / self.config.gripper_open_pct * GRIPPER_RANGE[1]

    # -- moving
    def command(self, targets: dict[str, float], timeout: float) -> MoveResult:
        unknown = set(targets) - set(StretchJointState().as_dict())
        if unknown:
            raise KeyError(f"unknown Stretch command(s) {sorted(unknown)}")
        now = self.joints()
        r = self.robot
        if "base_x" in targets:
            r.base.translate_by(float(targets["base_x"]) - now.base_x)  # signed: negative drives backwards
        if "lift" in targets:
            r.lift.move_to(float(targets["lift"]))
        if "arm" in targets:
            r.arm.move_to(float(targets["arm"]))
        for name in WRIST_JOINTS:
            if name in targets:
                r.end_of_arm.move_to(name, float(targets[name]))
        if "gripper" in targets:
            r.end_of_arm.move_to(GRIPPER_JOINT, self._angle_to_pct(float(targets["gripper"])))
        r.push_command()
        return self._wait(targets, timeout)

    def _wait(self, targets: dict[str, float], timeout: float) -> MoveResult:
        t0 = time.monotonic()
        previous = self.joints()
        while True:
            time.sleep(self.config.poll_s)
            now = self.joints()
            if all(arrived(name, value, getattr(now, name), getattr(previous, name), TOLERANCE)
                   for name, value in targets.items()):  # fmt: skip
                return MoveResult(True, time.monotonic() - t0, now)
            if time.monotonic() - t0 > timeout:
                return MoveResult(False, time.monotonic() - t0, now)
            previous = now

    def hold(self) -> None:
        """Every joint told to stay where it is now (the gripper keeps its command, so a grasp holds)."""
        now = self.joints()
        r = self.robot
        r.base.translate_by(0.0)
        r.lift.move_to(now.lift)
        r.arm.move_to(now.arm)
        for name in WRIST_JOINTS:
            r.end_of_arm.move_to(name, getattr(now, name))
        r.push_command()

    def home(self, timeout: float = 15.0) -> MoveResult:
        targets = self.config.home.as_dict()
        del targets["base_x"]  # homing never drives the base
        return self.command(targets, timeout)

    @property
    def num_starts(self) -> int:
        return len(self.config.start_offsets)

    def start(self, i: int) -> None:
        """Home pose offset by start i: lateral by driving the base, height by the lift."""
        lateral, height = self.config.start_offsets[i % self.num_starts]
        h = self.config.home
        self.command({"base_x": h.base_x + lateral, "lift": h.lift + height, "arm": h.arm, "wrist_yaw": h.wrist_yaw,
                      "wrist_pitch": h.wrist_pitch, "wrist_roll": h.wrist_roll, "gripper": h.gripper},
                     timeout=20.0)  # fmt: skip

    def close(self) -> None:
        self.hold()
        self.robot.stop()
