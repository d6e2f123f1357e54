"""A fake of the ``record3d`` package: ``Record3DStream`` with devices, callbacks and frame getters.
The test pushes frames with ``emit`` (the library calls ``on_new_frame`` from its own thread)."""

from __future__ import annotations

import threading
import types

import numpy as np


class Intrinsics:
    def __init__(self, fx, fy, tx, ty):
        self.fx, self.fy, self.tx, self.ty = fx, fy, tx, ty


class Device:
    def __init__(self, udid="fake-iphone", product_id=101):
        self.udid, self.product_id = udid, product_id


class Record3DStream:
    devices = [Device()]
    last: Record3DStream | None = None

    def __init__(self):
        self.on_new_frame = self.on_stream_stopped = None
        self.connected = None
        self.rgb = np.zeros((1, 1, 3), np.uint8)
        self.depth = np.zeros((1, 1), np.float32)
        self.coeffs = Intrinsics(1.0, 1.0, 0.0, 0.0)
        Record3DStream.last = self

    @staticmethod
    def get_connected_devices():
        return list(Record3DStream.devices)

    def connect(self, device):
        self.connected = device
        return True

    def get_rgb_frame(self):
        return self.rgb

    def get_depth_frame(self):
        return self.depth

    def get_intrinsic_mat_coeffs(self):
        return self.coeffs

    def emit(self, rgb, depth, coeffs=None):
        self.rgb, self.depth = rgb, depth
        if coeffs is not None:
            self.coeffs = coeffs
        t = threading.Thread(target=self.on_new_frame)
        t.start()
        t.join()

    def stop(self):
        self.on_stream_stopped()


def module() -> types.ModuleType:
    m = types.ModuleType("record3d")
    m.Record3DStream = Record3DStream
    return m
