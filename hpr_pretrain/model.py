"""MoCo v3 (Chen, Xie, He 2021) around the torchvision-layout ResNet of ``nets.resnet``.

Online branch: backbone -> projector (2-layer MLP, BN + ReLU, last BN without affine) -> predictor
(2-layer MLP, no last BN). Momentum branch: a copy of backbone + projector updated as an exponential
moving average of the online weights, never by gradients. Loss for views ``x1, x2``:
``ctr(q1, k2) + ctr(q2, k1)`` with ``ctr(q, k) = CE(q . k_all / T, own index) * 2T`` over the keys of
every rank (gathered). The backbone is a ``ResNetEncoder``, so ``backbone.state_dict()`` already is the
HPR encoder layout (``model.conv1.weight``, ..., no ``fc``).
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn.functional as F
from torch import nn

from nets.resnet import ResNetEncoder

from . import dist
from .config import ModelConfig


def mlp(in_dim: int, hidden: int, out_dim: int, last_bn: bool) -> nn.Sequential:
    """MoCo v3's 2-layer MLP: Linear (no bias) -> BN -> ReLU -> Linear (no bias) [-> BN without affine]."""
    layers: list[nn.Module] = [
        nn.Linear(in_dim, hidden, bias=False),
        nn.BatchNorm1d(hidden),
        nn.ReLU(inplace=True),
        nn.Linear(hidden, out_dim, bias=False),
    ]
    if last_bn:
        layers.append(nn.BatchNorm1d(out_dim, affine=False))
    return nn.Sequential(*layers)


class Branch(nn.Module):
    """Backbone + projector (what the momentum encoder copies)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.backbone = ResNetEncoder(cfg.arch)
        self.projector = mlp(self.backbone.out_dim, cfg.mlp_hidden, cfg.dim, last_bn=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.projector(self.backbone(x))


def momentum_at(step: int, total_steps: int, base: float) -> float:
    """Cosine momentum schedule: ``base`` at step 0, 1.0 at ``total_steps`` (MoCo v3 / BYOL)."""
    progress = min(1.0, step / max(1, total_steps))
    return 1.0 - 0.5 * (1.0 + math.cos(math.pi * progress)) * (1.0 - base)


class MoCoV3(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.temperature = cfg.temperature
        self.online = Branch(cfg)
        self.predictor = mlp(cfg.dim, cfg.mlp_hidden, cfg.dim, last_bn=False)
        self.momentum = copy.deepcopy(self.online)
        for p in self.momentum.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update_momentum(self, m: float) -> None:
        """``p_m <- m * p_m + (1 - m) * p_online`` for every parameter (buffers follow the branch's own BN)."""
        online = [p.detach() for p in self.online.parameters()]
        torch._foreach_lerp_(list(self.momentum.parameters()), online, 1.0 - m)

    def contrastive_loss(self, q: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        q = F.normalize(q.float(), dim=1)
        k = F.normalize(dist.all_gather_no_grad(k.float()), dim=1)
        logits = q @ k.T / self.temperature
        labels = torch.arange(len(q), device=q.device) + len(q) * dist.rank()
        return F.cross_entropy(logits, labels) * (2 * self.temperature)

    def forward(self, x1: torch.Tensor, x2: torch.Tensor, m: float) -> torch.Tensor:
        """The symmetric loss; also moves the momentum encoder (one call = one step, as DDP wants)."""
        q1, q2 = self.predictor(self.online(x1)), self.predictor(self.online(x2))
        with torch.no_grad():
            self.update_momentum(m)
            k1, k2 = self.momentum(x1), self.momentum(x2)
        return self.contrastive_loss(q1, k2) + self.contrastive_loss(q2, k1)

    @property
    def backbone(self) -> ResNetEncoder:
        return self.online.backbone
