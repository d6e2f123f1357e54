"""Drawer opening: pull a sliding drawer out by its bar handle (success: opened >= 10 cm)."""

from __future__ import annotations

import mujoco
import numpy as np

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

    @property
    def _handle_local(self) -> np.ndarray:
        return np.array([0.0, -0.045, self.height - 0.09])

    def add_fixture(self, parts: MJCFParts) -> None:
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

    def grasp_pose(self) -> np.ndarray:
        return facing_pose(self.to_world(self._handle_local - [0.0, self.initial_open, 0.0]), self.inward())

    def surfaces(self) -> list[tuple[np.ndarray, np.ndarray]]:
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

    def sample(self, rng: np.random.Generator) -> None:
        super().sample(rng)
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
