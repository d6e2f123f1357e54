"""The action statistics every policy network carries, shared by the kinds' models."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from stick_data.contract import ACTION_DIM

__all__ = ["ActionNormalized"]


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
