"""The policy checkpoint: one file with everything the robot needs to act exactly as trained.

``{"format", "version", "method", "model", "stats", "preprocess", "config", "axis_change",
"gripper_threshold", "code_version", "epoch", "val_loss", "optimizer", "scheduler", "rng"}``;
``policy.load(path)`` is the only reader on the robot side. Written atomically. ``read`` also accepts an
original Dobb-E policy file and returns it in this layout (``policy.loading.dobbe_payload``).
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from stick_data.atomic import torch_save_atomic

FORMAT = "dobbe-home.policy"
VERSION = 1


def save(path: str | os.PathLike, payload: dict) -> Path:
    return torch_save_atomic(path, {"format": FORMAT, "version": VERSION, **payload})


def read(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict:
    """Load and check a policy checkpoint; ValueError naming the file otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: policy checkpoint not found")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:
        raise ValueError(f"{path}: not a readable policy checkpoint ({e})") from None
    from .loading import dobbe_payload, is_dobbe_checkpoint

    if is_dobbe_checkpoint(payload):
        return dobbe_payload(payload, str(path))
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path}: neither a {FORMAT} checkpoint nor an original Dobb-E policy file")
    if payload.get("version") != VERSION:
        raise ValueError(f"{path}: checkpoint version {payload.get('version')!r}, this code reads {VERSION}")
    return payload
