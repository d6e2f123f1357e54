"""VINN: k nearest neighbours in (frozen) encoder space over the training frames; nothing is trained."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

from stick_data.progress import progress_bar

from ...encoders import build_encoder
from ...registry import PolicyKind, register
from .configuration import VINNConfig
from .modeling import VINN

if TYPE_CHECKING:
    from ...context import TrainContext


@register
class Vinn(PolicyKind):
    name = "vinn"
    Config = VINNConfig

    def build(self, model_cfg: Mapping[str, Any]) -> nn.Module:
        return VINN(build_encoder(model_cfg["encoder"]), k=int(self.config.k))

    def uses_depth(self, model_cfg: Mapping[str, Any]) -> bool:
        return False  # neighbours are found in image-feature space only

    def act(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None) -> torch.Tensor:
        return model.predict(model.encoder(image))

    def fit(self, ctx: TrainContext) -> dict:
        """Embed every training frame with the encoder in eval mode and keep the bank."""
        ctx.model.eval()
        embeddings, actions = [], []
        with torch.no_grad():
            for batch in progress_bar(ctx.batches(ctx.loader(ctx.train_ds, shuffle=False)), desc="vinn bank",
                                      unit="batch", file=sys.stderr, leave=False):  # fmt: skip
                image, _ = ctx.inputs(batch, augment=None)
                embeddings.append(ctx.model.encoder(image))
                actions.append(batch["action"].float())
        ctx.model.fit(torch.cat(embeddings), torch.cat(actions))
        ctx.save("best.pt", epoch=0, val_loss=float("nan"))
        ctx.save("last.pt", epoch=0, val_loss=float("nan"))
        return ctx.summarize(method=self.name, bank=len(ctx.train_ds))
