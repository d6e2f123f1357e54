"""Every episode on disk: ``<name>.r3d`` (the frames the policy saw, depth, camera poses from FK) and
``<name>.json`` (actions, plans, joint states, timings, why it ended).

The ``.r3d`` is a genuine Record3D file with our ``gripper`` key (the measured finger opening, 0..1), written
as today's app writes one (upright landscape frames, poses in the landscape-file frame N), so ``stick-data
inspect`` reads it back and ``stick-data convert`` turns robot episodes into a dataset with the labels a
Stick recording of the same motion gets.
Both files are written to temporary names and renamed, so a crash never leaves half an episode.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hardware import iphone_fovy, pinhole_intrinsics
from hardware.stretch import GRIPPER_RANGE, StretchJointState
from stick_data import pose
from stick_data.atomic import write_bytes_atomic
from stick_data.r3d import R3DWriter


class EpisodeRecorder:
    def __init__(self, folder: str | Path, name: str, fps: float = 30.0 / 8):
        self.folder, self.name, self.fps = Path(folder), name, fps
        self.folder.mkdir(parents=True, exist_ok=True)
        self._writer: R3DWriter | None = None
        self._t0: float | None = None
        self.steps: list[dict] = []

    @property
    def r3d_path(self) -> Path:
        return self.folder / f"{self.name}.r3d"

    @property
    def json_path(self) -> Path:
        return self.folder / f"{self.name}.json"

    def add_frame(self, rgb: np.ndarray, depth: np.ndarray, timestamp: float, camera_pose: np.ndarray,
                  joints: StretchJointState, intrinsics: np.ndarray | None = None) -> None:  # fmt: skip
        """One observation (landscape, as the policy saw it); ``camera_pose``: 4x4 camera link S in the robot's
        root frame."""
        if self._writer is None:
            h, w = rgb.shape[:2]
            k = intrinsics if intrinsics is not None else pinhole_intrinsics(w, h, iphone_fovy(w, h))
            self._writer = R3DWriter(self.r3d_path, w, h, depth.shape[1], depth.shape[0], k, fps=self.fps,
                                     extra_metadata={"source": "robot-server"})  # fmt: skip
            self._t0 = timestamp
        opening = float(np.clip(joints.gripper / GRIPPER_RANGE[1], 0.0, 1.0))
        written = pose.camera_link_to_file_pose(camera_pose, "landscape")
        self._writer.add_frame(rgb, depth.astype(np.float32), written, timestamp=timestamp - self._t0,
                               gripper=opening)  # fmt: skip

    def add_step(self, record: dict) -> None:
        self.steps.append(record)

    def close(self, summary: dict) -> None:
        if self._writer is not None:
            self._writer.close()
        payload = {**summary, "r3d": self.r3d_path.name if self._writer else None, "steps": self.steps}
        write_bytes_atomic(self.json_path, json.dumps(payload, indent=1, default=_jsonable).encode())

    def abort(self) -> None:
        if self._writer is not None:
            self._writer.abort()


def _jsonable(x: object) -> object:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, StretchJointState):
        return x.as_dict()
    raise TypeError(f"not JSON serializable: {type(x).__name__}")
