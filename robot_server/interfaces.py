"""The two small interfaces the control loop talks to (architecture sketch, "Interfaces").

``Robot``: the joint state, synchronous joint-target commands, hold, home. ``Camera``: the latest
RGB-D frame with a timestamp on the ``time.monotonic()`` clock, so the loop can refuse stale frames.
Implementations (chosen by type in ``registry``), a folder each: ``robots.sim`` (the MuJoCo Stretch),
``robots.stretch`` (``stretch_body``), ``cameras.sim`` (the simulated wrist iPhone), ``cameras.record3d``
(the iPhone over USB), ``cameras.replay`` (a recording).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol, runtime_checkable

import numpy as np

from hardware.stretch import MoveResult, StretchJointState  # one record and one state for every backend

__all__ = ["CameraFrame", "CameraLost", "Camera", "MoveResult", "Robot", "RobotStopped", "StretchJointState"]


class HardwareMissing(RuntimeError):
    """A hardware driver package is not installed; the message says what to install where."""


def hardware_module(name: str, needed_for: str, install: str) -> ModuleType:
    """Import a hardware driver package on first use, with an error saying what to install where."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        raise HardwareMissing(f"{needed_for} needs {install}") from e


class CameraLost(RuntimeError):
    """No frame arrived within the deadline, or the stream ended: the loop stops the robot."""


class RobotStopped(RuntimeError):
    """The robot cannot go on (its run-stop is on, the driver failed): the episode ends and the robot holds.
    The message says what happened and what to do."""


@dataclass(frozen=True)
class CameraFrame:
    """One RGB-D frame in the training orientation (landscape)."""

    rgb: np.ndarray  # (h, w, 3) uint8 RGB
    depth: np.ndarray  # (dh, dw) float32 metres, NaN where unknown
    timestamp: float  # time.monotonic() when the frame was captured
    intrinsics: np.ndarray | None = None  # 3x3 K of ``rgb`` (pixels), when the camera knows it
    confidence: np.ndarray | None = None  # (dh, dw) uint8 0..2 (Record3D), when streamed


@runtime_checkable
class Camera(Protocol):
    def read(self, timeout: float) -> CameraFrame:
        """A frame newer than the previous ``read``; raises ``CameraLost`` after ``timeout`` seconds."""
        ...

    def close(self) -> None: ...


@runtime_checkable
class Robot(Protocol):
    """The Stretch as the loop sees it: the 7 commanded quantities of ``StretchJointState``.

    ``base_x`` is the base's signed travel along its forward axis since the backend started (the
    virtual prismatic joint of the URDF), so a command of ``base_x - 0.02`` drives 2 cm backwards.
    """

    def joints(self) -> StretchJointState: ...

    def command(self, targets: dict[str, float], timeout: float) -> MoveResult:
        """Move the named joints to ``targets`` and wait until they arrive or ``timeout`` passes."""
        ...

    def hold(self) -> None:
        """Stop every motion where it is (safe stop; the robot stays powered, the gripper keeps its grip)."""
        ...

    def home(self, timeout: float) -> MoveResult:
        """Lift, arm, wrist and gripper to the home pose. Never drives the base."""
        ...

    @property
    def num_starts(self) -> int:
        """How many episode starts the robot knows (``start(i)`` takes ``i`` modulo this)."""
        ...

    def start(self, i: int) -> MoveResult:
        """Go to episode start i: the simulator's evaluation start i (and the scene reset), or on the real
        robot the home pose offset by the configured start i (lateral via the base, height via the lift).
        The move's result says whether it got there; an episode does not begin from anywhere else."""
        ...

    def close(self) -> None: ...
