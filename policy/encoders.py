"""A ~1.3 M-parameter CNN encoder for CPU budgets (about 20x fewer multiply-adds than ResNet34 at 128 px)."""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["SmallCNN"]


def _conv_bn(cin: int, cout: int, stride: int = 1, kernel: int = 3) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class SmallCNN(nn.Module):
    """Four stride-2 stages of 3x3 conv-BN-ReLU, a 1x1 projection to ``out_dim`` and a global average pool.

    Global pooling makes it resolution-agnostic (96-224 px); BatchNorm folds into the convolutions at export.
    """

    def __init__(self, out_dim: int = 512, width: int = 32) -> None:
        super().__init__()
        w = width
        self.out_dim = out_dim
        self.features = nn.Sequential(
            _conv_bn(3, w, stride=2),
            _conv_bn(w, 2 * w, stride=2),
            _conv_bn(2 * w, 2 * w),
            _conv_bn(2 * w, 4 * w, stride=2),
            _conv_bn(4 * w, 4 * w),
            _conv_bn(4 * w, 8 * w, stride=2),
            _conv_bn(8 * w, 8 * w),
            _conv_bn(8 * w, out_dim, kernel=1),
        )
        self.pool = nn.AdaptiveAvgPool2d(1)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.flatten(self.pool(self.features(x)), 1)
