"""The iPhone over USB through Record3D's ``record3d`` package (``camera=record3d``)."""

from .camera import INSTALL, Record3DCamera, make_camera, stream_to_training

__all__ = ["INSTALL", "Record3DCamera", "make_camera", "stream_to_training"]
