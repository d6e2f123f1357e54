"""The mount's design parameters and the frames they define (millimetres; no CAD kernel needed).

One set of numbers places the phone: ``MountDesign.lens_on_wrist`` (where the main lens's optical centre
sits in the Stretch's ``link_wrist_roll`` frame, and in the Stick's wrist frame W, which is the same
frame on the Stick) and ``tilt_deg`` (the phone leans toward the fingers). The phone clamp's pocket is
cut around each phone so that *its* lens lands on that point, which is why ``DOBBE_MOUNT`` is the same
for every phone in ``hardware.phones`` and why the grabber and robot clamps are the same for all of
them: only the phone clamp top and bottom change with the phone.

Frames (all right-handed, millimetres):

- ``C``: ARKit's camera frame (x along the phone's long side toward its bottom, y across toward the lens
  edge, z out of the screen; the camera looks along -z).
- ``L`` (lens frame): C moved ``lens_standoff`` along +z, onto the back glass. The phone's back lies on
  L's z = 0 plane, its body at 0 <= z <= depth; the clamp's back plate at -plate <= z <= 0.
- ``I`` (interface): L moved to ``interface_at`` on the back plate's outer face; the grabber clamp and
  the robot clamp bolt on here with four M3 screws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .phones import Phone


@dataclass(frozen=True)
class MountDesign:
    # Where the clamp puts the phone's camera in link_wrist_roll (mm) and how far it leans toward the
    # fingers: the pose of the original Dobb-E robot mount.
    lens_on_wrist: tuple[float, float, float] = (0.0, -90.0, 47.0)
    tilt_deg: float = 15.0
    lens_standoff: float = 1.0  # the camera's optical centre stands this far proud of the back glass (estimated)
    # Phone clamp
    clearance: float = 0.4  # pocket play on each long edge and at the top edge
    wall: float = 3.0
    plate: float = 3.0  # back plate under the phone
    grip_length: float = 90.0  # how much of the phone, from its top edge, the clamp holds
    squeeze: float = 0.8  # the side walls stop this far below the screen, so the cover presses the phone
    lip: float = 3.0  # how far the cover reaches over the screen's edge
    cover: float = 3.0
    window_margin: float = 2.0  # camera window around the bump outline
    button_margin: float = 2.0  # wall cut-outs reach this far past each button
    # Interface (in L: along the phone's long side from the lens, across): an M3 pattern below the camera
    interface_at: tuple[float, float] = (55.0, 0.0)
    interface_half: tuple[float, float] = (20.0, 18.0)  # half size of the clamps' interface plate
    interface_holes: tuple[float, float] = (15.0, 12.0)  # M3 hole offsets from the interface centre
    interface_thickness: float = 6.0  # room for M3 heat-set inserts (5.7 mm long)
    # Robot clamp: a collar around the gripper's body (link_wrist_roll frame). The width is the SG3
    # body's (66.4 mm, Hello Robot's URDF mesh); the section height and place are estimates: measure yours.
    gripper_section: tuple[float, float] = (66.4, 30.0)  # across (x), height (y)
    gripper_centre_y: float = 0.0
    collar_z: tuple[float, float] = (55.0, 85.0)
    collar_wall: float = 5.0
    pad: float = 2.0  # TPU liner between the collar and the gripper
    # Stick: the reacher-grabber's pole (estimated 22 mm tube) runs below the phone's lower end
    pole_diameter: float = 22.0
    pole_y: float = 45.0
    pole_z: tuple[float, float] = (55.0, 85.0)
    pole_clamp_wall: float = 5.0


DEFAULT_DESIGN = MountDesign()


def camera_rotation(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """ARKit camera axes in link_wrist_roll: the phone stands portrait with its lens end away from the
    fingers (-y), back glass toward the fingers (+z), leaning ``tilt_deg`` about x toward them."""
    t = np.radians(design.tilt_deg)
    x_cam = np.array([0.0, np.cos(t), -np.sin(t)])  # down the phone's long side
    y_cam = np.array([1.0, 0.0, 0.0])  # across the phone, toward the lens edge
    return np.column_stack([x_cam, y_cam, np.cross(x_cam, y_cam)])


def frame(rotation: np.ndarray, origin) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = origin
    return t


def camera_in_wrist(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """4x4 link_wrist_roll -> C (mm)."""
    return frame(camera_rotation(design), design.lens_on_wrist)


def lens_in_wrist(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """4x4 link_wrist_roll -> L (mm): the back glass under the lens."""
    return camera_in_wrist(design) @ frame(np.eye(3), (0.0, 0.0, design.lens_standoff))


def interface_in_lens(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """4x4 L -> I (mm): the back plate's outer face at the M3 pattern's centre."""
    u, v = design.interface_at
    return frame(np.eye(3), (u, v, -design.plate))


def interface_in_wrist(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    return lens_in_wrist(design) @ interface_in_lens(design)


@dataclass(frozen=True)
class Pocket:
    """The phone clamp's pocket in L (mm): the phone's body box with ``clearance`` on the long edges and the
    top edge; open at the bottom end."""

    x: tuple[float, float]  # top stop .. end of the clamp
    y: tuple[float, float]  # far wall .. lens-edge wall
    floor: float  # the back plate's inner face (z)


def phone_box_in_lens(p: Phone) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """The phone's body (x, y, z ranges, mm) in L when its lens sits on L's origin."""
    return (
        (-p.lens_from_top, p.height - p.lens_from_top),
        (p.lens_from_side - p.width, p.lens_from_side),
        (0.0, p.depth),
    )


def pocket(p: Phone, design: MountDesign = DEFAULT_DESIGN) -> Pocket:
    (x0, _), (y0, y1), _ = phone_box_in_lens(p)
    c = design.clearance
    return Pocket(x=(x0 - c, x0 + design.grip_length), y=(y0 - c, y1 + c), floor=0.0)


def phone_body_centre_in_camera(p: Phone, design: MountDesign = DEFAULT_DESIGN) -> tuple[float, float, float]:
    """Centre of the phone's body in C (mm)."""
    (x0, x1), (y0, y1), (z0, z1) = phone_box_in_lens(p)
    return ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2 + design.lens_standoff)


def rpy_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(np.cos(pitch)) < 1e-9:  # gimbal lock: put it all in yaw
        return 0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))
    return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))
