"""Conditions of "another day in the same home": seeded, composable changes to an evaluation episode in a task's scene.

The home is the one the demonstrations were recorded in (same task, same scene seed); what changes is what
changes from one day to the next in a real home: the light, where the fixture stands to a few centimetres,
what stands on the counter, the camera's exposure and compression, the depth sensor's faults, the phone
knocked in its mount, and where the robot starts. Demonstrations are always recorded in the nominal scene;
conditions apply to evaluation episodes only.

Each condition has a ``name`` and a ``severity`` (1.0: the ranges below; 0: no change; the ranges scale
linearly) up to its ``MAX_SEVERITY``, the largest at which every value it draws stays physical (``SEVERITY_LIMIT``
says what would break beyond it); a severity outside ``0..MAX_SEVERITY`` is refused. It acts through two hooks: ``prepare(task, rng)`` before the scene is compiled (things added to
it) and ``apply(env, rng)`` after the simulated Stretch is built (model edits, the start pose, a filter on
the camera's frames). Conditions compose: ``parse("lighting+mount@0.5")`` is both in one episode.
``episode_env(task, seed, conditions, draw_seed)`` builds the episode's ``StretchEnv``; every draw comes from
``draw_seed`` and the condition's name, so the same episode of two checkpoints meets the same day.
"""

from __future__ import annotations

import abc
import math
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import ClassVar

import cv2
import mujoco
import numpy as np

from hardware.design import MountDesign
from stick_data import pose

from .light_colour import KELVIN_FIT, LAMP_K, NOMINAL_LAMP_K, kelvin_rgb, lamp_tint
from .robot_env import NOMINAL_ARM
from .scene import rgba, vec
from .stick import add_depth_faults, reflective_depth
from .tasks import Task

_REGISTRY: dict[str, type[Condition]] = {}
# Named groups: one cell of an evaluation that composes several conditions.
GROUPS: dict[str, tuple[str, ...]] = {}


def register(cls: type[Condition]) -> type[Condition]:
    if cls.name in _REGISTRY or cls.name in GROUPS:
        raise ValueError(f"condition {cls.name!r} registered twice")
    if not (np.isfinite(cls.MAX_SEVERITY) and cls.MAX_SEVERITY >= 1.0 and cls.SEVERITY_LIMIT):
        raise ValueError(
            f"condition {cls.name!r}: needs a finite MAX_SEVERITY >= 1 and the SEVERITY_LIMIT it comes from"
        )
    _REGISTRY[cls.name] = cls
    return cls


def names() -> list[str]:
    """The single conditions, in registration order (what ``all`` evaluates, one cell each)."""
    return list(_REGISTRY)


class Condition(abc.ABC):
    name: ClassVar[str]
    description: ClassVar[str]
    MAX_SEVERITY: ClassVar[float]  # the largest severity at which every draw stays physical
    SEVERITY_LIMIT: ClassVar[str]  # what leaves the physical range above MAX_SEVERITY

    def __init__(self, severity: float = 1.0):
        if not (np.isfinite(severity) and 0 <= severity <= self.MAX_SEVERITY):
            raise ValueError(f"condition {self.name}: severity {severity:g} is outside its allowed range "
                             f"0..{self.MAX_SEVERITY:g} ({self.SEVERITY_LIMIT})")  # fmt: skip
        self.severity = float(severity)

    def prepare(self, task: Task, rng: np.random.Generator) -> None:
        """Before the scene is compiled: add to it (``task.scene_edits``)."""
        return None

    def apply(self, env, rng: np.random.Generator) -> None:
        """After the simulated Stretch (``sim.robot_env.StretchEnv``) is built, before its first reset."""
        return None

    def label(self) -> str:
        return self.name if self.severity == 1.0 else f"{self.name}@{self.severity:g}"

    def __repr__(self) -> str:
        return f"<condition {self.label()}>"


def _uniform(rng: np.random.Generator, half_range: float, n: int | None = None):
    return rng.uniform(-half_range, half_range, n)


def _floor(limit: float) -> float:
    """``limit`` rounded down to two decimals: a ``MAX_SEVERITY`` that reads exactly and stays inside ``limit``."""
    return math.floor(limit * 100) / 100


# ---------------------------------------------------------------- lighting


@register
class Lighting(Condition):
    name = "lighting"
    description = ("another time of day: a sun through the window (direction, intensity), the lamps dimmer or "
                   "brighter and warmer or cooler (2700-6500 K), shadows off on 30 % of the days")  # fmt: skip
    SHADOWS_OFF_P = 0.3  # at severity 1: the chance that this day's render has no shadows
    LAMP_GAIN = 1.6  # at severity 1: the lamps x1/1.6 .. x1.6
    AMBIENT = 0.4  # at severity 1: the headlight's ambient x0.6 .. x1.4
    MAX_SEVERITY = _floor(min((NOMINAL_LAMP_K - KELVIN_FIT[0]) / (NOMINAL_LAMP_K - LAMP_K[0]), 1 / AMBIENT))
    SEVERITY_LIMIT = (f"beyond it the warmest lamp falls below {KELVIN_FIT[0]:g} K, where the black-body fit ends; "
                      f"at {1 / AMBIENT:g} the ambient light's factor reaches zero")  # fmt: skip

    def prepare(self, task: Task, rng: np.random.Generator) -> None:
        s = self.severity
        if s == 0:
            return
        azimuth, elevation = rng.uniform(0, 2 * np.pi), np.deg2rad(rng.uniform(20, 60))
        direction = -np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                               np.sin(elevation)])  # fmt: skip
        sun = rng.uniform(0.2, 0.7) * s * kelvin_rgb(rng.uniform(4500, 6500))
        task.scene_edits.append(lambda parts: parts.worldbody.append(
            f'    <light name="sun" type="directional" pos="0 0 3" dir="{vec(direction)}" diffuse="{vec(sun)}" '
            'castshadow="true"/>'))  # fmt: skip

    def lamp_kelvin_range(self) -> tuple[float, float]:
        """This severity's colour temperatures: ``LAMP_K`` scaled about the nominal lamp."""
        s = self.severity
        return NOMINAL_LAMP_K - (NOMINAL_LAMP_K - LAMP_K[0]) * s, NOMINAL_LAMP_K + (LAMP_K[1] - NOMINAL_LAMP_K) * s

    def lamp_colour(self, rng: np.random.Generator) -> np.ndarray:
        """The day's factor on the lamps' RGB: a gain and a colour temperature, both drawn about the nominal lamp."""
        gain = float(np.exp(_uniform(rng, np.log(self.LAMP_GAIN) * self.severity)))
        return gain * lamp_tint(rng.uniform(*self.lamp_kelvin_range()))

    def apply(self, env, rng: np.random.Generator) -> None:
        s = self.severity
        m = env.model
        colour = self.lamp_colour(rng)
        for light in ("ceiling", "fill"):
            m.light_diffuse[m.light(light).id] *= colour
        m.vis.headlight.ambient[:] = np.asarray(m.vis.headlight.ambient) * (1 + _uniform(rng, self.AMBIENT * s))
        if env.camera is not None and rng.random() < self.SHADOWS_OFF_P * min(1.0, s):
            env.camera.shadows = False


# ---------------------------------------------------------------- the fixture moved


@register
class FixtureDisplaced(Condition):
    name = "fixture_moved"
    description = "the fixture stands up to 3 cm (each horizontal axis) and 3 degrees from where it was"
    METRES, DEGREES = 0.03, 3.0
    # Measured in scenes 0-2 of every task: the closest fixture (pick_place's) keeps 0.19 m from the robot at its
    # evaluation starts and 0.23 m from the walls and furniture, and no fixture point lies over 0.68 m from its
    # front-centre. At severity 2 a point moves at most 0.03 * 2 * sqrt(2) + 0.68 * sin(6 deg) = 0.16 m.
    MAX_SEVERITY = 2.0
    SEVERITY_LIMIT = "beyond it the fixture could reach the robot at its start (0.19 m away in the closest scene)"

    def apply(self, env, rng: np.random.Generator) -> None:
        s = self.severity
        shift = np.array([*_uniform(rng, self.METRES * s, 2), 0.0])
        turn = pose.rotvec_to_matrix(np.array([0.0, 0.0, np.deg2rad(_uniform(rng, self.DEGREES * s))]))
        about = env.task.origin  # the fixture turns about its own front-centre
        move = pose.make_transform(turn, about + shift - turn @ about)
        for name in env.task.fixture_bodies:
            move_body(env.model, name, move)


def move_body(model: mujoco.MjModel, name: str, move: np.ndarray) -> None:
    """Apply the world transform ``move`` to a body's initial pose: a free body's ``qpos0``, else a child of
    the world's ``body_pos`` / ``body_quat``."""
    b = model.body(name).id
    if model.body_parentid[b] != 0:
        raise ValueError(f"body {name!r} is not a child of the world")
    j = model.body_jntadr[b]
    if j >= 0 and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
        q = model.jnt_qposadr[j]
        position, wxyz = model.qpos0[q : q + 3], model.qpos0[q + 3 : q + 7]
    else:
        position, wxyz = model.body_pos[b], model.body_quat[b]
    w, x, y, z = wxyz
    old = pose.make_transform(pose.quat_to_matrix(np.array([x, y, z, w])), position)
    new = move @ old
    qx, qy, qz, qw = pose.matrix_to_quat(new[:3, :3])
    position[:] = new[:3, 3]
    wxyz[:] = (qw, qx, qy, qz)


# ---------------------------------------------------------------- distractors


DISTRACTOR_SHAPES = (  # MJCF geom type and half sizes (metres): a mug, a carton, a bottle, a tin
    ("cylinder", (0.04, 0.05)),
    ("box", (0.04, 0.03, 0.06)),
    ("cylinder", (0.03, 0.1)),
    ("cylinder", (0.035, 0.025)),
)


@register
class Distractors(Condition):
    name = "distractors"
    description = "1-3 everyday objects (mug, carton, bottle, tin) of random colours on the surfaces by the fixture"
    MAX_OBJECTS = 3
    MAX_SEVERITY = 1.0
    SEVERITY_LIMIT = (
        f"the count, 1 to {MAX_OBJECTS} x severity, is held at {MAX_OBJECTS}: a higher severity draws no more"
    )

    def prepare(self, task: Task, rng: np.random.Generator) -> None:
        surfaces = task.surfaces()
        if not surfaces or self.severity == 0:
            return
        count = int(rng.integers(1, max(1, round(self.MAX_OBJECTS * min(self.severity, 1.0))) + 1))
        bodies = []
        for i in range(count):
            centre, half = surfaces[int(rng.integers(len(surfaces)))]
            kind, size = DISTRACTOR_SHAPES[int(rng.integers(len(DISTRACTOR_SHAPES)))]
            margin = max(size[:2]) if kind == "box" else size[0]
            spot = np.asarray(centre, float) + [*(rng.uniform(-1, 1, 2) * np.maximum(np.asarray(half) - margin, 0)), 0]
            height = size[-1]
            world = task.to_world(spot + [0.0, 0.0, height + 0.002])
            yaw = rng.uniform(0, np.pi)
            bodies.append(f"""    <body name="distractor_{i}" pos="{vec(world)}" quat="{np.cos(yaw / 2):.6f} 0 0 {np.sin(yaw / 2):.6f}">
      <freejoint/>
      <geom type="{kind}" size="{vec(size)}" rgba="{rgba(rng.uniform(0.05, 0.95, 3))}" mass="0.2" friction="1"/>
    </body>""")  # fmt: skip
        task.scene_edits.append(lambda parts: parts.worldbody.extend(bodies))


# ---------------------------------------------------------------- camera


@register
class CameraShift(Condition):
    name = "camera"
    description = ("the phone's auto-exposure and white balance elsewhere (+-0.5 EV, +-15 % per channel), "
                   "compressed frames (JPEG quality 25-60) and sensor noise (sigma 3 levels)")  # fmt: skip
    WHITE_BALANCE = 0.15  # at severity 1: each channel's gain x0.85 .. x1.15
    MAX_SEVERITY = _floor(1 / WHITE_BALANCE)
    SEVERITY_LIMIT = "beyond it a channel's white-balance gain (1 +- 0.15 x severity) would turn negative"

    def apply(self, env, rng: np.random.Generator) -> None:
        s = self.severity
        gains = 2.0 ** _uniform(rng, 0.5 * s) * (1 + _uniform(rng, self.WHITE_BALANCE * s, 3))
        quality = int(round(100 - rng.uniform(40, 75) * min(s, 1.0)))
        sigma = 3.0 * s
        noise = np.random.default_rng(rng.integers(2**63))

        def shift(rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            out = rgb.astype(np.float32) * gains + noise.normal(0.0, sigma, rgb.shape).astype(np.float32)
            out = np.clip(out, 0, 255).astype(np.uint8)
            if quality < 100:
                ok, jpeg = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
                out = cv2.imdecode(jpeg, cv2.IMREAD_UNCHANGED)
            return out, depth

        env.camera.filters.append(shift)


# ---------------------------------------------------------------- depth


class _DepthFault(Condition):
    """A fault model of ``sim.stick`` applied to every frame's depth, with its own stream of draws."""

    fault: ClassVar[Callable[[np.ndarray, np.random.Generator, float], np.ndarray]]

    def apply(self, env, rng: np.random.Generator) -> None:
        if self.severity == 0:
            return
        frames = np.random.default_rng(rng.integers(2**63))
        env.camera.filters.append(lambda rgb, depth: (rgb, self.fault(depth, frames, self.severity)))


@register
class DepthLidar(_DepthFault):
    name = "depth_lidar"
    description = "LiDAR-like depth faults every frame: range-dependent noise, holes, bleeding at edges"
    MAX_SEVERITY = 2.0
    SEVERITY_LIMIT = "at 2 every depth edge pixel bleeds (half of them at 1): beyond, the share would pass all of them"
    fault = staticmethod(lambda depth, rng, severity: add_depth_faults(depth, rng, severity)[0])


@register
class DepthReflective(_DepthFault):
    name = "depth_reflective"
    description = "a reflective fixture front: over the middle of the view the depth reads 0.3-1 m too far"
    LIDAR_RANGE_M = 5.0  # the iPhone Pro LiDAR's stated range
    MAX_SEVERITY = LIDAR_RANGE_M - 1.0  # a front under 1 m away read up to 1 m x severity too far
    SEVERITY_LIMIT = "beyond it a reflection from a front 1 m away would read past the LiDAR's 5 m range"
    fault = staticmethod(reflective_depth)


# ---------------------------------------------------------------- the phone in its mount


@register
class MountOffset(Condition):
    name = "mount"
    description = "the iPhone knocked in its mount: up to 2 mm and 1 degree off (the robot still assumes nominal)"
    METRES, DEGREES = 0.002, 1.0
    LIP_M = MountDesign.lip / 1000  # how far the clamp's cover reaches over the screen's edge
    MAX_SEVERITY = _floor(LIP_M / METRES)
    SEVERITY_LIMIT = "beyond it the phone could slip past the 3 mm lip of the clamp's cover, out of the mount"

    def apply(self, env, rng: np.random.Generator) -> None:
        s = self.severity
        shift = _on_sphere(rng) * rng.uniform(0, self.METRES * s)
        turn = pose.rotvec_to_matrix(_on_sphere(rng) * np.deg2rad(rng.uniform(0, self.DEGREES * s)))
        env.knock_mount(pose.make_transform(turn, shift))  # the error is the phone's, in its own frame


def _on_sphere(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


# ---------------------------------------------------------------- the robot's start


@register
class StartNoise(Condition):
    name = "start_noise"
    description = "the robot starts off its evaluation start: base, lift and arm +-3 cm, wrist +-4 degrees"
    METRES, DEGREES = 0.03, 4.0
    MAX_SEVERITY = _floor(NOMINAL_ARM / METRES)
    SEVERITY_LIMIT = f"the arm starts {NOMINAL_ARM * 100:g} cm out: beyond it, it would retract past fully in"

    def apply(self, env, rng: np.random.Generator) -> None:
        s = self.severity
        w = env.wrist
        metres, radians = self.METRES * s, np.deg2rad(self.DEGREES * s)
        env.wrist = replace(w, base_x=w.base_x + _uniform(rng, metres), lift=w.lift + _uniform(rng, metres),
                            arm=max(0.0, w.arm + _uniform(rng, metres)),
                            wrist_yaw=w.wrist_yaw + _uniform(rng, radians),
                            wrist_pitch=w.wrist_pitch + _uniform(rng, radians),
                            wrist_roll=w.wrist_roll + _uniform(rng, radians))  # fmt: skip


GROUPS["another_day"] = tuple(names())  # every condition at once


# ---------------------------------------------------------------- parsing and building


@dataclass(frozen=True)
class Cell:
    """One evaluation cell: the conditions composed in it and the text that named it."""

    label: str
    conditions: tuple[Condition, ...]


def make(name: str, severity: float = 1.0) -> Condition:
    try:
        return _REGISTRY[name](severity)
    except KeyError:
        known = ", ".join(["nominal", *names(), *GROUPS, "all"])
        raise ValueError(f"unknown condition {name!r}; available: {known}") from None


def parse_cell(text: str) -> Cell:
    """``"nominal"``, ``"lighting"``, ``"lighting@0.5"``, ``"lighting+mount@0.5"`` (a severity belongs to the name
    it follows: lighting at 1, mount at 0.5), ``"another_day@0.5"`` (every condition at 0.5). A condition appears
    at most once in a cell."""
    text = text.strip()
    if text in ("", "nominal"):
        return Cell("nominal", ())
    conditions = []
    for part in text.split("+"):
        name, _, level = part.strip().partition("@")
        try:
            severity = float(level) if level else 1.0
        except ValueError:
            raise ValueError(f"condition {part!r}: severity {level!r} is not a number") from None
        for single in GROUPS.get(name, (name,)):
            conditions.append(make(single, severity))
    named = [c.name for c in conditions]
    if len(set(named)) < len(named):
        raise ValueError(f"cell {text!r} names a condition twice ({', '.join(named)})")
    return Cell(text, tuple(conditions))


def parse(text: str) -> list[Cell]:
    """``NAME[,NAME...]`` or ``all`` (nominal and every single condition) into evaluation cells."""
    items = [t for t in text.split(",") if t.strip()]
    if [t.strip() for t in items] == ["all"]:
        items = ["nominal", *names()]
    if not items:
        raise ValueError("no conditions given")
    return [parse_cell(t) for t in items]


def draw_rng(draw_seed: int | Iterable[int], condition: Condition) -> np.random.Generator:
    """The generator for one condition in one episode: the episode's seed and the condition's name, so a
    condition's draw does not depend on which others share the cell."""
    seed = [draw_seed] if isinstance(draw_seed, int) else list(draw_seed)
    return np.random.default_rng([*seed, zlib.crc32(condition.name.encode())])


def episode_env(task: str | Task, seed: int, conditions: Iterable[Condition], draw_seed: int | Iterable[int],
                rgb_size: tuple[int, int] = (640, 480), shadows: bool = True, home: int | None = None):  # fmt: skip
    """The simulated Stretch in scene ``seed`` (or numbered home ``home``) of ``task`` with ``conditions`` drawn
    from ``draw_seed``."""
    from . import tasks
    from .robot_env import StretchEnv

    task = tasks.make(task, seed=seed, shadows=shadows, home=home) if isinstance(task, str) else task
    draws = [(c, draw_rng(draw_seed, c)) for c in conditions]
    for c, rng in draws:
        c.prepare(task, rng)
    env = StretchEnv(task, rgb_size=rgb_size, shadows=shadows)
    for c, rng in draws:
        c.apply(env, rng)
    return env
