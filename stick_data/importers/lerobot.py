"""A LeRobot v3.0 dataset with a wrist camera and camera-pose states, as ``stick-data export-lerobot``
writes it: each episode becomes one trajectory again, in the folder it was exported from when the
episode rows say (``stick/home``, ``stick/env``, ``stick/recording``), else under ``--task/--home/--env``.
RGB comes back within the video codec's error, depth within the 12-bit quantisation step, labels
within float32 precision."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import lerobot, pose
from .. import trajectory as layout
from ..export_lerobot import DEPTH, GRIPPER, STATE, STATE_NAMES, WRIST, task_folder
from .base import Importer, ImportOptions, register_importer
from .writer import ImportFailure, TrajectoryData, to_depth_shape, to_model_frames, validate


def detect(src: Path) -> bool:
    return (src / lerobot.INFO_PATH).is_file()


def find(src: Path) -> list[tuple[lerobot.LeRobotDataset, dict]]:
    try:
        ds = lerobot.LeRobotDataset.open(src)
    except lerobot.LeRobotFormatError as e:
        raise ImportFailure(str(e)) from None
    return [(ds, ep) for ep in ds.episodes]


def describe(unit: tuple[lerobot.LeRobotDataset, dict]) -> str:
    ds, ep = unit
    return f"{ds.root} episode {ep['episode_index']}"


def _split_of(ds: lerobot.LeRobotDataset, index: int) -> bool:
    """True when the episode lies in the ``val`` split."""
    span = (ds.info.get("splits") or {}).get("val")
    if not span:
        return False
    start, stop = (int(x) for x in span.split(":"))
    return start <= index < stop


def _key(ds: lerobot.LeRobotDataset, ep: dict, options: ImportOptions) -> layout.TrajectoryKey:
    tasks = ep.get("tasks") or []
    task = options.task or (task_folder(tasks[0]) if tasks else None)
    home, env = options.home or ep.get("stick/home"), options.env or ep.get("stick/env")
    name = ep.get("stick/recording") or f"episode_{ep['episode_index']:06d}"
    if not (task and home and env):
        return options.key(name, ds.root / lerobot.EPISODES_PATH.format(chunk_index=0, file_index=0))
    return layout.TrajectoryKey(task, home, env, name, options.val or _split_of(ds, ep["episode_index"]))


def _camera_key(ds: lerobot.LeRobotDataset, depth: bool) -> str | None:
    preferred = DEPTH if depth else WRIST
    keys = [k for k in ds.video_keys() if ds.is_depth(k) == depth]
    return preferred if preferred in keys else (keys[0] if keys else None)


def load(unit: tuple[lerobot.LeRobotDataset, dict], src: Path, options: ImportOptions) -> TrajectoryData:
    ds, ep = unit
    info_path = ds.root / lerobot.INFO_PATH
    state_ft = ds.features.get(STATE) or {}
    if state_ft.get("names") != STATE_NAMES:
        raise ImportFailure(f"{info_path}: {STATE} is not a camera pose {STATE_NAMES} (names {state_ft.get('names')})")
    rgb_key, depth_key = _camera_key(ds, depth=False), _camera_key(ds, depth=True)
    if rgb_key is None:
        raise ImportFailure(f"{info_path}: no RGB video feature")
    rows = ds.data_rows(ep)
    if GRIPPER not in rows:
        raise ImportFailure(f"{info_path}: no {GRIPPER} column (the gripper opening per frame)")
    state = rows[STATE].astype(np.float64)
    world = pose.xyz_quat_to_matrix(state[:, :3], state[:, 3:])
    rel = pose.invert_transform(world[0]) @ world
    rel[0] = np.eye(4)
    warnings = []
    if depth_key is not None:
        quantizer = lerobot.DepthQuantizer.from_info(ds.features[depth_key].get("info") or {})
        depth = to_depth_shape(quantizer.dequantize(ds.episode_frames(depth_key, ep)))
    else:
        depth = np.full((len(rel), *layout.DEPTH_SHAPE), np.nan, np.float32)
        warnings.append("no depth video: depth stored as invalid (NaN)")
    axis = ep.get("stick/axis_change")
    if axis is None:
        axis = "landscape"
        warnings.append("axis change not recorded: assumed landscape")
    data = TrajectoryData(
        key=_key(ds, ep, options), rel=rel, gripper=rows[GRIPPER].reshape(-1).astype(np.float64),
        depth=depth, fps=float(ds.fps),
        info={"importer": "lerobot", "source": f"{ds.root.resolve()}#episode={ep['episode_index']}",
              "orientation": axis if axis in ("portrait", "landscape") else None, "axis_change": axis,
              "gripper_source": GRIPPER},
        rgb=to_model_frames(ds.episode_frames(rgb_key, ep)), warnings=warnings,
    )  # fmt: skip
    validate(data, describe(unit))
    return data


register_importer("lerobot", Importer(find=find, describe=describe, load=load, detect=detect))
