"""MuJoCo stand-in for the real world: a home, the Stretch with the iPhone, a simulated Stick.

Importing ``sim`` chooses the offscreen OpenGL backend before MuJoCo is imported (MuJoCo reads
``MUJOCO_GL`` once): EGL when libEGL loads, else OSMesa, unless the user set ``MUJOCO_GL``.
``sim.render.RGBDCamera`` raises a clear error when no backend can render.
"""

from __future__ import annotations

import ctypes.util
import os


def _choose_gl_backend() -> None:
    if "MUJOCO_GL" in os.environ:
        return
    if ctypes.util.find_library("EGL"):
        os.environ["MUJOCO_GL"] = "egl"
    elif ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    else:
        os.environ["MUJOCO_GL"] = "egl"  # rendering will fail with sim.render's explanation


_choose_gl_backend()
