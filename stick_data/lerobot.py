"""The LeRobot dataset format v3.0: what its files hold, written and read without the ``lerobot`` package.

LeRobot (>= 0.5) needs Python >= 3.12 and a CUDA torch, and 0.4.4 (the last release for Python 3.11)
pins torch < 2.11, so it cannot live beside our CPU torch; its v3.0 layout is plain parquet, JSON and
MP4, so we write and read it with pyarrow and PyAV (``tests/test_stick_data_lerobot_real.py`` reads an
export with real LeRobot 0.4.4 in a venv of its own). The facts
below mirror LeRobot's own writer (``lerobot/datasets/utils.py`` paths and sizes,
``dataset_metadata.py`` episode columns, ``compute_stats.py`` statistics, ``video_utils.py``
``get_video_info``, ``configs/video.py`` and ``depth_utils.py`` for depth):

- ``meta/info.json``: codebase_version "v3.0", fps, features (dtype, shape, names; videos carry an
  ``info`` block of ``video.*`` keys, ``has_audio`` and ``is_depth_map``), path templates,
  ``chunks_size``, file size limits, ``splits`` as ``"start:end"`` episode ranges.
- ``data/chunk-XXX/file-YYY.parquet``: one row per frame; vectors are fixed-size lists, scalars plain
  columns; ``timestamp`` float32, the index columns int64. Videos are not in the parquet.
- ``videos/<key>/chunk-XXX/file-YYY.mp4``: several episodes one after another in one stream; an
  episode's frame i sits at ``from_timestamp + i / fps``.
- ``meta/episodes/chunk-XXX/file-YYY.parquet``: one row per episode with its file indices, frame range,
  video time range and ``stats/<feature>/<stat>`` columns; ``meta/stats.json`` the aggregate;
  ``meta/tasks.parquet`` the task strings (pandas index ``task``) and their ``task_index``.
- Depth: 12-bit codes, log quantised between ``depth_min`` and ``depth_max`` with ``shift``, in a
  ``gray12le`` HEVC stream encoded lossless (LeRobot's ``DepthEncoderConfig``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000  # files per chunk folder
DATA_FILES_SIZE_MB = 100
VIDEO_FILES_SIZE_MB = 200
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE + ".parquet"
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(q * 100):02d}" for q in QUANTILES)  # q01 q10 q50 q90 q99, as LeRobot names them
INDEX_FEATURES = ("frame_index", "episode_index", "index", "task_index")

# Depth quantisation of LeRobot's DepthEncoderConfig (configs/video.py).
DEPTH_BITS = 12
DEPTH_QMAX = (1 << DEPTH_BITS) - 1


class LeRobotFormatError(ValueError):
    """A file of a LeRobot dataset does not hold what the format says."""


# ---------------------------------------------------------------- depth codes


@dataclass(frozen=True)
class DepthQuantizer:
    """Metres <-> 12-bit codes: ``code = rint((log(d + shift) - log(min + shift)) / (log(max + shift) -
    log(min + shift)) * 4095)``. Invalid depth (NaN, inf, <= 0) becomes code 0, which reads back as
    0 m (invalid, as the HoNY contract allows); LeRobot itself reads code 0 as ``depth_min``."""

    depth_min: float = 0.01
    depth_max: float = 10.0
    shift: float = 3.5
    use_log: bool = True

    def _scale(self) -> tuple[float, float]:
        if self.use_log:
            return math.log(self.depth_min + self.shift), math.log(self.depth_max + self.shift)
        return self.depth_min, self.depth_max

    def quantize(self, depth: np.ndarray) -> np.ndarray:
        lo, hi = self._scale()
        d = np.asarray(depth, dtype=np.float32)
        valid = np.isfinite(d) & (d > 0)
        x = np.log(np.where(valid, d, 1.0) + np.float32(self.shift)) if self.use_log else np.where(valid, d, 1.0)
        codes = np.rint((x - np.float32(lo)) / np.float32(hi - lo) * DEPTH_QMAX).clip(0, DEPTH_QMAX)
        return np.where(valid, codes, 0).astype(np.uint16)

    def dequantize(self, codes: np.ndarray) -> np.ndarray:
        lo, hi = self._scale()
        x = np.asarray(codes, dtype=np.float64) / DEPTH_QMAX * (hi - lo) + lo
        d = (np.exp(x) - self.shift) if self.use_log else x
        return np.where(np.asarray(codes) == 0, 0.0, d).astype(np.float32)

    def info(self) -> dict:
        """The ``video.*`` keys LeRobot reads the quantiser back from."""
        return {"video.depth_min": self.depth_min, "video.depth_max": self.depth_max,
                "video.shift": self.shift, "video.use_log": self.use_log}  # fmt: skip

    @classmethod
    def from_info(cls, info: dict) -> DepthQuantizer:
        default = cls()
        return cls(
            *(
                info.get(f"video.{name}", getattr(default, name))
                for name in ("depth_min", "depth_max", "shift", "use_log")
            )
        )


# ---------------------------------------------------------------- video streams


@dataclass(frozen=True)
class VideoSpec:
    """One encoded stream: what goes to the encoder and what info.json says about it."""

    codec: str  # encoder name for PyAV
    pix_fmt: str
    width: int
    height: int
    channels: int
    options: dict = field(default_factory=dict)
    is_depth_map: bool = False

    def info(self, fps: int, canonical_codec: str) -> dict:
        info = {
            "video.height": self.height,
            "video.width": self.width,
            "video.codec": canonical_codec,
            "video.pix_fmt": self.pix_fmt,
            "video.is_depth_map": self.is_depth_map,
            "video.fps": fps,
            "video.channels": self.channels,
            "has_audio": False,
            "is_depth_map": self.is_depth_map,
        }
        info.update(
            {f"video.{k}": int(v) if v.isdigit() else v for k, v in self.options.items() if k in ("g", "crf", "preset")}
        )
        return info


# GOP 2 as LeRobot's encoder default: any frame decodes after at most one other. No B-frames: LeRobot's
# PyAV reader seeks to the last keyframe by decode time and stops at the first frame shown at or after
# the query, so a keyframe coded ahead of a B-frame (x265's default) makes that B-frame's query fail.
RGB_VIDEO = VideoSpec("libx264", "yuv420p", 256, 256, 3, {"g": "2", "crf": "23", "preset": "veryfast", "bf": "0"})
DEPTH_VIDEO = VideoSpec("libx265", "gray12le", 256, 192, 1,
                        {"g": "2", "crf": "30", "preset": "ultrafast", "x265-params": "lossless=1:bframes=0:log-level=error"},
                        is_depth_map=True)  # fmt: skip


class VideoStreamWriter:
    """Frames of several episodes into one MP4; frame j of the file has pts ``j / fps`` exactly."""

    def __init__(self, path: Path, spec: VideoSpec, fps: int):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.spec = path, spec
        self._container = av.open(str(path), mode="w", format="mp4")
        self._stream = self._container.add_stream(spec.codec, rate=Fraction(fps), options=dict(spec.options))
        self._stream.width, self._stream.height, self._stream.pix_fmt = spec.width, spec.height, spec.pix_fmt
        self._stream.codec_context.time_base = Fraction(1, fps)
        self._stream.codec_context.thread_count = 1  # deterministic output
        self.frames = 0
        self.bytes = 0

    def write(self, image: np.ndarray) -> None:
        fmt = "rgb24" if self.spec.channels == 3 else self.spec.pix_fmt
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format=fmt)
        frame.pts = self.frames
        self._mux(self._stream.encode(frame))
        self.frames += 1

    def _mux(self, packets) -> None:
        for p in packets:
            self.bytes += p.size
            self._container.mux(p)

    def close(self) -> None:
        self._mux(self._stream.encode())
        self._container.close()


def decode_frames(path: Path, depth: bool = False) -> Iterator[tuple[float, np.ndarray]]:
    """``(timestamp s, frame)`` in order: RGB uint8 (H, W, 3) or 12-bit codes uint16 (H, W)."""
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        for f in c.decode(s):
            arr = f.to_ndarray(format="gray12le") if depth else f.to_ndarray(format="rgb24", threads=1)
            yield float(f.pts * f.time_base), arr


def frames_between(path: Path, start: float, stop: float, fps: float, depth: bool = False) -> np.ndarray:
    """The frames whose timestamps lie in ``[start, stop)`` (half a frame of tolerance), seeking first."""
    half = 0.5 / fps
    out = []
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        if start > 0:
            c.seek(int(max(0.0, start - 1.0) / s.time_base), stream=s, backward=True)
        for f in c.decode(s):
            t = float(f.pts * f.time_base)
            if t < start - half:
                continue
            if t >= stop - half:
                break
            out.append(f.to_ndarray(format="gray12le") if depth else f.to_ndarray(format="rgb24", threads=1))
    return np.stack(out) if out else np.zeros((0,), np.uint8)


# ---------------------------------------------------------------- statistics


def feature_stats(values: np.ndarray, image: bool = False) -> dict[str, np.ndarray]:
    """LeRobot's per-episode statistics of one feature: min, max, mean, std, count and quantiles.

    Vectors ``(N, D)`` reduce over frames to ``(D,)``; images ``(N, C, H, W)`` reduce over frames and
    pixels to ``(C, 1, 1)`` (the caller scales RGB to [0, 1], depth stays in its unit)."""
    x = np.asarray(values, dtype=np.float64)
    axes = (0, 2, 3) if image else 0
    if not image and x.ndim == 1:
        x = x[:, None]
    flat = np.moveaxis(x, 1, -1).reshape(-1, x.shape[1]) if image else x
    shape = (x.shape[1], 1, 1) if image else (x.shape[1],)
    stats = {
        "min": x.min(axis=axes).reshape(shape),
        "max": x.max(axis=axes).reshape(shape),
        "mean": x.mean(axis=axes).reshape(shape),
        "std": x.std(axis=axes).reshape(shape),
        "count": np.array([len(x)]),
    }
    for key, q in zip(QUANTILE_KEYS, np.quantile(flat, QUANTILES, axis=0), strict=True):
        stats[key] = q.reshape(shape)
    return stats


def aggregate_stats(per_episode: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Dataset statistics from episode ones, as LeRobot aggregates them: exact count-weighted mean and
    std; for quantiles, the envelope (lowest q01..q50, highest q90, q99), since exact global quantiles
    cannot be recovered from per-episode summaries."""
    counts = np.array([float(s["count"][0]) for s in per_episode])
    means = np.stack([s["mean"] for s in per_episode])
    variances = np.stack([s["std"] ** 2 for s in per_episode])
    w = counts.reshape(-1, *([1] * (means.ndim - 1)))
    mean = (means * w).sum(0) / counts.sum()
    var = ((variances + (means - mean) ** 2) * w).sum(0) / counts.sum()
    out = {
        "min": np.min([s["min"] for s in per_episode], axis=0),
        "max": np.max([s["max"] for s in per_episode], axis=0),
        "mean": mean,
        "std": np.sqrt(var),
        "count": np.array([int(counts.sum())]),
    }
    for key in QUANTILE_KEYS:
        pick = np.min if int(key[1:]) <= 50 else np.max
        out[key] = pick([s[key] for s in per_episode], axis=0)
    return out


def stats_to_json(stats: dict[str, dict[str, np.ndarray]]) -> dict:
    return {feature: {k: np.asarray(v).tolist() for k, v in s.items()} for feature, s in stats.items()}


# ---------------------------------------------------------------- reading


@dataclass
class LeRobotDataset:
    """Read access to a v3.0 dataset folder: its metadata, and any episode's rows and frames."""

    root: Path
    info: dict
    episodes: list[dict]
    tasks: dict[int, str]

    @classmethod
    def open(cls, root: str | Path) -> LeRobotDataset:
        import pyarrow.parquet as pq

        root = Path(root)
        info = _read_json(root / INFO_PATH)
        version = info.get("codebase_version")
        if version != CODEBASE_VERSION:
            raise LeRobotFormatError(
                f"{root / INFO_PATH}: codebase_version {version!r}, only {CODEBASE_VERSION!r} is read"
            )
        for key in ("fps", "features", "data_path"):
            if key not in info:
                raise LeRobotFormatError(f"{root / INFO_PATH}: no {key!r}")
        episode_files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not episode_files:
            raise LeRobotFormatError(f"{root / 'meta/episodes'}: no episode parquet files")
        episodes = []
        for path in episode_files:
            episodes += _read_parquet(path, pq).to_pylist()
        episodes.sort(key=lambda e: e["episode_index"])
        table = _read_parquet(root / TASKS_PATH, pq)
        if not {"task", "task_index"} <= set(table.column_names):
            raise LeRobotFormatError(f"{root / TASKS_PATH}: needs columns 'task' and 'task_index'")
        tasks = {
            int(i): str(t)
            for t, i in zip(table.column("task").to_pylist(), table.column("task_index").to_pylist(), strict=True)
        }
        return cls(root, info, episodes, tasks)

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    @property
    def features(self) -> dict:
        return self.info["features"]

    def video_keys(self) -> list[str]:
        return [k for k, ft in self.features.items() if ft.get("dtype") == "video"]

    def is_depth(self, key: str) -> bool:
        info = self.features[key].get("info") or {}
        return bool(info.get("is_depth_map") or info.get("video.is_depth_map"))

    def data_rows(self, episode: dict) -> dict[str, np.ndarray]:
        """The episode's parquet rows, column by column, in frame order."""
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        path = self.root / self.info["data_path"].format(chunk_index=episode["data/chunk_index"],
                                                         file_index=episode["data/file_index"])  # fmt: skip
        table = _read_parquet(path, pq)
        rows = table.filter(pc.equal(table.column("episode_index"), episode["episode_index"]))
        if rows.num_rows != episode["length"]:
            raise LeRobotFormatError(f"{path}: episode {episode['episode_index']} has {rows.num_rows} rows, "
                                     f"meta/episodes says {episode['length']}")  # fmt: skip
        out = {}
        for name in rows.column_names:
            col = rows.column(name).combine_chunks()
            out[name] = np.asarray(col.flatten()).reshape(len(col), -1) if _is_list(col.type) else col.to_numpy()
        order = np.argsort(out["frame_index"], kind="stable")
        return {k: v[order] for k, v in out.items()}

    def video_path(self, key: str, episode: dict) -> Path:
        return self.root / self.info["video_path"].format(video_key=key, chunk_index=episode[f"videos/{key}/chunk_index"],
                                                          file_index=episode[f"videos/{key}/file_index"])  # fmt: skip

    def episode_frames(self, key: str, episode: dict) -> np.ndarray:
        """All frames of one episode from its video file: RGB (N, H, W, 3) or depth codes (N, H, W)."""
        path = self.video_path(key, episode)
        start, stop = episode[f"videos/{key}/from_timestamp"], episode[f"videos/{key}/to_timestamp"]
        try:
            frames = frames_between(path, start, stop, self.fps, depth=self.is_depth(key))
        except (OSError, av.error.FFmpegError) as e:
            raise LeRobotFormatError(f"{path}: not a readable video ({getattr(e, 'strerror', None) or e})") from None
        if len(frames) != episode["length"]:
            raise LeRobotFormatError(f"{path}: {len(frames)} frames between {start:.3f} s and {stop:.3f} s, "
                                     f"episode {episode['episode_index']} has {episode['length']}")  # fmt: skip
        return frames


def _is_list(t) -> bool:
    import pyarrow as pa

    return pa.types.is_fixed_size_list(t) or pa.types.is_list(t) or pa.types.is_large_list(t)


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except OSError as e:
        raise LeRobotFormatError(f"{path}: cannot read ({e.strerror})") from None
    except ValueError as e:
        raise LeRobotFormatError(f"{path}: not JSON ({e})") from None
    if not isinstance(data, dict):
        raise LeRobotFormatError(f"{path}: not a JSON object")
    return data


def _read_parquet(path: Path, pq):
    try:
        return pq.read_table(path)
    except FileNotFoundError:
        raise LeRobotFormatError(f"{path}: missing") from None
    except Exception as e:  # pyarrow raises ArrowInvalid and friends for damaged files
        raise LeRobotFormatError(f"{path}: not a readable parquet file ({e})") from None
