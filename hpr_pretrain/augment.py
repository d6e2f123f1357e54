"""MoCo v3's two asymmetric views (formats.md section 5), drawn per sample on the batch with kornia.

View 1 and view 2 share the crop (scale 0.6..1, no flip), colour jitter (0.4, 0.4, 0.2, 0.1) p 0.8 and
grayscale p 0.2; blur is p 1.0 on view 1 and 0.1 on view 2, solarize p 0.2 on view 2 only. Every sample of
a batch draws its own parameters (``same_on_batch=False``; the original applied one draw to the whole batch).
The module runs wherever its input is: on the GPU when the batch is there.

Randomness comes from the module's own ``torch.Generator`` (its state is saved in checkpoints): each call
draws a seed from it and runs kornia under ``torch.random.fork_rng``, so the augmentation stream is
reproducible, resumable, and leaves the global RNG alone.
"""

from __future__ import annotations

import kornia.augmentation as K
import torch
from torch import nn

from policy.augment import blur_kernel
from policy.preprocess import IMAGENET_MEAN, IMAGENET_STD, PreprocessConfig, normalize_channels

from .config import AugmentConfig


def _view(cfg: AugmentConfig, size: int, blur_p: float, solarize_p: float) -> nn.Sequential:
    sigma = tuple(v * size / 224 for v in cfg.blur_sigma)
    ops: list[nn.Module] = [
        K.RandomResizedCrop((size, size), scale=tuple(cfg.crop_scale), ratio=tuple(cfg.crop_ratio)),
        K.ColorJitter(*cfg.jitter, p=cfg.jitter_p),
        K.RandomGrayscale(p=cfg.grayscale_p),
    ]
    if blur_p > 0:
        ops.append(K.RandomGaussianBlur(blur_kernel(size), sigma, p=blur_p))
    if solarize_p > 0:
        ops.append(K.RandomSolarize(thresholds=0.0, additions=0.0, p=solarize_p))  # PIL's: x >= 0.5 -> 1 - x
    return nn.Sequential(*ops)


class TwoViewAugment(nn.Module):
    """uint8 ``(B, S, S, 3)`` frames -> two ImageNet-normalized float32 ``(B, 3, size, size)`` views."""

    def __init__(self, cfg: AugmentConfig | None = None, size: int = 224, seed: int = 0):
        super().__init__()
        cfg = cfg or AugmentConfig()
        self.size = size
        self.pre = PreprocessConfig(image_size=size, use_depth=False, mean=IMAGENET_MEAN, std=IMAGENET_STD)
        self.view1 = _view(cfg, size, cfg.blur_p[0], cfg.solarize_p[0])
        self.view2 = _view(cfg, size, cfg.blur_p[1], cfg.solarize_p[1])
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if frames.dtype != torch.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
            raise ValueError(f"expected uint8 (B, S, S, 3) frames, got {frames.dtype} {tuple(frames.shape)}")
        x = frames.permute(0, 3, 1, 2).float().div_(255.0)
        seed = int(torch.randint(2**62, (1,), generator=self.generator))
        devices = [x.device.index or 0] if x.is_cuda else []
        with torch.random.fork_rng(devices=devices):
            torch.manual_seed(seed)
            v1, v2 = self.view1(x), self.view2(x)
        return normalize_channels(v1, self.pre), normalize_channels(v2, self.pre)
