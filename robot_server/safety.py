"""Safety limits applied to every step before anything moves (issue 6 B).

Policies are learned and can output anything; remote policies can be slow or hostile. The rules:
an action that is not 7 finite, plausibly sized numbers is rejected (the robot holds); the camera
motion it asks for is clipped in translation and rotation; the goal is kept inside a workspace box;
joint targets come from IK within the joint and wrist limits, and an IK that cannot get close is
rejected; a frame or command older than its deadline is refused; episodes end after ``max_steps``
or after ``max_rejected_in_a_row`` refusals.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from stick_data import pose
from stick_data.contract import ACTION_DIM as ACTION_SIZE  # [dx, dy, dz, rx, ry, rz, gripper]

from .registry import refuse_unknown_keys

MAX_ABS_ACTION = 100.0  # anything larger is not a de-normalized policy output but garbage


class UnsafeAction(ValueError):
    """The action is refused as a whole; the robot holds."""


@dataclass(frozen=True)
class SafetyConfig:
    max_translation_m: float = 0.05  # per step, the original's clip
    max_rotation_deg: float = 20.0  # per step
    # Camera position bounds in the robot's root frame (x forward along the base's drive axis, y left,
    # z up; the arm reaches along -y): no goal outside, whatever the policy says.
    workspace_min: tuple[float, float, float] = (-1.3, -1.1, 0.05)
    workspace_max: tuple[float, float, float] = (1.4, 0.3, 1.4)
    max_steps: int = 40  # per episode
    max_frame_age_s: float = 0.5  # a camera frame older than this when read: the camera is lost
    max_command_age_s: float = 2.0  # frame-to-command: a plan from an older frame is stale and dropped
    max_ik_position_error_m: float = 0.01  # an IK solution further than this from the goal is refused
    max_ik_rotation_error_deg: float = 5.0
    max_rejected_in_a_row: int = 3  # refused steps in a row (bad action, unreachable, no policy): stop
    # commanded moves in a row that do not arrive within move_timeout_s (the gripper pressing into the counter,
    # a joint held by something): the episode ends as `blocked`, holding, at most 3 x 5 s after it began
    max_blocked_in_a_row: int = 3
    move_timeout_s: float = 5.0  # a move that has not arrived by then is reported (and the robot held)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            values = v if isinstance(v, tuple) else (v,)
            if not all(np.isfinite(x) for x in values):
                raise ValueError(f"safety.{f.name} must be finite, got {v}")
        if self.max_translation_m <= 0 or self.max_rotation_deg <= 0 or self.max_steps < 1:
            raise ValueError("safety limits must be positive")
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise ValueError(f"empty workspace box {self.workspace_min}..{self.workspace_max}")

    @classmethod
    def from_dict(cls, d: dict | None) -> SafetyConfig:
        d = dict(d or {})
        refuse_unknown_keys(d, [f.name for f in fields(cls)], "safety")
        for key in ("workspace_min", "workspace_max"):
            if key in d:
                d[key] = tuple(float(x) for x in d[key])
        return cls(**d)

    def to_dict(self) -> dict:
        return asdict(self)


def validate_action(action: object) -> np.ndarray:
    """A policy output as float64 (7,), or ``UnsafeAction`` saying what is wrong with it."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise UnsafeAction(f"action is not numeric ({e})") from None
    if a.shape != (ACTION_SIZE,):
        raise UnsafeAction(f"action must have shape ({ACTION_SIZE},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise UnsafeAction(f"action has non-finite values {a.tolist()}")
    if np.max(np.abs(a)) > MAX_ABS_ACTION:
        raise UnsafeAction(f"action has implausible magnitudes {a.tolist()}")
    return a


@dataclass(frozen=True)
class ClippedMotion:
    motion: np.ndarray  # 4x4 camera motion actually allowed
    clipped: tuple[str, ...] = field(default=())  # which limits applied: "translation", "rotation"


def clip_motion(motion: np.ndarray, cfg: SafetyConfig) -> ClippedMotion:
    """Scale the translation to at most ``max_translation_m`` and the rotation angle to ``max_rotation_deg``
    (about the same axis): the direction of the motion is kept, only its size is limited."""
    out = np.array(motion, dtype=np.float64)
    clipped = []
    t = out[:3, 3]
    distance = float(np.linalg.norm(t))
    if distance > cfg.max_translation_m:
        out[:3, 3] = t * (cfg.max_translation_m / distance)
        clipped.append("translation")
    rotvec = pose.matrix_to_rotvec(out[:3, :3])
    angle, limit = float(np.linalg.norm(rotvec)), np.radians(cfg.max_rotation_deg)
    if angle > limit:
        out[:3, :3] = pose.rotvec_to_matrix(rotvec * (limit / angle))
        clipped.append("rotation")
    return ClippedMotion(out, tuple(clipped))


def clip_to_workspace(goal: np.ndarray, cfg: SafetyConfig) -> tuple[np.ndarray, bool]:
    """The goal with its position clamped into the workspace box; True when it had to be moved."""
    out = np.array(goal, dtype=np.float64)
    inside = np.clip(out[:3, 3], cfg.workspace_min, cfg.workspace_max)
    moved = bool(np.any(inside != out[:3, 3]))
    out[:3, 3] = inside
    return out, moved
