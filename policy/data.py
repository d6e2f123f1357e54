"""Behaviour-cloning samples from converted trajectories (HoNY layout, formats.md sections 2-3).

Speed comes from decoding once: the first time a trajectory is used, its H.264 video is decoded
sequentially (PyAV) into a raw uint8 file and its LZFSE depth into a raw float32 file; samples
are then read from memory maps, so a random-order epoch never seeks in a video.

Cache design:

- where: ``<trajectory>/.cache/`` by default (next to the data; the dataset reader ignores it),
  or ``<cache_dir>/<recording>-<hash of the folder path>/`` when ``cache_dir`` is set (for
  read-only datasets);
- what: ``rgb<S>-<key>.u8`` (N, S, S, 3) frames after ``policy.preprocess.model_frames`` (S = 256,
  the stored frames unchanged, or the model size: the same uint8 images either way) and
  ``depth-<key>.f32`` (N, 192, 256) metres as stored (NaN/inf kept, optional confidence mask);
  N is the file size over the frame size, so no side file is needed;
- validity: ``key`` hashes the source files' sizes and mtimes with every setting that changes the
  bytes (cache format version, S, the confidence threshold): a changed source or setting names a
  new file, which is built while older ones stay readable, then the old ones are deleted;
- atomic: written to a temporary name in the same folder, then renamed (``os.replace``), so a
  crash or a concurrent builder never leaves a half file under a valid name;
- processes: memory maps are opened lazily in each process (never pickled), so DataLoader
  workers share the page cache whatever the start method.

Original Dobb-E folders carry the same files but may lack ``completed.txt``: trajectories are
found with ``find_trajectories(root, include_incomplete=True)`` and kept when they hold labels,
a video and (when depth is used) depth, and no ``abandoned.txt``.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import torch
from torch.utils.data import Dataset

from stick_data import pose
from stick_data import trajectory as layout
from stick_data.contract import ACTION_DIM
from stick_data.image import MODEL_FRAME_SIZE
from stick_data.trajectory import DEPTH_SHAPE, Trajectory, TrajectoryKey, find_trajectories
from stick_data.video import iter_video

from .preprocess import ArrayLike, mask_low_confidence, model_frames

STD_FLOOR = 1e-3  # 1 mm / 1 mrad per step: an axis that barely moves is not blown up into noise
CACHE_VERSION = 1


# ---------------------------------------------------------------- action statistics


def _like(v: np.ndarray, a: ArrayLike) -> ArrayLike:
    if isinstance(a, torch.Tensor):
        return torch.as_tensor(v, dtype=a.dtype if a.is_floating_point() else torch.float32, device=a.device)
    return v.astype(a.dtype if np.issubdtype(np.asarray(a).dtype, np.floating) else np.float64)


@dataclass
class ActionStats:
    """Per-axis action normalization ``(a - mean) / std``; computed on the training split, saved in
    the checkpoint, used at inference."""

    mean: np.ndarray  # (7,)
    std: np.ndarray  # (7,)

    def __post_init__(self) -> None:
        self.mean = np.asarray(self.mean, dtype=np.float64).reshape(ACTION_DIM)
        self.std = np.asarray(self.std, dtype=np.float64).reshape(ACTION_DIM)
        if not (np.all(np.isfinite(self.mean)) and np.all(self.std > 0)):
            raise ValueError(f"bad action statistics: mean {self.mean}, std {self.std}")

    @classmethod
    def from_actions(cls, actions: np.ndarray, std_floor: float = STD_FLOOR) -> ActionStats:
        a = np.asarray(actions, dtype=np.float64).reshape(-1, ACTION_DIM)
        if len(a) == 0:
            raise ValueError("no actions to compute statistics from")
        return cls(a.mean(axis=0), np.maximum(a.std(axis=0), std_floor))

    def normalize(self, a: ArrayLike) -> ArrayLike:
        return (a - _like(self.mean, a)) / _like(self.std, a)

    def denormalize(self, a: ArrayLike) -> ArrayLike:
        return a * _like(self.std, a) + _like(self.mean, a)

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> ActionStats:
        return cls(np.asarray(d["mean"]), np.asarray(d["std"]))


# formats.md section 3: the original's statistics for the six pose axes. The gripper (0..1) gets
# mean 0.5, std 0.5, mapping it to -1..1. For checkpoints that carry no statistics.
DOBBE_FALLBACK = ActionStats(
    np.array([7.295e-5, 5.2102e-3, 9.5942e-4, -1.997e-4, -1.5271e-3, 3.3574e-4, 0.5]),
    np.array([0.0144, 0.0221, 0.0110, 0.0158, 0.0465, 0.0253, 0.5]),
)


# ---------------------------------------------------------------- configuration and discovery


@dataclass
class DataConfig:
    root: str | list[str] = "data"
    task: str | list[str] | None = None  # Task folder name(s); None = every task
    k: int = 8  # action horizon in frames (30 fps / 8 = 3.75 Hz)
    val_fraction: float = 0.1  # of whole trajectories, only when no ``<Env>_val`` folder exists
    seed: int = 0  # for the fraction split
    cache_dir: str | None = None  # None: ``.cache/`` inside each trajectory folder
    image_size: int = MODEL_FRAME_SIZE  # cached frame side: 256 (as stored) or exactly the model's image_size
    use_depth: bool = True
    min_confidence: int = 0  # depth pixels below this confidence become NaN (0: keep all)


def _as_list(value: str | os.PathLike | Sequence | None) -> list:
    if value is None:
        return []
    return [value] if isinstance(value, str | os.PathLike) else list(value)


def _usable(t: Trajectory, use_depth: bool) -> bool:
    f = t.folder
    needed = [layout.LABELS, layout.VIDEO] + ([layout.DEPTH] if use_depth else [])
    return all((f / n).is_file() for n in needed) and not (f / layout.ABANDONED).exists()


def discover(cfg: DataConfig) -> list[tuple[Trajectory, TrajectoryKey]]:
    """Usable trajectories under every root, filtered by task; raises when none match."""
    tasks = set(_as_list(cfg.task))
    found, seen_tasks = [], set()
    for root in _as_list(cfg.root):
        for t in find_trajectories(root, include_incomplete=True):
            if not _usable(t, cfg.use_depth):
                continue
            key = t.key(root)
            seen_tasks.add(key.task)
            if not tasks or key.task in tasks:
                found.append((t, key))
    if not found:
        have = ", ".join(sorted(seen_tasks)) or "none"
        raise FileNotFoundError(f"no usable trajectories for task {cfg.task!r} under {cfg.root} (tasks found: {have})")
    return found


# ---------------------------------------------------------------- cache


def _source_key(paths: Sequence[Path], *settings: object) -> str:
    stats = [(p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in paths]
    return hashlib.sha1(json.dumps([CACHE_VERSION, stats, settings]).encode()).hexdigest()[:16]


def cache_folder(t: Trajectory, cache_dir: str | None) -> Path:
    if cache_dir is None:
        return t.folder / ".cache"
    return Path(cache_dir) / f"{t.folder.name}-{hashlib.sha1(str(t.folder.resolve()).encode()).hexdigest()[:12]}"


def _cached_file(folder: Path, stem: str, key: str, build: Callable[[BinaryIO], None]) -> Path:
    """``folder/stem-key.bin`` built once by ``build(file)``: temp file + rename, stale keys removed."""
    path = folder / f"{stem}-{key}.bin"
    if path.is_file():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{path.name}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as f:
            build(f)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    for old in folder.glob(f"{stem}-*.bin"):
        if old != path:
            old.unlink(missing_ok=True)
    return path


def _write_video(video: Path, size: int) -> Callable[[BinaryIO], None]:
    def build(f: BinaryIO) -> None:
        for frame in iter_video(video):
            f.write(model_frames(frame, size).numpy().tobytes())

    return build


def _write_depth(t: Trajectory, min_confidence: int) -> Callable[[BinaryIO], None]:
    def build(f: BinaryIO) -> None:
        depth = t.depth()
        if min_confidence > 0:
            conf = t.confidence()
            if conf is None:
                raise FileNotFoundError(f"{t.folder}: min_confidence={min_confidence} but no confidence file")
            depth = mask_low_confidence(depth, conf, min_confidence)
        f.write(np.ascontiguousarray(depth, dtype=np.float32).tobytes())

    return build


def rgb_cache(t: Trajectory, cfg: DataConfig) -> Path:
    """The trajectory's frames at ``cfg.image_size``, decoded once."""
    key = _source_key([t.video_path()], cfg.image_size)
    build = _write_video(t.video_path(), cfg.image_size)
    return _cached_file(cache_folder(t, cfg.cache_dir), f"rgb{cfg.image_size}", key, build)


def depth_cache(t: Trajectory, cfg: DataConfig) -> Path:
    """The trajectory's depth, decompressed (and confidence-masked) once."""
    sources = [t.folder / layout.DEPTH] + ([t.folder / layout.CONFIDENCE] if cfg.min_confidence > 0 else [])
    key = _source_key(sources, cfg.min_confidence)
    return _cached_file(cache_folder(t, cfg.cache_dir), "depth", key, _write_depth(t, cfg.min_confidence))


def frame_count(path: Path, dtype: type, frame_shape: tuple[int, ...]) -> int:
    return path.stat().st_size // (int(np.prod(frame_shape)) * np.dtype(dtype).itemsize)


def open_frame_map(path: Path, dtype: type, frame_shape: tuple[int, ...]) -> np.memmap:
    return np.memmap(path, dtype=dtype, mode="r", shape=(frame_count(path, dtype, frame_shape), *frame_shape))


# ---------------------------------------------------------------- dataset


@dataclass(frozen=True)
class _Source:
    rgb: Path
    depth: Path | None
    frames: int


class StickDataset(Dataset):
    """One sample per frame ``i`` that has a frame ``i + k``.

    Sample: ``rgb`` uint8 (S, S, 3) RGB, channels last like video and camera frames (S =
    ``cfg.image_size``; feed it to ``preprocess_rgb`` / ``TrainAugment``), ``depth`` float32
    (192, 256) metres as stored (NaN/inf kept; absent when ``use_depth`` is off), ``action``
    float32 (7,) normalized with ``stats``, ``action_raw`` float32 (7,), ``trajectory`` (index
    into ``trajectories``) and ``frame``. No augmentation here: ``TrainAugment`` runs on the batch.
    ``stats`` defaults to this dataset's own statistics (what the training split wants).
    """

    def __init__(self, trajectories: Sequence[Trajectory], cfg: DataConfig, stats: ActionStats | None = None):
        self.trajectories = list(trajectories)
        self.cfg = cfg
        self._sources: list[_Source] = []
        actions, index = [], []
        for j, t in enumerate(self.trajectories):
            rel, gripper = t.labels()
            source = self._prepare(t, len(gripper))
            a = pose.relative_actions(rel[: source.frames], gripper[: source.frames], cfg.k)
            self._sources.append(source)
            actions.append(a)
            index.append(np.stack([np.full(len(a), j), np.arange(len(a))], axis=1))
        self.actions_raw = np.concatenate(actions or [np.zeros((0, ACTION_DIM))]).astype(np.float32)
        self.index = np.concatenate(index or [np.zeros((0, 2), np.int64)])
        self.offsets = np.cumsum([0] + [len(a) for a in actions])
        self.stats = stats if stats is not None else ActionStats.from_actions(self.actions_raw)
        self._maps: dict[int, tuple[np.memmap, np.memmap | None]] = {}

    def _prepare(self, t: Trajectory, n_labels: int) -> _Source:
        """Build (or find) the caches and check that video, depth and labels agree in length."""
        rgb = rgb_cache(t, self.cfg)
        depth = depth_cache(t, self.cfg) if self.cfg.use_depth else None
        lengths = {"labels": n_labels, "video": frame_count(rgb, np.uint8, self._rgb_shape)}
        if depth is not None:
            lengths["depth"] = frame_count(depth, np.float32, DEPTH_SHAPE)
        n = min(lengths.values())
        if len(set(lengths.values())) > 1:
            warnings.warn(f"{t.folder}: frame counts differ {lengths}; using the first {n}", stacklevel=3)
        if n <= self.cfg.k:
            warnings.warn(f"{t.folder}: {n} frames, none has a frame {self.cfg.k} later", stacklevel=3)
        return _Source(rgb, depth, n)

    @property
    def _rgb_shape(self) -> tuple[int, int, int]:
        return (self.cfg.image_size, self.cfg.image_size, 3)

    def _arrays(self, j: int) -> tuple[np.memmap, np.memmap | None]:
        if j not in self._maps:
            s = self._sources[j]
            depth = open_frame_map(s.depth, np.float32, DEPTH_SHAPE) if s.depth is not None else None
            self._maps[j] = (open_frame_map(s.rgb, np.uint8, self._rgb_shape), depth)
        return self._maps[j]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_maps": {}}  # maps are reopened in each worker, never pickled

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor | int]:
        j, f = (int(v) for v in self.index[i])
        rgb, depth = self._arrays(j)
        raw = self.actions_raw[i]
        sample = {
            "rgb": torch.from_numpy(np.array(rgb[f])),
            "action": torch.from_numpy(self.stats.normalize(raw).astype(np.float32)),
            "action_raw": torch.from_numpy(raw.copy()),
            "trajectory": j,
            "frame": f,
        }
        if depth is not None:
            sample["depth"] = torch.from_numpy(np.array(depth[f]))
        return sample

    def samples_of(self, trajectory: int) -> range:
        """Sample indices of one trajectory, in frame order (for per-trajectory plots)."""
        return range(int(self.offsets[trajectory]), int(self.offsets[trajectory + 1]))


# ---------------------------------------------------------------- splits


def _fraction_split(n: int, fraction: float, seed: int) -> set[int]:
    """Seeded choice of whole trajectories for validation; at least one each side when possible."""
    if fraction <= 0 or n < 2:
        return set()
    n_val = min(n - 1, max(1, round(fraction * n)))
    return {int(i) for i in np.random.default_rng(seed).permutation(n)[:n_val]}


def load_splits(cfg: DataConfig) -> tuple[StickDataset, StickDataset | None, ActionStats]:
    """Train and validation datasets and the training statistics (shared by both).

    Validation is every ``<Env>_val`` trajectory when there is one, else a seeded
    ``val_fraction`` of whole trajectories (never frames of a training trajectory).
    """
    found = discover(cfg)
    if any(key.val for _, key in found):
        is_val = [key.val for _, key in found]
    else:
        chosen = _fraction_split(len(found), cfg.val_fraction, cfg.seed)
        is_val = [j in chosen for j in range(len(found))]
    train_t = [t for (t, _), v in zip(found, is_val, strict=True) if not v]
    val_t = [t for (t, _), v in zip(found, is_val, strict=True) if v]
    if not train_t:
        raise ValueError(f"every trajectory under {cfg.root} is in a _val environment: nothing to train on")
    train = StickDataset(train_t, cfg)
    val = StickDataset(val_t, cfg, stats=train.stats) if val_t else None
    return train, val, train.stats
