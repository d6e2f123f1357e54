"""The simulated robot's wrist iPhone as a ``Camera`` (``camera=sim``, with ``robot=sim`` only). Frames are
rendered on request, so a sim frame is never stale; they leave the simulated phone as Record3D's USB stream
sends them (portrait, ``sim.render.portrait_stream_frame``) and are turned by the record3d camera's own code
(``cameras.record3d.stream_to_training``)."""

from __future__ import annotations

import time

import numpy as np

from sim.render import intrinsics, portrait_stream_frame
from sim.robot_env import StretchEnv
from sim.stick import add_depth_faults, reflective_depth

from ...interfaces import CameraFrame, CameraLost
from ...registry import RobotSetup
from ...robots.sim import SimRobot
from ..record3d import stream_to_training


def make_camera(cfg: dict, setup: RobotSetup) -> SimCamera:
    """``camera=sim``: the wrist iPhone of the simulated robot, depth corrupted by ``sim_depth_faults``."""
    if not isinstance(setup.robot, SimRobot):
        raise ValueError("camera=sim renders the simulated robot's scene: it needs robot=sim")
    return SimCamera(setup.robot.env, depth_faults=cfg.get("sim_depth_faults"))


DEPTH_FAULTS = ("lidar", "reflective")


class SimCamera:
    """The iPhone on the simulated wrist. ``fail_after`` frames make it go silent (tests of a lost camera);
    ``depth_faults`` corrupts depth: ``lidar`` (noise, holes, edge bleeding as in the Stick's recordings)
    or ``reflective`` (a wrong, too-far patch, as a reflective surface gives)."""

    def __init__(self, env: StretchEnv, fail_after: int | None = None, depth_faults: str | None = None,
                 seed: int = 0):  # fmt: skip
        if env.camera is None:
            raise ValueError("the StretchEnv was built with render=False: no camera")
        if depth_faults not in (None, *DEPTH_FAULTS):
            raise ValueError(f"depth_faults must be one of {DEPTH_FAULTS} or None, got {depth_faults!r}")
        self.env = env
        self.fail_after = fail_after
        self.depth_faults = depth_faults
        self.rng = np.random.default_rng(seed)
        self.frames = 0
        w, h = env.camera.rgb_size
        self.k = intrinsics(env.model, env.camera.camera, w, h)

    def read(self, timeout: float) -> CameraFrame:
        if self.fail_after is not None and self.frames >= self.fail_after:
            raise CameraLost(f"simulated camera stopped after {self.frames} frames")
        self.frames += 1
        rgb, depth = self.env.camera.render(self.env.data)
        if self.depth_faults == "lidar":
            depth = add_depth_faults(depth, self.rng)[0]
        elif self.depth_faults == "reflective":
            depth = reflective_depth(depth, self.rng)
        return stream_to_training(*portrait_stream_frame(rgb, depth, self.k), time.monotonic())

    def close(self) -> None:
        pass
