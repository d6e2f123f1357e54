"""Behaviour cloning (Dobb-E's policy): encoder + depth features -> FC 512 -> ReLU -> FC 7, trained with MSE on
normalized actions."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

from ...encoders import build_encoder
from ...registry import PolicyKind, register
from .configuration import BCConfig
from .modeling import BCPolicy

if TYPE_CHECKING:
    from ...context import TrainContext


@register
class BehaviourCloning(PolicyKind):
    name = "bc"
    Config = BCConfig

    def build(self, model_cfg: Mapping[str, Any]) -> nn.Module:
        return BCPolicy(build_encoder(model_cfg["encoder"]), use_depth=bool(model_cfg["use_depth"]),
                        duplicate_features=bool(model_cfg.get("duplicate_features", False)))  # fmt: skip

    def act(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None) -> torch.Tensor:
        return model(image, depth16)

    def loss(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None,
             batch: dict) -> torch.Tensor:  # fmt: skip
        return nn.functional.mse_loss(model(image, depth16).float(), batch["action"].float())

    def export_module(self, model: nn.Module) -> nn.Module:
        return model

    def fit(self, ctx: TrainContext) -> dict:
        return ctx.descend(self)
