"""One trajectory folder of the HoNY contract from any importer, validated first, published atomically."""

from __future__ import annotations

import json
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .. import __version__, image, pose
from .. import trajectory as layout
from ..atomic import replace_folder
from ..inspection import check_label_values
from ..video import H264Writer


class ImportFailure(ValueError):
    """Bad input for one trajectory: the message names the file and the problem."""


@dataclass
class TrajectoryData:
    """Everything a trajectory folder holds, before it is written."""

    key: layout.TrajectoryKey
    rel: np.ndarray  # (N, 4, 4) relative camera poses, frame 0 the identity
    gripper: np.ndarray  # (N,) opening 0..1
    depth: np.ndarray  # (N, 192, 256) float32 metres
    fps: float
    info: dict  # importer, source, axis_change, ... for completed.txt
    rgb: np.ndarray | None = None  # (N, 256, 256, 3) uint8, encoded here ...
    video_file: Path | None = None  # ... or a 256x256 H.264 file of N frames copied as it is
    files: dict[str, Path] = field(default_factory=dict)  # other files copied verbatim (name -> source)
    labels_file: Path | None = None  # labels.json copied verbatim (it was validated to equal rel/gripper)
    depth_file: Path | None = None  # the LZFSE depth stream copied verbatim
    warnings: list[str] = field(default_factory=list)


def to_model_frames(frames: np.ndarray) -> np.ndarray:
    """Squash frames to the 256x256 the dataset stores (no crop, as the converter does)."""
    if frames.shape[1:3] == (image.MODEL_FRAME_SIZE, image.MODEL_FRAME_SIZE):
        return frames
    return np.stack([image.resize_to_model(f) for f in frames])


def to_depth_shape(planes: np.ndarray) -> np.ndarray:
    """Depth planes at 192x256; other sizes are resampled with nearest neighbours (no blending across edges)."""
    if planes.shape[1:] == layout.DEPTH_SHAPE:
        return planes.astype(np.float32, copy=False)
    size = layout.DEPTH_SHAPE[::-1]
    return np.stack([cv2.resize(p.astype(np.float32), size, interpolation=cv2.INTER_NEAREST) for p in planes])


def validate(t: TrajectoryData, where: str) -> None:
    """The contract a folder must meet; raises ImportFailure naming ``where`` (the source file)."""
    n = len(t.rel)
    if n == 0:
        raise ImportFailure(f"{where}: no frames")
    counts = {"labels": n, "gripper": len(t.gripper), "depth": len(t.depth)}
    if t.rgb is not None:
        counts["video"] = len(t.rgb)
    if len(set(counts.values())) > 1:
        raise ImportFailure(f"{where}: frame counts disagree: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if t.depth.shape[1:] != layout.DEPTH_SHAPE:
        raise ImportFailure(f"{where}: depth frames are {t.depth.shape[1:]}, expected {layout.DEPTH_SHAPE}")
    _, quats = pose.matrix_to_xyz_quat(t.rel) if np.isfinite(t.rel).all() else (None, np.zeros((n, 4)))
    problems = check_label_values(t.rel, quats, np.asarray(t.gripper, dtype=np.float64))
    if problems:
        raise ImportFailure(f"{where}: {problems[0].split(': ', 1)[-1]}")


def write_trajectory(t: TrajectoryData, root: Path, overwrite: bool = False) -> Path:
    """Write the folder in a hidden temporary beside its final place, then rename it into place."""
    final = t.key.folder(root)
    if (final / layout.COMPLETED).is_file() and not overwrite:
        raise FileExistsError(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        if t.video_file is not None:
            shutil.copyfile(t.video_file, tmp / layout.VIDEO)
        else:
            size = image.MODEL_FRAME_SIZE
            with H264Writer(tmp / layout.VIDEO, size, size, t.fps) as video:
                for frame in t.rgb:
                    video.write(frame)
        if t.depth_file is not None:
            shutil.copyfile(t.depth_file, tmp / layout.DEPTH)
        else:
            layout.write_planes(tmp / layout.DEPTH, t.depth.astype(np.float32))
        if t.labels_file is not None:
            shutil.copyfile(t.labels_file, tmp / layout.LABELS)
        else:
            (tmp / layout.LABELS).write_text(layout.labels_to_json(t.rel, t.gripper))
        for name, src in t.files.items():
            shutil.copyfile(src, tmp / name)
        info = {"converter": f"stick_data {__version__}", **t.info, "frames": len(t.rel), "fps": t.fps,
                "warnings": t.warnings}  # fmt: skip
        (tmp / layout.COMPLETED).write_text(json.dumps(info, indent=1) + "\n")  # written last
        replace_folder(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final
