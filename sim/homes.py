"""Numbered homes: what differs between real homes, drawn from a home number.

``tasks.make(name, home=H)`` builds task ``name`` in home ``H``: the room (size, wall and floor materials,
furniture along the walls, lamps, a window with the sun through it, clutter) comes from ``H`` alone, so every
task family met in home ``H`` shares it; the fixture (style, size, handle shape and position, materials and
the units beside it) comes from ``H`` and the family, so ``drawer_open`` and ``drawer_close`` in one home use
one drawer. The same number always gives the same MJCF. Without a home number a task keeps its scene-seed
room and fixture (``sim.scene.add_room``), which ``make demo`` and every earlier result use.

``EVAL_HOMES`` are held out: no training corpus may contain them (``refuse_eval_homes``).
``docs/homes.md`` lists the ranges; ``tests/test_sim_homes.py`` checks that every family stays solvable by
the scripted Stick and reachable by the simulated Stretch from its evaluation starts.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .light_colour import kelvin_rgb, lamp_tint
from .scene import MJCFParts, rgba, vec

EVAL_HOMES: tuple[int, ...] = tuple(range(1000, 1020))  # the held-out homes of the zero-shot evaluation
_STREAM = 24  # mixed into every home's generator so home draws share no stream with scene seeds


def refuse_eval_homes(homes: Iterable[int]) -> None:
    """Raise ``ValueError`` naming the evaluation homes among ``homes``."""
    held = sorted(set(homes) & set(EVAL_HOMES))
    if held:
        raise ValueError(f"home(s) {', '.join(map(str, held))} are evaluation homes (sim.homes.EVAL_HOMES = "
                         f"{EVAL_HOMES[0]}..{EVAL_HOMES[-1]}), held out of every training corpus")  # fmt: skip


def home_rng(home: int, *stream: int | str) -> np.random.Generator:
    """A generator for one part of home ``home``: strings (a family's name) are hashed, so adding a family or a
    part never changes the draws of another."""
    if home < 0:
        raise ValueError(f"home numbers are >= 0, got {home}")
    keys = [zlib.crc32(s.encode()) if isinstance(s, str) else int(s) for s in stream]
    return np.random.default_rng([_STREAM, home, *keys])


def _pick(rng: np.random.Generator, palette: dict[str, tuple]) -> tuple[str, np.ndarray]:
    name = list(palette)[int(rng.integers(len(palette)))]
    return name, np.clip(np.asarray(palette[name], float) + rng.uniform(-0.04, 0.04, 3), 0.0, 1.0)


WALL_PAINTS = {
    "white": (0.92, 0.91, 0.88), "grey": (0.74, 0.74, 0.73), "beige": (0.85, 0.79, 0.67),
    "sage": (0.69, 0.75, 0.64), "blue-grey": (0.62, 0.69, 0.77), "terracotta": (0.77, 0.55, 0.45),
    "pale yellow": (0.93, 0.87, 0.64), "navy": (0.22, 0.27, 0.37), "blush": (0.88, 0.74, 0.72),
}  # fmt: skip
WALL_FINISHES = ("paint", "plaster", "wallpaper")
FLOORS = {  # kind -> palette of its main colour
    "wood": {"oak": (0.66, 0.5, 0.33), "walnut": (0.4, 0.27, 0.17), "ash": (0.8, 0.72, 0.58), "grey oak": (0.55, 0.52, 0.48)},
    "tile": {"white": (0.88, 0.88, 0.86), "slate": (0.35, 0.37, 0.4), "terracotta": (0.7, 0.4, 0.28), "sand": (0.82, 0.76, 0.62)},
    "carpet": {"beige": (0.72, 0.66, 0.56), "grey": (0.5, 0.5, 0.52), "blue": (0.3, 0.36, 0.5), "green": (0.38, 0.46, 0.36)},
    "concrete": {"light": (0.66, 0.65, 0.63), "dark": (0.42, 0.42, 0.42)},
}  # fmt: skip
CABINETS = {  # the fixtures' finish: colour and how glossy
    "white laminate": (0.93, 0.93, 0.91), "cream": (0.9, 0.85, 0.72), "light oak": (0.76, 0.6, 0.42),
    "walnut": (0.42, 0.28, 0.18), "grey": (0.5, 0.51, 0.52), "sage": (0.55, 0.63, 0.52),
    "navy": (0.18, 0.24, 0.36), "black": (0.12, 0.12, 0.13), "red": (0.62, 0.16, 0.14),
}  # fmt: skip
HANDLE_FINISHES = {  # colour, specular
    "steel": ((0.72, 0.72, 0.74), 0.9), "black": ((0.08, 0.08, 0.08), 0.3), "brass": ((0.72, 0.58, 0.3), 0.8),
    "white": ((0.92, 0.92, 0.9), 0.3), "bronze": ((0.33, 0.22, 0.14), 0.6),
}  # fmt: skip
FURNITURE = {"oak": (0.62, 0.46, 0.3), "walnut": (0.36, 0.24, 0.15), "white": (0.9, 0.9, 0.88),
             "black": (0.15, 0.15, 0.16), "grey fabric": (0.5, 0.5, 0.53), "blue fabric": (0.25, 0.33, 0.5),
             "green fabric": (0.33, 0.45, 0.35), "mustard fabric": (0.75, 0.58, 0.22)}  # fmt: skip
FURNITURE_KINDS = ("sofa", "table", "bookshelf", "armchair", "plant", "sideboard", "fridge")
# Half sizes (x along the wall, y out of it, z) per kind, metres, before the per-home scale
FURNITURE_SIZE = {"sofa": (0.9, 0.4, 0.42), "table": (0.5, 0.35, 0.37), "bookshelf": (0.4, 0.16, 0.9),
                  "armchair": (0.4, 0.38, 0.4), "plant": (0.18, 0.18, 0.55), "sideboard": (0.6, 0.22, 0.4),
                  "fridge": (0.32, 0.32, 0.9)}  # fmt: skip
CLUTTER_SHAPES = (  # MJCF geom type and half sizes: a mug, a carton, a bottle, a tin, a book, a bowl
    ("cylinder", (0.04, 0.05)), ("box", (0.04, 0.03, 0.06)), ("cylinder", (0.03, 0.1)),
    ("cylinder", (0.035, 0.025)), ("box", (0.1, 0.07, 0.015)), ("cylinder", (0.07, 0.025)),
)  # fmt: skip
# Lamp ranges: those of the "another day" lighting condition at severity 1 (sim.conditions.Lighting), here fixed
# per home instead of drawn per episode: colour temperature, gain about the nominal lamp, shadows off.
LAMP_K = (2700.0, 6500.0)
LAMP_GAIN = 1.6
SHADOWS_OFF_P = 0.3
AMBIENT = 0.4
SUN_P = 0.5  # the share of homes with the sun through a window (its direction and strength as the condition's)
# What the room leaves clear around a fixture, in the fixture's frame (x lateral, y into it): the robot stands in
# front of it (its base up to ~1 m out, +-0.7 m across with the evaluation starts and the fixture's yaw).
WORK_ZONE = (np.array([0.0, -0.75]), np.array([0.85, 0.75]))


@dataclass
class Footprint:
    """An oriented rectangle on the floor: centre, half extents along its own x and y, yaw."""

    centre: np.ndarray
    half: np.ndarray
    yaw: float

    def corners(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        r = np.array([[c, -s], [s, c]])
        signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]])
        return self.centre + (signs * self.half) @ r.T

    def overlaps(self, other: Footprint, margin: float = 0.0) -> bool:
        """Separating-axis test of the two rectangles, each grown by ``margin``."""
        a, b = self.grown(margin).corners(), other.grown(margin).corners()
        for yaw in (self.yaw, other.yaw):
            for axis in (np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])):
                pa, pb = a @ axis, b @ axis
                if pa.max() < pb.min() or pb.max() < pa.min():
                    return False
        return True

    def grown(self, margin: float) -> Footprint:
        return Footprint(self.centre, self.half + margin, self.yaw)


@dataclass
class Furniture:
    kind: str
    footprint: Footprint
    height: float  # of its top
    rgb: np.ndarray
    accent: np.ndarray  # cushions, books, leaves


@dataclass
class Home:
    """The room of home ``number``; its fixture's style is drawn by the task (``Task.sample_home``)."""

    number: int
    half_x: float  # the side walls at x = +-half_x
    back_y: float  # the back wall
    wall_height: float
    wall_paint: str
    wall_rgb: np.ndarray
    wall_finish: str
    floor_kind: str
    floor_colour: str
    floor_rgb: np.ndarray
    cabinet_finish: str
    cabinet_rgb: np.ndarray
    cabinet_specular: float
    handle_finish: str
    handle_rgb: np.ndarray
    handle_specular: float
    lamp_pos: np.ndarray
    lamp_kelvin: float
    lamp_gain: float
    lamp_shadows: bool
    ambient: float
    sun: np.ndarray | None  # direction of the sun through the window, or None
    sun_rgb: np.ndarray | None
    window_side: int  # -1 the left wall, 1 the right
    second_lamp: np.ndarray | None  # a floor lamp's bulb position, or None
    furniture_kinds: list[str] = field(default_factory=list)  # what furniture() placed

    @classmethod
    def draw(cls, number: int) -> Home:
        rng = home_rng(number, "room")
        wall_paint, wall_rgb = _pick(rng, WALL_PAINTS)
        floor_kind = list(FLOORS)[int(rng.integers(len(FLOORS)))]
        floor_colour, floor_rgb = _pick(rng, FLOORS[floor_kind])
        cabinet_finish, cabinet_rgb = _pick(rng, CABINETS)
        handle_finish = list(HANDLE_FINISHES)[int(rng.integers(len(HANDLE_FINISHES)))]
        handle_rgb, handle_specular = HANDLE_FINISHES[handle_finish]
        elevation, azimuth = np.deg2rad(rng.uniform(20, 60)), rng.uniform(0, 2 * np.pi)
        sun_dir = -np.array(
            [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
        )
        with_sun = rng.random() < SUN_P

        sun_rgb = rng.uniform(0.2, 0.7) * kelvin_rgb(rng.uniform(4500, 6500))
        home = cls(
            number=number, half_x=rng.uniform(1.7, 2.5), back_y=rng.uniform(1.95, 2.6),
            wall_height=rng.uniform(2.4, 2.9), wall_paint=wall_paint, wall_rgb=wall_rgb,
            wall_finish=WALL_FINISHES[int(rng.integers(len(WALL_FINISHES)))], floor_kind=floor_kind,
            floor_colour=floor_colour, floor_rgb=floor_rgb, cabinet_finish=cabinet_finish, cabinet_rgb=cabinet_rgb,
            cabinet_specular=rng.uniform(0.05, 0.6), handle_finish=handle_finish,
            handle_rgb=np.asarray(handle_rgb), handle_specular=handle_specular,
            lamp_pos=np.array([rng.uniform(-1, 1), rng.uniform(-1.5, 0.5), 0.0]),
            lamp_kelvin=rng.uniform(*LAMP_K), lamp_gain=float(np.exp(rng.uniform(-1, 1) * np.log(LAMP_GAIN))),
            lamp_shadows=bool(rng.random() >= SHADOWS_OFF_P), ambient=0.25 * (1 + rng.uniform(-AMBIENT, AMBIENT)),
            sun=sun_dir if with_sun else None, sun_rgb=sun_rgb if with_sun else None,
            window_side=int(rng.choice([-1, 1])),
            second_lamp=None,
        )  # fmt: skip
        home.lamp_pos[2] = home.wall_height - rng.uniform(0.1, 0.4)
        if rng.random() < 0.4:
            home.second_lamp = np.array([rng.choice([-1, 1]) * (home.half_x - 0.3), rng.uniform(-1.0, 0.3), 1.5])
        return home

    # ---- the room around a fixture
    def furniture(self, fixture: Footprint) -> list[Furniture]:
        """2-5 pieces along the side walls and in the back corners, each clear of the fixture (and the units
        beside it), of the robot's work zone in front of it and of one another."""
        rng = home_rng(self.number, "furniture")
        zone_local_c, zone_half = WORK_ZONE
        c, s = np.cos(fixture.yaw), np.sin(fixture.yaw)
        r = np.array([[c, -s], [s, c]])
        zone = Footprint(fixture.centre + r @ (zone_local_c - [0.0, fixture.half[1]]), zone_half, fixture.yaw)
        placed: list[Furniture] = []
        wanted = int(rng.integers(2, 6))
        for _ in range(24):  # slots tried until enough pieces fit
            if len(placed) == wanted:
                break
            kind = FURNITURE_KINDS[int(rng.integers(len(FURNITURE_KINDS)))]
            half = np.asarray(FURNITURE_SIZE[kind]) * rng.uniform(0.85, 1.15)
            wall = int(rng.integers(3))  # 0 left, 1 right, 2 back
            if wall < 2:
                side = -1 if wall == 0 else 1
                centre = np.array(
                    [side * (self.half_x - 0.02 - half[1]), rng.uniform(-1.6, self.back_y - 0.05 - half[0])]
                )
                yaw = -side * np.pi / 2
            else:
                centre = np.array(
                    [rng.uniform(-self.half_x + half[0], self.half_x - half[0]), self.back_y - 0.02 - half[1]]
                )
                yaw = 0.0
            foot = Footprint(centre, half[:2].copy(), yaw)
            if (
                foot.overlaps(fixture, 0.08)
                or foot.overlaps(zone)
                or any(foot.overlaps(p.footprint, 0.03) for p in placed)
            ):
                continue
            if wall < 2 and abs(centre[0]) + half[1] > self.half_x:  # the room too narrow for it
                continue
            _, colour = _pick(rng, FURNITURE)
            _, accent = _pick(rng, FURNITURE)
            placed.append(Furniture(kind, foot, 2 * half[2], colour, accent))
        self.furniture_kinds = [p.kind for p in placed]
        return placed

    def add_room(self, parts: MJCFParts, fixture: Footprint, shadows: bool = True) -> list[Furniture]:
        """The room's assets, walls, floor, furniture and lights; returns the furniture (for clutter on it)."""
        rng = home_rng(self.number, "materials")
        fa = self.floor_rgb
        if self.floor_kind == "wood":  # planks: long stripes of two close shades
            floor_tex = (f'builtin="checker" rgb1="{vec(fa)}" rgb2="{vec(fa * rng.uniform(0.8, 0.92))}" mark="edge" '
                         f'markrgb="{vec(fa * 0.55)}"')  # fmt: skip
            repeat = (rng.uniform(1.0, 2.0), rng.uniform(12, 22))
        elif self.floor_kind == "tile":
            floor_tex = f'builtin="checker" rgb1="{vec(fa)}" rgb2="{vec(fa * rng.uniform(0.9, 1.0))}" mark="edge" markrgb="{vec(fa * 0.6)}"'
            repeat = (rng.uniform(4, 10),) * 2
        elif self.floor_kind == "carpet":
            floor_tex = f'builtin="flat" rgb1="{vec(fa)}" rgb2="{vec(fa * 0.8)}" mark="random" random="0.3" markrgb="{vec(fa * 0.75)}"'
            repeat = (rng.uniform(6, 12),) * 2
        else:
            floor_tex = f'builtin="gradient" rgb1="{vec(fa)}" rgb2="{vec(fa * 0.85)}"'
            repeat = (rng.uniform(2, 5),) * 2
        wr = self.wall_rgb
        if self.wall_finish == "plaster":
            wall_tex = f'builtin="flat" rgb1="{vec(wr)}" rgb2="{vec(wr)}" mark="random" random="0.08" markrgb="{vec(wr * 0.9)}"'
        elif self.wall_finish == "wallpaper":
            wall_tex = f'builtin="checker" rgb1="{vec(wr)}" rgb2="{vec(np.clip(wr * rng.uniform(0.85, 1.1), 0, 1))}"'
        else:
            wall_tex = f'builtin="flat" rgb1="{vec(wr)}" rgb2="{vec(wr)}"'
        wall_repeat = (rng.uniform(8, 20), 1.0) if self.wall_finish == "wallpaper" else (4.0, 2.0)
        parts.assets += [
            f'    <texture name="floor_tex" type="2d" {floor_tex} width="256" height="256"/>',
            f'    <material name="floor_mat" texture="floor_tex" texrepeat="{repeat[0]:.2f} {repeat[1]:.2f}" '
            f'reflectance="{0.08 if self.floor_kind in ("tile", "wood") else 0.0}"/>',
            f'    <texture name="wall_tex" type="2d" {wall_tex} width="128" height="128"/>',
            f'    <material name="wall_mat" texture="wall_tex" texrepeat="{wall_repeat[0]:.2f} {wall_repeat[1]:.2f}"/>',
            f'    <material name="window_mat" rgba="0.85 0.9 1 1" emission="{0.8 if self.sun is not None else 0.4}"/>',
        ]  # fmt: skip
        hx, by, hz = self.half_x, self.back_y, self.wall_height / 2
        floor_half = max(hx, by, 2.0) + 0.5
        ws = self.window_side
        window_y = rng.uniform(-0.8, min(0.6, by - 1.0))
        parts.worldbody += [
            f'    <geom name="floor" type="plane" size="{floor_half:.3f} {floor_half:.3f} 0.05" material="floor_mat"/>',
            f'    <geom name="wall_back" type="box" pos="0 {by:.3f} {hz:.3f}" size="{hx:.3f} 0.02 {hz:.3f}" material="wall_mat"/>',
            f'    <geom name="wall_left" type="box" pos="{-hx:.3f} {(by - 2.2) / 2:.3f} {hz:.3f}" size="0.02 {(by + 2.2) / 2:.3f} {hz:.3f}" material="wall_mat"/>',
            f'    <geom name="wall_right" type="box" pos="{hx:.3f} {(by - 2.2) / 2:.3f} {hz:.3f}" size="0.02 {(by + 2.2) / 2:.3f} {hz:.3f}" material="wall_mat"/>',
            f'    <geom name="window" type="box" pos="{ws * (hx - 0.025):.3f} {window_y:.3f} 1.45" size="0.006 0.5 0.55" material="window_mat" contype="0" conaffinity="0"/>',
        ]  # fmt: skip
        pieces = self.furniture(fixture)
        for i, piece in enumerate(pieces):
            parts.assets.append(f'    <material name="furniture_{i}_mat" rgba="{rgba(piece.rgb)}"/>')
            parts.assets.append(f'    <material name="furniture_{i}_accent" rgba="{rgba(piece.accent)}"/>')
            parts.worldbody.append(_furniture_body(f"furniture_{i}", piece))

        from_lamp = self.lamp_gain * lamp_tint(self.lamp_kelvin)
        diffuse = rng.uniform(0.5, 0.9) * from_lamp
        cast = "true" if shadows and self.lamp_shadows else "false"
        parts.worldbody += [
            f'    <light name="ceiling" pos="{vec(self.lamp_pos)}" dir="0 0.3 -1" diffuse="{vec(diffuse)}" castshadow="{cast}"/>',
            f'    <light name="fill" pos="0 -1.5 2" dir="0 1 -0.5" diffuse="{vec(0.25 * from_lamp)}" castshadow="false"/>',
        ]  # fmt: skip
        if self.sun is not None:
            parts.worldbody.append(
                f'    <light name="window_sun" type="directional" pos="0 0 3" dir="{vec(self.sun)}" '
                f'diffuse="{vec(self.sun_rgb)}" castshadow="{"true" if shadows else "false"}"/>'
            )
        if self.second_lamp is not None:
            parts.worldbody.append(
                f'    <light name="floor_lamp" pos="{vec(self.second_lamp)}" diffuse="{vec(0.3 * from_lamp)}" '
                'attenuation="1 0.3 0.1" castshadow="false"/>'
            )
        a = self.ambient
        parts.headlight = f'ambient="{a:.3f} {a:.3f} {a:.3f}" diffuse="0.35 0.35 0.35" specular="0 0 0"'
        return pieces


def _furniture_body(name: str, piece: Furniture) -> str:
    """MJCF of one piece: boxes and cylinders in its frame (x along the wall, y out of it toward the room)."""
    (cx, cy), (hx, hy), yaw = piece.footprint.centre, piece.footprint.half, piece.footprint.yaw
    h = piece.height
    m, acc = f'material="{name}_mat"', f'material="{name}_accent"'
    if piece.kind in ("sofa", "armchair"):
        seat = 0.45 * h
        geoms = [f'<geom type="box" pos="0 0 {seat / 2:.3f}" size="{hx:.3f} {hy:.3f} {seat / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="0 {hy - 0.1:.3f} {h / 2:.3f}" size="{hx:.3f} 0.1 {h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="{-hx + 0.08:.3f} 0 {0.7 * h / 2:.3f}" size="0.08 {hy:.3f} {0.7 * h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="{hx - 0.08:.3f} 0 {0.7 * h / 2:.3f}" size="0.08 {hy:.3f} {0.7 * h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="0 {-0.05:.3f} {seat + 0.04:.3f}" size="{hx - 0.17:.3f} {hy - 0.15:.3f} 0.04" {acc}/>']  # fmt: skip
    elif piece.kind == "table":
        geoms = [f'<geom type="box" pos="0 0 {h - 0.02:.3f}" size="{hx:.3f} {hy:.3f} 0.02" {m}/>']
        geoms += [f'<geom type="box" pos="{sx * (hx - 0.04):.3f} {sy * (hy - 0.04):.3f} {(h - 0.04) / 2:.3f}" '
                  f'size="0.025 0.025 {(h - 0.04) / 2:.3f}" {m}/>' for sx in (-1, 1) for sy in (-1, 1)]  # fmt: skip
    elif piece.kind == "bookshelf":
        geoms = [f'<geom type="box" pos="0 {hy - 0.01:.3f} {h / 2:.3f}" size="{hx:.3f} 0.01 {h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="{-hx + 0.01:.3f} 0 {h / 2:.3f}" size="0.01 {hy:.3f} {h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="{hx - 0.01:.3f} 0 {h / 2:.3f}" size="0.01 {hy:.3f} {h / 2:.3f}" {m}/>']  # fmt: skip
        for k in range(5):
            z = 0.02 + k * (h - 0.04) / 4
            geoms.append(f'<geom type="box" pos="0 0 {z:.3f}" size="{hx:.3f} {hy:.3f} 0.01" {m}/>')
            if k < 4:
                geoms.append(
                    f'<geom type="box" pos="0 0.02 {z + 0.12:.3f}" size="{hx * 0.7:.3f} {hy * 0.7:.3f} 0.11" {acc}/>'
                )
    elif piece.kind == "plant":
        pot = 0.35 * h
        geoms = [f'<geom type="cylinder" pos="0 0 {pot / 2:.3f}" size="{0.6 * hx:.3f} {pot / 2:.3f}" {m}/>',
                 f'<geom type="sphere" pos="0 0 {pot + hx:.3f}" size="{hx:.3f}" rgba="0.22 0.42 0.2 1"/>',
                 f'<geom type="sphere" pos="0.05 -0.04 {h - hx * 0.7:.3f}" size="{0.8 * hx:.3f}" rgba="0.25 0.5 0.22 1"/>']  # fmt: skip
    elif piece.kind == "fridge":
        geoms = [f'<geom type="box" pos="0 0 {h / 2:.3f}" size="{hx:.3f} {hy:.3f} {h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="{hx - 0.06:.3f} {-hy - 0.02:.3f} {0.6 * h:.3f}" size="0.01 0.02 0.2" {acc}/>']  # fmt: skip
    else:  # sideboard
        geoms = [f'<geom type="box" pos="0 0 {h / 2:.3f}" size="{hx:.3f} {hy:.3f} {h / 2:.3f}" {m}/>',
                 f'<geom type="box" pos="0 {-hy - 0.005:.3f} {h / 2:.3f}" size="{hx - 0.03:.3f} 0.005 {h / 2 - 0.03:.3f}" {acc}/>']  # fmt: skip
    # The piece's y points out of the wall, into the room: its yaw turns the room's -y onto that direction.
    turn = yaw + np.pi
    body = (
        f'    <body name="{name}" pos="{cx:.3f} {cy:.3f} 0" quat="{np.cos(turn / 2):.6f} 0 0 {np.sin(turn / 2):.6f}">'
    )
    return "\n".join([body, *(f"      {g}" for g in geoms), "    </body>"])


def add_clutter(parts: MJCFParts, rng: np.random.Generator, surfaces: list[tuple[np.ndarray, np.ndarray, float]],
                max_objects: int = 4) -> int:  # fmt: skip
    """0..``max_objects`` everyday objects standing on ``surfaces`` (world centre, half extents x y, yaw), fixed
    where they stand (so a later draw, e.g. the distractors condition's, cannot knock them off by interpenetrating);
    returns how many."""
    count = int(rng.integers(0, max_objects + 1))
    taken: list[Footprint] = []
    n = 0
    for _ in range(4 * count):
        if n == count or not surfaces:
            break
        centre, half, yaw = surfaces[int(rng.integers(len(surfaces)))]
        kind, size = CLUTTER_SHAPES[int(rng.integers(len(CLUTTER_SHAPES)))]
        reach = np.array(size[:2]) if kind == "box" else np.array([size[0], size[0]])
        room = np.asarray(half) - reach
        if np.any(room < 0):
            continue
        local = rng.uniform(-1, 1, 2) * room
        c, s = np.cos(yaw), np.sin(yaw)
        at = np.asarray(centre[:2]) + np.array([[c, -s], [s, c]]) @ local
        foot = Footprint(at, reach, yaw)
        if any(foot.overlaps(t, 0.01) for t in taken):
            continue
        taken.append(foot)
        z = centre[2] + size[-1] + 0.001
        turn = rng.uniform(0, np.pi) if kind == "box" else 0.0
        parts.worldbody.append(
            f'    <geom name="clutter_{n}" type="{kind}" pos="{at[0]:.4f} {at[1]:.4f} {z:.4f}" '
            f'quat="{np.cos((yaw + turn) / 2):.6f} 0 0 {np.sin((yaw + turn) / 2):.6f}" size="{vec(size)}" '
            f'rgba="{rgba(rng.uniform(0.05, 0.95, 3))}"/>'
        )
        n += 1
    return n
