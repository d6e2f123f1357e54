"""What every simulated task provides: a randomized fixture, a success predicate on physical
state, a scripted Stick expert, and the start poses for demonstrations.

Poses of the Stick are poses of its wrist frame W (the frame of the Stretch's
``link_wrist_roll``): z points from the wrist toward the fingertips, the fingers open along x,
and the iPhone camera sits at ``hardware.DOBBE_MOUNT`` in W, exactly as on the robot.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np

from stick_data import pose

from ..scene import MJCFParts, add_room, vec

FINGERTIP_REACH = 0.235  # metres from W's origin to the middle of the fingertip pads (as on the SG3)


@dataclass(frozen=True)
class Segment:
    """Move the Stick to ``pose`` (4x4 world pose of W) with the gripper at ``gripper`` (1 open)
    over ``duration`` seconds (minimum-jerk in time)."""

    pose: np.ndarray
    gripper: float
    duration: float


def facing_pose(
    target: np.ndarray, toward: np.ndarray, reach: float = FINGERTIP_REACH, roll: float = 0.0
) -> np.ndarray:
    """W pose that puts the fingertip centre at ``target`` pointing along ``toward`` (horizontal).
    With ``roll`` 0 the fingers open vertically (W's x is world up) and close around horizontal
    bars; ``roll`` = pi/2 turns them to close around vertical bars or the sides of an object."""
    z = np.asarray(toward, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.array([0.0, 0.0, 1.0])
    x = x - (x @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    x, y = np.cos(roll) * x + np.sin(roll) * y, -np.sin(roll) * x + np.cos(roll) * y
    r = np.stack([x, y, z], axis=1)
    return pose.make_transform(r, np.asarray(target, dtype=float) - reach * z)


def offset(p: np.ndarray, world_delta) -> np.ndarray:
    out = p.copy()
    out[:3, 3] += np.asarray(world_delta, dtype=float)
    return out


class Task(abc.ABC):
    """One seeded instance of a task family; ``seed`` fixes fixture pose, colours and lighting."""

    name: ClassVar[str]
    description: ClassVar[str]
    # Metres in front of the grasp point where demonstrations (the grid) and evaluations start. The robot
    # reaches forward only with its arm (0.52 m), so start distance + the task's forward travel must fit.
    start_distance: ClassVar[float] = 0.35
    # The bodies (children of the world) that make the fixture, moved together when it is displaced.
    fixture_bodies: ClassVar[tuple[str, ...]] = ("cabinet",)
    # The fixture a numbered home shares among families (drawer_close pushes shut its home's drawer_open drawer).
    home_family: ClassVar[str | None] = None

    def __init__(self, seed: int = 0, shadows: bool = True, home: int | None = None):
        """``home``: a numbered home (``sim.homes``) instead of the scene-seed room and fixture; ``seed`` then only
        names the scene in the recordings' noise streams."""
        self.seed = seed
        self.shadows = shadows
        # Additions to the scene after the room and the fixture (``sim.conditions``); none in the nominal scene.
        self.scene_edits: list[Callable[[MJCFParts], None]] = []
        if home is None:
            self.home = None
            self.rng = np.random.default_rng(seed)
            self.sample(self.rng)
        else:
            from ..homes import Home, home_rng

            self.home = Home.draw(home)
            self.rng = home_rng(home, self.family)
            self.sample_home(self.rng, self.home)

    @property
    def family(self) -> str:
        return self.home_family or self.name

    # ---- to implement
    @abc.abstractmethod
    def sample(self, rng: np.random.Generator) -> None:
        """Draw the fixture pose and appearance."""

    @abc.abstractmethod
    def add_fixture(self, parts: MJCFParts) -> None:
        """Add the fixture's assets and bodies."""

    @abc.abstractmethod
    def grasp_pose(self) -> np.ndarray:
        """World W pose at which the closed fingers hold (or touch) the fixture's handle."""

    @abc.abstractmethod
    def expert(self, start: np.ndarray, rng: np.random.Generator) -> list[Segment]:
        """The scripted demonstration from a start pose."""

    @abc.abstractmethod
    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Whether the task is done, judged on physical state only."""

    def surfaces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Free horizontal surfaces by the fixture where things can stand: (centre, half extents x y), in the
        fixture frame; default none."""
        return []

    def sample_home(self, rng: np.random.Generator, home) -> None:
        """Draw the fixture in a numbered home (``sim.homes.Home``): styles, sizes and handles vary as between
        homes, the materials follow the home's."""
        raise NotImplementedError(f"{self.name} has no numbered homes")

    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        """The fixture and the units beside it on the floor: (centre x y, half extents x y) in the fixture frame."""
        return np.array([0.0, 0.25]), np.array([0.3, 0.25])

    def world_footprint(self):
        from ..homes import Footprint

        centre, half = self.footprint()
        return Footprint(self.to_world([*centre, 0.0])[:2], np.asarray(half, float), self.yaw)

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Set the fixture's initial state (e.g. a drawer already open); default: as built."""
        return None

    # ---- shared
    # Every fixture has a frame: ``origin`` (front-centre at the floor) and ``yaw`` about z, set by
    # ``sample``; x lateral, y into the fixture, z up.
    origin: np.ndarray
    yaw: float

    def fixture_rotation(self) -> np.ndarray:
        return pose.rotvec_to_matrix(np.array([0.0, 0.0, self.yaw]))

    def to_world(self, p) -> np.ndarray:
        """A point given in the fixture frame, in world coordinates."""
        return self.origin + self.fixture_rotation() @ np.asarray(p, dtype=float)

    def inward(self) -> np.ndarray:
        """The fixture frame's y axis: from the user into the fixture (horizontal, unit)."""
        return self.fixture_rotation()[:, 1]

    def fixture_placement(self) -> str:
        """MJCF ``pos`` and ``quat`` attributes of the fixture's root body."""
        return f'pos="{vec(self.origin)}" quat="{np.cos(self.yaw / 2):.6f} 0 0 {np.sin(self.yaw / 2):.6f}"'

    @property
    def approach_direction(self) -> np.ndarray:
        """Unit horizontal vector from the user toward the fixture."""
        return self.grasp_pose()[:3, 2]

    def parts(self) -> MJCFParts:
        parts = MJCFParts()
        if self.home is None:
            add_room(parts, np.random.default_rng(self.seed + 7919), shadows=self.shadows)
            self.add_fixture(parts)
        else:
            from ..homes import add_clutter, home_rng

            furniture = self.home.add_room(parts, self.world_footprint(), shadows=self.shadows)
            self.add_fixture(parts)
            tops = [(self.to_world(c), h, self.yaw) for c, h in self.surfaces()]
            tops += [(np.array([*f.footprint.centre, f.height]), 0.9 * f.footprint.half, f.footprint.yaw)
                     for f in furniture if f.kind in ("table", "sideboard", "fridge")]  # fmt: skip
            self.clutter = add_clutter(parts, home_rng(self.home.number, self.family, "clutter"), tops)
        for edit in self.scene_edits:
            edit(parts)
        return parts

    def stick_starts(self, grid: tuple[int, int] = (5, 5), distance: float | None = None,
                     width: float = 0.24, height: float = 0.16) -> list[np.ndarray]:  # fmt: skip
        """Demo start poses on a lateral x vertical grid at ``distance`` (default ``start_distance``) in
        front of the grasp point, row by row (the paper's 5x5 grid of starts)."""
        distance = self.start_distance if distance is None else distance
        g = self.grasp_pose()
        z = g[:3, 2]
        lateral = np.cross(np.array([0.0, 0.0, 1.0]), z)
        starts = []
        for v in np.linspace(-height / 2, height / 2, grid[1]):
            for u in np.linspace(-width / 2, width / 2, grid[0]):
                starts.append(offset(g, -distance * z + u * lateral + np.array([0.0, 0.0, v])))
        return starts


def jitter(p: np.ndarray, rng: np.random.Generator, metres: float = 0.004) -> np.ndarray:
    return offset(p, rng.uniform(-metres, metres, 3))
