"""The simulated Stretch of ``sim`` as a ``Robot`` (``robot=sim``), and its wrist iPhone as a ``Camera``
(``camera=sim``). The one robot_server module that imports the simulator, and only when the registry
picks one of these types.

Frames are rendered on request, so a sim frame is never stale; they leave the simulated phone as Record3D's
USB stream sends them (portrait, ``sim.render.portrait_stream_frame``) and are turned by the record3d
camera's own code (``cameras.record3d.stream_to_training``). Commands step the physics until the joints
arrive (``StretchEnv.command``), which is the synchronous move the loop waits for.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from hardware.stretch import MoveResult, StretchJointState
from sim.render import intrinsics, portrait_stream_frame
from sim.robot_env import EVAL_STARTS, StretchEnv
from sim.stick import add_depth_faults, reflective_depth

from ..cameras.record3d import stream_to_training
from ..interfaces import CameraFrame, CameraLost
from ..registry import RobotSetup


def make_robot(cfg: dict) -> RobotSetup:
    """``robot=sim``: the Stretch in the home of ``task`` (scene ``seed``, by default the scene the policy's
    demonstrations were recorded in), rendering ``rgb_size`` frames, under the "another day" conditions
    ``sim_conditions`` (``sim.conditions`` cell text, e.g. ``lighting+mount@0.5``; drawn from ``sim_draw``)."""
    from sim import conditions

    seed = scene_seed(cfg)
    cell = conditions.parse_cell(cfg.get("sim_conditions") or "nominal")
    env = conditions.episode_env(cfg["task"], seed, cell.conditions, [seed, int(cfg.get("sim_draw") or 0)],
                                 rgb_size=tuple(cfg.get("rgb_size", (640, 480))))  # fmt: skip
    robot = SimRobot(env)
    return RobotSetup(robot, default_camera="sim", judge=robot.success)


def scene_seed(cfg: dict) -> int:
    """``seed`` when given (with a warning when the policy was taught in another scene: it would fail there for
    that reason alone), else the scene of the policy's demonstrations (``policy.provenance``), else 0."""
    from policy.provenance import recorded_scene

    recorded = recorded_scene(cfg["policy"], cfg.get("task")) if cfg.get("policy") else None
    told = cfg.get("seed")
    if told is None:
        return 0 if recorded is None else recorded
    if recorded is not None and int(told) != recorded:
        print(f"robot-server: warning: seed={told}, but the policy's demonstrations were recorded in scene {recorded}"
              f" ({cfg['policy']}); evaluating in scene {told}, a home the policy has not seen", file=sys.stderr)  # fmt: skip
    return int(told)


def make_camera(cfg: dict, setup: RobotSetup) -> SimCamera:
    """``camera=sim``: the wrist iPhone of the simulated robot, depth corrupted by ``sim_depth_faults``."""
    if not isinstance(setup.robot, SimRobot):
        raise ValueError("camera=sim renders the simulated robot's scene: it needs robot=sim")
    return SimCamera(setup.robot.env, depth_faults=cfg.get("sim_depth_faults"))


class SimRobot:
    def __init__(self, env: StretchEnv):
        self.env = env

    @property
    def num_starts(self) -> int:
        return len(EVAL_STARTS)

    def start(self, i: int) -> MoveResult:
        """Scene and robot back to evaluation start i (in simulation the fixture is reset too): placed there,
        so it always arrives."""
        self.env.reset(i)
        return MoveResult(True, 0.0, self.env.joints())

    def home(self, timeout: float = 10.0) -> MoveResult:
        """Lift, arm, wrist and gripper to the pose the starts are offsets of; the base stays."""
        targets = self.env.wrist.as_dict()
        del targets["base_x"]
        return self.env.command(targets, timeout=timeout)

    def joints(self) -> StretchJointState:
        return self.env.joints()

    def command(self, targets: dict[str, float], timeout: float) -> MoveResult:
        return self.env.command(targets, timeout=timeout)

    def hold(self) -> None:
        """Targets := where the joints are (no physics stepped). The gripper keeps its target, so a
        held object stays squeezed."""
        targets = self.env.joints().as_dict()
        del targets["gripper"]
        self.env.command(targets, timeout=0.0)

    def success(self) -> bool:
        return self.env.success()

    def close(self) -> None:
        self.env.close()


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
