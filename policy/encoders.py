"""The image encoders every policy kind builds by config name: the torchvision-layout ResNets and a small CPU CNN.

Every encoder maps (B, 3, H, W) -> (B, out_dim) features and has ``out_dim``.
"""

from __future__ import annotations

import torch
from torch import nn

from nets.resnet import RESNET_LAYERS, ResNetEncoder

__all__ = ["ENCODERS", "SmallCNN", "build_encoder"]

ENCODERS = (*RESNET_LAYERS, "small_cnn")


def build_encoder(name: str) -> nn.Module:
    """The untrained encoder a ``model.encoder`` setting names; the ones here all give 512 features."""
    if name in RESNET_LAYERS:
        return ResNetEncoder(name)
    if name == "small_cnn":
        return SmallCNN()
    raise ValueError(f"unknown encoder {name!r}; expected one of {ENCODERS}")


def _conv_bn(cin: int, cout: int, stride: int = 1, kernel: int = 3) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class SmallCNN(nn.Module):
    """A ~1.3 M-parameter encoder for CPU budgets (about 20x fewer multiply-adds than ResNet34 at 128 px).

    Four stride-2 stages of 3x3 conv-BN-ReLU, a 1x1 projection to ``out_dim`` and a global average pool.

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
