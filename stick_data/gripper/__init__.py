"""Gripper-opening labeler: the Stick has no encoder, so a small CNN reads the normalized
distance between the two gripper tips (0 closed .. 1 fully open) off each RGB frame.

The converter (``stick-data convert --gripper-model PATH``) feeds it exactly the 256x256
dataset frames (``image.resize_to_model(reader.read_rgb(i, 256))``) and may smooth the result
with ``median_filter``; ``stick-data gripper train`` makes the checkpoint (see ``train``).

``load_labeler(path)`` also reads the original Dobb-E ``gripper_model.pth`` (a bare ResNet18 state dict, told
apart by its keys) as an ``original.OriginalLabeler``, which reads the full-resolution frame as the original did.
Both offer ``prepare`` (one frame, run in the converter's decoding threads) and ``predict_prepared`` (a batch).

Speed (measured on this project's 2-core CPU machine, torch and cv2 on one thread, 240
frames): ``predict`` takes about 0.27 ms per frame including preprocessing (box resize to
128x128 and normalization ~0.08 ms, network ~0.15 ms), so a 120-frame recording costs ~35 ms.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from .model import FORMAT, GripperNet, TrainingInfo, check_frames, from_payload, load_checkpoint, preprocess, read_file

__all__ = ["GripperLabeler", "load_labeler", "median_filter"]


def load_labeler(path: str | os.PathLike, device: str | torch.device = "cpu", threads: int | None = None,
                 precision: str = "fp32"):  # fmt: skip
    """Our labeler checkpoint or the original Dobb-E ``gripper_model.pth``, by its keys; ``ValueError`` naming the
    file otherwise. ``threads``: inference threads of the original's network (default: torch's); ``precision``:
    its arithmetic (``precision.LABELER_PRECISIONS``; ours runs in fp32 only, at a fraction of a millisecond a frame)."""
    from pathlib import Path

    from .original import OriginalLabeler, is_original_state_dict

    payload = read_file(path, device)
    if is_original_state_dict(payload):
        return OriginalLabeler.load(payload, path, threads=threads, precision=precision)
    if precision != "fp32":
        raise ValueError(f"{path}: precision {precision} applies to the original Dobb-E gripper_model.pth only; "
                         "this is our labeler, which runs in fp32")  # fmt: skip
    model, info = from_payload(payload, Path(path), device)
    return GripperLabeler(model, info, device)


class GripperLabeler:
    """A trained ``GripperNet`` ready for inference (eval mode, no grad, fixed batches)."""

    batch_size = 64  # large enough to amortize per-call overhead, small enough to stay in cache
    reads_full_frame = False  # reads the 256x256 dataset frame
    format = FORMAT
    precision = "fp32"
    default_filter = 5  # temporal median window the converter applies unless told otherwise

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

    def prepare(self, frame: np.ndarray) -> np.ndarray:
        return frame

    def predict_prepared(self, frames: np.ndarray) -> np.ndarray:
        return self.predict(frames)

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
