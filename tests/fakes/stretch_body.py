"""A fake of the ``stretch_body.robot.Robot`` API surface the stretch backend uses.

Commands queue until ``push_command``, as on the robot; joints then travel toward their targets a
fraction per ``pull_status`` (so waits poll a moving robot). Every call is logged for assertions.
"""

from __future__ import annotations

import types


class _Joint:
    def __init__(self, log, name, pos=0.0, pct=False):
        self.log, self.name = log, name
        self.status = {"pos": pos}
        if pct:
            self.status["pos_pct"] = pos
        self.pct = pct
        self.pending = self.target = None

    def move_to(self, x):
        self.log.append((self.name, "move_to", float(x)))
        self.pending = float(x)

    def _push(self):
        if self.pending is not None:
            self.target, self.pending = self.pending, None

    def _advance(self):
        if self.target is None:
            return
        key = "pos_pct" if self.pct else "pos"
        now = self.status[key]
        step = self.target - now
        self.status[key] = self.target if abs(step) < 1e-4 else now + 0.5 * step
        if self.pct:
            self.status["pos"] = self.status["pos_pct"]


class _Base:
    def __init__(self, log):
        self.log = log
        self.status = {"x": 1.25, "y": 0.0, "theta": 0.0}  # odometry does not start at zero
        self.pending, self.goal = 0.0, None

    def translate_by(self, x_m):
        self.log.append(("base", "translate_by", float(x_m)))
        self.pending += float(x_m)

    def _push(self):
        if self.pending:
            self.goal = self.status["x"] + self.pending
        self.pending = 0.0

    def _advance(self):
        if self.goal is not None:
            step = self.goal - self.status["x"]
            self.status["x"] = self.goal if abs(step) < 1e-4 else self.status["x"] + 0.5 * step


class _EndOfArm:
    def __init__(self, log):
        self.joints = {n: _Joint(log, n) for n in ("wrist_yaw", "wrist_pitch", "wrist_roll")}
        self.joints["stretch_gripper"] = _Joint(log, "stretch_gripper", 0.0, pct=True)

    def move_to(self, name, x):
        self.joints[name].move_to(x)

    def get_joint(self, name):
        return self.joints[name]


class Robot:
    instances: list[Robot] = []

    def __init__(self):
        self.log: list[tuple] = []
        self.base = _Base(self.log)
        self.lift = _Joint(self.log, "lift", 0.6)
        self.arm = _Joint(self.log, "arm", 0.1)
        self.end_of_arm = _EndOfArm(self.log)
        self.started = self.stopped = False
        Robot.instances.append(self)

    def _parts(self):
        return [self.base, self.lift, self.arm, *self.end_of_arm.joints.values()]

    def startup(self):
        self.started = True
        return True

    def is_calibrated(self):
        return True

    def push_command(self):
        self.log.append(("robot", "push_command"))
        for p in self._parts():
            p._push()

    def pull_status(self):
        for p in self._parts():
            p._advance()

    def stop(self):
        self.stopped = True


def module() -> types.ModuleType:
    """``stretch_body`` as a package with its ``robot`` submodule, for ``sys.modules``."""
    package = types.ModuleType("stretch_body")
    robot = types.ModuleType("stretch_body.robot")
    robot.Robot = Robot
    package.robot = robot
    return package
