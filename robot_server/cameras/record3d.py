"""The iPhone on the wrist, streamed over USB by the Record3D app through the ``record3d`` package.

Frames are turned into the training orientation exactly as ``stick_data`` turns recordings: portrait
phones rotated 90 degrees clockwise (RGB, depth and K alike, with the ``stick_data.image`` functions the
recording reader uses), any depth size kept (``policy.preprocess`` resizes it to 192x256 as the
converter did). The original assumed portrait phones and broke on landscape ones.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from stick_data.image import to_landscape_intrinsics, to_landscape_plane, to_landscape_rgb

from ..interfaces import CameraFrame, CameraLost, hardware_module


def make_camera(cfg: dict, setup: object) -> Record3DCamera:
    """``camera=record3d``: the iPhone ``camera_device`` (index among the connected ones)."""
    return Record3DCamera(int(cfg.get("camera_device", 0)))


class Record3DCamera:
    """``Record3DStream`` with a frame event; ``read`` waits for a frame newer than the last one."""

    def __init__(self, device_index: int = 0, stream: object | None = None, devices: list | None = None):
        if stream is None:
            record3d = hardware_module("record3d", "camera=record3d", "the record3d package (pip install record3d) "
                                       "and the Record3D app streaming over USB")  # fmt: skip
            devices = record3d.Record3DStream.get_connected_devices() if devices is None else devices
            if not devices:
                raise CameraLost("no iPhone found: connect it by USB and start USB streaming in Record3D")
            if not 0 <= device_index < len(devices):
                raise CameraLost(f"device index {device_index} out of range: {len(devices)} device(s) connected")
            stream = record3d.Record3DStream()
            stream.on_new_frame = self._on_new_frame
            stream.on_stream_stopped = self._on_stream_stopped
            stream.connect(devices[device_index])
        else:
            stream.on_new_frame = self._on_new_frame
            stream.on_stream_stopped = self._on_stream_stopped
        self.stream = stream
        self._event = threading.Event()
        self._stopped = False
        self._stamp = 0.0

    def _on_new_frame(self) -> None:  # called on the library's thread
        self._stamp = time.monotonic()
        self._event.set()

    def _on_stream_stopped(self) -> None:
        self._stopped = True
        self._event.set()

    def read(self, timeout: float) -> CameraFrame:
        if not self._event.wait(timeout):
            raise CameraLost(f"no frame from the iPhone for {timeout:.2f} s")
        self._event.clear()
        if self._stopped:
            raise CameraLost("the Record3D stream stopped")
        stamp = self._stamp
        rgb = np.asarray(self.stream.get_rgb_frame(), dtype=np.uint8)
        depth = np.asarray(self.stream.get_depth_frame(), dtype=np.float32)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or depth.ndim != 2:
            raise CameraLost(f"unexpected stream shapes rgb {rgb.shape}, depth {depth.shape}")
        portrait = rgb.shape[0] > rgb.shape[1]
        k = self._intrinsics(rgb.shape[0], portrait)
        return CameraFrame(to_landscape_rgb(rgb, portrait), to_landscape_plane(depth, portrait), stamp, k)

    def _intrinsics(self, height: int, portrait: bool) -> np.ndarray | None:
        try:
            c = self.stream.get_intrinsic_mat_coeffs()
        except AttributeError:
            return None
        k = np.array([[float(c.fx), 0.0, float(c.tx)], [0.0, float(c.fy), float(c.ty)], [0.0, 0.0, 1.0]])
        return to_landscape_intrinsics(k, height, portrait)

    def close(self) -> None:
        disconnect = getattr(self.stream, "disconnect", None)
        if disconnect is not None:
            disconnect()
