"""The one preprocessing path from a 256x256 dataset frame (or any camera frame) to the policy input.

Training, offline evaluation and the robot server all call these functions, so what the robot
runs is what was trained. The image path is a named mode (``PreprocessConfig.mode``, saved in
every checkpoint), looked up in ``FRAME_MODES``. ``"squash"``, ours, is, in uint8:

1. any frame that is not 256x256 is squashed to it by ``stick_data.image.resize_to_model`` (what
   the converter did when it wrote the dataset video);
2. the 256x256 frame is squashed to ``image_size`` by the same function (no crop);
3. ``/ 255`` and ImageNet normalization.

A square uint8 frame already at ``image_size`` is taken to be the output of step 2 (the dataset
cache can store frames at the model size, see ``policy.data``), so caching step 2 changes nothing.

``"dobbe_original"`` is the original Dobb-E robot's path, which its checkpoints were run with:
squash the camera frame to 256x256 with OpenCV's ``INTER_CUBIC``, then (its torchvision
``Resize(256)`` of a 256x256 image being the identity) centre-crop ``image_size`` (224) and
ImageNet normalization. Original checkpoints select it automatically (``policy.load``).

The original Dobb-E trained on the full 256 frame resized to 224 and ran the robot on that centre
crop: two different views. Ours uses the full frame for both, and ``policy.augment.TrainAugment`` crops
around the full frame (scale near 1) of the same step-2 image, so with its randomness switched off it
*is* the eval view (tested).

Depth follows formats.md section 4 exactly (NaN/inf/negative -> 0, 4x4 average pool to 48x64,
4x4 grid of 12x16 patches, median of each). The median is torch's (the lower of the two middle
values for the 192 values of a patch), as the original ``DepthBC`` computed it, so original
checkpoints see the depth features they were trained on.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from stick_data.contract import DEPTH_FEATURES, DEPTH_GRID, DEPTH_POOL, DEPTH_SHAPE
from stick_data.image import MODEL_FRAME_SIZE, resize_to_model

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
SQUASH = "squash"
DOBBE_ORIGINAL = "dobbe_original"

ArrayLike = np.ndarray | torch.Tensor


@dataclass(frozen=True)
class PreprocessConfig:
    """Everything the robot needs to reproduce the training input; saved in the checkpoint."""

    image_size: int = 224  # model input side; 224 as the paper, 96-128 for CPU budgets
    use_depth: bool = True
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    mode: str = SQUASH  # a key of FRAME_MODES

    def __post_init__(self) -> None:
        if self.mode not in FRAME_MODES:
            raise ValueError(f"unknown preprocessing mode {self.mode!r}; expected one of {sorted(FRAME_MODES)}")

    @property
    def cache_size(self) -> int:
        """The dataset frame side a cache may hold for this mode without changing its output."""
        return self.image_size if self.mode == SQUASH else MODEL_FRAME_SIZE

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PreprocessConfig:
        # Checkpoints written before modes were recorded all used the squash path.
        return cls(int(d["image_size"]), bool(d["use_depth"]), tuple(d["mean"]), tuple(d["std"]), d.get("mode", SQUASH))


# ---------------------------------------------------------------- RGB


def _as_uint8_batch(rgb: ArrayLike) -> np.ndarray | torch.Tensor:
    """(H, W, 3) or (B, H, W, 3) uint8 -> (B, H, W, 3); rejects floats (a silent /255 bug otherwise)."""
    if rgb.dtype not in (np.uint8, torch.uint8):
        raise TypeError(f"expected uint8 RGB, got {rgb.dtype}")
    if rgb.ndim == 3:
        rgb = rgb[None]
    if rgb.ndim != 4 or rgb.shape[-1] != 3:
        raise ValueError(f"expected (H, W, 3) or (B, H, W, 3) RGB, got shape {tuple(rgb.shape)}")
    return rgb


def _squash_frame(frame: np.ndarray, image_size: int) -> np.ndarray:
    return resize_to_model(resize_to_model(frame, MODEL_FRAME_SIZE), image_size)


def _dobbe_original_frame(frame: np.ndarray, image_size: int) -> np.ndarray:
    # cv2 returns a copy for an equal size, so a 256x256 dataset frame is used as it is.
    square = cv2.resize(frame, (MODEL_FRAME_SIZE, MODEL_FRAME_SIZE), interpolation=cv2.INTER_CUBIC)
    top = int(round((MODEL_FRAME_SIZE - image_size) / 2.0))  # torchvision CenterCrop's offset
    return square[top : top + image_size, top : top + image_size]


# mode -> (one uint8 HxWx3 frame, image_size) -> uint8 (image_size, image_size, 3)
FRAME_MODES = {SQUASH: _squash_frame, DOBBE_ORIGINAL: _dobbe_original_frame}


def model_frames(rgb: ArrayLike, image_size: int, mode: str = SQUASH) -> torch.Tensor:
    """The mode's uint8 ``(B, S, S, 3)`` frames at the model size (the squash steps 1-2 above).

    In squash mode, frames already ``S x S`` pass through; other frames (and every frame in other
    modes) are resized on the CPU by the mode's function. A tensor comes back on its device.
    """
    rgb = _as_uint8_batch(rgb)
    if mode == SQUASH and tuple(rgb.shape[1:3]) == (image_size, image_size):
        return torch.as_tensor(rgb)
    frames = rgb.cpu().numpy() if isinstance(rgb, torch.Tensor) else rgb
    resize = FRAME_MODES[mode]
    out = np.empty((len(frames), image_size, image_size, 3), np.uint8)
    for j, frame in enumerate(frames):
        out[j] = resize(np.ascontiguousarray(frame), image_size)
    return torch.from_numpy(out).to(rgb.device if isinstance(rgb, torch.Tensor) else "cpu")


def to_unit_float(frames: torch.Tensor) -> torch.Tensor:
    """uint8 (B, S, S, 3) -> float32 (B, 3, S, S) in [0, 1]."""
    return frames.permute(0, 3, 1, 2).float().div_(255.0)


def normalize_channels(x: torch.Tensor, cfg: PreprocessConfig) -> torch.Tensor:
    """(B, 3, S, S) in [0, 1] -> standardized with the config's per-channel mean and std."""
    mean = torch.tensor(cfg.mean, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(cfg.std, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def preprocess_rgb(rgb: ArrayLike, cfg: PreprocessConfig = PreprocessConfig()) -> torch.Tensor:
    """Eval / robot view: uint8 RGB ``(H, W, 3)`` or ``(B, H, W, 3)``, any size -> float32 ``(B, 3, S, S)``."""
    return normalize_channels(to_unit_float(model_frames(rgb, cfg.image_size, cfg.mode)), cfg)


# ---------------------------------------------------------------- depth


def mask_low_confidence(depth: ArrayLike, confidence: ArrayLike, min_confidence: int) -> ArrayLike:
    """Depth with pixels of confidence < ``min_confidence`` set to NaN (0 keeps everything).

    Optional masking (issue 4 A); the robot must apply it with the same threshold as training.
    """
    if min_confidence <= 0:
        return depth
    if isinstance(depth, torch.Tensor):
        return torch.where(torch.as_tensor(confidence) < min_confidence, torch.nan, depth)
    return np.where(np.asarray(confidence) < min_confidence, np.float32(np.nan), depth).astype(np.float32)


def preprocess_depth(depth: ArrayLike) -> torch.Tensor:
    """Metres ``(H, W)`` or ``(B, H, W)`` (NaN/inf allowed) -> ``(B, 16)`` float32 patch medians, row-major.

    Invalid values (NaN, inf, negative) become 0 as in the original; depth of another size is
    first resized (nearest, half-pixel centres) to 192x256.
    """
    d = torch.as_tensor(depth).float()
    if d.ndim == 2:
        d = d[None]
    if d.ndim != 3:
        raise ValueError(f"expected (H, W) or (B, H, W) depth, got shape {tuple(d.shape)}")
    d = torch.where(torch.isfinite(d) & (d > 0), d, torch.zeros((), dtype=d.dtype, device=d.device))
    d = d[:, None]
    if tuple(d.shape[-2:]) != DEPTH_SHAPE:
        d = F.interpolate(d, size=DEPTH_SHAPE, mode="nearest-exact")
    d = F.avg_pool2d(d, DEPTH_POOL)[:, 0]  # (B, 48, 64)
    b, h, w = d.shape
    ph, pw = h // DEPTH_GRID, w // DEPTH_GRID
    patches = d.reshape(b, DEPTH_GRID, ph, DEPTH_GRID, pw).permute(0, 1, 3, 2, 4).reshape(b, DEPTH_FEATURES, ph * pw)
    return patches.median(dim=-1).values
