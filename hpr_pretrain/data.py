"""Every frame of every trajectory under the dataset roots, as uint8 images read from memory maps.

Decoding: each trajectory's H.264 video is decoded once, sequentially (PyAV), into the same uint8 frame
cache ``policy-train`` uses (``policy.data.rgb_cache``: ``<trajectory>/.cache/rgb<S>-<key>.bin``, atomic,
rebuilt when the video changes). Sampling is then uniform over frames with no seeking: an epoch is a seeded
permutation of all training frames, cut into global batches; rank ``r`` of ``W`` takes the ``r``-th slice of
each global batch, so the frames a step sees do not depend on the number of ranks (and a resumed run can
skip exactly the consumed part of an epoch).

Disk: the cache holds ``S * S * 3`` bytes a frame (196 kB at 256; HoNY's 1.5 M frames: 295 GB at 256, 74 GB
at ``cache_size=128``). ``cache_dir`` puts it elsewhere (read-only datasets, fast local disks).

Held-out frames for the k-NN probe (``split``): with labels by task, whole trajectories (the ``<Env>_val``
folders when there are any, else a seeded fraction of each task's trajectories); with labels by trajectory,
the last ``holdout_fraction`` of each trajectory's frames. Held-out frames are never trained on.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from policy import data as policy_data
from stick_data.trajectory import Trajectory, TrajectoryKey

from .config import DataConfig


def _as_list(value: str | Sequence[str] | None) -> list[str]:
    if value is None:
        return []
    return [value] if isinstance(value, str) else [str(v) for v in value]


def _cache_config(cfg: DataConfig) -> policy_data.DataConfig:
    return policy_data.DataConfig(
        root=_as_list(cfg.roots), task=cfg.task, cache_dir=cfg.cache_dir, image_size=cfg.cache_size, use_depth=False
    )


def discover(cfg: DataConfig) -> list[tuple[Trajectory, TrajectoryKey]]:
    """Usable trajectories (labels + video) under every root, as ``policy-train`` finds them."""
    if not _as_list(cfg.roots):
        raise ValueError("data.roots is empty: give one or more dataset roots, e.g. data.roots=[data/]")
    return policy_data.discover(_cache_config(cfg))


@dataclass(frozen=True)
class Segment:
    """Frames ``start:stop`` of trajectory ``source``."""

    source: int
    start: int
    stop: int


class FrameStore:
    """The decoded frames of a list of trajectories: ``frames(j)`` is trajectory ``j``'s (N, S, S, 3) memmap."""

    def __init__(self, trajectories: Sequence[Trajectory], keys: Sequence[TrajectoryKey], cfg: DataConfig,
                 build: Sequence[int] | None = None):  # fmt: skip
        """``build``: indices whose caches this process builds (others must exist or are built on first use)."""
        self.trajectories, self.keys, self.cfg = list(trajectories), list(keys), cfg
        self._cache_cfg = _cache_config(cfg)
        for j in range(len(self.trajectories)) if build is None else build:
            policy_data.rgb_cache(self.trajectories[j], self._cache_cfg)
        self._maps: dict[int, np.memmap] = {}
        self._paths: list[Path] | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.cfg.cache_size, self.cfg.cache_size, 3)

    def _path(self, j: int) -> Path:
        if self._paths is None:
            self._paths = [policy_data.rgb_cache(t, self._cache_cfg) for t in self.trajectories]
        return self._paths[j]

    def lengths(self) -> list[int]:
        return [policy_data.frame_count(self._path(j), np.uint8, self.shape) for j in range(len(self.trajectories))]

    def frames(self, j: int) -> np.memmap:
        if j not in self._maps:
            self._maps[j] = policy_data.open_frame_map(self._path(j), np.uint8, self.shape)
        return self._maps[j]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_maps": {}}  # memory maps are reopened in each DataLoader worker


class FrameDataset(Dataset):
    """Map-style dataset over segments of a ``FrameStore``: item ``i`` -> (uint8 (S, S, 3) frame, i)."""

    def __init__(self, store: FrameStore, segments: Sequence[Segment]):
        self.store = store
        self.segments = [s for s in segments if s.stop > s.start]
        self.offsets = np.cumsum([0] + [s.stop - s.start for s in self.segments])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def locate(self, i: int | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(trajectory index, frame index) of item(s) ``i``."""
        i = np.asarray(i)
        seg = np.searchsorted(self.offsets, i, side="right") - 1
        source = np.array([s.source for s in self.segments])[seg]
        start = np.array([s.start for s in self.segments])[seg]
        return source, start + (i - self.offsets[seg])

    def __getitem__(self, i: int) -> tuple[torch.Tensor, int]:
        j, f = (int(v) for v in self.locate(i))
        return torch.from_numpy(np.array(self.store.frames(j)[f])), i

    def frames_at(self, items: Sequence[int]) -> torch.Tensor:
        """uint8 (B, S, S, 3) for a list of items (the k-NN probe reads its frames in one go)."""
        return torch.stack([self[int(i)][0] for i in items])


class GlobalBatchSampler(Sampler[int]):
    """Uniform over frames, seeded per epoch; yields this rank's slice of every global batch, in order.

    Incomplete last global batch is dropped (MoCo's BatchNorm wants full batches, and every rank must take
    the same number of steps). ``set_epoch(epoch, skip_steps)`` starts inside an epoch (resume).
    """

    def __init__(self, n: int, global_batch: int, rank: int = 0, world: int = 1, seed: int = 0):
        if global_batch % world:
            raise ValueError(f"batch_size {global_batch} is not divisible by the {world} ranks")
        if n < global_batch:
            raise ValueError(f"{n} training frames is fewer than one batch of {global_batch}: lower batch_size")
        self.n, self.global_batch, self.rank, self.world, self.seed = n, global_batch, rank, world, seed
        self.local_batch = global_batch // world
        self.epoch, self.skip_steps = 0, 0

    @property
    def steps_per_epoch(self) -> int:
        return self.n // self.global_batch

    def set_epoch(self, epoch: int, skip_steps: int = 0) -> None:
        self.epoch, self.skip_steps = epoch, skip_steps

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        perm = torch.randperm(self.n, generator=g)[: self.steps_per_epoch * self.global_batch]
        batches = perm.view(self.steps_per_epoch, self.world, self.local_batch)[self.skip_steps :, self.rank]
        return iter(batches.reshape(-1).tolist())

    def __len__(self) -> int:
        return (self.steps_per_epoch - self.skip_steps) * self.local_batch


@dataclass
class Split:
    """Training frames and the k-NN probe's bank (labelled frames) and queries (held-out frames)."""

    train: list[Segment]
    bank: list[Segment]
    queries: list[Segment]
    labels: list[int]  # per trajectory: the class the probe predicts
    label_names: list[str]
    label_kind: str  # task | trajectory


def _fraction(n: int, fraction: float, rng: np.random.Generator) -> set[int]:
    """Seeded choice of ``round(fraction * n)`` of ``n`` items; at least one, never all (n >= 2)."""
    if fraction <= 0 or n < 2:
        return set()
    return {int(i) for i in rng.permutation(n)[: min(n - 1, max(1, round(fraction * n)))]}


def split(keys: Sequence[TrajectoryKey], lengths: Sequence[int], cfg: DataConfig, label: str = "auto",
          seed: int = 0) -> Split:  # fmt: skip
    tasks = sorted({k.task for k in keys})
    kind = ("task" if len(tasks) >= 2 else "trajectory") if label == "auto" else label
    if kind == "task":
        if len(tasks) < 2:
            raise ValueError(f"eval.label=task needs at least two tasks; found {tasks}")
        held: set[int] = {j for j, k in enumerate(keys) if k.val}
        if not held:
            rng = np.random.default_rng(seed)
            for task in tasks:
                members = [j for j, k in enumerate(keys) if k.task == task]
                held |= {members[i] for i in _fraction(len(members), cfg.holdout_fraction, rng)}
        train = [Segment(j, 0, n) for j, n in enumerate(lengths) if j not in held]
        queries = [Segment(j, 0, n) for j, n in enumerate(lengths) if j in held]
        return Split(train, train, queries, [tasks.index(k.task) for k in keys], tasks, kind)
    if kind != "trajectory":
        raise ValueError(f"eval.label must be task, trajectory or auto, got {label!r}")
    cut = [n - int(round(cfg.holdout_fraction * n)) for n in lengths]
    train = [Segment(j, 0, c) for j, c in enumerate(cut)]
    queries = [Segment(j, c, n) for j, (c, n) in enumerate(zip(cut, lengths, strict=True))]
    names = [f"{k.task}/{k.home}/{k.env}/{k.name}" for k in keys]
    return Split(train, train, queries, list(range(len(keys))), names, kind)


def even_subsample(n: int, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``range(n)``, evenly spread (deterministic)."""
    if n <= at_most:
        return np.arange(n)
    return np.linspace(0, n - 1, at_most).round().astype(np.int64)
