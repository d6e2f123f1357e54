"""``robot-server run ... view=rerun``: what the robot saw and did, step by step, in Rerun.

Each episode is one Rerun recording: per step the camera RGB and depth exactly as the policy got them, the
predicted action, the planned camera goal and the joint targets, the gripper command, and why a step was
refused; at the end, the end reason. It streams to a Rerun viewer already listening on this machine
(``rerun`` started beforehand, gRPC port ``VIEWER_PORT``), or else is saved as ``<log_dir>/episode_NNN.rrd``
to open later (``rerun episode_000.rrd``). Same interface as ``episode_log.EpisodeRecorder`` (``add_frame``,
``add_step``, ``close``, ``abort``), so the loop feeds both alike; ``rerun-sdk`` is the ``[view]`` extra.
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np

from hardware.stretch import StretchJointState

VIEWER_HOST, VIEWER_PORT = "127.0.0.1", 9876  # rerun's default gRPC port; only ever this machine
ACTION_AXES = ("x", "y", "z", "rx", "ry", "rz", "gripper")


def viewer_listening(host: str = VIEWER_HOST, port: int = VIEWER_PORT, timeout_s: float = 0.2) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


class RerunEpisode:
    """One episode as a Rerun recording, streamed to a local viewer or saved to ``folder/name.rrd``."""

    def __init__(self, folder: str | Path | None, name: str, stream: bool | None = None):
        try:
            import rerun as rr
        except ImportError:
            raise ValueError("view=rerun needs the rerun-sdk package: pip install 'dobbe-home[view]'") from None
        self.rr = rr
        self.rec = rr.RecordingStream("robot_server", recording_id=name)
        stream = viewer_listening() if stream is None else stream
        self.path: Path | None = None
        if stream:
            self.rec.connect_grpc()  # the SDK's own default: this machine's viewer on VIEWER_PORT
        else:
            if folder is None:
                raise ValueError("view=rerun with no viewer running saves .rrd files: it needs a log_dir")
            self.path = Path(folder) / f"{name}.rrd"
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(str(self.path))
        self._frame = 0

    def add_frame(self, rgb: np.ndarray, depth: np.ndarray, timestamp: float, camera_pose: np.ndarray,
                  joints: StretchJointState, intrinsics: np.ndarray | None = None) -> None:  # fmt: skip
        rr, rec = self.rr, self.rec
        rec.set_time("step", sequence=self._frame)
        rec.log("camera/rgb", rr.Image(rgb).compress(jpeg_quality=90))
        rec.log("camera/depth", rr.DepthImage(np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0), meter=1.0))
        rec.log("world/camera", rr.Transform3D(translation=camera_pose[:3, 3], mat3x3=camera_pose[:3, :3]))
        for name, value in joints.as_dict().items():
            rec.log(f"joints/{name}", rr.Scalars([float(value)]))

    def add_step(self, record: dict) -> None:
        rr, rec = self.rr, self.rec
        rec.set_time("step", sequence=self._frame)
        if record.get("action") is not None:
            for axis, value in zip(ACTION_AXES, record["action"], strict=True):
                rec.log(f"action/{axis}", rr.Scalars([float(value)]))
        goal = record.get("camera_goal")
        if goal is not None:
            goal = np.asarray(goal)
            rec.log("world/goal", rr.Transform3D(translation=goal[:3, 3], mat3x3=goal[:3, :3]))
        for name, value in (record.get("targets") or {}).items():
            rec.log(f"targets/{name}", rr.Scalars([float(value)]))
        rec.log("gripper_closed", rr.Scalars([float(record.get("gripper_closed", False))]))
        level = rr.TextLogLevel.INFO if record.get("targets") is not None else rr.TextLogLevel.WARN
        rec.log("log", rr.TextLog(f"step {record.get('index')}: {record.get('reason')}", level=level))
        self._frame += 1

    def close(self, summary: dict) -> None:
        message = f"end: {summary.get('end_reason')}{': ' + summary['message'] if summary.get('message') else ''}"
        self.rec.log("log", self.rr.TextLog(message, level=self.rr.TextLogLevel.INFO))
        self.rec.flush()
        self.rec.disconnect()

    def abort(self) -> None:
        self.rec.disconnect()


class Recorders:
    """Several episode recorders fed as one (the episode log and the Rerun view)."""

    def __init__(self, *recorders):
        self.recorders = [r for r in recorders if r is not None]

    def add_frame(self, *args, **kwargs) -> None:
        for r in self.recorders:
            r.add_frame(*args, **kwargs)

    def add_step(self, record: dict) -> None:
        for r in self.recorders:
            r.add_step(record)

    def close(self, summary: dict) -> None:
        for r in self.recorders:
            r.close(summary)

    def abort(self) -> None:
        for r in self.recorders:
            r.abort()
