"""The phone itself: its main camera's field of view and its body size (for the simulated phone)."""

from __future__ import annotations

import numpy as np

from .design import DEFAULT_DESIGN, phone_body_centre_in_camera
from .phones import DEFAULT_PHONE, phone

# iPhone main ("wide", 26 mm equivalent) camera: 4:3 sensor, 67 degrees across its long side
# (ARKit reports fx ~ 1445 px at 1920x1440). The sensor's long side is the camera x axis.
IPHONE_HFOV_DEG = 67.0
IPHONE_SIZE = tuple(v / 1000.0 for v in phone(DEFAULT_PHONE).size)  # long side, short side, thickness (m)


def iphone_fovy(width: int, height: int, hfov_deg: float = IPHONE_HFOV_DEG) -> float:
    """Vertical field of view (degrees) of a landscape iPhone frame of ``width`` x ``height`` pixels.

    MuJoCo cameras take ``fovy``; an iPhone frame is a crop of the 4:3 sensor along its short side,
    so the long side keeps ``hfov_deg`` and the short side shrinks with the aspect ratio. Frames from
    the camera are landscape (its x axis is the sensor's long side): a portrait frame is a rotated one.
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


def phone_body_centre() -> tuple[float, float, float]:
    """Centre of the default phone's body in its camera frame (m): ARKit x runs from the lens end along the
    long side, y toward the lens side, and the body sits ``lens_standoff`` behind the lens (+z)."""
    return tuple(v / 1000.0 for v in phone_body_centre_in_camera(phone(DEFAULT_PHONE), DEFAULT_DESIGN))
