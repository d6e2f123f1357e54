"""``stick-data export-lerobot``: a HoNY dataset -> a LeRobot v3.0 dataset (one episode per trajectory).

Per frame: ``observation.images.wrist`` (the 256x256 RGB video), ``observation.images.depth`` (LeRobot's
depth convention: 12-bit log-quantised codes in a lossless gray12le HEVC stream), ``observation.state``
(the camera pose relative to the first frame, ``[x, y, z, qx, qy, qz, qw]`` as in labels.json),
``observation.gripper`` (the opening, 0 closed .. 1 open) and ``action`` (the 7-number relative action of
formats.md section 3 over ``action_steps`` frames at the exported rate; the last frames, which have no
later frame, hold still with their own opening). Tasks are the task folder names with spaces for
underscores. Training trajectories come first, then the validation ones (``splits``).

The dataset is built in a hidden folder beside ``--out`` and renamed into place when complete.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, lerobot, pose
from . import trajectory as layout
from .atomic import replace_folder
from .contract import ACTION_AXES
from .inspection import check_trajectory
from .measures import trajectory_fps
from .progress import progress_bar
from .video import iter_video

WRIST = "observation.images.wrist"
DEPTH = "observation.images.depth"
STATE = "observation.state"
GRIPPER = "observation.gripper"
ACTION = "action"
STATE_NAMES = ["x", "y", "z", "qx", "qy", "qz", "qw"]
EXPORT_RATES = (30, 15)
STATS_PIXEL_STRIDE = 4  # image statistics on every 4th pixel each way (LeRobot downsamples too)


def task_string(folder_name: str) -> str:
    """``Drawer_Opening`` -> ``Drawer Opening`` (LeRobot tasks are text); ``task_folder`` inverts it."""
    return folder_name.replace("_", " ")


def task_folder(task: str) -> str:
    return "_".join(task.split())


def features(fps: int, depth: lerobot.DepthQuantizer) -> dict:
    def vector(names: list[str]) -> dict:
        return {"dtype": "float32", "shape": [len(names)], "names": names}

    def video(spec: lerobot.VideoSpec, canonical: str, extra: dict) -> dict:
        return {"dtype": "video", "shape": [spec.height, spec.width, spec.channels],
                "names": ["height", "width", "channels"], "info": spec.info(fps, canonical) | extra}  # fmt: skip

    return {
        WRIST: video(lerobot.RGB_VIDEO, "h264", {}),
        DEPTH: video(lerobot.DEPTH_VIDEO, "hevc", depth.info() | {"depth_unit": "m"}),
        STATE: vector(STATE_NAMES),
        GRIPPER: {"dtype": "float32", "shape": [1], "names": ["opening"]},
        ACTION: vector(list(ACTION_AXES)),
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        **{name: {"dtype": "int64", "shape": [1], "names": None} for name in lerobot.INDEX_FEATURES},
    }


# ---------------------------------------------------------------- one trajectory -> arrays


@dataclass
class EpisodeArrays:
    state: np.ndarray  # (n, 7) float32
    gripper: np.ndarray  # (n,) float32
    action: np.ndarray  # (n, 7) float32
    rgb: np.ndarray  # (n, 256, 256, 3) uint8
    depth_codes: np.ndarray  # (n, 192, 256) uint16


def source_step(src_fps: float, fps: int, where: Path) -> int:
    step = src_fps / fps
    if step < 1 - 1e-6 or abs(step - round(step)) > 1e-6:
        raise ValueError(f"{where}: recorded at {src_fps:g} fps, which is not a multiple of {fps} fps")
    return int(round(step))


def hold_padded_actions(rel: np.ndarray, gripper: np.ndarray, k: int) -> np.ndarray:
    """Actions of formats.md for every frame; the last k frames (no frame k later) hold still."""
    actions = pose.relative_actions(rel, gripper, k)
    hold = np.zeros((len(rel) - len(actions), 7))
    hold[:, 6] = gripper[len(actions) :]
    return np.concatenate([actions, hold]) if len(actions) else hold


def episode_arrays(t: layout.Trajectory, fps: int, action_steps: int, depth: lerobot.DepthQuantizer) -> EpisodeArrays:
    rel, grip = t.labels()
    step = source_step(trajectory_fps(t), fps, t.folder)
    keep = np.arange(0, len(rel), step)
    rel, grip = rel[keep], grip[keep]
    xyz, quats = pose.matrix_to_xyz_quat(rel)
    rgb = np.stack([f for i, f in enumerate(iter_video(t.video_path())) if i % step == 0])
    if rgb.shape[1:] != (256, 256, 3):
        raise ValueError(f"{t.video_path()}: frames are {rgb.shape[2]}x{rgb.shape[1]}, expected 256x256")
    return EpisodeArrays(
        state=np.concatenate([xyz, quats], axis=1).astype(np.float32),
        gripper=grip.astype(np.float32),
        action=hold_padded_actions(rel, grip, action_steps).astype(np.float32),
        rgb=rgb,
        depth_codes=depth.quantize(t.depth()[keep]),
    )


def episode_stats(e: EpisodeArrays, ids: dict[str, np.ndarray], timestamps: np.ndarray,
                  depth: lerobot.DepthQuantizer) -> dict[str, dict]:  # fmt: skip
    s = STATS_PIXEL_STRIDE
    rgb = np.moveaxis(e.rgb[:, ::s, ::s], -1, 1).astype(np.float32) / 255.0
    # Depth statistics in metres as LeRobot reads the codes back (code 0 as depth_min).
    metres = depth.dequantize(e.depth_codes[:, ::s, ::s])
    metres = np.where(e.depth_codes[:, ::s, ::s] == 0, np.float32(depth.depth_min), metres)[:, None]
    return {
        WRIST: lerobot.feature_stats(rgb, image=True),
        DEPTH: lerobot.feature_stats(metres, image=True),
        STATE: lerobot.feature_stats(e.state),
        GRIPPER: lerobot.feature_stats(e.gripper),
        ACTION: lerobot.feature_stats(e.action),
        "timestamp": lerobot.feature_stats(timestamps),
        **{name: lerobot.feature_stats(v) for name, v in ids.items()},
    }


# ---------------------------------------------------------------- files that roll over


class _RollingFiles:
    """chunk/file indices for one kind of file: a new file once the current one passes the size
    limit (checked between episodes, so an episode never spans two files), a new chunk every
    ``chunks_size`` files."""

    def __init__(self, limit_bytes: float, chunks_size: int):
        self.limit, self.chunks_size = limit_bytes, chunks_size
        self.number = 0  # files started before the current one

    def indices(self) -> tuple[int, int]:
        return divmod(self.number, self.chunks_size)

    def needs_new(self, current_bytes: int) -> bool:
        return current_bytes >= self.limit

    def advance(self) -> None:
        self.number += 1


class _VideoFiles:
    def __init__(self, out: Path, key: str, spec: lerobot.VideoSpec, fps: int, limit_bytes: float, chunks_size: int):
        self.out, self.key, self.spec, self.fps = out, key, spec, fps
        self.files = _RollingFiles(limit_bytes, chunks_size)
        self.writer: lerobot.VideoStreamWriter | None = None

    def begin_episode(self) -> dict:
        if self.writer is not None and self.files.needs_new(self.writer.bytes):
            self.writer.close()
            self.writer = None
            self.files.advance()
        chunk, file = self.files.indices()
        if self.writer is None:
            path = self.out / lerobot.VIDEO_PATH.format(video_key=self.key, chunk_index=chunk, file_index=file)
            self.writer = lerobot.VideoStreamWriter(path, self.spec, self.fps)
        return {f"videos/{self.key}/chunk_index": chunk, f"videos/{self.key}/file_index": file,
                f"videos/{self.key}/from_timestamp": self.writer.frames / self.fps}  # fmt: skip

    def write(self, frames: np.ndarray) -> dict:
        for f in frames:
            self.writer.write(f)
        return {f"videos/{self.key}/to_timestamp": self.writer.frames / self.fps}

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


class _DataFiles:
    def __init__(self, out: Path, limit_bytes: float, chunks_size: int):
        self.out = out
        self.files = _RollingFiles(limit_bytes, chunks_size)
        self.tables: list = []
        self.bytes = 0

    def add(self, table) -> dict:
        if self.tables and self.files.needs_new(self.bytes):
            self.flush()
            self.files.advance()
        self.tables.append(table)
        self.bytes += table.nbytes
        chunk, file = self.files.indices()
        return {"data/chunk_index": chunk, "data/file_index": file}

    def flush(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.tables:
            chunk, file = self.files.indices()
            path = self.out / lerobot.DATA_PATH.format(chunk_index=chunk, file_index=file)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.concat_tables(self.tables), path)
        self.tables, self.bytes = [], 0


def data_table(e: EpisodeArrays, ids: dict[str, np.ndarray], timestamps: np.ndarray):
    import pyarrow as pa

    def fixed(a: np.ndarray) -> pa.Array:
        return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1), pa.float32()), a.shape[1])

    columns = {STATE: fixed(e.state), GRIPPER: pa.array(e.gripper, pa.float32()), ACTION: fixed(e.action),
               "timestamp": pa.array(timestamps, pa.float32())}  # fmt: skip
    columns |= {name: pa.array(v, pa.int64()) for name, v in ids.items()}
    return pa.table(columns)


def tasks_table(tasks: list[str]):
    """``meta/tasks.parquet`` as pandas writes a frame indexed by ``task`` (LeRobot reads it with pandas)."""
    import pyarrow as pa

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],  # fmt: skip
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def episodes_table(rows: list[dict]):
    import pyarrow as pa

    columns: dict[str, list] = {}
    for row in rows:
        for k, v in row.items():
            columns.setdefault(k, []).append(v.tolist() if isinstance(v, np.ndarray) else v)
    return pa.table({k: pa.array(v) for k, v in columns.items()})


# ---------------------------------------------------------------- the dataset


@dataclass
class ExportOptions:
    out: Path
    fps: int = 30
    repo_id: str | None = None
    action_steps: int = 1
    overwrite: bool = False
    video_files_size_mb: float = lerobot.VIDEO_FILES_SIZE_MB
    data_files_size_mb: float = lerobot.DATA_FILES_SIZE_MB
    chunks_size: int = lerobot.CHUNKS_SIZE
    depth: lerobot.DepthQuantizer = field(default_factory=lerobot.DepthQuantizer)

    def target(self) -> Path:
        return self.out / self.repo_id if self.repo_id else self.out


@dataclass
class ExportResult:
    path: Path
    episodes: int
    frames: int
    skipped: list[str]  # "folder: reason"


def _ordered(root: Path) -> list[layout.Trajectory]:
    found = layout.find_trajectories(root)
    return sorted(found, key=lambda t: (t.key(root).val, str(t.folder)))


def export_dataset(root: str | Path, options: ExportOptions, progress: bool = True) -> ExportResult:
    """Write the LeRobot dataset; trajectories that fail the HoNY checks are left out and reported."""
    root = Path(root)
    if options.fps not in EXPORT_RATES:
        raise ValueError(f"fps must be one of {EXPORT_RATES}, got {options.fps}")
    final = options.target()
    if final.exists() and not options.overwrite:
        raise ValueError(f"{final}: already exists (use --overwrite to replace it)")
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        result = _write(root, tmp, options, progress)
        result.path = replace_folder(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return result


def _write(root: Path, out: Path, o: ExportOptions, progress: bool) -> ExportResult:
    mb = 1024 * 1024
    videos = {WRIST: _VideoFiles(out, WRIST, lerobot.RGB_VIDEO, o.fps, o.video_files_size_mb * mb, o.chunks_size),
              DEPTH: _VideoFiles(out, DEPTH, lerobot.DEPTH_VIDEO, o.fps, o.video_files_size_mb * mb, o.chunks_size)}  # fmt: skip
    data = _DataFiles(out, o.data_files_size_mb * mb, o.chunks_size)
    tasks: list[str] = []
    rows: list[dict] = []
    all_stats: list[dict] = []
    skipped: list[str] = []
    val_start = None
    frames = 0
    trajectories = _ordered(root)
    for t in progress_bar(trajectories, unit="traj", desc="export", disable=not progress):
        key = t.key(root)
        problems = check_trajectory(t, quick=True).problems
        try:
            if problems:
                raise ValueError(f"{t.folder}: {problems[0]}")
            e = episode_arrays(t, o.fps, o.action_steps, o.depth)
        except (OSError, ValueError) as err:
            skipped.append(str(err))
            continue
        if key.val and val_start is None:
            val_start = len(rows)
        task = task_string(key.task)
        if task not in tasks:
            tasks.append(task)
        n, index = len(e.state), len(rows)
        ids = {"frame_index": np.arange(n), "episode_index": np.full(n, index),
               "index": np.arange(frames, frames + n), "task_index": np.full(n, tasks.index(task))}  # fmt: skip
        timestamps = (np.arange(n) / o.fps).astype(np.float32)
        row = {"episode_index": index, "tasks": [task], "length": n}
        row |= data.add(data_table(e, ids, timestamps))
        row |= {"dataset_from_index": frames, "dataset_to_index": frames + n}
        for name, frames_of in ((WRIST, e.rgb), (DEPTH, e.depth_codes)):
            row |= videos[name].begin_episode()
            row |= videos[name].write(frames_of)
        row |= {"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0}
        stats = episode_stats(e, ids, timestamps, o.depth)
        all_stats.append(stats)
        row |= {f"stats/{feature}/{k}": v for feature, s in stats.items() for k, v in s.items()}
        # Where the episode came from, so an import puts it back in the same folder.
        row |= {"stick/home": key.home, "stick/env": key.env, "stick/recording": key.name,
                "stick/axis_change": t.conversion_info().get("axis_change", "landscape")}  # fmt: skip
        rows.append(row)
        frames += n
    for v in videos.values():
        v.close()
    data.flush()
    if not rows:
        raise ValueError(f"{root}: no trajectory could be exported" + (f" ({skipped[0]})" if skipped else ""))
    _write_meta(out, o, rows, tasks, all_stats, frames, val_start)
    return ExportResult(out, len(rows), frames, skipped)


def _write_meta(out: Path, o: ExportOptions, rows: list[dict], tasks: list[str], all_stats: list[dict],
                frames: int, val_start: int | None) -> None:  # fmt: skip
    import pyarrow.parquet as pq

    n = len(rows)
    splits = {"train": f"0:{val_start if val_start is not None else n}"}
    if val_start is not None:
        splits["val"] = f"{val_start}:{n}"
    info = {
        "codebase_version": lerobot.CODEBASE_VERSION,
        "robot_type": "dobbe_stick",
        "total_episodes": n,
        "total_frames": frames,
        "total_tasks": len(tasks),
        "chunks_size": o.chunks_size,
        "data_files_size_in_mb": o.data_files_size_mb,
        "video_files_size_in_mb": o.video_files_size_mb,
        "fps": o.fps,
        "splits": splits,
        "data_path": lerobot.DATA_PATH,
        "video_path": lerobot.VIDEO_PATH,
        "features": features(o.fps, o.depth),
        # What an action row means, which no LeRobot key says: the motion over this many exported frames.
        "stick/action_steps": o.action_steps,
    }
    meta = out / "meta"
    (meta / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
    (meta / "info.json").write_text(json.dumps(info, indent=4) + "\n")
    aggregate = {name: lerobot.aggregate_stats([s[name] for s in all_stats]) for name in all_stats[0]}
    (meta / "stats.json").write_text(json.dumps(lerobot.stats_to_json(aggregate), indent=4) + "\n")
    pq.write_table(tasks_table(tasks), out / lerobot.TASKS_PATH)
    pq.write_table(episodes_table(rows), out / lerobot.EPISODES_PATH.format(chunk_index=0, file_index=0))
    card = (f"# {o.repo_id or out.name}\n\nLeRobot {lerobot.CODEBASE_VERSION} dataset of Stick demonstrations, "
            f"written by stick_data {__version__} (`stick-data export-lerobot`): {n} episodes, {frames} frames "
            f"at {o.fps} fps, tasks: {', '.join(tasks)}.\n")  # fmt: skip
    (out / "README.md").write_text(card)


# ---------------------------------------------------------------- CLI


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export-lerobot",
        help="write a HoNY dataset as a LeRobot v3.0 dataset",
        description="Export every complete trajectory under ROOT as one episode of a LeRobot v3.0 dataset "
        "(wrist RGB video, depth video, camera pose state, 7-D relative actions, tasks from the task "
        "folders, statistics with quantiles). Trajectories that fail `stick-data check` are left out and "
        "listed. Exit code 0 when every trajectory was exported.",
    )
    p.add_argument("root", type=Path, metavar="ROOT", help="HoNY dataset root")
    p.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="dataset folder (or its parent with --repo-id)"
    )
    p.add_argument("--fps", type=int, choices=EXPORT_RATES, default=30, help="exported frame rate (default 30)")
    p.add_argument(
        "--repo-id", metavar="NAME", help="e.g. user/stick_drawer: written to DIR/NAME, as LeRobot's cache lays it out"
    )
    p.add_argument("--action-steps", type=int, default=1, metavar="K",
                   help="each action spans K exported frames (default 1)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.action_steps < 1:
        print("stick-data export-lerobot: --action-steps must be >= 1", file=sys.stderr)
        return 2
    options = ExportOptions(out=args.out, fps=args.fps, repo_id=args.repo_id, action_steps=args.action_steps,
                            overwrite=args.overwrite)  # fmt: skip
    t0 = time.perf_counter()
    try:
        result = export_dataset(args.root, options, progress=not args.quiet)
    except ValueError as e:
        print(f"stick-data export-lerobot: {e}", file=sys.stderr)
        return 2
    for reason in result.skipped:
        print(f"skipped {reason}", file=sys.stderr)
    print(f"{result.episodes} episodes, {result.frames} frames at {args.fps} fps -> {result.path} "
          f"({len(result.skipped)} skipped, {time.perf_counter() - t0:.1f} s)")  # fmt: skip
    return 1 if result.skipped else 0
