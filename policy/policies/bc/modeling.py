"""The Dobb-E behaviour-cloning head: image features + repeated depth medians -> FC 512 -> ReLU -> FC 7.

Module names (``encoder.model.*``, ``fc1``, ``fc2``, ``act_mean``, ``act_std``) follow the original Dobb-E
checkpoint so that its policies load without renaming (formats.md section 4).
"""

from __future__ import annotations

import torch
from torch import nn

from stick_data.contract import ACTION_DIM, DEPTH_FEATURES

from ...normalize import ActionNormalized

__all__ = ["BCPolicy"]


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
