"""Robots and cameras by the config's type string (``robot=sim|stretch``, ``camera=sim|record3d|replay``).

Each entry names a ``module:function`` that is imported only when that type is chosen, so the real robot's
computer never imports the simulator, and a robot without a phone never imports ``record3d``. A new robot
or camera is one new folder (or module) with a factory, plus one line here or a ``register_*`` call:

- a robot factory takes the run's config and returns a ``RobotSetup``;
- a camera factory takes the run's config and the ``RobotSetup`` (the simulated camera renders the
  simulated robot's scene) and returns a ``Camera``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from .interfaces import Camera, Robot


@dataclass
class RobotSetup:
    robot: Robot
    default_camera: str  # what ``camera=auto`` means with this robot
    judge: Callable[[], bool] | None = None  # live success check (the simulator); None: the operator judges


ROBOTS: dict[str, str] = {
    "sim": "robot_server.robots.sim:make_robot",  # the MuJoCo Stretch of ``sim`` (imports the simulator)
    "stretch": "robot_server.robots.stretch:make_robot",  # the real Stretch 2/3 through stretch_body
}
CAMERAS: dict[str, str] = {
    "sim": "robot_server.cameras.sim:make_camera",  # the simulated wrist iPhone (robot=sim only)
    "record3d": "robot_server.cameras.record3d:make_camera",  # the iPhone over USB
    "replay": "robot_server.cameras.replay:make_camera",  # a recorded .r3d played back
}


def refuse_unknown_keys(section: dict, known, where: str) -> None:
    """A config section's keys all known: a misspelt one would silently give a default, so it is refused,
    named, with what is known."""
    unknown = sorted(set(section) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; known: {list(known)}")


def register_robot(kind: str, factory: str) -> None:
    """Add a robot type: ``factory`` is ``"package.module:function"`` (imported when the type is used)."""
    ROBOTS[kind] = _checked(factory)


def register_camera(kind: str, factory: str) -> None:
    """Add a camera type: ``factory`` is ``"package.module:function"`` (imported when the type is used)."""
    CAMERAS[kind] = _checked(factory)


def make_robot(cfg: dict) -> RobotSetup:
    kind = str(cfg.get("robot", "sim"))
    return _load(ROBOTS, "robot", kind)(cfg)


def make_camera(cfg: dict, setup: RobotSetup) -> Camera:
    kind = str(cfg.get("camera", "auto"))
    kind = setup.default_camera if kind == "auto" else kind
    return _load(CAMERAS, "camera", kind)(cfg, setup)


def _load(table: dict[str, str], what: str, kind: str) -> Callable:
    if kind not in table:
        raise ValueError(f"{what} must be one of {sorted(table)}{' or auto' if what == 'camera' else ''}, got {kind!r}")
    module, function = table[kind].split(":")
    return getattr(importlib.import_module(module), function)


def _checked(factory: str) -> str:
    module, sep, function = factory.partition(":")
    if not (module and sep and function):
        raise ValueError(f"a factory is 'package.module:function', got {factory!r}")
    return factory
