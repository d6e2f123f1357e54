"""The simulated Stretch of ``sim`` as a ``Robot`` (``robot=sim``); its wrist iPhone is ``cameras.sim``.
With that camera, the only robot_server code that imports the simulator, and only when the registry picks
one of these types. Commands step the physics until the joints arrive (``StretchEnv.command``), which is the
synchronous move the loop waits for.
"""

from __future__ import annotations

import sys

from hardware.stretch import MoveResult, StretchJointState
from sim.robot_env import EVAL_STARTS, StretchEnv

from ...registry import RobotSetup


def make_robot(cfg: dict) -> RobotSetup:
    """``robot=sim``: the Stretch in the home of ``task`` (scene ``seed`` or numbered home ``home``, by default
    where the policy's demonstrations were recorded), rendering ``rgb_size`` frames, under the "another day"
    conditions ``sim_conditions`` (``sim.conditions`` cell text, e.g. ``lighting+mount@0.5``; drawn from
    ``sim_draw``)."""
    from sim import conditions

    seed, home = sim_scene(cfg)
    cell = conditions.parse_cell(cfg.get("sim_conditions") or "nominal")
    draw = [seed if home is None else home, int(cfg.get("sim_draw") or 0)]
    env = conditions.episode_env(cfg["task"], seed, cell.conditions, draw, rgb_size=tuple(cfg.get("rgb_size", (640, 480))),
                                 home=home)  # fmt: skip
    robot = SimRobot(env)
    return RobotSetup(robot, default_camera="sim", judge=robot.success)


def sim_scene(cfg: dict) -> tuple[int, int | None]:
    """(scene seed, numbered home or None) to evaluate in: ``home`` when given (a note when the policy was not
    taught there), else one of the homes the policy's demonstrations were recorded in (``policy.provenance``),
    else the scene of ``scene_seed``."""
    from policy.provenance import recorded_homes

    told = cfg.get("home")
    taught = recorded_homes(cfg["policy"], cfg.get("task")) if cfg.get("policy") else []
    if told is not None:
        if taught and int(told) not in taught:
            print(f"robot-server: home={told} is not among the {len(taught)} home(s) the policy was taught in "
                  f"({cfg['policy']}): a home it has never seen", file=sys.stderr)  # fmt: skip
        return int(cfg.get("seed") or 0), int(told)
    if taught and cfg.get("seed") is None:
        print(f"robot-server: the policy was taught in {len(taught)} numbered home(s) ({_span(taught)}); evaluating "
              f"in home {taught[0]}, one of them (home=H picks another, e.g. a held-out one of sim.homes.EVAL_HOMES)",
              file=sys.stderr)  # fmt: skip
        return 0, taught[0]
    return scene_seed(cfg), None


def _span(numbers: list[int]) -> str:
    return str(numbers[0]) if len(numbers) == 1 else f"{numbers[0]}..{numbers[-1]}"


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
