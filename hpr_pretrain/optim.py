"""LARS (MoCo v3's variant), AdamW as the alternative, and the warmup + cosine learning-rate schedule."""

from __future__ import annotations

import math
from collections.abc import Iterable

import torch
from torch import nn

from .config import OptimConfig


class LARS(torch.optim.Optimizer):
    """SGD with momentum whose step for each weight matrix is rescaled by ``trust * |w| / |g + wd w|``.

    As in MoCo v3 (and SimCLR/BYOL): biases and BatchNorm parameters (``ndim <= 1``) get neither weight
    decay nor the trust-ratio scaling. Update: ``mu = momentum * mu + g'``, ``w -= lr * mu``.
    """

    def __init__(self, params: Iterable, lr: float = 0.0, weight_decay: float = 0.0, momentum: float = 0.9,
                 trust_coefficient: float = 0.001):  # fmt: skip
        defaults = dict(lr=lr, weight_decay=weight_decay, momentum=momentum, trust_coefficient=trust_coefficient)
        super().__init__(params, defaults)

    @torch.no_grad()
    def step(self, closure=None):  # noqa: ANN001 - the Optimizer API
        loss = closure() if closure is not None else None
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                update = p.grad
                if p.ndim > 1:
                    update = update.add(p, alpha=group["weight_decay"])
                    w_norm, u_norm = torch.linalg.vector_norm(p), torch.linalg.vector_norm(update)
                    ratio = torch.where((w_norm > 0) & (u_norm > 0), group["trust_coefficient"] * w_norm / u_norm,
                                        torch.ones_like(w_norm))  # fmt: skip
                    update = update.mul(ratio)
                state = self.state[p]
                if "mu" not in state:
                    state["mu"] = torch.zeros_like(p)
                state["mu"].mul_(group["momentum"]).add_(update)
                p.add_(state["mu"], alpha=-group["lr"])
        return loss


def build_optimizer(model: nn.Module, cfg: OptimConfig) -> torch.optim.Optimizer:
    """Over the trainable parameters only (the momentum encoder is not trained by gradients)."""
    params = [p for p in model.parameters() if p.requires_grad]
    if cfg.name == "lars":
        return LARS(params, weight_decay=cfg.weight_decay, momentum=cfg.momentum,
                    trust_coefficient=cfg.trust_coefficient)  # fmt: skip
    if cfg.name == "adamw":
        decay = [p for p in params if p.ndim > 1]
        no_decay = [p for p in params if p.ndim <= 1]
        groups = [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
        return torch.optim.AdamW(groups, betas=tuple(cfg.betas))
    raise ValueError(f"optim.name must be lars or adamw, got {cfg.name!r}")


def peak_lr(cfg: OptimConfig, global_batch: int) -> float:
    """The linear scaling rule: ``base_lr * batch / 256``."""
    return cfg.base_lr * global_batch / 256


def lr_at(step: int, total_steps: int, warmup_steps: int, peak: float) -> float:
    """Linear warmup to ``peak`` over ``warmup_steps`` (reached at the last warmup step), then cosine to 0."""
    if step < warmup_steps:
        return peak * (step + 1) / warmup_steps
    progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
    return peak * 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def set_lr(optimizer: torch.optim.Optimizer, lr: float) -> None:
    for group in optimizer.param_groups:
        group["lr"] = lr
