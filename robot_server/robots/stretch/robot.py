"""The real Stretch 2/3 (SE3, DW3 wrist, SG3 gripper) through Hello Robot's ``stretch_body`` (no ROS), as a
``Robot`` (``robot=stretch``). Written against ``hello-robot-stretch-body==0.7.31``; the names used here are
checked against that wheel by ``tests/test_robot_conformance.py``.

What stretch_body really does, and what this backend does about it:

- Status is refreshed by ``Robot.startup()``'s background threads (25 Hz base/lift/arm/pimu, 15 Hz the
  Dynamixel wrist and gripper); ``Robot.pull_status()`` is a no-op. So a move has arrived only when every
  commanded joint shows ``settle_readings`` fresh readings (status ``timestamp_pc`` after the command) that
  are stopped (the steppers' motion-generator flag ``is_mg_moving``; a Dynamixel's ``vel`` under
  ``stall_min_vel``) and within that joint's tolerance.
- Lift, arm and base commands queue until ``push_command()``; ``end_of_arm.move_to`` goes to the servo at
  once. ``base.translate_by(d)`` is incremental and signed; ``translate_by(0.0)`` stops the base.
- The gripper is commanded in stretch_body's percent scale through the robot's own
  ``gripper_conversion`` (finger angle <-> pct); "closed" squeezes at ``gripper_closed_pct`` (-35, the
  original Dobb-E's "tight"), "open" is ``GRIPPER_OPEN`` (0.3 rad, ~80 pct, the Stick's opening).
- The wrist pitch is current-controlled without an integral term and sags under the phone: its tolerance
  is wide (0.1 rad, stretch_body's own ``distance_tol`` for it) and, while it sits within it, the pitch
  reported is the commanded one, so the sag does not add up step after step (the original's "pitch drift").
- ``move_to`` on an un-homed joint only logs a warning, so an un-homed robot is refused at start with the
  command that homes it. The run-stop (``pimu.status['runstop_event']``) is read on every ``joints()`` and
  while waiting: it raises ``RobotStopped``, so the episode ends and nothing resumes when it is released.
- ``Robot.stop()`` turns the torque off on the wrist yaw and the gripper (``disable_torque_on_stop``), which
  drops a held object: ``close()`` keeps their torque unless ``release_on_close``.

``base_x`` is the base's signed travel along its forward axis since ``startup``, from odometry. ``home``
moves lift, arm, wrist and gripper only, never the base; it is not stretch_body's homing (run
``stretch_robot_home.py`` once after power-up for that).
"""

from __future__ import annotations

import sys
import time

from hardware.stretch import (
    GRIPPER_RANGE,
    PRISMATIC_COMMANDS,
    WRIST_COMMANDS,
    MoveResult,
    StretchJointState,
    command_values,
    within,
)

from ...interfaces import RobotStopped, hardware_module
from ...registry import RobotSetup
from .config import DEFAULT_CONFIG, StretchBodyConfig, config_from_section

GRIPPER_JOINT = "stretch_gripper"
# What the run-stop does on a Stretch 3 (SE3) and a Stretch 2 (RE2V0) alike, read in stretch_body 0.7.31: the
# steppers (base, lift, arm) stop; the Dynamixel sentry (dynamixel_hello_XL430.py step_sentry, with
# robot_sentry 'dynamixel_stop_on_runstop': 1) stops and turns off the torque of every servo with
# 'enable_runstop': 1, which is the wrist yaw, pitch, roll and the gripper (robot_params_SE3.py
# SE3_stretch_gripper_SG3, SE3_wrist_yaw_DW3, SE3_wrist_pitch_DW3, SE3_wrist_roll_DW3; the RE2V0 devices
# likewise), and turns it back on at release.
RUNSTOP_EFFECT = ("the base, lift and arm stopped, and stretch_body turned off the torque of the wrist yaw, pitch, "
                  "roll and gripper: a held object drops and the wrist pitch sags under the phone")  # fmt: skip
HOME_COMMAND = "stretch_robot_home.py"
STILL_VEL = 0.1  # rad/s: a Dynamixel below this is stopped (robot_params_SE3.py 'stall_min_vel')


def make_robot(cfg: dict) -> RobotSetup:
    """``robot=stretch``: the real robot with the ``stretch:`` section of the config."""
    return RobotSetup(StretchBodyRobot(config_from_section(cfg.get("stretch"))), default_camera="record3d")


class StretchBodyRobot:
    """``stretch_body.robot.Robot`` behind the loop's interface; pass ``robot=`` to use one already started."""

    def __init__(self, config: StretchBodyConfig = DEFAULT_CONFIG, robot: object | None = None):
        self.config = config
        if robot is None:
            robot_module = hardware_module("stretch_body.robot", "robot=stretch", "Hello Robot's stretch_body on "
                                           "the robot's computer (pip install hello-robot-stretch-body)")  # fmt: skip
            robot = robot_module.Robot()
            if not robot.startup():
                raise RobotStopped("stretch_body: robot startup failed (another process may hold the robot: "
                                   "stretch_free_robot_process.py frees it)")  # fmt: skip
        self.robot = robot
        if not robot.is_homed():
            robot.stop()
            raise RobotStopped(f"the Stretch is not homed (stretch_body ignores moves until it is): run "
                               f"{HOME_COMMAND}, then start again")  # fmt: skip
        self._gripper = robot.end_of_arm.get_joint(GRIPPER_JOINT)
        self._base_origin = float(robot.base.status["x"])
        self._commanded_pitch: float | None = None

    # -- reading
    def _check_runstop(self) -> None:
        if self.robot.pimu.status["runstop_event"]:
            raise RobotStopped(f"the run-stop is on: {RUNSTOP_EFFECT}; the episode ended. Release the run-stop "
                               "(press the glowing button) and start a new episode")  # fmt: skip

    def joints(self) -> StretchJointState:
        """The 7 quantities as the status threads last read them; raises ``RobotStopped`` on a run-stop."""
        self._check_runstop()
        return self._read()

    def _read(self) -> StretchJointState:
        r, eoa = self.robot, self.robot.end_of_arm
        return StretchJointState(
            base_x=float(r.base.status["x"]) - self._base_origin,
            lift=float(r.lift.status["pos"]),
            arm=float(r.arm.status["pos"]),
            wrist_yaw=float(eoa.get_joint("wrist_yaw").status["pos"]),
            wrist_pitch=self._reported_pitch(float(eoa.get_joint("wrist_pitch").status["pos"])),
            wrist_roll=float(eoa.get_joint("wrist_roll").status["pos"]),
            gripper=self.pct_to_angle(float(self._gripper.status["pos_pct"])),
        )

    def _reported_pitch(self, measured: float) -> float:
        """The commanded pitch while the measured one sags within tolerance of it, else the measured."""
        commanded = self._commanded_pitch
        if commanded is not None and within("wrist_pitch", commanded, measured, self.config.tolerance):
            return commanded
        return measured

    def angle_to_pct(self, angle: float) -> float:
        """Finger angle (rad) -> stretch_gripper pct; closing commands squeeze at ``gripper_closed_pct``."""
        if angle < GRIPPER_RANGE[0]:
            return self.config.gripper_closed_pct
        pct = float(self._gripper.gripper_conversion.finger_to_robotis(angle))
        return min(pct, float(self._gripper.pct_max_open))

    def pct_to_angle(self, pct: float) -> float:
        return float(self._gripper.gripper_conversion.robotis_to_finger(pct))

    # -- moving
    def command(self, targets: dict[str, float], timeout: float) -> MoveResult:
        targets = command_values(targets)
        self._check_runstop()
        now = self._read()
        t_command = time.time()  # stretch_body stamps status with time.time()
        self._send(targets, now)
        return self._wait(targets, t_command, timeout)

    def _send(self, targets: dict[str, float], now: StretchJointState) -> None:
        r = self.robot
        if "base_x" in targets:
            r.base.translate_by(float(targets["base_x"]) - now.base_x)  # signed: negative drives backwards
        if "lift" in targets:
            r.lift.move_to(float(targets["lift"]))
        if "arm" in targets:
            r.arm.move_to(float(targets["arm"]))
        for name in WRIST_COMMANDS:  # Dynamixel moves go out now, not on push_command
            if name in targets:
                r.end_of_arm.move_to(name, float(targets[name]))
        if "wrist_pitch" in targets:
            self._commanded_pitch = float(targets["wrist_pitch"])
        if "gripper" in targets:
            r.end_of_arm.move_to(GRIPPER_JOINT, self.angle_to_pct(float(targets["gripper"])))
        r.push_command()

    def _wait(self, targets: dict[str, float], t_command: float, timeout: float) -> MoveResult:
        t0 = time.monotonic()
        settled = {name: 0 for name in targets}
        last_stamp = {name: t_command for name in targets}
        while True:
            self._check_runstop()
            now = self._read()
            for name, target in targets.items():
                stamp = self._stamp(name)
                if stamp > last_stamp[name]:  # a reading the status thread made after the last one counted
                    last_stamp[name] = stamp
                    ok = not self._moving(name) and within(name, target, getattr(now, name), self.config.tolerance)
                    settled[name] = settled[name] + 1 if ok else 0
            pending = tuple(name for name, n in settled.items() if n < self.config.settle_readings)
            elapsed = time.monotonic() - t0
            if not pending or elapsed > timeout:
                return MoveResult(not pending, elapsed, now, pending)
            time.sleep(self.config.poll_s)

    def _joint_status(self, name: str) -> dict:
        r = self.robot
        if name == "base_x":
            return r.base.status
        if name in ("lift", "arm"):
            return getattr(r, name).status
        return r.end_of_arm.get_joint(GRIPPER_JOINT if name == "gripper" else name).status

    def _stamp(self, name: str) -> float:
        return float(self._joint_status(name)["timestamp_pc"])

    def _moving(self, name: str) -> bool:
        r = self.robot
        if name == "base_x":
            return bool(r.base.left_wheel.status["is_mg_moving"] or r.base.right_wheel.status["is_mg_moving"])
        if name in PRISMATIC_COMMANDS:
            return bool(getattr(r, name).motor.status["is_mg_moving"])
        return abs(float(self._joint_status(name)["vel"])) >= STILL_VEL

    def hold(self) -> None:
        """Every joint told to stay where it is (the gripper keeps its command, so a grasp holds). Never
        raises on a run-stop: stretch_body ignores the commands then, and the robot is already still."""
        now = self._read()
        r = self.robot
        r.base.translate_by(0.0)
        r.lift.move_to(now.lift)
        r.arm.move_to(now.arm)
        for name in WRIST_COMMANDS:
            r.end_of_arm.move_to(name, getattr(now, name))
        r.push_command()

    def home(self, timeout: float = 15.0) -> MoveResult:
        targets = self.config.home.as_dict()
        del targets["base_x"]  # homing never drives the base
        return self.command(targets, timeout)

    @property
    def num_starts(self) -> int:
        return len(self.config.start_offsets)

    def start(self, i: int) -> MoveResult:
        """Home pose offset by start i: lateral by driving the base, height by the lift."""
        lateral, height = self.config.start_offsets[i % self.num_starts]
        targets = {**self.config.home.as_dict(), "base_x": self.config.home.base_x + lateral,
                   "lift": self.config.home.lift + height}  # fmt: skip
        return self.command(targets, timeout=self.config.start_timeout_s)

    def ease_grip(self) -> float | None:
        """Command the gripper to where its fingers now rest: a grasp is then held at no squeeze, instead of
        pressing toward ``gripper_closed_pct`` with nothing to watch it. stretch_body's own stall sentry does
        the same while it runs (stretch_gripper.py ``StretchGripper.step_sentry``: a stalled, straining
        gripper is backed off, "the gripper's spring design allows it to retain its grasp despite the
        backoff"), and it stops with ``robot.stop()``. Returns the pct commanded."""
        resting = float(self._gripper.status["pos_pct"])
        self.robot.end_of_arm.move_to(GRIPPER_JOINT, resting)
        return resting

    def close(self) -> None:
        """Hold, ease the grip, then release stretch_body (its threads and ports). The gripper and wrist yaw
        keep their torque, and so what they hold, unless ``release_on_close``."""
        self.hold()
        if not self.robot.pimu.status["runstop_event"]:  # under the run-stop the servos have no torque anyway
            pct = self.ease_grip()
            print(f"robot-server: the gripper holds at {pct:.1f} pct (where its fingers rest), not squeezing, "
                  "after stretch_body stops", file=sys.stderr)  # fmt: skip
        if not self.config.release_on_close:
            for name in ("wrist_yaw", GRIPPER_JOINT):
                self.robot.end_of_arm.get_joint(name).params["disable_torque_on_stop"] = 0
        self.robot.stop()
