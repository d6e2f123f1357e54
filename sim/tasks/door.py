"""Cabinet door opening: swing a hinged door open by its vertical handle (success: >= 35 deg)."""

from __future__ import annotations

import mujoco
import numpy as np

from stick_data import pose

from ..scene import MJCFParts, cabinet_shell, rgba, vec
from .base import Segment, Task, facing_pose, jitter, offset

OPEN_SUCCESS = np.deg2rad(35.0)
EXPERT_ANGLE = np.deg2rad(60.0)


class DoorOpen(Task):
    name = "door_open"
    description = "swing a hinged cabinet door open by its handle (>= 35 degrees)"

    def sample(self, rng: np.random.Generator) -> None:
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.1), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.height = rng.uniform(0.6, 0.85)
        self.body_rgb, self.door_rgb = rng.uniform(0.2, 0.9, 3), rng.uniform(0.2, 0.9, 3)
        self.handle_rgb = rng.uniform(0.05, 0.35, 3)
        self.width = 0.40  # door width
        # The hinge is on the fixture's +x edge, so opening turns the wrist to positive yaw, where the dex
        # wrist has room (the original's yaw limits are -0.4..1.7 rad: the other way stops at 23 degrees).

    @property
    def _hinge_local(self) -> np.ndarray:
        return np.array([self.width / 2, 0.0, 0.0])

    @property
    def _handle_local(self) -> np.ndarray:
        return np.array([-(self.width / 2 - 0.05), -0.045, self.height * 0.55])

    def add_fixture(self, parts: MJCFParts) -> None:
        w, d, h = self.width / 2 + 0.01, 0.22, self.height
        hx, hy, hz = self._handle_local
        parts.assets += [
            f'    <material name="cabinet_mat" rgba="{rgba(self.body_rgb)}"/>',
            f'    <material name="door_mat" rgba="{rgba(self.door_rgb)}"/>',
            f'    <material name="handle_mat" rgba="{rgba(self.handle_rgb)}" specular="0.6"/>',
        ]
        parts.worldbody.append(f"""    <body name="cabinet" {self.fixture_placement()}>
{cabinet_shell(w, d, h, bottom=0.06)}
      <body name="door" pos="{vec(self._hinge_local)}">
        <joint name="door_hinge" type="hinge" axis="0 0 1" range="0 1.7" damping="2" frictionloss="0.3"/>
        <geom name="door_panel" type="box" density="300" pos="{-self.width / 2} -0.011 {h / 2 + 0.01}" size="{self.width / 2 - 0.003} 0.01 {h / 2 - 0.035}" material="door_mat"/>
        <geom name="handle" type="capsule" fromto="{hx - self._hinge_local[0]} {hy} {hz - 0.07} {hx - self._hinge_local[0]} {hy} {hz + 0.07}" size="0.009" material="handle_mat" friction="1.5"/>
        <geom type="cylinder" fromto="{hx - self._hinge_local[0]} {hy} {hz - 0.06} {hx - self._hinge_local[0]} -0.02 {hz - 0.06}" size="0.006" material="handle_mat"/>
        <geom type="cylinder" fromto="{hx - self._hinge_local[0]} {hy} {hz + 0.06} {hx - self._hinge_local[0]} -0.02 {hz + 0.06}" size="0.006" material="handle_mat"/>
      </body>
    </body>""")

    def _grasp_at(self, angle: float) -> np.ndarray:
        """W pose holding the handle with the door opened by ``angle``."""
        swing = pose.rotvec_to_matrix(np.array([0.0, 0.0, angle]))
        handle = self._hinge_local + swing @ (self._handle_local - self._hinge_local)
        inward = self.fixture_rotation() @ swing @ np.array([0.0, 1.0, 0.0])
        return facing_pose(self.to_world(handle), inward, roll=np.pi / 2)

    def grasp_pose(self) -> np.ndarray:
        return self._grasp_at(0.0)

    def surfaces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(np.array([0.0, 0.22, self.height]), np.array([self.width / 2, 0.21]))]  # the cabinet's top

    def expert(self, start: np.ndarray, rng: np.random.Generator) -> list[Segment]:
        g = jitter(self.grasp_pose(), rng, 0.003)
        z = g[:3, 2]
        speed = rng.uniform(0.9, 1.1)
        plan = [
            Segment(jitter(offset(g, -0.10 * z), rng), 1.0, 1.2 * speed),
            Segment(g, 1.0, 0.6 * speed),
            Segment(g, 0.0, 0.4),
        ]
        steps = 16
        for k in range(1, steps + 1):  # follow the handle's arc, turning with the door
            plan.append(Segment(self._grasp_at(EXPERT_ANGLE * k / steps), 0.0, 2.0 * speed / steps))
        end = self._grasp_at(EXPERT_ANGLE)
        plan += [Segment(end, 1.0, 0.3), Segment(offset(end, -0.08 * end[:3, 2]), 1.0, 0.5)]
        return plan

    def opening(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        return float(data.qpos[model.joint("door_hinge").qposadr[0]])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.opening(model, data) >= OPEN_SUCCESS
