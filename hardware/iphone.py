"""The phone itself: its main camera's field of view and its body size (for the simulated phone)."""

from __future__ import annotations

import numpy as np

from stick_data.pose import ARKIT_IN_CAMERA_LINK, make_transform

from .design import DEFAULT_DESIGN, MountDesign, phone_body_centre_in_camera
from .phones import DEFAULT_PHONE, phone

# iPhone main ("wide", 26 mm equivalent) camera: 4:3 sensor, 67 degrees across its long side
# (ARKit reports fx ~ 1445 px at 1920x1440). The sensor's long side is the camera x axis.
IPHONE_HFOV_DEG = 67.0
IPHONE_SIZE = tuple(v / 1000.0 for v in phone(DEFAULT_PHONE).size)  # long side, short side, thickness (m)


def iphone_fovy(width: int, height: int, hfov_deg: float = IPHONE_HFOV_DEG) -> float:
    """Vertical field of view (degrees) of a landscape iPhone frame of ``width`` x ``height`` pixels.

    MuJoCo cameras take ``fovy``; an iPhone frame is a crop of the 4:3 sensor along its short side,
    so the long side keeps ``hfov_deg`` and the short side shrinks with the aspect ratio. The simulated
    phone renders the upright landscape view; a portrait frame (Record3D's USB stream, its old files) is a
    turned one.
    """
    if width < height:
        raise ValueError(f"render {width}x{height} from the iPhone camera in landscape and rotate for portrait")
    half = np.tan(np.radians(hfov_deg) / 2) * height / width
    return float(np.degrees(2 * np.arctan(half)))


def pinhole_intrinsics(width: int, height: int, fovy_deg: float) -> np.ndarray:
    """K (pixels) of a ``width`` x ``height`` frame with square pixels and vertical field of view ``fovy_deg``,
    principal point at the centre: what the simulated phone writes into recordings."""
    f = 0.5 * height / np.tan(0.5 * np.radians(fovy_deg))
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def phone_body_pose(design: MountDesign = DEFAULT_DESIGN) -> np.ndarray:
    """4x4 (m) of the default phone's body box in the camera link S: its axes run along the long side, the
    short side and the thickness (``IPHONE_SIZE``), which are ARKit's x, y and z, and its centre is where
    the body lies from the lens (ARKit x from the lens end along the long side, y toward the lens edge,
    ``lens_standoff`` behind the lens)."""
    centre_c = np.array(phone_body_centre_in_camera(phone(DEFAULT_PHONE), design)) / 1000.0
    return make_transform(ARKIT_IN_CAMERA_LINK, ARKIT_IN_CAMERA_LINK @ centre_c)
