"""What one training sample means (formats.md sections 3-4): the 7-number action and the depth features.

Every stage that produces, normalizes, predicts or executes an action imports the layout from here, so
the order and units cannot drift between the converter, the policy and the robot.
"""

from __future__ import annotations

from .trajectory import DEPTH_SHAPE

# [dx, dy, dz] metres, [rx, ry, rz] axis-angle radians (the relative camera motion over k frames, in the
# dataset's axis convention), then the gripper opening 0 (closed) .. 1 (fully open).
ACTION_AXES = ("x", "y", "z", "rx", "ry", "rz", "gripper")
ACTION_UNITS = ("m", "m", "m", "rad", "rad", "rad", "opening 0..1")
ACTION_DIM = len(ACTION_AXES)
GRIPPER_INDEX = ACTION_AXES.index("gripper")

# Depth as the policy sees it: the 192x256 plane average-pooled by DEPTH_POOL (to 48x64), then the
# median of each cell of a DEPTH_GRID x DEPTH_GRID grid (12x16 pixels each), row-major.
DEPTH_POOL = 4
DEPTH_GRID = 4
DEPTH_FEATURES = DEPTH_GRID * DEPTH_GRID

__all__ = ["ACTION_AXES", "ACTION_DIM", "ACTION_UNITS", "DEPTH_FEATURES", "DEPTH_GRID", "DEPTH_POOL", "DEPTH_SHAPE",
           "GRIPPER_INDEX"]  # fmt: skip
