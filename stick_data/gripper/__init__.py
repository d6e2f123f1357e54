"""Gripper-opening labeler: the Stick has no encoder, so a small CNN reads the normalized
distance between the two gripper tips (0 closed .. 1 fully open) off each RGB frame.

The converter (``stick-data convert --gripper-model PATH``) feeds it exactly the 256x256
dataset frames (``image.resize_to_model(reader.read_rgb(i, 256))``) and may smooth the result
with ``median_filter``; ``stick-data gripper train`` makes the checkpoint (see ``train``).

Speed (measured on this project's 2-core CPU machine, torch and cv2 on one thread, 240
frames): ``predict`` takes about 0.27 ms per frame including preprocessing (box resize to
128x128 and normalization ~0.08 ms, network ~0.15 ms), so a 120-frame recording costs ~35 ms.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from .model import GripperNet, TrainingInfo, check_frames, load_checkpoint, preprocess

__all__ = ["GripperLabeler", "median_filter"]


class GripperLabeler:
    """A trained ``GripperNet`` ready for inference (eval mode, no grad, fixed batches)."""

    batch_size = 64  # large enough to amortize per-call overhead, small enough to stay in cache

    def __init__(self, model: GripperNet, info: TrainingInfo, device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.info = info  # what the checkpoint records about its training (val MSE, frames, ...)

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | torch.device = "cpu") -> GripperLabeler:
        model, info = load_checkpoint(path, device)
        return cls(model, info, device)

    @property
    def input_size(self) -> int:
        return self.model.config.input_size

    def predict(self, frames: np.ndarray) -> np.ndarray:
        """(B, 256, 256, 3) uint8 RGB -> (B,) float64 openings in [0, 1]."""
        frames = np.asarray(frames)
        check_frames(frames)
        if len(frames) == 0:
            return np.zeros(0, dtype=np.float64)
        out = []
        with torch.inference_mode():
            for start in range(0, len(frames), self.batch_size):
                x = preprocess(frames[start : start + self.batch_size], self.input_size).to(self.device)
                out.append(self.model(x).double().cpu().numpy())
        return np.clip(np.concatenate(out), 0.0, 1.0)


def median_filter(values: np.ndarray, window: int) -> np.ndarray:
    """Temporal median over an odd ``window`` of frames, edges padded by repetition.

    Removes single-frame glitches of the labeler without shifting open/close events in time.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise ValueError(f"median_filter expects a 1-D sequence, got shape {values.shape}")
    if window < 1 or window % 2 == 0:
        raise ValueError(f"median window must be a positive odd number, got {window}")
    if window == 1 or len(values) == 0:
        return values.copy()
    half = window // 2
    padded = np.pad(values, half, mode="edge")
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, window), axis=1)
