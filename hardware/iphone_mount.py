"""Where the iPhone camera sits on the Stretch's wrist (formats.md section 6), from the mount's design."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .design import DEFAULT_DESIGN, MOUNT_VARIANTS, MountDesign, camera_link_in_wrist, mount_design, rpy_from_matrix


@dataclass(frozen=True)
class IPhoneMount:
    """A fixed joint from ``parent_link`` to the phone's camera frame.

    The camera frame is the camera link S (``hardware.design``): the frame of Record3D's portrait files and
    of its USB stream, x down and y right with the phone in landscape, z toward the operator (the camera
    looks along -z). ``rpy`` is URDF roll-pitch-yaw (fixed axes x, then y, then z).
    """

    parent_link: str = "link_wrist_roll"
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def from_transform(cls, t: np.ndarray, parent_link: str = "link_wrist_roll") -> IPhoneMount:
        """The mount whose :meth:`transform` is ``t`` (4x4, metres)."""
        xyz = tuple(round(float(v), 7) for v in t[:3, 3])
        return cls(parent_link, xyz, tuple(round(v, 7) for v in rpy_from_matrix(t[:3, :3])))

    @classmethod
    def load(cls, path) -> IPhoneMount:
        """The mount in a ``mount.json`` that ``robot-server calibrate-mount`` wrote (its ``"mount"`` entry)."""
        import json
        from pathlib import Path

        try:
            entry = json.loads(Path(path).read_text())["mount"]
            return cls(str(entry["parent_link"]), tuple(map(float, entry["xyz"])), tuple(map(float, entry["rpy"])))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not a calibrated mount file ({type(e).__name__}: {e})") from e

    @classmethod
    def from_design(cls, design: MountDesign = DEFAULT_DESIGN) -> IPhoneMount:
        """Where the printed robot clamp (``hardware.parts``) puts the phone's camera."""
        t = camera_link_in_wrist(design)
        t[:3, 3] /= 1000.0  # the design is in millimetres
        return cls.from_transform(t)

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


# The printed mounts' camera poses, one per robot model. stretch2 is the original Dobb-E code's
# (0, -0.09, 0.047) m, rpy (pi, 15 deg, pi/2), which that code rounded to (3.14, 0.261799, 1.57).
# `robot-server calibrate-mount` measures a real one.
MOUNTS: dict[str, IPhoneMount] = {name: IPhoneMount.from_design(d) for name, d in MOUNT_VARIANTS.items()}
DOBBE_MOUNT = MOUNTS[DEFAULT_DESIGN.robot]  # the simulated Stretch 3's


def mount_for(robot: str) -> IPhoneMount:
    """The printed mount's camera joint on robot model ``robot`` (``stretch2`` | ``stretch3``)."""
    return MOUNTS[mount_design(robot).robot]
