"""A recorded ``.r3d`` played back as the robot's camera: dry runs of the loop without a phone, and the
"camera stops" case (the recording ends -> ``CameraLost``)."""

from __future__ import annotations

import time
from pathlib import Path

from stick_data.r3d import R3DReader

from ...interfaces import CameraFrame, CameraLost


def make_camera(cfg: dict, setup: object) -> ReplayCamera:
    """``camera=replay``: ``camera_file`` played once; its end is a lost camera."""
    if not cfg.get("camera_file"):
        raise ValueError("camera=replay needs camera_file=RECORDING.r3d")
    return ReplayCamera(cfg["camera_file"])


class ReplayCamera:
    def __init__(self, path: str | Path, loop: bool = False):
        self.reader = R3DReader(path)
        self.loop = loop
        self.index = 0

    def read(self, timeout: float) -> CameraFrame:
        if self.index >= len(self.reader):
            if not self.loop:
                raise CameraLost(f"{self.reader.path}: recording ended after {len(self.reader)} frames")
            self.index = 0
        i = self.index
        self.index += 1
        return CameraFrame(self.reader.read_rgb(i), self.reader.read_depth(i), time.monotonic(),
                           self.reader.metadata.landscape_intrinsics)  # fmt: skip

    def close(self) -> None:
        self.reader.close()
