"""When a commanded move has arrived, and the record of one move: shared by every Stretch backend."""

from __future__ import annotations

from dataclasses import dataclass, field

from .joints import PRISMATIC_COMMANDS, StretchJointState


@dataclass
class MoveResult:
    reached: bool
    seconds: float  # how long the move took (simulated seconds in the simulator, wall clock on the robot)
    joints: StretchJointState
    pending: tuple[str, ...] = ()  # the commands that had not arrived when the wait ended


@dataclass(frozen=True)
class ArrivalTolerance:
    """How close a joint must come to its target (m for base/lift/arm, rad for the wrist); ``per_joint``
    overrides one joint (the real wrist pitch sags under the phone). ``still``: the most a joint may move
    between two readings and count as stopped."""

    position_m: float = 0.005
    angle_rad: float = 0.02
    still: float = 1e-4
    per_joint: dict[str, float] = field(default_factory=dict)

    def of(self, name: str) -> float:
        if name in self.per_joint:
            return self.per_joint[name]
        return self.position_m if name in PRISMATIC_COMMANDS else self.angle_rad


def within(name: str, target: float, now: float, tolerance: ArrivalTolerance = ArrivalTolerance()) -> bool:
    """Close enough to the target; the gripper always is, since a grasped object stops it short."""
    return name == "gripper" or abs(now - target) < tolerance.of(name)


def arrived(name: str, target: float, now: float, before: float,
            tolerance: ArrivalTolerance = ArrivalTolerance()) -> bool:  # fmt: skip
    """A commanded joint has arrived: still between two readings and within tolerance of its target."""
    return abs(now - before) < tolerance.still and within(name, target, now, tolerance)
