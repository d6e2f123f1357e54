"""Drawer opening: pull a sliding drawer out by its bar handle (success: opened >= 10 cm)."""

from __future__ import annotations

import mujoco
import numpy as np

from ..fixture_parts import add_units, handle_geoms, neighbours, unit_tops
from ..scene import MJCFParts, cabinet_shell, rgba
from .base import Segment, Task, facing_pose, jitter, offset

OPEN_SUCCESS = 0.10  # metres


class DrawerOpen(Task):
    name = "drawer_open"
    description = "pull a drawer open by its handle (>= 10 cm)"

    def sample(self, rng: np.random.Generator) -> None:
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.1), 0.0])  # front-centre at floor
        self.yaw = rng.uniform(-0.25, 0.25)
        self.height = rng.uniform(0.55, 0.85)  # cabinet height; the drawer is its top slot
        self.body_rgb = rng.uniform(0.2, 0.9, 3)
        self.front_rgb = rng.uniform(0.2, 0.9, 3)
        self.handle_rgb = rng.uniform(0.05, 0.35, 3)
        self.initial_open = 0.0  # metres; DrawerClose starts open
        self.standoff, self.handle_drop = 0.045, 0.09  # the handle's centre in front of and below the top

    def sample_home(self, rng: np.random.Generator, home) -> None:
        """A drawer in a home: the top drawer of a cabinet or chest of its home's finish, 40-68 cm wide, 38-56 cm
        deep, 50-92 cm high, its front 10-16 cm high; a round, square or slim bar handle of the home's finish
        (10-24 cm long, 3.2-5 cm off the front); 0-3 fronts below it and 0-2 units beside it."""
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.1), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.height = rng.uniform(0.5, 0.92)
        self.w, self.d = rng.uniform(0.2, 0.34), rng.uniform(0.19, 0.28)  # half width, half depth
        self.front_half = rng.uniform(0.05, 0.08)
        self.handle_drop = 0.025 + self.front_half  # the front's top 2.5 cm under the cabinet's top
        self.handle = {"shape": str(rng.choice(["round", "square", "slim"])),
                       "half_length": rng.uniform(0.05, min(0.12, self.w - 0.06)),
                       "radius": rng.uniform(0.006, 0.011)}  # fmt: skip
        self.standoff = rng.uniform(0.032, 0.05)
        if self.handle["shape"] == "slim":
            self.handle["radius"] = rng.uniform(0.005, 0.007)
        self.body_rgb = home.cabinet_rgb
        self.front_rgb = home.cabinet_rgb if rng.random() < 0.7 else rng.uniform(0.2, 0.9, 3)
        self.handle_rgb = home.handle_rgb
        self.lower_fronts = int(rng.integers(0, 4))
        self.units = neighbours(rng, self.w)
        self.initial_open = 0.0

    @property
    def _handle_local(self) -> np.ndarray:
        return np.array([0.0, -self.standoff, self.height - self.handle_drop])

    def add_fixture(self, parts: MJCFParts) -> None:
        if self.home is not None:
            return self._add_home_fixture(parts)
        w, d, h = 0.25, 0.22, self.height  # half width, half depth, height
        hz = self._handle_local[2]  # the drawer body sits at its handle's height
        parts.assets += [
            f'    <material name="cabinet_mat" rgba="{rgba(self.body_rgb)}"/>',
            f'    <material name="drawer_mat" rgba="{rgba(self.front_rgb)}"/>',
            f'    <material name="handle_mat" rgba="{rgba(self.handle_rgb)}" specular="0.6"/>',
        ]
        parts.worldbody.append(f"""    <body name="cabinet" {self.fixture_placement()}>
{cabinet_shell(w, d, h, bottom=h - 0.19)}
      <body name="drawer" pos="0 0 {hz}">
        <joint name="drawer_slide" type="slide" axis="0 -1 0" range="0 0.35" damping="8" frictionloss="1.5"/>
        <geom name="drawer_front" type="box" pos="0 0.01 0" size="{w - 0.025} 0.01 0.065" material="drawer_mat"/>
        <geom type="box" pos="0 {d} -0.07" size="{w - 0.03} {d - 0.02} 0.005" material="drawer_mat" mass="0.5"/>
        <geom type="box" pos="{-w + 0.035} {d} -0.02" size="0.005 {d - 0.02} 0.05" material="drawer_mat"/>
        <geom type="box" pos="{w - 0.035} {d} -0.02" size="0.005 {d - 0.02} 0.05" material="drawer_mat"/>
        <geom type="box" pos="0 {2 * d - 0.03} -0.02" size="{w - 0.03} 0.005 0.05" material="drawer_mat"/>
        <geom name="handle" type="capsule" fromto="-0.07 -0.045 0 0.07 -0.045 0" size="0.009" material="handle_mat" friction="1.5"/>
        <geom type="cylinder" fromto="-0.06 -0.045 0 -0.06 0 0" size="0.006" material="handle_mat"/>
        <geom type="cylinder" fromto="0.06 -0.045 0 0.06 0 0" size="0.006" material="handle_mat"/>
      </body>
    </body>""")

    def _add_home_fixture(self, parts: MJCFParts) -> None:
        w, d, h, fh = self.w, self.d, self.height, self.front_half
        hz = self._handle_local[2]
        s, spec = self.standoff, self.home.cabinet_specular
        parts.assets += [
            f'    <material name="cabinet_mat" rgba="{rgba(self.body_rgb)}" specular="{spec:.3f}"/>',
            f'    <material name="drawer_mat" rgba="{rgba(self.front_rgb)}" specular="{spec:.3f}"/>',
            f'    <material name="handle_mat" rgba="{rgba(self.handle_rgb)}" specular="{self.home.handle_specular:.2f}"/>',
        ]  # fmt: skip
        bottom = hz - fh - 0.035  # the solid block under the drawer
        lower = []
        pitch = (bottom - 0.06) / max(1, self.lower_fronts)
        for k in range(self.lower_fronts if pitch > 0.1 else 0):  # the chest's other drawers, shut
            zc = bottom - (k + 0.5) * pitch
            lower.append(
                f'      <geom type="box" pos="0 -0.009 {zc:.4f}" size="{w - 0.025:.4f} 0.009 {pitch / 2 - 0.008:.4f}" material="drawer_mat"/>'
            )
            lower += ["      " + g for g in handle_geoms(self.handle, np.array([0.0, -0.018, zc]), s - 0.018, "x")]
        slide = min(0.35, 2 * d - 0.04)
        parts.worldbody.append(f"""    <body name="cabinet" {self.fixture_placement()}>
{cabinet_shell(round(w, 4), round(d, 4), round(h, 4), bottom=round(bottom, 4))}
{chr(10).join(lower)}
{add_units(self.units, w, d, h, self.handle, s)}
      <body name="drawer" pos="0 0 {hz:.4f}">
        <joint name="drawer_slide" type="slide" axis="0 -1 0" range="0 {slide:.3f}" damping="8" frictionloss="1.5"/>
        <geom name="drawer_front" type="box" pos="0 0.01 0" size="{w - 0.025:.4f} 0.01 {fh:.4f}" material="drawer_mat"/>
        <geom type="box" pos="0 {d:.4f} {-fh - 0.005:.4f}" size="{w - 0.03:.4f} {d - 0.02:.4f} 0.005" material="drawer_mat" mass="0.5"/>
        <geom type="box" pos="{-w + 0.035:.4f} {d:.4f} -0.02" size="0.005 {d - 0.02:.4f} {min(0.05, fh - 0.015):.4f}" material="drawer_mat"/>
        <geom type="box" pos="{w - 0.035:.4f} {d:.4f} -0.02" size="0.005 {d - 0.02:.4f} {min(0.05, fh - 0.015):.4f}" material="drawer_mat"/>
        <geom type="box" pos="0 {2 * d - 0.03:.4f} -0.02" size="{w - 0.03:.4f} 0.005 {min(0.05, fh - 0.015):.4f}" material="drawer_mat"/>
{chr(10).join("        " + g for g in handle_geoms(self.handle, np.array([0.0, -s, 0.0]), s, "x", name="handle"))}
      </body>
    </body>""")  # fmt: skip

    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        if self.home is None:
            return np.array([0.0, 0.22]), np.array([0.25, 0.22])
        left = self.w + sum(u["w"] * 2 for u in self.units if u["side"] < 0)
        right = self.w + sum(u["w"] * 2 for u in self.units if u["side"] > 0)
        return np.array([(right - left) / 2, self.d]), np.array([(left + right) / 2, self.d])

    def grasp_pose(self) -> np.ndarray:
        return facing_pose(self.to_world(self._handle_local - [0.0, self.initial_open, 0.0]), self.inward())

    def surfaces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        if self.home is not None:
            return [(np.array([0.0, self.d, self.height]), np.array([self.w - 0.01, self.d - 0.01])),
                    *unit_tops(self.units, self.w, self.d, self.height)]  # fmt: skip
        return [(np.array([0.0, 0.22, self.height]), np.array([0.24, 0.21]))]  # the cabinet's top

    def expert(self, start: np.ndarray, rng: np.random.Generator) -> list[Segment]:
        g = jitter(self.grasp_pose(), rng, 0.003)
        z = g[:3, 2]
        speed = rng.uniform(0.9, 1.1)
        return [
            Segment(jitter(offset(g, -0.10 * z), rng), 1.0, 1.2 * speed),
            Segment(g, 1.0, 0.6 * speed),
            Segment(g, 0.0, 0.4),
            Segment(offset(g, -0.20 * z), 0.0, 1.3 * speed),
            Segment(offset(g, -0.20 * z), 1.0, 0.3),
            Segment(offset(g, -0.26 * z), 1.0, 0.4),
        ]

    def opening(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        return float(data.qpos[model.joint("drawer_slide").qposadr[0]])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.opening(model, data) >= OPEN_SUCCESS


CLOSED_SUCCESS = 0.03  # metres still open at most


class DrawerClose(DrawerOpen):
    name = "drawer_close"
    description = "push an open drawer shut (<= 3 cm left open)"
    start_distance = 0.25  # + the push (<= 0.19 m) within the arm's reach from the evaluation starts
    home_family = "drawer_open"

    def sample(self, rng: np.random.Generator) -> None:
        super().sample(rng)
        self.initial_open = rng.uniform(0.14, 0.18)

    def sample_home(self, rng: np.random.Generator, home) -> None:
        super().sample_home(rng, home)  # first: the home's drawer is drawer_open's
        self.initial_open = rng.uniform(0.14, 0.18)

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        data.qpos[model.joint("drawer_slide").qposadr[0]] = self.initial_open

    def expert(self, start: np.ndarray, rng: np.random.Generator) -> list[Segment]:
        # Closed fingers push the drawer front just below the handle, then back off.
        g = jitter(offset(self.grasp_pose(), [0.0, 0.0, -0.035]), rng, 0.003)
        z = g[:3, 2]
        push = self.initial_open + 0.01
        speed = rng.uniform(0.9, 1.1)
        return [
            Segment(jitter(offset(g, -0.10 * z), rng), 0.0, 1.2 * speed),
            Segment(offset(g, 0.01 * z), 0.0, 0.6 * speed),
            Segment(offset(g, (0.01 + push) * z), 0.0, 1.3 * speed),
            Segment(offset(g, (push - 0.08) * z), 0.0, 0.6),
        ]

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.opening(model, data) <= CLOSED_SUCCESS
