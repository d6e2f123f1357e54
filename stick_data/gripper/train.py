"""Training the gripper labeler on frames whose opening is known.

Sources (mixable, one or more):

* ``.r3d`` files, or folders of them, carrying the ground-truth ``"gripper"`` metadata key;
* converted dataset roots (or single trajectory folders) whose labels came from that metadata
  (``completed.txt`` says ``gripper_source: metadata``); labels made by a model are skipped,
  training on them would only copy the old model;
* CSV files of hand-marked tips, as the paper did: columns ``source,frame,x1,y1,x2,y2`` with
  ``source`` a ``.r3d`` or trajectory folder (relative paths resolved against the CSV's folder)
  and tip pixels in the 256x256 dataset frame; opening = tip distance / ``max_tip_distance``
  (default: the largest distance in that CSV).

Validation holds out whole recordings (frames of one recording are nearly duplicates, so a
per-frame split would report a far too optimistic MSE). Augmentation is per sample:
brightness/contrast jitter and a small translation. No horizontal flip: the tip distance would
survive it, but the phone is fixed on the Stick, so the labeler never meets mirrored views and
jitter plus translation already reach a low validation MSE. AdamW with a one-cycle schedule; the checkpoint is
the last epoch's model (the schedule ends at a tiny learning rate, so it is a settled one).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .. import image
from ..progress import progress_bar
from ..r3d import FrameError, R3DError, R3DReader
from ..trajectory import LABELS, Trajectory, find_trajectories
from ..video import read_video
from .model import GripperNet, ModelConfig, TrainingInfo, downscale, normalize

CSV_COLUMNS = ("source", "frame", "x1", "y1", "x2", "y2")


class DataError(ValueError):
    """Training input that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class AugmentConfig:
    brightness: float = 0.2  # additive offset, in normalized [-1, 1] units
    contrast: float = 0.3  # contrast factor drawn from 1 +- contrast
    shift: int = 4  # translation in pixels of the model input (x2 in the 256 frame)


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 12
    batch_size: int = 32
    lr: float = 3e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.2
    seed: int = 0
    max_tip_distance: float | None = None  # CSV sources; None: the largest distance per CSV
    # torch intra-op threads while training (restored afterwards); None: leave torch's setting.
    # One is the default: batches of this small net are too small to split well (2 threads
    # gained ~10 % on an idle 2-core machine), and on a busy one OpenMP spin-waiting made
    # 2 threads 2-4x slower than 1.
    threads: int | None = 1
    model: ModelConfig = ModelConfig()
    augment: AugmentConfig = AugmentConfig()

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch size must be at least 1")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"val fraction must lie strictly between 0 and 1, got {self.val_fraction}")
        if self.max_tip_distance is not None and not self.max_tip_distance > 0:
            raise ValueError(f"max tip distance must be positive, got {self.max_tip_distance}")
        if self.threads is not None and self.threads < 1:
            raise ValueError(f"threads must be at least 1, got {self.threads}")


@dataclass
class Recording:
    """Labelled frames of one recording (the unit of the train/validation split)."""

    name: str  # resolved source path: one recording, however it was given
    frames: np.ndarray  # (n, S, S, 3) uint8, already downscaled to the model input
    targets: np.ndarray  # (n,) float32 in [0, 1]


@dataclass
class LabelledData:
    recordings: list[Recording]
    notes: list[str] = field(default_factory=list)  # sources or frames skipped, and why

    @property
    def frames(self) -> int:
        return sum(len(r.targets) for r in self.recordings)


@dataclass
class TrainResult:
    model: GripperNet
    info: TrainingInfo
    notes: list[str]


# ---------------------------------------------------------------- data sources


def load_data(paths: Iterable[str | Path], config: TrainConfig) -> LabelledData:
    """Read every source; unreadable input raises DataError, unusable-but-valid input is noted."""
    data = LabelledData([])
    size = config.model.input_size
    for path in map(Path, paths):
        if not path.exists():
            raise DataError(f"{path}: no such file or folder")
        if path.is_file() and path.suffix.lower() == ".csv":
            data.recordings += _load_csv(path, size, config.max_tip_distance)
        elif path.is_file():
            _add(data, _load_r3d(path, size))
        elif (path / LABELS).is_file():
            _add(data, _load_trajectory(Trajectory(path), size))
        else:
            r3ds, trajectories = sorted(path.rglob("*.r3d")), find_trajectories(path)
            if not r3ds and not trajectories:
                raise DataError(f"{path}: no .r3d files or converted trajectories found")
            for p in r3ds:
                _add(data, _load_r3d(p, size))
            for t in trajectories:
                _add(data, _load_trajectory(t, size))
    return data


def _add(data: LabelledData, loaded: tuple[Recording | None, list[str]]) -> None:
    recording, notes = loaded
    data.notes += notes
    if recording is not None and len(recording.targets):
        data.recordings.append(recording)


def _load_r3d(path: Path, size: int) -> tuple[Recording | None, list[str]]:
    try:
        with R3DReader(path) as reader:
            gripper = reader.metadata.gripper
            if gripper is None:
                return None, [f"{path}: no 'gripper' metadata, skipped"]
            frames, targets, bad = [], [], 0
            for i in range(len(reader)):
                try:
                    frames.append(image.resize_to_model(reader.read_rgb(i, image.MODEL_FRAME_SIZE)))
                except FrameError:
                    bad += 1
                    continue
                targets.append(gripper[i])
    except R3DError as e:
        raise DataError(str(e)) from None
    notes = [f"{path}: {bad} unreadable frames skipped"] if bad else []
    return _recording(path, frames, targets, size), notes


def _load_trajectory(trajectory: Trajectory, size: int) -> tuple[Recording | None, list[str]]:
    source = trajectory.conversion_info().get("gripper_source")
    if source != "metadata":
        return None, [f"{trajectory.folder}: gripper labels come from {source or 'an unknown source'}, "
                      "not ground-truth metadata; skipped"]  # fmt: skip
    _, gripper = _trajectory_labels(trajectory)
    frames = _trajectory_frames(trajectory)
    if len(frames) != len(gripper):
        raise DataError(f"{trajectory.folder}: video has {len(frames)} frames, labels have {len(gripper)}")
    return _recording(trajectory.folder, list(frames), list(gripper), size), []


def _trajectory_labels(trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    try:
        return trajectory.labels()
    except (OSError, ValueError) as e:
        raise DataError(f"{trajectory.folder}: unreadable labels ({e})") from None


def _trajectory_frames(trajectory: Trajectory) -> np.ndarray:
    try:
        frames = read_video(trajectory.video_path())
    except Exception as e:  # PyAV raises its own error hierarchy for missing or damaged files
        raise DataError(f"{trajectory.video_path()}: unreadable video ({e})") from None
    if frames.shape[1:] != (image.MODEL_FRAME_SIZE, image.MODEL_FRAME_SIZE, 3):
        raise DataError(f"{trajectory.video_path()}: frames are {frames.shape[2]}x{frames.shape[1]}, expected 256x256")
    return frames


def _recording(source: Path, frames: list[np.ndarray], targets: list[float], size: int) -> Recording:
    small = downscale(np.stack(frames), size) if frames else np.zeros((0, size, size, 3), np.uint8)
    return Recording(str(source.resolve()), small, np.clip(np.asarray(targets, np.float32), 0.0, 1.0))


@dataclass(frozen=True)
class _TipMark:
    source: Path
    frame: int
    distance: float


def _read_csv(path: Path) -> list[_TipMark]:
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in CSV_COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise DataError(f"{path}: missing CSV columns {', '.join(missing)} (need {','.join(CSV_COLUMNS)})")
            marks = [_parse_row(path, reader.line_num, row) for row in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise DataError(f"{path}: unreadable CSV ({e})") from None
    if not marks:
        raise DataError(f"{path}: CSV has no rows")
    return marks


def _parse_row(path: Path, line: int, row: dict[str, str]) -> _TipMark:
    try:
        frame = int(row["frame"])
        x1, y1, x2, y2 = (float(row[k]) for k in ("x1", "y1", "x2", "y2"))
    except (TypeError, ValueError):
        raise DataError(f"{path}:{line}: frame must be an integer and x1,y1,x2,y2 numbers") from None
    if frame < 0 or not all(math.isfinite(v) for v in (x1, y1, x2, y2)):
        raise DataError(f"{path}:{line}: negative frame index or non-finite tip position")
    source = (row["source"] or "").strip()
    if not source:
        raise DataError(f"{path}:{line}: empty source")
    # joining keeps an absolute source as it is and resolves a relative one against the CSV's folder
    return _TipMark((path.parent / source).resolve(), frame, math.hypot(x2 - x1, y2 - y1))


def _load_csv(path: Path, size: int, max_tip_distance: float | None) -> list[Recording]:
    marks = _read_csv(path)
    scale = max_tip_distance or max(m.distance for m in marks)
    if scale <= 0:
        raise DataError(f"{path}: every tip distance is zero; give --max-tip-distance")
    by_source: dict[Path, list[_TipMark]] = {}
    for m in marks:
        by_source.setdefault(m.source, []).append(m)
    recordings = []
    for source, group in by_source.items():
        frames = _frames_at(path, source, [m.frame for m in group])
        recordings.append(_recording(source, frames, [m.distance / scale for m in group], size))
    return recordings


def _frames_at(csv_path: Path, source: Path, indices: list[int]) -> list[np.ndarray]:
    """The 256x256 dataset frames ``indices`` of a ``.r3d`` or trajectory folder."""
    if source.is_dir():
        video = _trajectory_frames(Trajectory(source))
        bad = [i for i in indices if i >= len(video)]
        if bad:
            raise DataError(f"{csv_path}: frame {bad[0]} is past the end of {source} ({len(video)} frames)")
        return [video[i] for i in indices]
    try:
        with R3DReader(source) as reader:
            bad = [i for i in indices if i >= len(reader)]
            if bad:
                raise DataError(f"{csv_path}: frame {bad[0]} is past the end of {source} ({len(reader)} frames)")
            return [image.resize_to_model(reader.read_rgb(i, image.MODEL_FRAME_SIZE)) for i in indices]
    except (R3DError, FrameError) as e:
        raise DataError(f"{source}: {e} (listed in {csv_path})") from None


# ---------------------------------------------------------------- training


def split_recordings(
    recordings: list[Recording], val_fraction: float, seed: int
) -> tuple[list[Recording], list[Recording]]:
    """Whole recordings to validation: ``round(fraction * n)``, at least one, never all.

    Entries with the same name (one recording given twice, or as a ``.r3d`` and in a CSV) are
    the same recording and land on the same side.
    """
    names = sorted({r.name for r in recordings})
    if len(names) < 2:
        raise DataError(
            f"need labelled frames from at least 2 recordings to hold one out for validation, got {len(names)}"
        )
    perm = np.random.default_rng(seed).permutation(len(names))
    n_val = min(len(names) - 1, max(1, round(val_fraction * len(names))))
    val_names = {names[i] for i in perm[:n_val]}
    return [r for r in recordings if r.name not in val_names], [r for r in recordings if r.name in val_names]


def augment(x: torch.Tensor, config: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    """Per-sample brightness/contrast jitter and translation (edge pixels repeated)."""
    b, _, h, w = x.shape
    contrast = 1.0 + (torch.rand(b, 1, 1, 1, generator=generator) * 2 - 1) * config.contrast
    brightness = (torch.rand(b, 1, 1, 1, generator=generator) * 2 - 1) * config.brightness
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = ((x - mean) * contrast + mean + brightness).clamp_(-1.0, 1.0)
    s = config.shift
    if s:
        padded = F.pad(x, (s, s, s, s), mode="replicate")
        dy, dx = torch.randint(0, 2 * s + 1, (2, b), generator=generator).tolist()
        x = torch.stack([padded[i, :, dy[i] : dy[i] + h, dx[i] : dx[i] + w] for i in range(b)])
    return x


def _stack(recordings: list[Recording]) -> tuple[torch.Tensor, torch.Tensor]:
    frames = torch.from_numpy(np.concatenate([r.frames for r in recordings]))
    targets = torch.from_numpy(np.concatenate([r.targets for r in recordings]))
    return frames, targets


def evaluate(model: GripperNet, frames: torch.Tensor, targets: torch.Tensor, batch_size: int = 256) -> float:
    """MSE of the unaugmented predictions (the same preprocessing as ``GripperLabeler.predict``)."""
    model.eval()
    with torch.inference_mode():
        preds = torch.cat([model(normalize(frames[i : i + batch_size])) for i in range(0, len(frames), batch_size)])
    return float(F.mse_loss(preds.double(), targets.double()))


def train(paths: Iterable[str | Path], config: TrainConfig = TrainConfig(), progress: bool = True) -> TrainResult:
    """Load the sources, hold out recordings, fit, and measure; the model is the last epoch's."""
    data = load_data(paths, config)
    if data.frames == 0:
        raise DataError("no usable labelled frames" + (": " + "; ".join(data.notes) if data.notes else ""))
    train_recs, val_recs = split_recordings(data.recordings, config.val_fraction, config.seed)
    x_train, y_train = _stack(train_recs)
    x_val, y_val = _stack(val_recs)
    torch.manual_seed(config.seed)
    model = GripperNet(config.model)
    with _torch_threads(config.threads):
        _fit(model, x_train, y_train, config, progress)
        val_mse, train_mse = evaluate(model, x_val, y_val), evaluate(model, x_train, y_train)
    info = TrainingInfo(
        val_mse=val_mse,
        train_mse=train_mse,
        frames=data.frames,
        train_frames=len(y_train),
        val_frames=len(y_val),
        recordings=len({r.name for r in data.recordings}),
        val_recordings=sorted({Path(r.name).name for r in val_recs}),
        epochs=config.epochs,
        seed=config.seed,
    )
    return TrainResult(model.eval(), info, data.notes)


@contextmanager
def _torch_threads(threads: int | None) -> Iterator[None]:
    """Set torch's intra-op thread count for a block and restore it, so callers keep theirs."""
    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _fit(model: GripperNet, frames: torch.Tensor, targets: torch.Tensor, config: TrainConfig, progress: bool) -> None:
    """AdamW with a one-cycle learning-rate schedule: ends at a tiny rate, so the last epoch is settled."""
    generator = torch.Generator().manual_seed(config.seed)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps = config.epochs * math.ceil(len(targets) / config.batch_size)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, config.lr, total_steps=steps)
    model.train()
    with progress_bar(total=steps, desc="gripper train", unit="batch", disable=not progress) as bar:
        for epoch in range(config.epochs):
            order = torch.randperm(len(targets), generator=generator)
            for start in range(0, len(order), config.batch_size):
                idx = order[start : start + config.batch_size]
                x = augment(normalize(frames[idx]), config.augment, generator)
                loss = F.mse_loss(model(x), targets[idx])
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                schedule.step()
                bar.update()
                bar.set_postfix(epoch=epoch + 1, loss=f"{loss.item():.4f}", refresh=False)
