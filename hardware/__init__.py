"""Physical parts of the system: the Stick and the iPhone mount on the Stretch's wrist.

The mount pose here is the single source of truth for where the phone's camera sits on the
robot; ``sim`` places its camera with it and ``robot_server`` builds its URDF from it. It is
computed from the mount's design (``hardware.design``), the same numbers the printed parts are
built from (``hardware.parts``, which needs the ``[hardware]`` extra; see hardware/README.md).
"""

from .iphone import IPHONE_HFOV_DEG, IPHONE_SIZE, iphone_fovy, phone_body_pose, pinhole_intrinsics
from .iphone_mount import DOBBE_MOUNT, MOUNTS, IPhoneMount, mount_for

__all__ = [
    "DOBBE_MOUNT",
    "MOUNTS",
    "IPHONE_HFOV_DEG",
    "IPHONE_SIZE",
    "IPhoneMount",
    "iphone_fovy",
    "mount_for",
    "phone_body_pose",
    "pinhole_intrinsics",
]
