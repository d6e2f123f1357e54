"""The simulated wrist iPhone (``camera=sim``): imported only when the registry picks it."""

from .camera import DEPTH_FAULTS, SimCamera, make_camera

__all__ = ["DEPTH_FAULTS", "SimCamera", "make_camera"]
