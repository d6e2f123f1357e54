"""A recorded ``.r3d`` played back (``camera=replay``)."""

from .camera import ReplayCamera, make_camera

__all__ = ["ReplayCamera", "make_camera"]
