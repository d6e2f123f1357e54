"""One policy action -> joint targets for the Stretch, through the safety limits (formats.md section 6).

The policy predicts the next camera motion ``A`` in the label frame (x right, y toward the tips, z up);
it is turned back into a motion of the URDF's camera link ``A_cam = P.T @ A @ P`` with ``P_portrait``
whatever app version recorded the training data: the link is the portrait-file frame S, and the labels of
both app versions land in the one label frame (docs/formats.md, "The chain of frames"). It is then clipped, applied to the camera's current pose from FK (``goal = FK(q) @ A_cam``),
kept in the workspace, and solved by IK seeded with the current joints. The gripper value is binarized
at the per-task threshold. Every refusal says why, and nothing is commanded for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware.stretch import GRIPPER_CLOSED, GRIPPER_OPEN, StretchJointState
from stick_data import pose

from .kinematics import IKResult, StretchKinematics
from .safety import SafetyConfig, UnsafeAction, clip_motion, clip_to_workspace, validate_action


def action_to_camera_motion(action: np.ndarray) -> np.ndarray:
    """``[t, rotvec, ...]`` in the label frame -> 4x4 motion of the camera link, ``P.T @ A @ P`` with
    ``P_portrait`` (the link is the portrait-file frame)."""
    a = pose.make_transform(pose.rotvec_to_matrix(action[3:6]), action[:3])
    return pose.change_axes(a, pose.axis_change_matrix(pose.ACTION_AXIS_CHANGE).T)


@dataclass(frozen=True)
class StepPlan:
    """What the planner decided for one action; ``targets`` is None when the step is refused."""

    action: np.ndarray | None  # as validated (None when it was not even an action)
    targets: dict[str, float] | None
    reason: str  # "ok", or why nothing moves
    clipped: tuple[str, ...] = ()  # limits that shaped the motion: translation, rotation, workspace, ik
    gripper_closed: bool = False
    camera_goal: np.ndarray | None = None  # 4x4 in the root frame, after clipping
    ik: IKResult | None = None

    @property
    def executable(self) -> bool:
        return self.targets is not None


@dataclass
class MotionPlanner:
    kinematics: StretchKinematics
    gripper_threshold: float
    safety: SafetyConfig = SafetyConfig()
    gripper_open: float = GRIPPER_OPEN
    gripper_closed: float = GRIPPER_CLOSED

    def __post_init__(self) -> None:
        if not np.isfinite(self.gripper_threshold):
            raise ValueError(f"gripper threshold must be finite, got {self.gripper_threshold}")

    def plan(self, action: object, joints: StretchJointState) -> StepPlan:
        try:
            a = validate_action(action)
        except UnsafeAction as e:
            return StepPlan(None, None, f"rejected action: {e}")
        motion = clip_motion(action_to_camera_motion(a), self.safety)
        goal, moved = clip_to_workspace(self.kinematics.camera_pose(joints) @ motion.motion, self.safety)
        clipped = motion.clipped + (("workspace",) if moved else ())
        closed = bool(a[6] < self.gripper_threshold)
        ik = self.kinematics.ik(goal, joints)
        if not ik.converged:
            if (ik.position_error_m > self.safety.max_ik_position_error_m
                    or ik.rotation_error_deg > self.safety.max_ik_rotation_error_deg):  # fmt: skip
                return StepPlan(a, None, f"unreachable: IK {ik.position_error_m * 1000:.1f} mm / "
                                f"{ik.rotation_error_deg:.1f} deg from the goal", clipped, closed, goal, ik)  # fmt: skip
            clipped += ("ik",)  # near the limits: the closest in-limit pose, within tolerance
        targets = ik.state.as_dict()
        targets["gripper"] = self.gripper_closed if closed else self.gripper_open
        if not all(np.isfinite(v) for v in targets.values()):  # cannot happen with a finite goal; never command it
            return StepPlan(a, None, "rejected: non-finite joint targets", clipped, closed, goal, ik)
        return StepPlan(a, targets, "ok", clipped, closed, goal, ik)
