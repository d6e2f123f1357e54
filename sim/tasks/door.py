"""Cabinet door opening: swing a hinged door open by its vertical handle (success: >= 35 deg)."""

from __future__ import annotations

import mujoco
import numpy as np

from stick_data import pose

from ..fixture_parts import add_units, handle_geoms, neighbours, unit_tops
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
        self.depth_half = 0.22
        self.handle_inset, self.standoff, self.handle_height = 0.05, 0.045, 0.55  # from the free edge; of the height
        # The hinge is on the fixture's +x edge, so opening turns the wrist to positive yaw, where the dex
        # wrist has room (the original's yaw limits are -0.4..1.7 rad: the other way stops at 23 degrees).

    def sample_home(self, rng: np.random.Generator, home) -> None:
        """A door in a home: a cabinet of its home's finish 55-95 cm high with a door 32-48 cm wide (hinged on
        the right), 38-56 cm deep; a round, square or slim vertical bar handle of the home's finish (10-20 cm
        long, 4.2-5.2 cm off the door, 4-7 cm from its free edge, at 45-62 % of the height); 0-2 units beside it."""
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.1), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.height = rng.uniform(0.55, 0.95)
        self.width = rng.uniform(0.32, 0.48)
        self.depth_half = rng.uniform(0.19, 0.28)
        self.handle = {"shape": str(rng.choice(["round", "square", "slim"])), "half_length": rng.uniform(0.05, 0.1),
                       "radius": rng.uniform(0.006, 0.011)}  # fmt: skip
        if self.handle["shape"] == "slim":
            self.handle["radius"] = rng.uniform(0.005, 0.007)
        self.handle_inset, self.standoff = rng.uniform(0.04, 0.07), rng.uniform(0.042, 0.052)
        self.handle_height = rng.uniform(0.45, 0.62)
        self.body_rgb = home.cabinet_rgb
        self.door_rgb = home.cabinet_rgb if rng.random() < 0.7 else rng.uniform(0.2, 0.9, 3)
        self.handle_rgb = home.handle_rgb
        self.units = neighbours(rng, self.width / 2 + 0.01)

    @property
    def _hinge_local(self) -> np.ndarray:
        return np.array([self.width / 2, 0.0, 0.0])

    @property
    def _handle_local(self) -> np.ndarray:
        return np.array([-(self.width / 2 - self.handle_inset), -self.standoff, self.height * self.handle_height])

    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        w, d = self.width / 2 + 0.01, self.depth_half
        if self.home is None:
            return np.array([0.0, d]), np.array([w, d])
        left = w + sum(u["w"] * 2 for u in self.units if u["side"] < 0)
        right = w + sum(u["w"] * 2 for u in self.units if u["side"] > 0)
        return np.array([(right - left) / 2, d]), np.array([(left + right) / 2, d])

    def _add_home_fixture(self, parts: MJCFParts) -> None:
        w, d, h = self.width / 2 + 0.01, self.depth_half, self.height
        hx, hy, hz = self._handle_local
        spec = self.home.cabinet_specular
        parts.assets += [
            f'    <material name="cabinet_mat" rgba="{rgba(self.body_rgb)}" specular="{spec:.3f}"/>',
            f'    <material name="door_mat" rgba="{rgba(self.door_rgb)}" specular="{spec:.3f}"/>',
            f'    <material name="handle_mat" rgba="{rgba(self.handle_rgb)}" specular="{self.home.handle_specular:.2f}"/>',
        ]  # fmt: skip
        bar = np.array([hx - self._hinge_local[0], hy, hz])
        handle = handle_geoms(self.handle, bar, -0.02 - hy, "z", name="handle")
        parts.worldbody.append(f"""    <body name="cabinet" {self.fixture_placement()}>
{cabinet_shell(round(w, 4), round(d, 4), round(h, 4), bottom=0.06)}
{add_units(self.units, w, d, h, self.handle, self.standoff, front_mat="door_mat")}
      <body name="door" pos="{vec(self._hinge_local)}">
        <joint name="door_hinge" type="hinge" axis="0 0 1" range="0 1.7" damping="2" frictionloss="0.3"/>
        <geom name="door_panel" type="box" density="300" pos="{-self.width / 2:.4f} -0.011 {h / 2 + 0.01:.4f}" size="{self.width / 2 - 0.003:.4f} 0.01 {h / 2 - 0.035:.4f}" material="door_mat"/>
{chr(10).join("        " + g for g in handle)}
      </body>
    </body>""")  # fmt: skip

    def add_fixture(self, parts: MJCFParts) -> None:
        if self.home is not None:
            return self._add_home_fixture(parts)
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
        if self.home is not None:
            d = self.depth_half
            return [(np.array([0.0, d, self.height]), np.array([self.width / 2, d - 0.01])),
                    *unit_tops(self.units, self.width / 2 + 0.01, d, self.height)]  # fmt: skip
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
