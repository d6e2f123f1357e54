"""stretch_ai's demonstration recordings (``stretch/utils/data_tools/record.py``, FileDataRecorder).

One episode folder, ``<datadir>/<task>/<user>/<env>/<YYYY-mm-dd--HH-MM-SS>/``, holds the gripper
(D405) camera as ``gripper_compressed_video_h264.mp4`` (ffmpeg from PNGs at the recorder's fps, CRF 30)
and ``compressed_np_gripper_depth_float32.bin`` (LZFSE of the stacked float32 depth in metres, the
same size as the video frames), the same two for the head camera with a ``head_`` prefix,
``labels.json`` (per step: ``ee_cam_pose`` the 4x4 pose of ``gripper_camera_color_optical_frame`` in
the world, ``gripper`` the commanded opening 0..1, plus joint ``observations`` and ``actions``),
``configs.json`` (task, user and env names, ``num_frames``, git state), the empty
``rgb_rel_videos_exported.txt``, ``completed.txt`` (``Completed``) and, when the operator said so,
``success.txt`` (``Success`` or ``Failure``).

The wrist view of our dataset is the gripper camera: labels are its poses relative to the first
step with the optical-frame axis change (``pose.P_OPTICAL``); the head streams are not imported.
"""

from __future__ import annotations

import json
from pathlib import Path

import lzfse
import numpy as np

from .. import pose
from .. import trajectory as layout
from ..video import probe_video, read_video
from .base import Importer, ImportOptions, Skipped, key_from_path, register_importer
from .writer import ImportFailure, TrajectoryData, to_depth_shape, to_model_frames, validate

VIDEO = "gripper_compressed_video_h264.mp4"
DEPTH = "compressed_np_gripper_depth_float32.bin"
LABELS = "labels.json"
CONFIGS = "configs.json"
COMPLETED = "completed.txt"
SUCCESS = "success.txt"
HEAD_VIDEO = "head_compressed_video_h264.mp4"


def find(src: Path) -> list[Path]:
    return sorted({p.parent for p in src.rglob(VIDEO) if not any(x.startswith(".") for x in p.relative_to(src).parts)})


def detect(src: Path) -> bool:
    return src.is_dir() and bool(find(src))


def _json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ImportFailure(f"{path}: missing") from None
    except ValueError as e:
        raise ImportFailure(f"{path}: not JSON ({e})") from None


def _labels(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        steps = layout.frame_entries(_json(path), str(path))
    except ValueError as e:
        raise ImportFailure(str(e)) from None
    n = len(steps)
    try:
        poses = np.array([s["ee_cam_pose"] for s in steps], dtype=np.float64)
        gripper = np.array([s["gripper"] for s in steps], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as e:
        raise ImportFailure(f"{path}: malformed step ({type(e).__name__}: {e})") from None
    if poses.shape != (n, 4, 4) or not np.isfinite(poses).all():
        raise ImportFailure(f"{path}: ee_cam_pose is not a finite 4x4 matrix in every step")
    r = poses[:, :3, :3]
    if np.abs(r @ r.transpose(0, 2, 1) - np.eye(3)).max() > 1e-3:
        raise ImportFailure(f"{path}: ee_cam_pose rotation is not orthonormal")
    return poses, gripper


def load(folder: Path, src: Path, options: ImportOptions) -> TrajectoryData:
    success = folder / SUCCESS
    if success.is_file() and success.read_text().strip() != "Success" and not options.include_failures:
        raise Skipped(f"{success}: says {success.read_text().strip()!r} (--include-failures to import it)")
    if not (folder / COMPLETED).is_file():
        raise ImportFailure(f"{folder / COMPLETED}: missing (the recording was not finished)")
    configs = _json(folder / CONFIGS)
    if not isinstance(configs, dict):
        raise ImportFailure(f"{folder / CONFIGS}: not a JSON object")
    poses, gripper = _labels(folder / LABELS)
    n = len(poses)
    if configs.get("num_frames", n) != n:
        raise ImportFailure(f"{folder / CONFIGS}: num_frames {configs['num_frames']}, {LABELS} has {n} steps")
    try:
        info = probe_video(folder / VIDEO)
        frames = read_video(folder / VIDEO)
    except Exception as e:  # PyAV raises many types for damaged files
        raise ImportFailure(f"{folder / VIDEO}: not a readable video ({getattr(e, 'strerror', None) or e})") from None
    if len(frames) != n:
        raise ImportFailure(f"{folder / VIDEO}: {len(frames)} frames, {LABELS} has {n} steps")
    h, w = frames.shape[1:3]
    try:
        raw = lzfse.decompress((folder / DEPTH).read_bytes())
    except FileNotFoundError:
        raise ImportFailure(f"{folder / DEPTH}: missing") from None
    except Exception:
        raise ImportFailure(f"{folder / DEPTH}: not an LZFSE stream") from None
    if len(raw) != n * h * w * 4:
        raise ImportFailure(
            f"{folder / DEPTH}: {len(raw)} bytes, expected {n} float32 frames of {w}x{h} (the video size)"
        )
    depth = np.frombuffer(raw, np.float32).reshape(n, h, w)
    warnings = ["head camera streams not imported"] if (folder / HEAD_VIDEO).is_file() else []
    if (h * 4) != (w * 3):
        warnings.append(f"gripper frames {w}x{h} squashed to 256x256 and depth to 256x192")
    data = TrajectoryData(
        key=key_from_path(folder, src, options),
        rel=pose.relative_poses(poses, "optical"),
        gripper=gripper,
        depth=to_depth_shape(depth),
        fps=float(info.fps or 15.0),
        info={"importer": "stretch_ai", "source": str(folder.resolve()), "orientation": None,
              "axis_change": "optical", "gripper_source": "labels (commanded opening)",
              "success": success.read_text().strip() if success.is_file() else None},
        rgb=to_model_frames(frames),
        files={CONFIGS: folder / CONFIGS},
        warnings=warnings,
    )  # fmt: skip
    validate(data, str(folder / LABELS))
    return data


register_importer("stretch_ai", Importer(find=find, describe=str, load=load, detect=detect))
