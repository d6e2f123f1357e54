"""Light switch: press the top of a rocker switch to turn it on (success: the rocker flipped)."""

from __future__ import annotations

import mujoco
import numpy as np

from ..scene import MJCFParts, rgba
from .base import Segment, Task, facing_pose, jitter, offset

OFF, ON = 0.25, -0.25  # rocker angles (radians); positive: the top half sticks out
ON_SUCCESS = -0.15
HINGE_Y = -0.022  # rocker hinge in front of the wall panel's face (y = 0)
PAD_HALF = 0.02  # half thickness of the fingertip pads along the pointing direction (the SG3 pads are 4 cm discs)
# How far the pads aim past the rocker's "on" face. A policy's press falls a few mm short of its demos' (at
# 6 mm, 2 of 10 robot episodes stopped 1-3 mm short of flipping it), so a person presses firmly through.
PRESS_PAST = 0.012
# The rocker's stops are stiff: at the default softness a firm press pushed it ~0.15 rad through its "on"
# stop, and released it sprang back to -0.09 rad, between off and on.
STOP_SOLREF = "0.004 1"


class SwitchPress(Task):
    name = "switch_press"
    description = "press a rocker light switch on"

    def sample(self, rng: np.random.Generator) -> None:
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.1), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.height = rng.uniform(0.85, 1.05)  # the Stretch lift reaches the wrist to ~1.2 m
        self.panel_rgb, self.plate_rgb = rng.uniform(0.3, 0.9, 3), rng.uniform(0.6, 1.0, 3)
        self.rocker_rgb = rng.uniform(0.4, 1.0, 3)

    PLATES = {"white": (0.95, 0.95, 0.93), "ivory": (0.93, 0.9, 0.8), "black": (0.1, 0.1, 0.1),
              "steel": (0.72, 0.72, 0.74), "brass": (0.72, 0.58, 0.3)}  # fmt: skip

    def sample_home(self, rng: np.random.Generator, home) -> None:
        """A switch in a home: on a stretch of wall in the home's paint (50-90 cm wide, 1.2-1.6 m high) or on a
        panel of its own colour, 85-106 cm up; a plate 7.6-10 x 11-14 cm in white, ivory, black, steel or brass,
        its rocker 3.6-4.8 cm wide in the plate's colour or another; a socket under it in half the homes."""
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.9, 1.1), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.height = rng.uniform(0.85, 1.06)
        self.panel_half = rng.uniform(0.25, 0.45)
        self.panel_height = rng.uniform(1.2, 1.6)
        self.panel_rgb = home.wall_rgb if rng.random() < 0.6 else rng.uniform(0.3, 0.9, 3)
        plate = list(self.PLATES)[int(rng.integers(len(self.PLATES)))]
        self.plate_rgb = np.asarray(self.PLATES[plate])
        self.rocker_rgb = self.plate_rgb if rng.random() < 0.6 else rng.uniform(0.1, 1.0, 3)
        self.rocker_half = rng.uniform(0.018, 0.024)
        self.plate_half = (self.rocker_half + rng.uniform(0.02, 0.026), rng.uniform(0.055, 0.07))
        self.socket = bool(rng.random() < 0.5)

    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.0, 0.05]), np.array([getattr(self, "panel_half", 0.25), 0.05])

    def _add_home_fixture(self, parts: MJCFParts) -> None:
        h, ph, pw = self.height, self.panel_height, self.panel_half
        parts.assets += [
            f'    <material name="panel_mat" rgba="{rgba(self.panel_rgb)}"/>',
            f'    <material name="plate_mat" rgba="{rgba(self.plate_rgb)}" specular="0.5"/>',
            f'    <material name="rocker_mat" rgba="{rgba(self.rocker_rgb)}" specular="0.4"/>',
        ]
        socket = ""
        if self.socket:
            z = h - 0.25
            socket = "\n".join([
                f'      <geom type="box" pos="0 -0.003 {z:.4f}" size="0.045 0.003 0.045" material="plate_mat"/>',
                f'      <geom type="cylinder" pos="-0.01 -0.006 {z:.4f}" quat="0.7071 0.7071 0 0" size="0.004 0.001" rgba="0.05 0.05 0.05 1"/>',
                f'      <geom type="cylinder" pos="0.01 -0.006 {z:.4f}" quat="0.7071 0.7071 0 0" size="0.004 0.001" rgba="0.05 0.05 0.05 1"/>',
            ])  # fmt: skip
        px, pz = self.plate_half
        parts.worldbody.append(f"""    <body name="switch_panel" {self.fixture_placement()}>
      <geom type="box" pos="0 0.05 {ph / 2:.4f}" size="{pw:.4f} 0.05 {ph / 2:.4f}" material="panel_mat"/>
      <geom name="switch_plate" type="box" pos="0 -0.003 {h:.4f}" size="{px:.4f} 0.003 {pz:.4f}" material="plate_mat"/>
{socket}
      <body name="rocker" pos="0 {HINGE_Y} {h:.4f}">
        <joint name="rocker_hinge" type="hinge" axis="1 0 0" range="{ON} {OFF}" solreflimit="{STOP_SOLREF}" frictionloss="0.08" damping="0.05" armature="0.001" margin="0.01"/>
        <geom name="rocker" type="box" size="{self.rocker_half:.4f} 0.006 0.032" material="rocker_mat" friction="1.0"/>
      </body>
    </body>""")  # fmt: skip

    def add_fixture(self, parts: MJCFParts) -> None:
        if self.home is not None:
            return self._add_home_fixture(parts)
        h = self.height
        parts.assets += [
            f'    <material name="panel_mat" rgba="{rgba(self.panel_rgb)}"/>',
            f'    <material name="plate_mat" rgba="{rgba(self.plate_rgb)}"/>',
            f'    <material name="rocker_mat" rgba="{rgba(self.rocker_rgb)}"/>',
        ]
        parts.worldbody.append(f"""    <body name="switch_panel" {self.fixture_placement()}>
      <geom type="box" pos="0 0.05 0.65" size="0.25 0.05 0.65" material="panel_mat"/>
      <geom name="switch_plate" type="box" pos="0 -0.003 {h}" size="0.045 0.003 0.065" material="plate_mat"/>
      <body name="rocker" pos="0 {HINGE_Y} {h}">
        <joint name="rocker_hinge" type="hinge" axis="1 0 0" range="{ON} {OFF}" solreflimit="{STOP_SOLREF}" frictionloss="0.08" damping="0.05" armature="0.001" margin="0.01"/>
        <geom name="rocker" type="box" size="0.022 0.006 0.032" material="rocker_mat" friction="1.0"/>
      </body>
    </body>""")

    fixture_bodies = ("switch_panel",)

    def surfaces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        if self.home is not None:
            return [(np.array([0.0, 0.05, self.panel_height]), np.array([self.panel_half - 0.01, 0.05]))]
        return [(np.array([0.0, 0.05, 1.3]), np.array([0.24, 0.05]))]  # the top of the wall panel

    def initialize(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        data.qpos[model.joint("rocker_hinge").qposadr[0]] = OFF

    def grasp_pose(self) -> np.ndarray:
        """Closed fingertips on the rocker's upper half, ``PRESS_PAST`` beyond where its face ends up when on."""
        front_on = HINGE_Y - 0.006 * np.cos(ON) - 0.02 * np.sin(ON)
        target = np.array([0.0, front_on - PAD_HALF + PRESS_PAST, self.height + 0.02])
        return facing_pose(self.to_world(target), self.inward())

    def expert(self, start: np.ndarray, rng: np.random.Generator) -> list[Segment]:
        g = jitter(self.grasp_pose(), rng, 0.002)
        z = g[:3, 2]
        speed = rng.uniform(0.9, 1.1)
        return [
            Segment(start, 0.0, 0.4),  # close the fingers into a pointer
            Segment(jitter(offset(g, -0.08 * z), rng), 0.0, 1.2 * speed),
            Segment(g, 0.0, 0.7 * speed),
            Segment(g, 0.0, 0.2),
            Segment(offset(g, -0.10 * z), 0.0, 0.7 * speed),
        ]

    def angle(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        return float(data.qpos[model.joint("rocker_hinge").qposadr[0]])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.angle(model, data) <= ON_SUCCESS
