"""Closed-loop evaluation of a policy on the simulated Stick (no robot kinematics involved).

Each step: render the iPhone view, ``policy.act`` -> an action in the dataset's axis convention,
turned back into a camera motion ``A_cam = P.T @ A @ P`` (formats.md section 6), translation
clipped per step, then the Stick's camera is moved there over the k frames the action spans,
with the gripper binarized at the policy's threshold. This measures what the policy learned
before the robot server's IK and safety layer come into play; the robot evaluation uses the same
starts (``robot_env.EVAL_STARTS``) on the Stretch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware import DOBBE_MOUNT
from stick_data import pose

from . import tasks
from .robot_env import EVAL_STARTS
from .stick import FPS, StickSim, min_jerk


@dataclass
class EpisodeResult:
    start: int
    success: bool
    steps: int
    seconds: float  # simulated
    camera_path: np.ndarray  # (steps + 1, 3) camera positions


def stick_eval_start(task: tasks.Task, i: int) -> np.ndarray:
    """W pose of evaluation start i: the demo distance in front of the grasp, offset laterally
    and in height by ``EVAL_STARTS[i]`` (never a demo grid cell)."""
    g = task.grasp_pose()
    a = task.approach_direction
    lateral_axis = np.cross(np.array([0.0, 0.0, 1.0]), a)  # as Task.stick_starts
    u, v = EVAL_STARTS[i % len(EVAL_STARTS)]
    out = g.copy()
    out[:3, 3] += -task.start_distance * a + u * lateral_axis + np.array([0.0, 0.0, v])
    return out


def run_episode(policy, task: tasks.Task, start: int, max_steps: int = 40, k: int = 8,
                max_translation: float = 0.05, rgb_size: tuple[int, int] = (640, 480)) -> EpisodeResult:  # fmt: skip
    p = pose.axis_change_matrix(policy.axis_change)
    mount = DOBBE_MOUNT.transform()
    w = stick_eval_start(task, start)
    sim = StickSim(task, w, rgb_size=rgb_size)
    path = [sim.camera_pose()[:3, 3]]
    steps = 0
    try:
        for steps in range(1, max_steps + 1):
            rgb, depth = sim.camera.render(sim.data)
            action = policy.act(rgb, depth)
            if not np.all(np.isfinite(action)):
                break  # hold: a robot would stop here too
            a = pose.make_transform(pose.rotvec_to_matrix(action[3:6]), action[:3])
            a_cam = pose.change_axes(a, p.T)  # back from the dataset convention: P.T @ A @ P
            t = a_cam[:3, 3]
            if np.linalg.norm(t) > max_translation:
                a_cam[:3, 3] = t * max_translation / np.linalg.norm(t)
            cam_goal = sim.camera_pose() @ a_cam
            w_goal = cam_goal @ pose.invert_transform(mount)
            w_now = sim.stick_pose()
            grip = 0.0 if policy.gripper_closed(action) else 1.0
            for f in range(1, k + 1):
                sim.set_target(pose.interpolate_pose(w_now, w_goal, min_jerk(f / k)))
                sim.set_gripper(grip)
                sim.step_frame()
            path.append(sim.camera_pose()[:3, 3])
            if task.success(sim.model, sim.data):
                return EpisodeResult(start, True, steps, steps * k / FPS, np.array(path))
        return EpisodeResult(start, False, steps, steps * k / FPS, np.array(path))
    finally:
        sim.close()


def evaluate(policy, task_name: str, seed: int = 0, starts: int = 10, **kw) -> list[EpisodeResult]:
    task = tasks.make(task_name, seed=seed)
    return [run_episode(policy, task, i, **kw) for i in range(starts)]
