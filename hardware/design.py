"""The mount's design parameters and the frames they define (millimetres; no CAD kernel needed).

One design per robot model (``MOUNT_VARIANTS``): ``stretch2`` (Dex Wrist and the standard gripper, the
original Dobb-E pose) and ``stretch3`` (SG3 gripper with its D405). One set of numbers places the phone:
``MountDesign.lens_on_wrist`` (where the main lens's optical centre sits in the Stretch's
``link_wrist_roll`` frame, and in the Stick's wrist frame W, which is the same frame on the Stick) and
``tilt_deg`` (the phone leans toward the fingers). The phone lies in landscape as in the original's
photos: long side horizontal (along ``link_wrist_roll``'s x), lens on its lower edge, screen toward the
operator. The phone clamp's pocket is cut around each phone so that *its* lens lands on that point, which
is why a variant's mount is the same for every phone in ``hardware.phones`` and why the grabber and robot
clamps are the same for all of them: only the phone clamp top and bottom change with the phone.

Frames (all right-handed, millimetres; every camera frame looks along its -z):

- ``S``: the camera link, the frame of the URDF's camera joint and of Record3D <= 1.10's portrait files
  (x down, y along ``link_wrist_roll``'s x, z toward the operator), tilted ``tilt_deg`` toward the fingers.
- ``C``: ARKit's camera frame, ``S @ Rz(-90)`` for this hold (``stick_data.pose.ARKIT_IN_CAMERA_LINK``): x
  along the phone's long side toward its bottom, y across toward the lens edge, z out of the screen.
- ``L`` (lens frame): C moved ``lens_standoff`` along +z, onto the back glass. The phone's back lies on
  L's z = 0 plane, its body at 0 <= z <= depth; the clamp's back plate at -plate <= z <= 0.
- ``I`` (interface): L moved to ``interface_at`` on the back plate's outer face; the grabber clamp and
  the robot clamp bolt on here with four M3 screws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stick_data.pose import ARKIT_IN_CAMERA_LINK

from .phones import Phone


@dataclass(frozen=True)
class MountDesign:
    robot: str = "stretch3"  # the robot model the mount is built for (a key of MOUNT_VARIANTS)
    # Where the clamp puts the phone's camera in link_wrist_roll (mm) and how far it leans toward the fingers.
    lens_on_wrist: tuple[float, float, float] = (0.0, -136.0, 70.0)
    tilt_deg: float = 30.0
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
    # Robot clamp: a collar around the gripper's body (link_wrist_roll frame), sized on Hello Robot's URDF mesh:
    # the SG3 body's bounding section between the wrist-roll link and the D405's bracket (it tapers 3.5 mm
    # toward the wrist there, so the pads bear at the collar's front edge).
    gripper_section: tuple[float, float] = (57.3, 80.0)  # across (x), height (y)
    gripper_centre_y: float = 5.7
    collar_z: tuple[float, float] = (27.0, 40.0)
    collar_wall: float = 5.0
    pad: float = 2.0  # TPU liner between the collar and the gripper
    # Stick: the reacher-grabber's pole (estimated 22 mm tube) runs along W's z axis, where the robot's gripper
    # body is, so that the grabber's jaws end where the robot's fingers do
    pole_diameter: float = 22.0
    pole_y: float = 0.0
    pole_z: tuple[float, float] = (60.0, 90.0)  # spans the interface's reach along z, so the riser ends flush with it
    pole_clamp_wall: float = 5.0


# The Stretch 2's pose is the original's URDF camera joint, (0, -0.09, 0.047) m, rpy (pi, 15 deg, pi/2), on
# the ~43 mm standard gripper. On a Stretch 3 that pose puts the SG3's D405 over ~77 % of the image, so its
# mount sits higher and further forward and leans more, which keeps the fingertips where the original's
# frames show them (docs/hardware-search.md).
MOUNT_VARIANTS: dict[str, MountDesign] = {
    # The standard gripper's body is 43.2 x 55.6 mm (servo below) between its wrist flange and finger pivots.
    "stretch2": MountDesign(
        robot="stretch2",
        lens_on_wrist=(0.0, -90.0, 47.0),
        tilt_deg=15.0,
        gripper_section=(43.2, 55.6),
        gripper_centre_y=14.3,
        collar_z=(30.5, 45.0),
        pole_z=(40.0, 70.0),
    ),
    "stretch3": MountDesign(),
}
DEFAULT_ROBOT = "stretch3"  # the simulated Stretch is a Stretch 3
DEFAULT_DESIGN = MOUNT_VARIANTS[DEFAULT_ROBOT]


def mount_design(robot: str) -> MountDesign:
    """The mount variant for robot model ``robot`` (``stretch2`` | ``stretch3``)."""
    try:
        return MOUNT_VARIANTS[robot]
    except KeyError:
        raise ValueError(f"robot model must be one of {sorted(MOUNT_VARIANTS)}, got {robot!r}") from None


def camera_link_rotation(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """S's axes in link_wrist_roll: x down (link_wrist_roll's y at home), y along link_wrist_roll's x, z toward
    the operator, the whole leaning ``tilt_deg`` about link_wrist_roll's x so that the view dips toward the
    fingers."""
    t = np.radians(design.tilt_deg)
    x_link = np.array([0.0, np.cos(t), -np.sin(t)])
    y_link = np.array([1.0, 0.0, 0.0])
    return np.column_stack([x_link, y_link, np.cross(x_link, y_link)])


def frame(rotation: np.ndarray, origin) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = origin
    return t


def camera_link_in_wrist(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """4x4 link_wrist_roll -> S (mm): the URDF's camera joint."""
    return frame(camera_link_rotation(design), design.lens_on_wrist)


def camera_in_wrist(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """4x4 link_wrist_roll -> C (mm): ARKit's camera frame, which the phone's body is laid out in."""
    return frame(camera_link_rotation(design) @ ARKIT_IN_CAMERA_LINK, design.lens_on_wrist)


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
