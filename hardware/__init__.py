"""Physical parts of the system: the Stick and the iPhone mount on the Stretch's wrist.

The mount pose here is the single source of truth for where the phone's camera sits on the
robot; ``sim`` places its camera with it and ``robot_server`` builds its URDF from it.
"""

from .iphone_mount import DOBBE_MOUNT, IPhoneMount

__all__ = ["DOBBE_MOUNT", "IPhoneMount"]
