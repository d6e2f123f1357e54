"""Where the iPhone camera sits on the Stretch's wrist (formats.md section 6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class IPhoneMount:
    """A fixed joint from ``parent_link`` to the phone's camera frame.

    The camera frame is ARKit's camera frame: x right, y up, z toward the viewer (the camera
    looks along -z). ``rpy`` is URDF roll-pitch-yaw (fixed axes x, then y, then z).
    """

    parent_link: str = "link_wrist_roll"
    xyz: tuple[float, float, float] = (0.0, -0.09, 0.047)
    rpy: tuple[float, float, float] = (3.14, 0.261799, 1.57)

    def rotation(self) -> np.ndarray:
        """3x3 rotation of the camera frame in the parent link frame (URDF convention Rz Ry Rx)."""
        r, p, y = self.rpy
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        return rz @ ry @ rx

    def transform(self) -> np.ndarray:
        """4x4 parent-link-to-camera transform."""
        t = np.eye(4)
        t[:3, :3] = self.rotation()
        t[:3, 3] = self.xyz
        return t


# The mount of the original Dobb-E code; a later calibration may replace it.
DOBBE_MOUNT = IPhoneMount()
