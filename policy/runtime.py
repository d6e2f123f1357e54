"""``policy.load(path)``: a trained checkpoint as an object that acts on raw camera frames,
through exactly the preprocessing used in training."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from . import checkpoint
from .data import ActionStats
from .models import VINN, BCPolicy, build_encoder
from .preprocess import PreprocessConfig, preprocess_depth, preprocess_rgb


def build_model(method: str, model_cfg: dict) -> torch.nn.Module:
    """The network a config names, untrained (weights come from a checkpoint or training)."""
    encoder = build_encoder(model_cfg["encoder"])
    if method == "bc":
        return BCPolicy(encoder, use_depth=bool(model_cfg["use_depth"]))
    if method == "vinn":
        return VINN(encoder, k=int(model_cfg.get("vinn_k", 5)))
    raise ValueError(f"unknown method {method!r} (bc or vinn)")


@dataclass
class Policy:
    """Acts on one observation: ``act(rgb uint8 HxWx3 RGB, depth float32 HxW metres) -> (7,)``
    ``[dx, dy, dz, rx, ry, rz, gripper]`` in metres, axis-angle radians and 0..1 (de-normalized)."""

    method: str
    model: torch.nn.Module
    stats: ActionStats
    preprocess: PreprocessConfig
    gripper_threshold: float
    axis_change: str  # "landscape" | "portrait": the P the training labels used
    config: dict
    device: torch.device

    @torch.inference_mode()
    def act(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        return self.act_batch(rgb[None], None if depth is None else depth[None])[0]

    @torch.inference_mode()
    def act_batch(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> np.ndarray:
        image = preprocess_rgb(rgb, self.preprocess).to(self.device)
        if self.method == "bc" and self.preprocess.use_depth:
            if depth is None:
                raise ValueError("this policy uses depth: pass the depth frame")
            d16 = preprocess_depth(depth).to(self.device)
            normalized = self.model(image, d16)
        elif self.method == "bc":
            normalized = self.model(image)
        else:
            normalized = self.model.predict(self.model.encoder(image))
        return self.stats.denormalize(normalized.float().cpu().numpy())

    def gripper_closed(self, action: np.ndarray) -> bool:
        """The binarized gripper command (open vs. close hard), at the per-task threshold."""
        return bool(action[6] < self.gripper_threshold)


def load(path: str | os.PathLike, device: str | torch.device = "cpu") -> Policy:
    payload = checkpoint.read(path, map_location=device)
    model = build_model(payload["method"], payload["config"]["model"])
    try:
        model.load_state_dict(payload["model"])
    except RuntimeError as e:
        raise ValueError(f"{path}: weights do not fit the configured model ({e})") from None
    model.to(device).eval()
    return Policy(
        method=payload["method"],
        model=model,
        stats=ActionStats.from_dict(payload["stats"]),
        preprocess=PreprocessConfig.from_dict(payload["preprocess"]),
        gripper_threshold=float(payload["gripper_threshold"]),
        axis_change=payload["axis_change"],
        config=payload["config"],
        device=torch.device(device),
    )
