"""A fake of ``stretch_body`` 0.7.31 (Hello Robot's Stretch 2/3 driver) at the hardware edge, behaving as the
real library does. Every modelled behaviour names the real source it mirrors (paths inside the
``hello-robot-stretch-body==0.7.31`` wheel, ``stretch_body/...``); the names and signatures are checked
against the real wheel by ``tests/test_robot_conformance.py``.

What a test controls, and what is no part of the real API, lives on ``Robot.world`` (``FakeWorld``): the
run-stop button, the sag of the wrist pitch under the phone, an object between the fingers, homing, the
call log. The motion is simple (each joint travels at its default profile speed toward its goal), the
timing is real: status refreshes on background threads at the real rates, so reads are stale between them.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import types

logger = logging.getLogger("fake_stretch_body")

# robot_params_SE3.py 'rates': NonDXLStatusThread_Hz 25 (base, lift, arm, pimu), DXLStatusThread_Hz 15 (wrist, gripper)
NON_DXL_HZ, DXL_HZ = 25.0, 15.0
# robot_params_SE3.py 'motion' 'default' profile speeds: lift 0.11 m/s, arm 0.14 m/s, base 0.12 m/s, wrist yaw
# 2 rad/s; pitch and roll take their 'fast' ones here (2 and 3 rad/s), the SG3 6 rad/s at the servo.
SPEED = {"lift": 0.11, "arm": 0.14, "base": 0.12, "wrist_yaw": 2.0, "wrist_pitch": 2.0, "wrist_roll": 3.0}
# SE3_stretch_gripper_SG3 (robot_params_SE3.py): range_t [0, 9102], zero_t 3279, and its gripper_conversion.
SG3_RANGE_T, SG3_ZERO_T = (0, 9102), 3279
SG3_CONVERSION = {"finger_length_m": 0.171, "open_aperture_m": 0.09, "closed_aperture_m": 0.0,
                  "open_robotis": 70.0, "closed_robotis": 0.0}  # fmt: skip
RAD_PER_TICK = 2 * math.pi / 4096  # dynamixel_hello_XL430.py ticks_to_rad (XL430: 4096 ticks a turn)
STALL_MIN_VEL = 0.1  # rad/s, robot_params_SE3.py 'stall_min_vel' of the wrist servos


class FakeWorld:
    """What the test sets and reads; no part of stretch_body."""

    def __init__(self):
        self.lock = threading.RLock()
        self.log: list[tuple] = []
        self.runstop = False
        self.homed = True
        self.pitch_sag = 0.0  # rad the phone pulls the pitch below its goal (no integral term in its PID)
        self.object_pct: float | None = None  # the fingers stall here when closing on an object
        self.dropped = False  # the gripper let go of the object (torque off)
        self.status_reads = 0
        self.jammed: set[str] = set()  # prismatic joints held by an obstacle: their motor runs, they do not move
        self.pitch_flop = 0.6  # rad the phone pulls a torque-less wrist pitch down


class Device:
    """stretch_body/device.py ``Device``, the base of every device."""

    def __init__(self, world: FakeWorld, name: str):
        self.world, self.name = world, name
        self.logger = logger
        self.params: dict = {}

    def startup(self, threaded=False):
        return True

    def stop(self):
        pass


class Stepper(Device):
    """stretch_body/stepper.py ``Stepper``: status keys as in its ``__init__`` (``pos``, ``vel``, ``is_moving``,
    ``is_mg_moving`` (the motion generator), ``near_pos_setpoint``, ``pos_calibrated``, ``runstop_on``)."""

    def __init__(self, world: FakeWorld, name: str):
        super().__init__(world, name)
        self.status = {"pos": 0.0, "vel": 0.0, "is_moving": 0, "is_mg_moving": 0, "near_pos_setpoint": 1,
                       "pos_calibrated": 1, "runstop_on": 0, "timestamp": 0.0}  # fmt: skip


class _Axis:
    """One simulated motion: travels at ``speed`` toward ``goal``."""

    def __init__(self, pos: float, speed: float):
        self.pos, self.goal, self.speed, self.vel = pos, pos, speed, 0.0

    def advance(self, dt: float, limit: float | None = None) -> None:
        goal = self.goal if limit is None else max(self.goal, limit) if self.goal < self.pos else self.goal
        step = max(-self.speed * dt, min(self.speed * dt, goal - self.pos))
        self.pos += step
        self.vel = step / dt if dt > 0 else 0.0

    @property
    def moving(self) -> bool:
        return abs(self.goal - self.pos) > 1e-6 and self.vel != 0.0


class PrismaticJoint(Device):
    """stretch_body/prismatic_joint.py ``PrismaticJoint`` (``Lift``, ``Arm``): ``move_to`` queues an absolute
    goal in metres that ``push_command`` sends; on an un-homed joint it logs a warning and does nothing
    (``if not self.motor.status['pos_calibrated']: self.logger.warning(...); return``); goals are clipped to
    the soft limits; ``status['pos']`` and ``status['timestamp_pc']`` are set in ``__update_status``."""

    LIMITS = {"lift": (0.0, 1.1), "arm": (0.0, 0.52)}

    def __init__(self, world: FakeWorld, name: str, pos: float):
        super().__init__(world, name)
        self.motor = Stepper(world, f"hello-motor-{name}")
        self.status = {"timestamp_pc": 0.0, "pos": pos, "vel": 0.0, "force": 0.0, "motor": self.motor.status}
        self._axis = _Axis(pos, SPEED[name])
        self._queued: float | None = None

    def move_to(self, x_m, v_m=None, a_m=None, stiffness=None, contact_thresh_pos_N=None, contact_thresh_neg_N=None,
                req_calibration=True, contact_thresh_pos=None, contact_thresh_neg=None):  # fmt: skip
        self.world.log.append((self.name, "move_to", float(x_m)))
        if req_calibration and not self.motor.status["pos_calibrated"]:
            self.logger.warning("%s not calibrated", self.name.capitalize())
            return
        lo, hi = self.LIMITS[self.name]
        self._queued = min(max(lo, float(x_m)), hi)

    def push_command(self):
        if self._queued is not None and not self.world.runstop:
            self._axis.goal, self._queued = self._queued, None

    def _refresh(self, dt: float) -> None:
        if self.world.runstop:  # the run-stop halts the steppers (pimu.py runstop_event; stepper 'runstop_on')
            self._axis.goal = self._axis.pos
        self._axis.advance(0.0 if self.name in self.world.jammed else dt)
        self.motor.status.update(pos=self._axis.pos, vel=self._axis.vel, is_mg_moving=int(self._axis.moving),
                                 is_moving=int(self._axis.moving), runstop_on=int(self.world.runstop),
                                 near_pos_setpoint=int(abs(self._axis.goal - self._axis.pos) < 1e-3))  # fmt: skip
        self.status.update(timestamp_pc=time.time(), pos=self._axis.pos, vel=self._axis.vel)


class Base(Device):
    """stretch_body/base.py ``Base``: ``translate_by(x_m)`` sets an incremental position trajectory
    (``Stepper.MODE_POS_TRAJ_INCR``) on both wheels from where they are, sent on ``push_command``, so
    ``translate_by(0.0)`` stops the base; ``status['x']`` is odometry, reset to 0 at the first status."""

    def __init__(self, world: FakeWorld):
        super().__init__(world, "base")
        self.left_wheel, self.right_wheel = (
            Stepper(world, "hello-motor-left-wheel"),
            Stepper(world, "hello-motor-right-wheel"),
        )
        self.status = {"timestamp_pc": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0, "x_vel": 0.0,
                       "left_wheel": self.left_wheel.status, "right_wheel": self.right_wheel.status}  # fmt: skip
        self._axis = _Axis(0.0, SPEED["base"])
        self._queued: float | None = None

    def translate_by(self, x_m, v_m=None, a_m=None, stiffness=None, contact_thresh_N=None, contact_thresh=None):
        self.world.log.append(("base", "translate_by", float(x_m)))
        self._queued = float(x_m)

    def push_command(self):
        if self._queued is not None and not self.world.runstop:
            self._axis.goal, self._queued = self._axis.pos + self._queued, None  # incremental from where it is

    def _refresh(self, dt: float) -> None:
        if self.world.runstop:
            self._axis.goal = self._axis.pos
        self._axis.advance(dt)
        for wheel in (self.left_wheel, self.right_wheel):
            wheel.status.update(is_mg_moving=int(self._axis.moving), is_moving=int(self._axis.moving))
        self.status.update(timestamp_pc=time.time(), x=self._axis.pos, x_vel=self._axis.vel)


class DynamixelHelloXL430(Device):
    """stretch_body/dynamixel_hello_XL430.py: ``move_to`` goes to the servo at once (``self.motor.go_to_pos``),
    not on ``push_command``; it does nothing after a run-stop (``if self.was_runstopped: return``) or on an
    un-homed servo that needs homing (``params['req_calibration'] and not self.is_calibrated``: a warning);
    ``stop()`` turns the torque off when ``params['disable_torque_on_stop']``. Status keys ``pos`` (rad),
    ``vel``, ``effort``, ``timestamp_pc``, ``stalled``."""

    # robot_params_SE3.py: yaw and the SG3 need homing and drop torque on stop; pitch and roll do not.
    PARAMS = {"wrist_yaw": (1, 1), "wrist_pitch": (0, 0), "wrist_roll": (0, 0), "stretch_gripper": (1, 1)}

    def __init__(self, world: FakeWorld, name: str, pos: float = 0.0):
        super().__init__(world, name)
        req_calibration, torque_off = self.PARAMS[name]
        self.params = {"req_calibration": req_calibration, "disable_torque_on_stop": torque_off,
                       "stall_min_vel": STALL_MIN_VEL}  # fmt: skip
        self.status = {"timestamp_pc": 0.0, "pos": pos, "vel": 0.0, "effort": 0.0, "stalled": True}
        self.is_calibrated = True
        self.was_runstopped = False
        self.torque_enabled = True
        self._axis = _Axis(pos, SPEED.get(name, 0.0))

    def move_to(self, x_des, v_des=None, a_des=None):
        self.world.log.append((self.name, "move_to", float(x_des)))
        if self.was_runstopped:
            return
        if self.params["req_calibration"] and not self.is_calibrated:
            self.logger.warning("Dynamixel not calibrated: %s", self.name)
            return
        self._set_goal(float(x_des))

    def _set_goal(self, goal: float) -> None:
        self._axis.goal = goal

    def stop(self, close_port=True):
        if self.params["disable_torque_on_stop"]:
            self.torque_enabled = False

    def _measured(self) -> float:
        return self._axis.pos

    def _sentry_runstop(self) -> None:
        """dynamixel_hello_XL430.py ``step_sentry`` with ``dynamixel_stop_on_runstop`` and this servo's
        ``enable_runstop`` (1 for yaw, pitch, roll and the gripper, robot_params_SE3.py): at the run-stop,
        ``stop_trajectory()`` and ``disable_torque()``; at release, ``enable_torque()``, holding where it is."""
        if self.world.runstop and not self.was_runstopped:
            self.torque_enabled = False
            self._went_limp()
        elif not self.world.runstop and self.was_runstopped:
            self.torque_enabled = True
            self._axis.goal = self._axis.pos
        self.was_runstopped = self.world.runstop

    def _went_limp(self) -> None:
        """What the joint does with no torque: the yaw and roll stay put (nothing pulls them)."""

    def _refresh(self, dt: float) -> None:
        self._sentry_runstop()  # which also blocks move_to until released (``if self.was_runstopped: return``)
        if self.torque_enabled:
            self._axis.advance(dt)
        self.status.update(timestamp_pc=time.time(), pos=self._measured(), vel=self._axis.vel,
                           stalled=abs(self._axis.vel) < self.params["stall_min_vel"])  # fmt: skip


class WristPitch(DynamixelHelloXL430):
    """SE3_wrist_pitch_DW3 runs current-based position control (``use_pos_current_ctrl: 1``) with
    ``pid [400, 0, 200]``: no integral term, so the phone's weight leaves it short of its goal."""

    def _measured(self) -> float:
        return self._axis.pos - self.world.pitch_sag

    def _went_limp(self) -> None:
        self._axis.pos = self._axis.goal = self._axis.pos - self.world.pitch_flop  # the phone pulls it down


class GripperConversion:
    """stretch_body/gripper_conversion.py ``GripperConversion``: linear pct <-> aperture, finger angle =
    (aperture / 2) / finger_length."""

    def __init__(self, params):
        self.params = params
        self.finger_length_m = params["finger_length_m"]
        self.open_aperture_m, self.closed_aperture_m = params["open_aperture_m"], params["closed_aperture_m"]
        self.open_robotis, self.closed_robotis = params["open_robotis"], params["closed_robotis"]
        self.robotis_to_aperture_slope = (self.open_aperture_m - self.closed_aperture_m) / (
            self.open_robotis - self.closed_robotis
        )

    def robotis_to_aperture(self, robotis_in):
        return self.robotis_to_aperture_slope * (robotis_in - self.closed_robotis) + self.closed_aperture_m

    def aperture_to_robotis(self, aperture_m):
        return (aperture_m - self.closed_aperture_m) / self.robotis_to_aperture_slope + self.closed_robotis

    def aperture_to_finger_rad(self, aperture_m):
        return (aperture_m / 2.0) / self.finger_length_m

    def finger_rad_to_aperture(self, finger_rad):
        return 2.0 * (finger_rad * self.finger_length_m)

    def finger_to_robotis(self, finger_ang_rad):
        return self.aperture_to_robotis(self.finger_rad_to_aperture(finger_ang_rad))

    def robotis_to_finger(self, robotis_pct):
        return self.aperture_to_finger_rad(self.robotis_to_aperture(robotis_pct))


class StretchGripper(DynamixelHelloXL430):
    """stretch_body/stretch_gripper.py ``StretchGripper``: commanded in "pct", -100 (squeezed shut) .. 0
    (fingertips touching) .. ``pct_max_open`` (about 178 on the SE3's SG3, from ``range_t``), read back as
    ``status['pos_pct']``; ``gripper_conversion`` maps pct to aperture and finger angle."""

    PCT_TO_TICK = -(SG3_ZERO_T - SG3_RANGE_T[0]) / 100.0  # stretch_gripper.py pct_to_world_rad / world_rad_to_pct
    PCT_PER_SEC = 6.0 / (abs(PCT_TO_TICK) * RAD_PER_TICK)  # 6 rad/s at the servo

    def __init__(self, world: FakeWorld):
        super().__init__(world, "stretch_gripper")
        self.pct_max_open = -1 * ((SG3_RANGE_T[1] / self.PCT_TO_TICK) + 100)
        self.poses = {"zero": 0, "open": self.pct_max_open, "close": -100}
        self.gripper_conversion = GripperConversion(SG3_CONVERSION)
        self._axis = _Axis(self.pct_max_open / 2, self.PCT_PER_SEC)
        self.status["pos_pct"] = self._axis.pos

    def move_to(self, pct, v_r=None, a_r=None):
        DynamixelHelloXL430.move_to(self, pct, v_r, a_r)  # stretch_gripper.py: pct -> rad, then the servo's move_to

    def _set_goal(self, goal: float) -> None:
        self._axis.goal = max(-100.0, min(goal, self.pct_max_open))  # range_t clips the ticks

    def stop(self, close_port=True):
        super().stop(close_port)
        if not self.torque_enabled:
            self._went_limp()

    def _went_limp(self) -> None:
        if self.world.object_pct is not None and self._axis.pos <= self.world.object_pct:
            self.world.dropped = True  # the fingers go limp: what they held falls

    def _refresh(self, dt: float) -> None:
        self._sentry_runstop()
        if self.torque_enabled:
            self._axis.advance(dt, limit=self.world.object_pct)
        rad_per_pct = abs(self.PCT_TO_TICK) * RAD_PER_TICK
        pct = self._axis.pos
        self.status.update(timestamp_pc=time.time(), pos_pct=pct, pos=(pct - self.poses["zero"]) * rad_per_pct,
                           vel=self._axis.vel * rad_per_pct,
                           stalled=abs(self._axis.vel * rad_per_pct) < self.params["stall_min_vel"])  # fmt: skip


class EndOfArm(Device):
    """stretch_body/end_of_arm.py ``EndOfArm`` (the SE3's ``EOA_Wrist_DW3_Tool_SG3``): ``get_joint(name)``,
    ``move_to(joint, x_r, v_r=None, a_r=None)`` (straight to that servo's ``move_to``), ``motors``, ``joints``."""

    def __init__(self, world: FakeWorld):
        super().__init__(world, "eoa_wrist_dw3_tool_sg3")
        self.motors = {
            "wrist_yaw": DynamixelHelloXL430(world, "wrist_yaw"),
            "wrist_pitch": WristPitch(world, "wrist_pitch"),
            "wrist_roll": DynamixelHelloXL430(world, "wrist_roll"),
            "stretch_gripper": StretchGripper(world),
        }
        self.joints = self.motors.keys()
        self.status = {}

    def get_joint(self, joint_name):
        return self.motors.get(joint_name)

    def move_to(self, joint, x_r, v_r=None, a_r=None):
        self.motors[joint].move_to(x_r, v_r, a_r)

    def stop(self):
        for motor in self.motors.values():
            motor.stop(close_port=False)

    def _refresh(self, dt: float) -> None:
        for motor in self.motors.values():
            motor._refresh(dt)


class Pimu(Device):
    """stretch_body/pimu.py ``Pimu``: ``status['runstop_event']`` is True while the run-stop is on."""

    def __init__(self, world: FakeWorld):
        super().__init__(world, "pimu")
        self.status = {"timestamp_pc": 0.0, "runstop_event": False, "voltage": 12.5}

    def _refresh(self, dt: float) -> None:
        self.status.update(timestamp_pc=time.time(), runstop_event=self.world.runstop)


class _StatusThread(threading.Thread):
    """robot.py ``NonDXLStatusThread`` / ``DXLEndOfArmStatusThread``: refresh status at a fixed rate."""

    def __init__(self, world: FakeWorld, devices: list, rate_hz: float, name: str):
        super().__init__(name=name, daemon=True)
        self.world, self.devices, self.period = world, devices, 1.0 / rate_hz
        self.shutdown_flag = threading.Event()
        self.first_status = threading.Event()

    def run(self):
        last = time.monotonic()
        while not self.shutdown_flag.wait(self.period):
            now = time.monotonic()
            with self.world.lock:
                for device in self.devices:
                    device._refresh(now - last)
            last = now
            self.first_status.set()


class Robot(Device):
    """stretch_body/robot.py ``Robot``. ``startup()`` (returns bool) starts the status threads at 25 Hz
    (base, lift, arm, pimu) and 15 Hz (the Dynamixel end of arm) and waits for the first non-Dynamixel
    status; ``push_command()`` sends what the steppers queued; ``pull_status`` is Device's no-op;
    ``is_homed()``; ``is_calibrated()`` is its deprecated alias (a warning); ``stop()`` stops the threads,
    then every device."""

    def __init__(self):
        world = FakeWorld()
        super().__init__(world, "robot")
        self.world = world
        self.params = {"tool": "eoa_wrist_dw3_tool_sg3", "use_collision_manager": 0}
        self.pimu, self.base = Pimu(world), Base(world)
        self.lift, self.arm = PrismaticJoint(world, "lift", 0.6), PrismaticJoint(world, "arm", 0.1)
        self.end_of_arm = EndOfArm(world)
        self.status = {"pimu": self.pimu.status, "base": self.base.status, "lift": self.lift.status,
                       "arm": self.arm.status, "end_of_arm": self.end_of_arm.status}  # fmt: skip
        self.devices = {"pimu": self.pimu, "base": self.base, "lift": self.lift, "arm": self.arm,
                        "end_of_arm": self.end_of_arm}  # fmt: skip
        self.non_dxl_thread = self.dxl_end_of_arm_thread = None
        self.started = False

    def startup(self, start_non_dxl_thread=True, start_dxl_thread=True, start_sys_mon_thread=True):
        self.world.log.append(("robot", "startup"))
        homed = self.world.homed
        for joint in (self.lift, self.arm):
            joint.motor.status["pos_calibrated"] = int(homed)
        for name in ("wrist_yaw", "stretch_gripper"):
            self.end_of_arm.motors[name].is_calibrated = homed
        self.non_dxl_thread = _StatusThread(self.world, [self.pimu, self.base, self.lift, self.arm], NON_DXL_HZ,
                                            "NonDXLStatusThread")  # fmt: skip
        self.dxl_end_of_arm_thread = _StatusThread(self.world, [self.end_of_arm], DXL_HZ, "DXLEndOfArmStatusThread")
        if start_non_dxl_thread:
            self.non_dxl_thread.start()
            self.non_dxl_thread.first_status.wait(3.0)  # robot.py waits up to 3 s for the first status
        if start_dxl_thread:
            self.dxl_end_of_arm_thread.start()
        self.started = True
        return True

    def stop(self):
        self.world.log.append(("robot", "stop"))
        for thread in (self.non_dxl_thread, self.dxl_end_of_arm_thread):
            if thread is not None and thread.is_alive():
                thread.shutdown_flag.set()
                thread.join(1)
        for device in self.devices.values():
            device.stop()
        self.started = False

    def push_command(self):
        self.world.log.append(("robot", "push_command"))
        with self.world.lock:
            self.base.push_command()
            self.arm.push_command()
            self.lift.push_command()

    def pull_status(self):
        pass  # device.py ``Device.pull_status``: ``pass``; Robot does not override it (its threads do the work)

    def get_status(self):
        with self.world.lock:
            return self.status.copy()

    def is_homed(self):
        ready = self.lift.motor.status["pos_calibrated"] and self.arm.motor.status["pos_calibrated"]
        for j in self.end_of_arm.joints:
            motor = self.end_of_arm.motors[j]
            ready = ready and not (motor.params["req_calibration"] and not motor.is_calibrated)
        return bool(ready)

    def is_calibrated(self):
        self.logger.warning("is_calibrated() has been replaced by is_homed()")
        return self.is_homed()


# What each fake class stands for in the real package (the conformance test compares them).
REAL_CLASSES = {
    Robot: "stretch_body.robot.Robot",
    Base: "stretch_body.base.Base",
    PrismaticJoint: "stretch_body.prismatic_joint.PrismaticJoint",
    Stepper: "stretch_body.stepper.Stepper",
    EndOfArm: "stretch_body.end_of_arm_tools.EOA_Wrist_DW3_Tool_SG3",
    DynamixelHelloXL430: "stretch_body.dynamixel_hello_XL430.DynamixelHelloXL430",
    WristPitch: "stretch_body.wrist_pitch.WristPitch",
    StretchGripper: "stretch_body.stretch_gripper.StretchGripper3",
    GripperConversion: "stretch_body.gripper_conversion.GripperConversion",
    Pimu: "stretch_body.pimu.Pimu",
}


def module() -> types.ModuleType:
    """The fake as the ``stretch_body`` package (with its ``robot`` submodule), for ``sys.modules``."""
    package = types.ModuleType("stretch_body")
    package.robot = types.ModuleType("stretch_body.robot")
    package.robot.Robot = Robot
    return package
