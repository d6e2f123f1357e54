"""The home around a task's fixture: a room with floor, walls, furniture and lights, randomized.

Scenes are MJCF text assembled from parts: the room (here), the fixture (``sim.tasks``) and the
agent (the simulated Stick or the Stretch). Physics settings follow what held a grasp in the
feasibility run: elliptic friction cones, ``impratio`` 10, a 1/600 s step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

TIMESTEP = 1.0 / 600.0


def rgba(c: np.ndarray | tuple, a: float = 1.0) -> str:
    return " ".join(f"{v:.3f}" for v in (*c[:3], a))


def vec(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


@dataclass
class MJCFParts:
    """Pieces of one MJCF document, contributed by room, fixture and agent."""

    assets: list[str] = field(default_factory=list)
    worldbody: list[str] = field(default_factory=list)
    equality: list[str] = field(default_factory=list)
    actuators: list[str] = field(default_factory=list)
    contact: list[str] = field(default_factory=list)
    headlight: str = 'ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0 0 0"'

    def xml(self, model_name: str = "home") -> str:
        return f"""<mujoco model="{model_name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP:.8f}" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <visual>
    <headlight {self.headlight}/>
    <quality shadowsize="1024" offsamples="0"/>  <!-- no MSAA: frames are downscaled 2.5x to 256 anyway; 2x faster on llvmpipe -->
    <map znear="0.005" zfar="30"/>
  </visual>
  <asset>
{chr(10).join(self.assets)}
  </asset>
  <worldbody>
{chr(10).join(self.worldbody)}
  </worldbody>
  <contact>
{chr(10).join(self.contact)}
  </contact>
  <equality>
{chr(10).join(self.equality)}
  </equality>
  <actuator>
{chr(10).join(self.actuators)}
  </actuator>
</mujoco>"""


def add_room(parts: MJCFParts, rng: np.random.Generator, shadows: bool = True) -> None:
    """A 4 m x 4 m room: textured floor, three walls, a table and a sofa, a ceiling light with
    random position and intensity (casting shadows) plus a weaker fill light."""
    floor_a, floor_b = rng.uniform(0.2, 0.7, 3), rng.uniform(0.2, 0.7, 3)
    wall = rng.uniform(0.55, 0.95, 3)
    builtin = rng.choice(["checker", "gradient"])
    parts.assets += [
        f'    <texture name="floor_tex" type="2d" builtin="{builtin}" rgb1="{vec(floor_a)}" rgb2="{vec(floor_b)}" '
        f'width="256" height="256" mark="edge" markrgb="{vec(floor_a * 0.6)}"/>',
        f'    <material name="floor_mat" texture="floor_tex" texrepeat="{rng.uniform(3, 8):.2f} {rng.uniform(3, 8):.2f}" reflectance="0"/>',
        f'    <material name="wall_mat" rgba="{rgba(wall)}"/>',
        f'    <material name="furniture_mat" rgba="{rgba(rng.uniform(0.2, 0.8, 3))}"/>',
    ]
    light_pos = (rng.uniform(-1, 1), rng.uniform(-1.5, 0.5), rng.uniform(2.3, 2.8))
    diffuse = rng.uniform(0.5, 0.9)
    parts.worldbody += [
        '    <geom name="floor" type="plane" size="2 2 0.05" material="floor_mat"/>',
        '    <geom name="wall_back" type="box" pos="0 2 1.3" size="2 0.02 1.3" material="wall_mat"/>',
        '    <geom name="wall_left" type="box" pos="-2 0 1.3" size="0.02 2 1.3" material="wall_mat"/>',
        '    <geom name="wall_right" type="box" pos="2 0 1.3" size="0.02 2 1.3" material="wall_mat"/>',
        '    <geom name="table" type="box" pos="-1.3 1.2 0.36" size="0.4 0.3 0.36" material="furniture_mat"/>',
        '    <geom name="sofa" type="box" pos="1.3 1.3 0.25" size="0.5 0.35 0.25" material="furniture_mat"/>',
        f'    <light name="ceiling" pos="{vec(light_pos)}" dir="0 0.3 -1" diffuse="{diffuse:.2f} {diffuse:.2f} {diffuse:.2f}" '
        f'castshadow="{"true" if shadows else "false"}"/>',
        '    <light name="fill" pos="0 -1.5 2" dir="0 1 -0.5" diffuse="0.25 0.25 0.25" castshadow="false"/>',
    ]


def cabinet_shell(w: float, d: float, h: float, bottom: float, material: str = "cabinet_mat") -> str:
    """The open-fronted carcass of a cabinet (front face at y = 0): top, a solid bottom block of
    height ``bottom``, two sides and the back; ``w``/``d`` are half width and half depth."""
    return "\n".join([
        f'      <geom type="box" pos="0 {d} {h - 0.01}" size="{w} {d} 0.01" material="{material}"/>',
        f'      <geom type="box" pos="0 {d} {bottom / 2}" size="{w} {d} {bottom / 2}" material="{material}"/>',
        f'      <geom type="box" pos="{-w + 0.01} {d} {h / 2}" size="0.01 {d} {h / 2}" material="{material}"/>',
        f'      <geom type="box" pos="{w - 0.01} {d} {h / 2}" size="0.01 {d} {h / 2}" material="{material}"/>',
        f'      <geom type="box" pos="0 {2 * d - 0.01} {h / 2}" size="{w} 0.01 {h / 2}" material="{material}"/>',
    ])  # fmt: skip
