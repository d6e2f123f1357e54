"""The original Dobb-E processed folders: ``compressed_video_h264.mp4`` + depth + ``labels.json``.

The original scripts wrote the same files as our converter (formats.md section 2) and marked a folder
with ``rgb_rel_videos_exported.txt`` once its video and relative poses were exported; ``completed.txt``,
when there, is plain text rather than our JSON record. Folders with the marker are trusted to be
whole after a demux of the video; folders without it get every frame decoded. The files are checked
and copied byte for byte. ``relative_poses.pkl`` is never read: unpickling a downloaded file runs code,
and ``labels.json`` holds the same poses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import pose
from .. import trajectory as layout
from ..inspection import check_planes, check_video
from ..r3d import R3DError, R3DMetadata
from .base import Importer, ImportOptions, key_from_path, register_importer
from .writer import ImportFailure, TrajectoryData, validate

EXPORTED_MARKER = "rgb_rel_videos_exported.txt"
ORIGINAL_ORIENTATION = "portrait"  # the public HoNY data was recorded with the phone upright (app < 1.10.1)


def find(src: Path) -> list[Path]:
    folders = {p.parent for p in src.rglob(layout.LABELS) if (p.parent / layout.VIDEO).is_file()}
    return sorted(f for f in folders if not any(part.startswith(".") for part in f.relative_to(src).parts))


def detect(src: Path) -> bool:
    return src.is_dir() and bool(find(src))


def _known_axis_change(name: object) -> bool:
    try:
        pose.axis_change_matrix(name)
    except (ValueError, TypeError):
        return False
    return True


def _orientation(folder: Path, options: ImportOptions, warnings: list[str]) -> tuple[str, float | None]:
    """Which axis change the labels used, and the fps, from what the folder records."""
    try:
        record = json.loads((folder / layout.COMPLETED).read_text())
    except (OSError, ValueError):
        record = None
    if isinstance(record, dict) and _known_axis_change(record.get("axis_change")):
        return record["axis_change"], record.get("fps")
    if (folder / layout.METADATA).is_file():
        try:
            md = R3DMetadata.from_json(json.loads((folder / layout.METADATA).read_text()), folder / layout.METADATA)
            return md.orientation, md.fps
        except (R3DError, ValueError) as e:
            raise ImportFailure(f"{folder / layout.METADATA}: {getattr(e, 'problem', e)}") from None
    if options.axis_change:
        return options.axis_change, None
    warnings.append(f"orientation not recorded: assumed {ORIGINAL_ORIENTATION} (--axis-change to say otherwise)")
    return ORIGINAL_ORIENTATION, None


def load(folder: Path, src: Path, options: ImportOptions) -> TrajectoryData:
    key = key_from_path(folder, src, options)
    warnings: list[str] = []
    for name in (layout.VIDEO, layout.DEPTH, layout.LABELS):
        if not (folder / name).is_file():
            raise ImportFailure(f"{folder / name}: missing")
    try:
        rel, gripper = layout.parse_labels((folder / layout.LABELS).read_bytes(), str(folder / layout.LABELS))
    except ValueError as e:
        raise ImportFailure(str(e) if str(folder) in str(e) else f"{folder / layout.LABELS}: {e}") from None
    depth, problems = check_planes(folder / layout.DEPTH, np.float32)
    if problems:
        raise ImportFailure(f"{folder}/{problems[0]}")
    if (folder / layout.CONFIDENCE).is_file():
        conf, problems = check_planes(folder / layout.CONFIDENCE, np.uint8)
        if problems:
            raise ImportFailure(f"{folder}/{problems[0]}")
        if len(conf) != len(rel):
            raise ImportFailure(f"{folder / layout.CONFIDENCE}: {len(conf)} frames, {layout.LABELS} has {len(rel)}")
    frames, problems = check_video(folder / layout.VIDEO, quick=(folder / EXPORTED_MARKER).is_file())
    if problems:
        raise ImportFailure(f"{folder}/{problems[0]}")
    if frames != len(rel):
        raise ImportFailure(f"{folder / layout.VIDEO}: {frames} frames, {layout.LABELS} has {len(rel)}")
    orientation, fps = _orientation(folder, options, warnings)
    if fps is None:
        from ..video import probe_video

        fps = probe_video(folder / layout.VIDEO).fps or 30.0
    copied = {name: folder / name for name in (layout.CONFIDENCE, layout.METADATA) if (folder / name).is_file()}
    data = TrajectoryData(
        key=key, rel=rel, gripper=gripper, depth=depth, fps=float(fps),
        info={"importer": "dobbe", "source": str(folder.resolve()), "orientation": orientation,
              "axis_change": orientation, "gripper_source": "labels"},
        video_file=folder / layout.VIDEO, labels_file=folder / layout.LABELS, depth_file=folder / layout.DEPTH,
        files=copied, warnings=warnings,
    )  # fmt: skip
    validate(data, str(folder / layout.LABELS))
    return data


register_importer("dobbe", Importer(find=find, describe=str, load=load, detect=detect))
