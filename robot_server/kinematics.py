"""Forward and inverse kinematics of the iPhone camera on the Stretch (formats.md section 6).

The chain ``base_x_root -> iphone_camera`` of :mod:`hardware.stretch.urdf` is parsed once by pytorch-kinematics
(float64). Its fixed transforms and joint axes are then frozen into a numpy product of 4x4s: one FK plus the
analytic geometric Jacobian costs ~0.1 ms there, against ~0.5-1 ms for pytorch-kinematics' own
``chain.jacobian`` on one configuration (``bench/bench_ik.py``), and IK evaluates both a few times per solve.

IK works on the 6 quantities the robot commands (``VARIABLES``): the 4 telescoping arm segments move as one
extension, split evenly as the robot and ``sim`` do. It is a damped least-squares (Levenberg-Marquardt)
loop seeded with the current joints: weighted position/rotation error, joint and wrist limits enforced by
an active set, every step capped, the travel from the seed bounded (a trust region), and the best iterate
kept, so an unreachable goal yields ``converged=False`` and a nearby, in-limit state, never a wild jump.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np
import torch

from hardware.stretch import ARM_JOINTS, StretchJointState, WristLimits
from hardware.stretch.urdf import CAMERA_LINK, ROOT_LINK, build_urdf
from stick_data import pose


def _import_pytorch_kinematics():
    """pytorch-kinematics imports MuJoCo for its MJCF reader whenever MuJoCo is installed (its ``__init__``
    tries ``pytorch_kinematics.mjcf`` and skips it on ImportError). The robot server reads URDF only, and
    the robot's computer never loads the simulator, so MuJoCo is hidden during that import unless
    something already loaded it."""
    if "mujoco" in sys.modules:
        import pytorch_kinematics

        return pytorch_kinematics
    sys.modules["mujoco"] = None  # makes ``import mujoco`` raise ImportError
    try:
        import pytorch_kinematics
    finally:
        if sys.modules.get("mujoco", 0) is None:
            del sys.modules["mujoco"]
    return pytorch_kinematics


pk = _import_pytorch_kinematics()

JOINT_NAMES = (
    "joint_base_x",
    "joint_lift",
    *ARM_JOINTS,
    "joint_wrist_yaw",
    "joint_wrist_pitch",
    "joint_wrist_roll",
)
VARIABLES = ("base_x", "lift", "arm", "wrist_yaw", "wrist_pitch", "wrist_roll")
PRISMATIC = np.array([True, True, True, False, False, False])
# q (9 chain joints) = EXPAND @ x (6 variables): each arm segment carries a quarter of the extension.
EXPAND = np.zeros((len(JOINT_NAMES), len(VARIABLES)))
EXPAND[[0, 1, 6, 7, 8], [0, 1, 3, 4, 5]] = 1.0
EXPAND[2:6, 2] = 1.0 / len(ARM_JOINTS)
_EYE3 = np.eye(3)
_CROSS_1, _CROSS_2 = [1, 2, 0], [2, 0, 1]  # a x b = a[1] b[2] - a[2] b[1], cyclically


@dataclass(frozen=True)
class IKConfig:
    """Solver settings. Tolerances sit well inside the 1 mm / 0.5 deg goals: near the solution the loop
    converges quadratically, so the margin costs at most one iteration."""

    max_iterations: int = 20
    position_tolerance_m: float = 1e-4
    rotation_tolerance_deg: float = 0.05
    rotation_weight_m: float = 0.25  # a radian of rotation error weighs this many metres (~ the wrist's lever)
    damping: float = 1e-6  # lambda^2 of the damped normal equations (weighted units)
    max_step_m: float = 0.1  # per iteration, prismatic variables
    max_step_rad: float = 0.35  # per iteration, revolute variables (20 deg)
    max_travel_m: float = 0.2  # trust region around the seed, prismatic
    max_travel_rad: float = 0.8  # trust region around the seed, revolute
    patience: int = 3  # give up after this many iterations without a better iterate (unreachable goals)


@dataclass(frozen=True)
class IKResult:
    state: StretchJointState  # within the limits; the seed's gripper
    converged: bool
    position_error_m: float
    rotation_error_deg: float
    iterations: int  # steps taken to reach ``state``


@dataclass(frozen=True)
class _Joint:
    """One moving joint of the frozen chain: the fixed transform before it and its unit axis."""

    before: np.ndarray  # 4x4 from the previous joint's moving frame (or the root) to this joint's frame
    axis: np.ndarray  # (3,) in this joint's frame
    revolute: bool
    skew: np.ndarray = field(init=False)  # [axis]x and axis axis^T: Rodrigues' formula without a general rotvec
    outer: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        a = self.axis
        object.__setattr__(self, "skew", np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]))
        object.__setattr__(self, "outer", np.outer(a, a))

    def rotation(self, angle: float) -> np.ndarray:
        c, s = math.cos(angle), math.sin(angle)
        return c * _EYE3 + s * self.skew + (1.0 - c) * self.outer


def q_from_state(state: StretchJointState) -> np.ndarray:
    """The 9 chain joint positions of a robot state (the arm extension split evenly)."""
    return EXPAND @ _variables(state)


def state_from_q(q: np.ndarray, gripper: float = StretchJointState.gripper) -> StretchJointState:
    """The robot state of 9 chain joint positions (arm = sum of the 4 segments)."""
    q = np.asarray(q, dtype=np.float64)
    x = [q[0], q[1], q[2:6].sum(), q[6], q[7], q[8]]
    return StretchJointState(*(float(v) for v in x), gripper=gripper)


def _variables(state: StretchJointState) -> np.ndarray:
    return np.array([getattr(state, name) for name in VARIABLES], dtype=np.float64)


@dataclass
class StretchKinematics:
    """Camera FK/IK on the Stretch-with-iPhone URDF; build once and reuse (building takes ~0.3 s)."""

    urdf: str = field(default_factory=build_urdf)
    wrist_limits: WristLimits = field(default_factory=WristLimits)
    config: IKConfig = field(default_factory=IKConfig)

    def __post_init__(self) -> None:
        self.chain = pk.build_serial_chain_from_urdf(self.urdf.encode(), CAMERA_LINK, ROOT_LINK).to(dtype=torch.float64)
        names = tuple(self.chain.get_joint_parameter_names())
        if names != JOINT_NAMES:
            raise ValueError(f"unexpected chain joints {names}; expected {JOINT_NAMES}")
        self._joints, self._tail = _freeze(self.chain)
        self._revolute = np.array([j.revolute for j in self._joints])
        self.lower, self.upper = self._limits()

    # -- forward kinematics
    def fk(self, q: np.ndarray) -> np.ndarray:
        """4x4 camera (ARKit axes) pose in the root frame ``base_x_root`` at 9 chain joint positions."""
        return self._fk_jacobian(np.asarray(q, dtype=np.float64))[0]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x9 geometric Jacobian (linear velocity of the camera origin; angular velocity), root frame."""
        return self._fk_jacobian(np.asarray(q, dtype=np.float64))[1]

    def camera_pose(self, state: StretchJointState) -> np.ndarray:
        return self.fk(q_from_state(state))

    def _fk_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.eye(4)
        origins, axes = np.empty((len(q), 3)), np.empty((len(q), 3))
        for i, (joint, value) in enumerate(zip(self._joints, q, strict=True)):
            t = t @ joint.before
            origins[i], axes[i] = t[:3, 3], t[:3, :3] @ joint.axis
            if joint.revolute:
                t[:3, :3] = t[:3, :3] @ joint.rotation(value)
            else:
                t[:3, 3] += axes[i] * value
        t = t @ self._tail
        jacobian = np.zeros((6, len(q)))
        rev, lever = self._revolute, t[:3, 3] - origins[self._revolute]
        a = axes[rev]
        jacobian[:3, rev] = (a[:, _CROSS_1] * lever[:, _CROSS_2] - a[:, _CROSS_2] * lever[:, _CROSS_1]).T
        jacobian[3:, rev] = a.T
        jacobian[:3, ~rev] = axes[~rev].T
        return t, jacobian

    # -- inverse kinematics
    def ik(self, goal: np.ndarray, seed: StretchJointState, config: IKConfig | None = None) -> IKResult:
        """Joints that put the camera at ``goal`` (4x4 in the root frame), starting from ``seed``.

        ``converged`` is False when the goal is out of reach within the limits, the trust region or the
        iteration budget; ``state`` is then the best in-limit iterate found, not to be executed blindly.
        """
        goal = np.asarray(goal, dtype=np.float64)
        if goal.shape != (4, 4) or not np.all(np.isfinite(goal)):
            raise ValueError("IK goal must be a finite 4x4 transform")
        cfg = config or self.config
        x = np.clip(_variables(seed), self.lower, self.upper)
        travel = np.where(PRISMATIC, cfg.max_travel_m, cfg.max_travel_rad)
        lower, upper = np.maximum(self.lower, x - travel), np.minimum(self.upper, x + travel)
        weights = np.array([1.0, 1.0, 1.0, *[cfg.rotation_weight_m] * 3])
        best = (np.inf, x, np.inf, np.inf, 0)
        for iteration in range(cfg.max_iterations + 1):
            t, jacobian = self._fk_jacobian(EXPAND @ x)
            error = np.concatenate([goal[:3, 3] - t[:3, 3], pose.matrix_to_rotvec(goal[:3, :3] @ t[:3, :3].T)])
            position, rotation = np.linalg.norm(error[:3]), np.degrees(np.linalg.norm(error[3:]))
            cost = float(np.linalg.norm(weights * error))
            if cost < best[0]:
                best = (cost, x, position, rotation, iteration)
            if position <= cfg.position_tolerance_m and rotation <= cfg.rotation_tolerance_deg:
                break
            if iteration == cfg.max_iterations or iteration - best[4] >= cfg.patience:
                break
            step = self._step(weights[:, None] * jacobian @ EXPAND, weights * error, x, lower, upper, cfg)
            if not np.any(np.abs(step) > 1e-12):
                break  # stalled against the limits
            x = np.clip(x + step, lower, upper)
        _, x, position, rotation, iteration = best
        converged = position <= cfg.position_tolerance_m and rotation <= cfg.rotation_tolerance_deg
        state = state_from_q(EXPAND @ x, gripper=seed.gripper)
        return IKResult(state, bool(converged), float(position), float(rotation), iteration)

    @staticmethod
    def _step(
        jacobian: np.ndarray, error: np.ndarray, x: np.ndarray, lower: np.ndarray, upper: np.ndarray, cfg: IKConfig
    ) -> np.ndarray:
        """Damped least-squares step over the variables not pinned at a limit they would push past,
        scaled down as a whole so that no variable moves more than the per-iteration cap."""
        free = np.ones(len(x), dtype=bool)
        step = np.zeros(len(x))
        for _ in range(len(x)):
            j = jacobian[:, free]
            step[:] = 0.0
            step[free] = np.linalg.solve(j.T @ j + cfg.damping * np.eye(j.shape[1]), j.T @ error)
            pinned = free & (((x <= lower) & (step < 0)) | ((x >= upper) & (step > 0)))
            if not pinned.any():
                break
            free &= ~pinned
            if not free.any():
                return np.zeros(len(x))
        cap = np.where(PRISMATIC, cfg.max_step_m, cfg.max_step_rad)
        return step * min(1.0, float(np.min(cap / np.maximum(np.abs(step), 1e-300))))

    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Limits of the 6 variables: the URDF's (the arm's summed over its segments) within the wrist's."""
        low, high = (np.asarray(v, dtype=np.float64) for v in self.chain.get_joint_limits())
        lower = np.array([low[0], low[1], low[2:6].sum(), low[6], low[7], low[8]])
        upper = np.array([high[0], high[1], high[2:6].sum(), high[6], high[7], high[8]])
        wrist = np.array([self.wrist_limits.yaw, self.wrist_limits.pitch, self.wrist_limits.roll])
        lower[3:], upper[3:] = np.maximum(lower[3:], wrist[:, 0]), np.minimum(upper[3:], wrist[:, 1])
        if np.any(lower > upper):
            raise ValueError(f"wrist limits {self.wrist_limits} do not overlap the URDF's")
        return lower, upper


def _freeze(chain: pk.SerialChain) -> tuple[list[_Joint], np.ndarray]:
    """The chain as numpy: per moving joint the fixed transform before it, plus the trailing fixed one.

    Each frame contributes ``link_offset @ joint_offset`` then its joint motion, as in pytorch-kinematics.
    """
    joints, before = [], np.eye(4)
    for name in chain.get_frame_names(exclude_fixed=False)[1:]:  # the root frame is the origin
        frame = chain.find_frame(name)
        before = before @ _matrix(frame.link.offset) @ _matrix(frame.joint.offset)
        if frame.joint.joint_type != "fixed":
            axis = frame.joint.axis.detach().numpy().astype(np.float64)
            joints.append(_Joint(before, axis, frame.joint.joint_type == "revolute"))
            before = np.eye(4)
    return joints, before


def _matrix(transform: pk.Transform3d | None) -> np.ndarray:
    return np.eye(4) if transform is None else transform.get_matrix()[0].detach().numpy().astype(np.float64)
