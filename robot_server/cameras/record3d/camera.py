"""The iPhone on the wrist, streamed over USB by the Record3D app through the ``record3d`` package
(``camera=record3d``). Written against ``record3d==1.4.1``; the names used here are checked against that
wheel by ``tests/test_robot_conformance.py``.

What the library does, and what this camera does about it:

- ``on_new_frame`` / ``on_stream_stopped`` run on the library's C++ thread with nothing around them to
  catch an exception (one there ends the process), and the library reuses its frame buffers. So the
  state they touch exists before they are attached, and ``on_new_frame`` copies RGB, depth and the
  intrinsics under a lock and never raises; ``read`` hands out those copies.
- ``connect(device)`` returns False when it fails: that is an error here, not a silent black stream.
- ``get_intrinsic_mat()`` gives fx, fy, tx, ty of the RGB image as streamed (the author's statement in
  marek-simonik/record3d#18 and #108), so K needs no scaling for the RGB frame; it turns with the frame.
- ``get_device_type()`` is 0 for the front TrueDepth camera (the official demo mirrors those frames) and 1
  for the back LiDAR camera. Dobb-E's phone looks forward through the back camera, so TrueDepth is refused.

The USB stream sends portrait frames (720x960 RGB; Record3D's author in marek-simonik/record3d#25) in the
frame of the old app's portrait files, the camera link S. They are turned into the training orientation
exactly as ``stick_data`` turns portrait recordings: 90 degrees clockwise (RGB, depth and K alike, with the
``stick_data.image`` functions the recording reader uses; ``stream_to_training``), after which the grabber's
tips come up from the bottom centre as in HoNY; any depth size is kept (``policy.preprocess`` resizes it as
the converter did).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from stick_data.image import to_landscape_intrinsics, to_landscape_plane, to_landscape_rgb

from ...interfaces import CameraFrame, CameraLost, hardware_module

DEVICE_TYPE_TRUEDEPTH, DEVICE_TYPE_LIDAR = 0, 1  # record3d's demo: DEVICE_TYPE__TRUEDEPTH / DEVICE_TYPE__LIDAR
INSTALL = "the record3d package (pip install record3d) and the Record3D app streaming over USB"


def stream_to_training(rgb: np.ndarray, depth: np.ndarray, k: np.ndarray | None, stamp: float) -> CameraFrame:
    """A streamed frame in the training orientation: portrait frames turned 90 degrees clockwise, K alike."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or depth.ndim != 2:
        raise CameraLost(f"unexpected stream shapes rgb {rgb.shape}, depth {depth.shape}")
    portrait = rgb.shape[0] > rgb.shape[1]
    k = to_landscape_intrinsics(k, rgb.shape[0], portrait) if k is not None else None
    return CameraFrame(to_landscape_rgb(rgb, portrait), to_landscape_plane(depth, portrait), stamp, k)


def make_camera(cfg: dict, setup: object) -> Record3DCamera:
    """``camera=record3d``: the iPhone ``camera_device`` (index among the connected ones)."""
    return Record3DCamera(int(cfg.get("camera_device", 0)))


@dataclass(frozen=True)
class _Frame:
    rgb: np.ndarray
    depth: np.ndarray
    k: np.ndarray | None
    stamp: float


class Record3DCamera:
    """``Record3DStream`` with frames copied in its callback; ``read`` waits for a frame newer than the last."""

    def __init__(self, device_index: int = 0, stream: object | None = None, devices: list | None = None):
        self._lock = threading.Lock()
        self._event = threading.Event()
        self._frame: _Frame | None = None
        self._stopped = False
        self._error: str | None = None
        self._served = 0.0  # stamp of the last frame ``read`` returned
        self._device_index, self._record3d = device_index, None
        if stream is None:
            record3d = hardware_module("record3d", "camera=record3d", INSTALL)
            self._record3d = record3d
            devices = record3d.Record3DStream.get_connected_devices() if devices is None else devices
            if not devices:
                raise CameraLost("no iPhone found: connect it by USB and start USB streaming in Record3D")
            if not 0 <= device_index < len(devices):
                raise CameraLost(f"device index {device_index} out of range: {len(devices)} device(s) connected")
            stream = record3d.Record3DStream()
            self._attach(stream)
            device = devices[device_index]
            if not stream.connect(device):
                raise CameraLost(f"could not connect to the iPhone {getattr(device, 'udid', device_index)!s}: is "
                                 "Record3D open with USB streaming on, and no other program streaming from it?")  # fmt: skip
        else:
            self._attach(stream)
        self.stream = stream

    def _attach(self, stream: object) -> None:
        self.stream = stream
        stream.on_new_frame = self._on_new_frame
        stream.on_stream_stopped = self._on_stream_stopped

    # -- the library's thread: never raise here
    def _on_new_frame(self) -> None:
        try:
            frame = self._copy_frame()
        except Exception as e:  # an exception on the C++ thread would end the process
            with self._lock:
                self._error = f"{type(e).__name__}: {e}"
            self._event.set()
            return
        with self._lock:
            self._frame = frame
        self._event.set()

    def _copy_frame(self) -> _Frame:
        stamp = time.monotonic()
        if self.stream.get_device_type() == DEVICE_TYPE_TRUEDEPTH:
            raise ValueError("the stream comes from the front (TrueDepth) camera: switch Record3D to the back "
                             "LiDAR camera, which is the one that looks past the gripper")  # fmt: skip
        rgb = np.array(self.stream.get_rgb_frame(), dtype=np.uint8, copy=True)
        depth = np.array(self.stream.get_depth_frame(), dtype=np.float32, copy=True)
        c = self.stream.get_intrinsic_mat()
        k = np.array([[float(c.fx), 0.0, float(c.tx)], [0.0, float(c.fy), float(c.ty)], [0.0, 0.0, 1.0]])
        return _Frame(rgb, depth, k, stamp)

    def _on_stream_stopped(self) -> None:
        with self._lock:
            self._stopped = True
        self._event.set()

    # -- the loop's thread
    def read(self, timeout: float) -> CameraFrame:
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                frame, stopped, error = self._frame, self._stopped, self._error
                self._error = None
            if stopped:
                raise CameraLost("the Record3D stream stopped: the iPhone was unplugged, locked, or the app "
                                 "stopped streaming; the robot holds")  # fmt: skip
            if error is not None:
                raise CameraLost(f"bad frame from the iPhone: {error}")
            if frame is not None and frame.stamp > self._served:
                self._served = frame.stamp
                return stream_to_training(frame.rgb, frame.depth, frame.k, frame.stamp)
            left = deadline - time.monotonic()
            if left <= 0 or not self._event.wait(left):
                raise CameraLost(f"no frame from the iPhone for {timeout:.2f} s")
            self._event.clear()

    def reconnect(self, timeout_s: float, poll_s: float = 0.5) -> bool:
        """After the stream stopped (the phone unplugged or locked): look for the phone every ``poll_s`` and
        stream from it again, for up to ``timeout_s``. False when it did not come back in time."""
        if self._record3d is None:
            return False  # a stream handed in from outside cannot be opened again here
        with self._lock:
            if not self._stopped:
                return True  # the stream never stopped: frames were only late
        deadline = time.monotonic() + timeout_s
        while True:
            devices = self._record3d.Record3DStream.get_connected_devices()
            if len(devices) > self._device_index:
                stream = self._record3d.Record3DStream()
                with self._lock:
                    self._frame, self._stopped, self._error = None, False, None
                self._attach(stream)
                if stream.connect(devices[self._device_index]):
                    return True
            if time.monotonic() + poll_s > deadline:
                return False
            time.sleep(poll_s)

    def close(self) -> None:
        self.stream.disconnect()
