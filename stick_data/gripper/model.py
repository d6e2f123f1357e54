"""The gripper-opening network, its input preprocessing and its checkpoint format.

Preprocessing lives here once so training and ``GripperLabeler.predict`` cannot drift apart:
the 256x256 dataset frame is box-filtered to ``input_size`` (128 by default: an exact 2x
reduction, the cheapest resize cv2 does), then scaled to [-1, 1]. The network is deliberately
small (a 4x4 patchify stem, three stride-2 convolutions with BatchNorm, an MLP head over the
4x4 feature map so the finger *positions* survive, a sigmoid): the converter runs it on every
frame, so it must cost well under a millisecond per frame on one CPU thread.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from ..atomic import torch_save_atomic

FORMAT = "stick_data.gripper"
FORMAT_VERSION = 1
FRAME_SIZE = 256  # the dataset frame the labeler reads (image.resize_to_model)


@dataclass(frozen=True)
class ModelConfig:
    input_size: int = 128
    channels: tuple[int, ...] = (16, 32, 64, 64)  # stem, then one stride-2 conv each
    hidden: int = 64

    def __post_init__(self) -> None:
        stride = 4 * 2 ** (len(self.channels) - 1)
        if self.input_size % stride:
            raise ValueError(f"input_size {self.input_size} must be a multiple of {stride}")

    @property
    def feature_size(self) -> int:
        return self.input_size // (4 * 2 ** (len(self.channels) - 1))


def _conv(cin: int, cout: int, kernel: int, stride: int, padding: int) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, kernel, stride, padding, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class GripperNet(nn.Module):
    """(B, 3, S, S) normalized frames -> (B,) opening in [0, 1]."""

    def __init__(self, config: ModelConfig = ModelConfig()):
        super().__init__()
        self.config = config
        layers = _conv(3, config.channels[0], 4, 4, 0)
        for cin, cout in itertools.pairwise(config.channels):
            layers += _conv(cin, cout, 3, 2, 1)
        self.features = nn.Sequential(*layers)
        flat = config.channels[-1] * config.feature_size**2
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(flat, config.hidden), nn.ReLU(inplace=True),
                                  nn.Linear(config.hidden, 1))  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.head(self.features(x))).squeeze(1)


# ---------------------------------------------------------------- preprocessing


def check_frames(frames: np.ndarray) -> None:
    if frames.ndim != 4 or frames.shape[1:] != (FRAME_SIZE, FRAME_SIZE, 3) or frames.dtype != np.uint8:
        raise ValueError(
            f"frames must be uint8 (B, {FRAME_SIZE}, {FRAME_SIZE}, 3) RGB, got {frames.dtype} {frames.shape}"
        )


def downscale(frames: np.ndarray, size: int) -> np.ndarray:
    """(B, 256, 256, 3) uint8 -> (B, size, size, 3) uint8, box filter (cv2.INTER_AREA).

    Training caches this (small, uint8) and augments after it; predict runs it per batch.
    """
    check_frames(frames)
    if size == FRAME_SIZE:
        return frames.copy()
    return np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in frames])


def normalize(small: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(B, S, S, 3) uint8 -> (B, 3, S, S) float32 in [-1, 1]; memory stays channels-last (no transpose copy)."""
    x = torch.as_tensor(small).permute(0, 3, 1, 2)
    return x.float().mul_(1 / 127.5).sub_(1.0)


def preprocess(frames: np.ndarray, size: int) -> torch.Tensor:
    return normalize(downscale(frames, size))


# ---------------------------------------------------------------- checkpoint


@dataclass
class TrainingInfo:
    """What a checkpoint records about its training (no dates or host names: reproducible)."""

    val_mse: float
    train_mse: float
    frames: int
    train_frames: int
    val_frames: int
    recordings: int
    val_recordings: list[str] = field(default_factory=list)
    epochs: int = 0
    seed: int = 0


def save_checkpoint(path: str | os.PathLike, model: GripperNet, info: TrainingInfo) -> Path:
    """Atomic write (temp file + os.replace): a killed run never leaves a truncated checkpoint."""
    config = asdict(model.config)
    config["channels"] = list(config["channels"])
    payload = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "config": config,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "training": asdict(info),
    }
    return torch_save_atomic(path, payload)


def read_file(path: str | os.PathLike, device: str | torch.device = "cpu") -> object:
    """``torch.load(weights_only=True)`` of a labeler file; ``ValueError("<path>: ...")`` when missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: gripper model file not found")
    try:
        return torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # torch raises pickle, zip and runtime errors for foreign files
        raise ValueError(f"{path}: not a gripper labeler checkpoint (cannot be loaded: {e})") from None


def load_checkpoint(path: str | os.PathLike, device: str | torch.device = "cpu") -> tuple[GripperNet, TrainingInfo]:
    """Raises ``ValueError("<path>: ...")`` for a missing file, a non-labeler file or another version."""
    return from_payload(read_file(path, device), Path(path), device)


def from_payload(payload: object, path: Path, device: str | torch.device = "cpu") -> tuple[GripperNet, TrainingInfo]:
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path}: not a gripper labeler checkpoint (no '{FORMAT}' format tag, and not the original "
                         "Dobb-E gripper_model.pth layout)")  # fmt: skip
    if payload.get("version") != FORMAT_VERSION:
        raise ValueError(f"{path}: gripper checkpoint format version {payload.get('version')!r}, "
                         f"this code reads version {FORMAT_VERSION}")  # fmt: skip
    try:
        config = ModelConfig(**{**payload["config"], "channels": tuple(payload["config"]["channels"])})
        model = GripperNet(config)
        model.load_state_dict(payload["state_dict"])
        info = TrainingInfo(**payload["training"])
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise ValueError(f"{path}: damaged gripper checkpoint ({e})") from None
    return model.to(device).eval(), info
