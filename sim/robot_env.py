"""``StretchEnv``: the simulated Stretch in a task's home, the stand-in for the real robot.

The robot stands beside the fixture with its arm (which extends along the base's -y) pointing at
it, so that the wrist frame W (``link_wrist_roll``) faces the fixture the way the Stick did in
the demonstrations. ``reset(i)`` puts the wrist at evaluation start i: the demo distance in front
of the fixture, shifted by the base (lateral) and the lift (height) per ``EVAL_STARTS``, a fixed
schedule that avoids the demo grid. ``command`` is synchronous, as the robot server's loop needs:
it steps physics until the joints reach their targets or a timeout passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from hardware import iphone_fovy
from hardware.stretch import GRIPPER_RANGE, MoveResult, StretchJointState, arrived
from stick_data import pose

from . import tasks
from .render import RENDER_IN_CAMERA_LINK, RGBDCamera, camera_link_to_world
from .scene import TIMESTEP
from .stretch import ROOT_BODY, read_joints, set_joint_positions, set_physics_options, set_targets, stretch_spec

PREFIX = "robot/"
NOMINAL_ARM = 0.05  # arm extension at the evaluation starts: leaves 0.47 m of the 0.52 m reach to go forward
# (lateral via the base, height via the lift), metres from the grid centre; the demo grid uses
# lateral multiples of 0.06 and heights of 0.04, so none of these coincide with a demo start.
EVAL_STARTS: tuple[tuple[float, float], ...] = (
    (-0.09, -0.02), (-0.09, 0.06), (-0.03, -0.06), (-0.03, 0.02), (0.03, -0.02),
    (0.03, 0.06), (0.09, -0.06), (0.09, 0.02), (-0.06, -0.06), (0.06, 0.06),
)  # fmt: skip


@lru_cache(maxsize=1)
def _zero_wrist() -> tuple[np.ndarray, np.ndarray]:
    """W's position and orientation in the base frame with every joint at zero (from the model)."""
    spec = stretch_spec()
    model = spec.compile()
    data = mujoco.MjData(model)
    set_joint_positions(model, data, StretchJointState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    b = model.body("link_wrist_roll").id
    return data.xpos[b].copy(), data.xmat[b].reshape(3, 3).copy()


@dataclass
class Observation:
    rgb: np.ndarray  # (h, w, 3) uint8 from the wrist iPhone camera, upright landscape
    depth: np.ndarray  # (192, 256) float32 metres
    joints: StretchJointState
    camera_pose: np.ndarray  # 4x4 camera link S to world (the URDF's camera link)
    time: float  # simulated seconds since reset


class StretchEnv:
    def __init__(self, task: str | tasks.Task, seed: int = 0, rgb_size: tuple[int, int] = (640, 480),
                 depth_size: tuple[int, int] = (256, 192), shadows: bool = True, render: bool = True):  # fmt: skip
        self.task = tasks.make(task, seed=seed, shadows=shadows) if isinstance(task, str) else task
        self.base_pose, self.wrist = self._placement()
        scene = mujoco.MjSpec.from_string(self.task.parts().xml(f"{self.task.name}_stretch"))
        set_physics_options(scene, timestep=TIMESTEP)
        x, y, z, w = pose.matrix_to_quat(self.base_pose[:3, :3])
        frame = scene.worldbody.add_frame(pos=self.base_pose[:3, 3], quat=[w, x, y, z])
        frame.attach_body(stretch_spec(fovy=iphone_fovy(*rgb_size)).body(ROOT_BODY), PREFIX, "")
        self.model = scene.compile()
        self.data = mujoco.MjData(self.model)
        self.camera = RGBDCamera(self.model, PREFIX + "iphone", rgb_size, depth_size, shadows) if render else None
        self._t0 = 0.0
        self.reset(0)

    # -- placement
    def _placement(self) -> tuple[np.ndarray, StretchJointState]:
        """Base pose and the wrist angles that make W face the fixture as at the demo grid centre."""
        centre = pose.make_transform(np.eye(3), -self.task.start_distance * self.task.approach_direction)
        centre = centre @ self.task.grasp_pose()
        z_world = np.array([0.0, 0.0, 1.0])
        y_base = -self.task.approach_direction
        base_r = np.stack([np.cross(y_base, z_world), y_base, z_world], axis=1)
        p0, w0 = _zero_wrist()  # the wrist roll then turns W's x and y about its z
        m = w0.T @ base_r.T @ centre[:3, :3]
        if abs(m[2, 2] - 1.0) > 1e-6:
            raise ValueError(f"{self.task.name}: the demo wrist orientation is not reachable by wrist roll alone")
        roll = float(np.arctan2(m[1, 0], m[0, 0]))
        lift = centre[2, 3] - p0[2]
        offset = base_r @ (p0 + np.array([0.0, -NOMINAL_ARM, 0.0]))
        base = pose.make_transform(base_r, np.array([*(centre[:2, 3] - offset[:2]), 0.0]))
        wrist = StretchJointState(base_x=0.0, lift=lift, arm=NOMINAL_ARM, wrist_roll=roll, gripper=GRIPPER_RANGE[1])
        return base, wrist

    def start_state(self, i: int) -> StretchJointState:
        lateral, height = EVAL_STARTS[i % len(EVAL_STARTS)]
        w = self.wrist
        return StretchJointState(w.base_x + lateral, w.lift + height, w.arm, w.wrist_yaw, w.wrist_pitch,
                                 w.wrist_roll, w.gripper)  # fmt: skip

    # -- episode
    def reset(self, start: int = 0, joints: StretchJointState | None = None) -> Observation | None:
        """Fixture and robot back to evaluation start ``start``, or to ``joints`` when given (e.g. the
        state that puts the camera where a demonstration began)."""
        mujoco.mj_resetData(self.model, self.data)
        self.task.initialize(self.model, self.data)
        set_joint_positions(self.model, self.data, joints or self.start_state(start), PREFIX)
        mujoco.mj_step(self.model, self.data, nstep=30)  # settle contacts
        self._t0 = self.data.time
        return self.observe() if self.camera is not None else None

    def joints(self) -> StretchJointState:
        return read_joints(self.model, self.data, PREFIX)

    def wrist_pose(self) -> np.ndarray:
        b = self.model.body(PREFIX + "link_wrist_roll").id
        return pose.make_transform(self.data.xmat[b].reshape(3, 3), self.data.xpos[b])

    def camera_pose(self) -> np.ndarray:
        """The phone's camera link S in the world."""
        return camera_link_to_world(self.model, self.data, PREFIX + "iphone")

    def knock_mount(self, error: np.ndarray) -> None:
        """Move the phone in its mount by the 4x4 ``error`` in its camera link's frame S (the robot's URDF keeps
        the nominal mount, as a real robot's would). Takes effect at the next physics step."""
        cid = self.model.camera(PREFIX + "iphone").id
        w, x, y, z = self.model.cam_quat[cid]
        render = pose.make_transform(pose.quat_to_matrix(np.array([x, y, z, w])), self.model.cam_pos[cid])
        to_link = pose.invert_transform(RENDER_IN_CAMERA_LINK)
        moved = render @ to_link @ error @ RENDER_IN_CAMERA_LINK
        qx, qy, qz, qw = pose.matrix_to_quat(moved[:3, :3])
        self.model.cam_pos[cid] = moved[:3, 3]
        self.model.cam_quat[cid] = (qw, qx, qy, qz)

    def observe(self) -> Observation:
        if self.camera is None:
            raise ValueError("observe() needs rendering (render=True)")
        rgb, depth = self.camera.render(self.data)
        return Observation(rgb, depth, self.joints(), self.camera_pose(), self.data.time - self._t0)

    def command(self, targets: StretchJointState | dict[str, float], timeout: float = 5.0) -> MoveResult:
        """Set joint targets and step until every commanded joint is within tolerance and still
        (the gripper: until it stops, since a grasped object stops it short), or ``timeout``; a move that
        times out names the joints still pending, as the real backend's does."""
        goal = targets.as_dict() if isinstance(targets, StretchJointState) else dict(targets)
        set_targets(self.model, self.data, goal, PREFIX)
        t_start = self.data.time
        previous = self.joints().as_dict()
        pending = tuple(goal)
        while self.data.time - t_start < timeout:
            mujoco.mj_step(self.model, self.data, nstep=20)
            now = self.joints().as_dict()
            pending = tuple(name for name, value in goal.items() if not arrived(name, value, now[name], previous[name]))
            if not pending:
                return MoveResult(True, self.data.time - t_start, self.joints())
            previous = now
        return MoveResult(False, self.data.time - t_start, self.joints(), pending)

    def success(self) -> bool:
        return self.task.success(self.model, self.data)

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()

    def __enter__(self) -> StretchEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
