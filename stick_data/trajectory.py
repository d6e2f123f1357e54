"""The dataset contract (HoNY layout, formats.md section 2): one reader and writer for it.

``<root>/<Task>/<Home>/<Env>[_val]/<recording>/`` holds one trajectory. Downstream stages
(pretraining, fine-tuning) read trajectories only through ``Trajectory`` and
``find_trajectories`` so the layout lives in one place.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import lzfse
import numpy as np

from . import pose

VIDEO = "compressed_video_h264.mp4"
DEPTH = "compressed_np_depth_float32.bin"
CONFIDENCE = "compressed_np_confs.bin"
LABELS = "labels.json"
METADATA = "metadata.json"
COMPLETED = "completed.txt"
ABANDONED = "abandoned.txt"

DEPTH_SHAPE = (192, 256)  # rows, cols of every stored depth frame
VAL_SUFFIX = "_val"


# ---------------------------------------------------------------- labels


def labels_to_json(rel: np.ndarray, gripper: np.ndarray) -> str:
    """``labels.json`` text: ``{"i": {"xyz", "quats" (xyzw), "gripper"}}``. Deterministic."""
    xyz, quats = pose.matrix_to_xyz_quat(rel)
    labels = {
        str(i): {"xyz": xyz[i].tolist(), "quats": quats[i].tolist(), "gripper": float(gripper[i])}
        for i in range(len(rel))
    }
    return json.dumps(labels)


def frame_entries(data: object, source: str) -> list:
    """The values of a per-frame JSON object ``{"0": ..., "1": ...}`` in frame order (labels.json, and the
    per-step labels other recorders write); raises ValueError naming ``source``."""
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{source}: not a non-empty JSON object")
    n = len(data)
    if sorted(data, key=lambda k: int(k) if k.isdigit() else -1) != [str(i) for i in range(n)]:
        raise ValueError(f"{source}: keys are not the frame indices 0..{n - 1}")
    return [data[str(i)] for i in range(n)]


def parse_labels(text: str | bytes, source: str = LABELS) -> tuple[np.ndarray, np.ndarray]:
    """Parse ``labels.json`` into ``(rel (N,4,4), gripper (N,))``; raises ValueError naming the problem."""
    entries = frame_entries(json.loads(text), source)
    n = len(entries)
    try:
        xyz = np.array([e["xyz"] for e in entries], dtype=np.float64)
        quats = np.array([e["quats"] for e in entries], dtype=np.float64)
        gripper = np.array([e["gripper"] for e in entries], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{source}: malformed entry ({e})") from None
    if xyz.shape != (n, 3) or quats.shape != (n, 4) or gripper.shape != (n,):
        raise ValueError(f"{source}: wrong field sizes")
    try:
        return pose.xyz_quat_to_matrix(xyz, quats), gripper
    except ValueError as e:  # zero or non-finite quaternion
        raise ValueError(f"{source}: {e}") from None


# ---------------------------------------------------------------- stacked planes


def write_planes(path: Path, planes: np.ndarray) -> None:
    path.write_bytes(lzfse.compress(np.ascontiguousarray(planes).tobytes()))


def read_planes(path: Path, dtype: type, shape: tuple[int, int] = DEPTH_SHAPE) -> np.ndarray:
    raw = lzfse.decompress(path.read_bytes())
    frame_bytes = shape[0] * shape[1] * np.dtype(dtype).itemsize
    if len(raw) % frame_bytes:
        raise ValueError(f"{path}: {len(raw)} bytes is not a whole number of {shape} {np.dtype(dtype).name} frames")
    return np.frombuffer(raw, dtype=dtype).reshape(-1, *shape)


# ---------------------------------------------------------------- one trajectory


@dataclass(frozen=True)
class TrajectoryKey:
    """Where a trajectory sits in the layout."""

    task: str
    home: str
    env: str  # without the _val suffix
    name: str
    val: bool

    def folder(self, root: str | os.PathLike) -> Path:
        return Path(root) / self.task / self.home / (self.env + (VAL_SUFFIX if self.val else "")) / self.name


class Trajectory:
    """Read access to one trajectory folder (ours or the original Dobb-E scripts')."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)

    @property
    def completed(self) -> bool:
        return (self.folder / COMPLETED).is_file()

    def key(self, root: str | os.PathLike) -> TrajectoryKey:
        parts = self.folder.relative_to(root).parts
        if len(parts) != 4:
            raise ValueError(f"{self.folder}: not at <Task>/<Home>/<Env>/<recording> under {root}")
        task, home, env, name = parts
        val = env.endswith(VAL_SUFFIX)
        return TrajectoryKey(task, home, env[: -len(VAL_SUFFIX)] if val else env, name, val)

    def labels(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rel (N, 4, 4), gripper (N,))``."""
        path = self.folder / LABELS
        return parse_labels(path.read_bytes(), str(path))

    def actions(self, k: int = 8) -> np.ndarray:
        rel, gripper = self.labels()
        return pose.relative_actions(rel, gripper, k)

    def depth(self) -> np.ndarray:
        """``(N, 192, 256)`` float32 metres, invalid pixels as stored (NaN/inf/0)."""
        return read_planes(self.folder / DEPTH, np.float32)

    def confidence(self) -> np.ndarray | None:
        path = self.folder / CONFIDENCE
        return read_planes(path, np.uint8) if path.is_file() else None

    def video_path(self) -> Path:
        return self.folder / VIDEO

    def metadata(self) -> dict | None:
        path = self.folder / METADATA
        return json.loads(path.read_text()) if path.is_file() else None

    def conversion_info(self) -> dict:
        """What the converter recorded in ``completed.txt`` (empty for other writers)."""
        try:
            info = json.loads((self.folder / COMPLETED).read_text())
        except (OSError, ValueError):
            return {}
        return info if isinstance(info, dict) else {}


def find_trajectories(root: str | os.PathLike, include_incomplete: bool = False) -> list[Trajectory]:
    """Every trajectory folder under ``root`` (depth 4), sorted; by default completed ones only.

    A folder counts as a trajectory if it holds a video or labels; hidden folders (the
    converter's temporary ones) are never returned.
    """
    root = Path(root)
    found = []
    for folder in sorted(root.glob("*/*/*/*")):
        if not folder.is_dir() or any(p.startswith(".") for p in folder.relative_to(root).parts):
            continue
        if not ((folder / VIDEO).exists() or (folder / LABELS).exists() or (folder / COMPLETED).exists()):
            continue
        t = Trajectory(folder)
        if include_incomplete or t.completed:
            found.append(t)
    return found


def files_named(root: str | os.PathLike, name: str):
    """Every file called ``name`` below ``root``, through symbolic links too (a corpus subset is often a folder
    of links into the corpus, which ``Path.rglob`` would not enter)."""
    for folder, _, files in os.walk(root, followlinks=True):
        if name in files:
            yield Path(folder) / name
