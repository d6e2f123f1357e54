"""A fake of ``record3d`` 1.4.1 (the Record3D app's USB stream; a pybind11 module) at the hardware edge,
behaving as the real one does. The names and signatures are checked against the real wheel by
``tests/test_robot_conformance.py``; each behaviour below names where it was read: the module's own
signatures (``record3d.Record3DStream.<name>.__doc__``), its C++ bindings
(``python-bindings/src/PythonBindings.cpp`` in marek-simonik/record3d) and its ``demo-main.py``.

What a test controls (``emit``, ``stop``, the connect result, the camera type), and what the fake records
(exceptions raised on its thread), is no part of the real API.
"""

from __future__ import annotations

import threading
import types

import numpy as np

DEVICE_TYPE_TRUEDEPTH, DEVICE_TYPE_LIDAR = 0, 1  # demo-main.py DEVICE_TYPE__TRUEDEPTH / DEVICE_TYPE__LIDAR


class IntrinsicMatrixCoeffs:
    """``record3d.IntrinsicMatrixCoeffs``: read-only ``fx``, ``fy``, ``tx``, ``ty`` of the RGB image."""

    def __init__(self, fx, fy, tx, ty):
        self.fx, self.fy, self.tx, self.ty = fx, fy, tx, ty


class DeviceInfo:
    """``record3d.DeviceInfo``: ``product_id`` and ``udid`` of a connected iPhone."""

    def __init__(self, udid="fake-iphone", product_id=101):
        self.udid, self.product_id = udid, product_id


class CameraPose:
    """``record3d.CameraPose``: quaternion ``qx qy qz qw`` and position ``tx ty tz``."""

    def __init__(self):
        self.qx = self.qy = self.qz = 0.0
        self.qw = 1.0
        self.tx = self.ty = self.tz = 0.0


class Record3DStream:
    """``record3d.Record3DStream``. ``on_new_frame`` / ``on_stream_stopped`` are called on the library's own
    thread, with no try/catch around the call (PythonBindings.cpp): an exception there ends the process,
    which the fake records in ``thread_exceptions`` instead. The getters return the library's buffers,
    which the next frame overwrites in place."""

    TEST_CONTROLS = ("emit", "overwrite", "stop")  # no part of the real API
    devices = [DeviceInfo()]  # what get_connected_devices() finds
    connect_result = True
    frame_on_connect: tuple | None = None  # (rgb, depth): the first frame arrives inside connect()
    device_type = DEVICE_TYPE_LIDAR
    last: Record3DStream | None = None

    def __init__(self):
        self.on_new_frame = self.on_stream_stopped = None
        self.connected: DeviceInfo | None = None
        self._rgb = np.zeros((1, 1, 3), np.uint8)
        self._depth = np.zeros((1, 1), np.float32)
        self._coeffs = IntrinsicMatrixCoeffs(1.0, 1.0, 0.0, 0.0)
        self.thread_exceptions: list[BaseException] = []
        Record3DStream.last = self

    @staticmethod
    def get_connected_devices():
        return list(Record3DStream.devices)

    def connect(self, arg0):
        self.connected = arg0 if Record3DStream.connect_result else None
        if self.connected is not None and Record3DStream.frame_on_connect is not None:
            self.emit(*Record3DStream.frame_on_connect)  # a streaming phone sends at once, on the library's thread
        return Record3DStream.connect_result

    def disconnect(self):
        self.connected = None

    def get_rgb_frame(self):
        return self._rgb

    def get_depth_frame(self):
        return self._depth

    def get_confidence_frame(self):
        return np.zeros(self._depth.shape, np.uint8)

    def get_misc_data(self):
        return np.zeros(0, np.uint8)

    def get_intrinsic_mat(self):
        return self._coeffs

    def get_camera_pose(self):
        return CameraPose()

    def get_device_type(self):
        return Record3DStream.device_type

    # -- test controls
    def emit(self, rgb, depth, coeffs=None):
        """A new frame: written into the same buffers when the shapes allow (the library reuses them), then
        ``on_new_frame`` on the library's thread."""
        self._write(rgb, depth)
        if coeffs is not None:
            self._coeffs = coeffs
        self._on_library_thread(self.on_new_frame)

    def overwrite(self, rgb, depth):
        """The next frame lands in the buffers without a callback yet (what a reader without a copy sees)."""
        self._write(rgb, depth)

    def stop(self):
        """The phone is unplugged or the app stops streaming."""
        self._on_library_thread(self.on_stream_stopped)

    def _write(self, rgb, depth):
        rgb, depth = np.asarray(rgb, np.uint8), np.asarray(depth, np.float32)
        if self._rgb.shape == rgb.shape and self._depth.shape == depth.shape:
            self._rgb[...], self._depth[...] = rgb, depth
        else:
            self._rgb, self._depth = rgb.copy(), depth.copy()

    def _on_library_thread(self, callback):
        def run():
            try:
                callback()
            except BaseException as e:  # on the real library: the process ends here
                self.thread_exceptions.append(e)

        t = threading.Thread(target=run, name="record3d-stream")
        t.start()
        t.join()


# What each fake class stands for in the real module (the conformance test compares them).
REAL_CLASSES = {
    Record3DStream: "record3d.Record3DStream",
    DeviceInfo: "record3d.DeviceInfo",
    IntrinsicMatrixCoeffs: "record3d.IntrinsicMatrixCoeffs",
    CameraPose: "record3d.CameraPose",
}


def module() -> types.ModuleType:
    m = types.ModuleType("record3d")
    m.Record3DStream = Record3DStream
    m.DeviceInfo = DeviceInfo
    m.IntrinsicMatrixCoeffs = IntrinsicMatrixCoeffs
    m.CameraPose = CameraPose
    return m
