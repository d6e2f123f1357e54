"""Pick and place: pick a block off a table and put it into a bin beside it (success: the block
rests inside the bin and the gripper has let go)."""

from __future__ import annotations

import mujoco
import numpy as np

from ..scene import MJCFParts, rgba, vec
from .base import Segment, Task, facing_pose, jitter, offset

BLOCK_HALF = np.array([0.02, 0.02, 0.04])  # a 4 x 4 x 8 cm block
BIN_INNER, BIN_WALL, BIN_HEIGHT = 0.065, 0.005, 0.06
PLACE_DESCENT = 0.06  # from the carrying height (block bottom 11 cm over the table) to letting go
RELEASE_DESCENT = 0.015  # the last part of it, with the fingers opening


class PickPlace(Task):
    name = "pick_place"
    description = "put a block from the table into a bin"

    def sample(self, rng: np.random.Generator) -> None:
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.85, 1.0), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.table_height = rng.uniform(0.45, 0.7)
        self.block_local = np.array([rng.uniform(-0.14, -0.08), rng.uniform(0.10, 0.14), 0.0])
        self.bin_local = np.array([rng.uniform(0.10, 0.16), rng.uniform(0.12, 0.16), 0.0])
        self.table_rgb, self.block_rgb, self.bin_rgb = (rng.uniform(0.15, 0.95, 3) for _ in range(3))
        self.top_half = (0.4, 0.2)

    TABLE_WOODS = {"oak": (0.62, 0.46, 0.3), "walnut": (0.36, 0.24, 0.15), "white": (0.9, 0.9, 0.88),
                   "black": (0.15, 0.15, 0.16), "pine": (0.8, 0.66, 0.45), "grey": (0.55, 0.55, 0.56)}  # fmt: skip

    def sample_home(self, rng: np.random.Generator, home) -> None:
        """A table in a home: 68-100 cm wide, 40-60 cm deep, 45-72 cm high, on four legs, a pedestal or a trestle,
        of oak, walnut, white, black, pine or grey; the block and the bin of any colour, 0-2 chairs beside it."""
        self.origin = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.85, 1.0), 0.0])
        self.yaw = rng.uniform(-0.25, 0.25)
        self.table_height = rng.uniform(0.45, 0.72)
        self.block_local = np.array([rng.uniform(-0.14, -0.08), rng.uniform(0.10, 0.14), 0.0])
        self.bin_local = np.array([rng.uniform(0.10, 0.16), rng.uniform(0.12, 0.16), 0.0])
        wood = list(self.TABLE_WOODS)[int(rng.integers(len(self.TABLE_WOODS)))]
        self.table_rgb = np.clip(np.asarray(self.TABLE_WOODS[wood]) + rng.uniform(-0.04, 0.04, 3), 0, 1)
        self.block_rgb, self.bin_rgb = rng.uniform(0.1, 0.95, 3), rng.uniform(0.1, 0.95, 3)
        self.top_half = (rng.uniform(0.34, 0.5), rng.uniform(0.2, 0.3))
        self.legs = str(rng.choice(["four legs", "pedestal", "trestle"]))
        self.chairs = [side for side in (-1, 1) if rng.random() < 0.4]

    def _table_geoms(self) -> str:
        h, (tx, ty) = self.table_height, self.top_half
        if self.home is None:
            return f"""      <geom name="table_top" type="box" pos="0 0.2 {h - 0.015}" size="0.4 0.2 0.015" material="table_mat"/>
      <geom type="box" pos="0 0.2 {(h - 0.03) / 2}" size="0.35 0.15 {(h - 0.03) / 2}" material="table_mat"/>"""
        geoms = [
            f'<geom name="table_top" type="box" pos="0 {ty:.4f} {h - 0.015:.4f}" size="{tx:.4f} {ty:.4f} 0.015" material="table_mat"/>'
        ]
        leg = (h - 0.03) / 2
        if self.legs == "four legs":
            geoms += [f'<geom type="box" pos="{sx * (tx - 0.05):.4f} {ty + sy * (ty - 0.05):.4f} {leg:.4f}" size="0.022 0.022 {leg:.4f}" material="table_mat"/>'
                      for sx in (-1, 1) for sy in (-1, 1)]  # fmt: skip
        elif self.legs == "pedestal":
            geoms += [f'<geom type="cylinder" pos="0 {ty:.4f} {leg:.4f}" size="0.05 {leg:.4f}" material="table_mat"/>',
                      f'<geom type="box" pos="0 {ty:.4f} 0.015" size="{0.6 * tx:.4f} {0.7 * ty:.4f} 0.015" material="table_mat"/>']  # fmt: skip
        else:
            geoms += [f'<geom type="box" pos="{sx * (tx - 0.08):.4f} {ty:.4f} {leg:.4f}" size="0.025 {ty - 0.04:.4f} {leg:.4f}" material="table_mat"/>'
                      for sx in (-1, 1)]  # fmt: skip
            geoms.append(
                f'<geom type="box" pos="0 {ty:.4f} 0.12" size="{tx - 0.1:.4f} 0.02 0.02" material="table_mat"/>'
            )
        return "\n".join("      " + g for g in geoms)

    def _chairs(self) -> list[str]:
        """Chairs at the table's ends, turned toward it (outside the footprint the room keeps clear)."""
        out = []
        for k, side in enumerate(getattr(self, "chairs", [])):
            at = self.to_world([side * (self.top_half[0] + 0.3), self.top_half[1], 0.0])
            yaw = self.yaw + (np.pi / 2 if side > 0 else -np.pi / 2)
            out.append(f"""    <body name="chair_{k}" pos="{vec(at)}" quat="{np.cos(yaw / 2):.6f} 0 0 {np.sin(yaw / 2):.6f}">
      <geom type="box" pos="0 0 0.44" size="0.2 0.2 0.02" material="table_mat"/>
      <geom type="box" pos="0 0.19 0.7" size="0.2 0.015 0.26" material="table_mat"/>
      <geom type="box" pos="0 0 0.21" size="0.03 0.03 0.21" material="table_mat"/>
    </body>""")
        return out

    def footprint(self) -> tuple[np.ndarray, np.ndarray]:
        tx, ty = self.top_half
        reach = tx + (0.52 if getattr(self, "chairs", []) else 0.0)
        return np.array([0.0, ty]), np.array([reach, ty])

    def add_fixture(self, parts: MJCFParts) -> None:
        h = self.table_height
        block = self.to_world(self.block_local + [0.0, 0.0, h + BLOCK_HALF[2] + 0.001])
        bx, by = self.bin_local[:2]
        wall = BIN_INNER + BIN_WALL
        parts.assets += [
            f'    <material name="table_mat" rgba="{rgba(self.table_rgb)}"/>',
            f'    <material name="block_mat" rgba="{rgba(self.block_rgb)}"/>',
            f'    <material name="bin_mat" rgba="{rgba(self.bin_rgb)}"/>',
        ]
        parts.worldbody.append(f"""    <body name="table" {self.fixture_placement()}>
{self._table_geoms()}
      <body name="bin" pos="{bx} {by} {h}">
        <geom name="bin_floor" type="box" pos="0 0 0.0025" size="{wall} {wall} 0.0025" material="bin_mat"/>
        <geom type="box" pos="0 {wall - BIN_WALL / 2:.4f} {BIN_HEIGHT / 2}" size="{wall} {BIN_WALL / 2} {BIN_HEIGHT / 2}" material="bin_mat"/>
        <geom type="box" pos="0 {-wall + BIN_WALL / 2:.4f} {BIN_HEIGHT / 2}" size="{wall} {BIN_WALL / 2} {BIN_HEIGHT / 2}" material="bin_mat"/>
        <geom type="box" pos="{wall - BIN_WALL / 2:.4f} 0 {BIN_HEIGHT / 2}" size="{BIN_WALL / 2} {wall} {BIN_HEIGHT / 2}" material="bin_mat"/>
        <geom type="box" pos="{-wall + BIN_WALL / 2:.4f} 0 {BIN_HEIGHT / 2}" size="{BIN_WALL / 2} {wall} {BIN_HEIGHT / 2}" material="bin_mat"/>
      </body>
    </body>
    <body name="block" pos="{vec(block)}" quat="{np.cos(self.yaw / 2):.6f} 0 0 {np.sin(self.yaw / 2):.6f}">
      <freejoint name="block_free"/>
      <geom name="block" type="box" size="{vec(BLOCK_HALF)}" material="block_mat" mass="0.1" friction="1.2"/>
    </body>""")
        parts.worldbody += self._chairs()

    fixture_bodies = ("table", "block")

    def surfaces(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The back of the table, behind the block and the bin (the robot's way to both stays clear)."""
        if self.home is not None:
            tx, ty = self.top_half
            return [
                (np.array([0.0, (0.29 + 2 * ty) / 2, self.table_height]), np.array([tx - 0.02, (2 * ty - 0.29) / 2]))
            ]
        return [(np.array([0.0, 0.34, self.table_height]), np.array([0.38, 0.05]))]

    def grasp_pose(self) -> np.ndarray:
        """Fingers closing sideways around the block, a little above its middle."""
        centre = self.block_local + [0.0, 0.0, self.table_height + BLOCK_HALF[2] + 0.01]
        return facing_pose(self.to_world(centre), self.inward(), roll=np.pi / 2)

    def expert(self, start: np.ndarray, rng: np.random.Generator) -> list[Segment]:
        """Grasp, lift over the bin's wall, carry, lower the block into the bin and let go. The fingers open
        during the last ``RELEASE_DESCENT`` of the way down, not standing still at the bottom: standing
        still, frames that look alike would be labelled both closed and open, and a policy hovers there
        with the opening halfway. Lowered until the fingers nearly touch the wall's top, the block drops
        ~2 cm."""
        g = jitter(self.grasp_pose(), rng, 0.003)
        z = g[:3, 2]
        up = np.array([0.0, 0.0, 1.0])
        lift = BIN_HEIGHT + 0.05
        over_bin = offset(g, self.fixture_rotation() @ (self.bin_local - self.block_local) + lift * up)
        place = offset(over_bin, -PLACE_DESCENT * up)
        speed = rng.uniform(0.9, 1.1)
        return [
            Segment(jitter(offset(g, -0.10 * z), rng), 1.0, 1.2 * speed),
            Segment(g, 1.0, 0.6 * speed),
            Segment(g, 0.0, 0.4),
            Segment(offset(g, lift * up), 0.0, 0.7 * speed),
            Segment(jitter(over_bin, rng, 0.002), 0.0, 0.9 * speed),
            Segment(offset(place, RELEASE_DESCENT * up), 0.0, 0.5 * speed),
            Segment(place, 1.0, 0.4),
            Segment(offset(place, -0.10 * z + 0.08 * up), 1.0, 0.7),
        ]

    def block_in_bin(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        block = data.xpos[model.body("block").id]
        bin_pos = data.xpos[model.body("bin").id]
        local = self.fixture_rotation().T @ (block - bin_pos)
        inside = np.all(np.abs(local[:2]) < BIN_INNER - 0.01)
        return bool(inside and local[2] < BIN_HEIGHT)

    def released(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Nothing but the bin, the table and the room touches the block (not the Stick, not the robot)."""
        block = model.body("block").id
        support = {0, model.body("bin").id, model.body("table").id}  # 0: the world body (floor, walls)
        for c in data.contact[: data.ncon]:
            a, b = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
            if block in (a, b) and (b if a == block else a) not in support:
                return False
        return True

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.block_in_bin(model, data) and self.released(model, data)
