"""The Dobb-E behaviour-cloning head: image features + repeated depth medians -> FC 512 -> ReLU -> FC 7.

Module names (``encoder.model.*``, ``fc1``, ``fc2``, ``act_mean``, ``act_std``) follow the original Dobb-E
checkpoint so that its policies load without renaming (formats.md section 4).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from stick_data.contract import ACTION_DIM, DEPTH_FEATURES

from .resnet import RESNET_LAYERS, ResNetEncoder
from .small_cnn import SmallCNN

__all__ = ["ACTION_DIM", "ENCODERS", "ActionNormalized", "BCPolicy", "build_encoder"]

ENCODERS = (*RESNET_LAYERS, "small_cnn")


def build_encoder(name: str) -> nn.Module:
    """Encoder by config name; every encoder maps (B, 3, H, W) -> (B, 512) and has ``out_dim``."""
    if name in RESNET_LAYERS:
        return ResNetEncoder(name)
    if name == "small_cnn":
        return SmallCNN()
    raise ValueError(f"unknown encoder {name!r}; expected one of {ENCODERS}")


class ActionNormalized(nn.Module):
    """Per-axis action statistics kept as buffers, so they travel inside every state dict and checkpoint."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("act_mean", torch.zeros(ACTION_DIM))
        self.register_buffer("act_std", torch.ones(ACTION_DIM))

    def set_action_stats(self, mean: Any, std: Sequence[float] | torch.Tensor | None = None) -> None:
        """Set from ``(mean, std)`` sequences/tensors, or from one object with ``.mean`` and ``.std`` attributes."""
        if std is None:
            mean, std = mean.mean, mean.std
        mean_t = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
        std_t = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
        if mean_t.numel() != ACTION_DIM or std_t.numel() != ACTION_DIM:
            raise ValueError(f"action statistics need {ACTION_DIM} values, got {mean_t.numel()} and {std_t.numel()}")
        if not (torch.isfinite(mean_t).all() and torch.isfinite(std_t).all() and (std_t > 0).all()):
            raise ValueError(f"action statistics must be finite with std > 0, got mean={mean_t} std={std_t}")
        self.act_mean.copy_(mean_t)
        self.act_std.copy_(std_t)

    def normalize(self, a: torch.Tensor) -> torch.Tensor:
        return (a - self.act_mean) / self.act_std

    def denormalize(self, a: torch.Tensor) -> torch.Tensor:
        """Normalized network output -> metres / axis-angle radians / gripper 0..1."""
        return a * self.act_std + self.act_mean


class BCPolicy(ActionNormalized):
    """RGB(-D) policy predicting normalized 7-D relative actions.

    ``depth16`` is the (B, depth_features) median-pooled depth from ``policy.preprocess``; it is tiled
    (``[d0..d15, d0..d15, ...]``) to the image feature width so depth and image carry equal weight in ``fc1``.
    Without depth ``fc1`` takes the features alone, unless ``duplicate_features``: the original Dobb-E built
    a 1024-wide ``fc1`` whatever the depth setting and fed an RGB-only policy ``cat([features, features])``.
    """

    def __init__(self, encoder: nn.Module, use_depth: bool = True, depth_features: int = DEPTH_FEATURES,
                 duplicate_features: bool = False) -> None:  # fmt: skip
        super().__init__()
        feat = int(encoder.out_dim)
        if use_depth and feat % depth_features:
            raise ValueError(f"encoder width {feat} is not a multiple of depth_features={depth_features}")
        self.encoder = encoder
        self.use_depth = use_depth
        self.depth_features = depth_features
        self.duplicate_features = duplicate_features and not use_depth
        self.fc1 = nn.Linear(2 * feat if use_depth or duplicate_features else feat, 512)
        self.relu = nn.ReLU(inplace=True)
        self.fc2 = nn.Linear(512, ACTION_DIM)

    def forward(self, image: torch.Tensor, depth16: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 3, H, W) normalized image [+ (B, depth_features) depth] -> (B, 7) normalized action.

        The no-depth variant ignores ``depth16`` so callers can always pass it.
        """
        x = self.encoder(image)
        if self.use_depth:
            if depth16 is None:
                raise ValueError(f"this policy uses depth: pass depth16 (B, {self.depth_features})")
            if depth16.shape != (x.shape[0], self.depth_features):
                raise ValueError(f"depth16 must be (B={x.shape[0]}, {self.depth_features}), got {tuple(depth16.shape)}")
            x = torch.cat([x, depth16.to(x.dtype).repeat(1, x.shape[1] // self.depth_features)], dim=1)
        elif self.duplicate_features:
            x = torch.cat([x, x], dim=1)
        return self.fc2(self.relu(self.fc1(x)))
