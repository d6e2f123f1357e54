"""Per-sample training augmentation of the policy's inputs: the paper's recipe and the changes of another day.

Every operation is named, has a strength (0 switches it off) and is set in ``AugmentConfig`` (the ``augment:``
section of ``policy-train``), which every checkpoint records (``config.augment``, and ``augmentation``: the
operations that were on, with their strengths). None of it knows the simulator: a user's recordings have no
simulator behind them, so each operation models what changes in a real home or a real sensor.

The paper's recipe (Dobb-E, section 3.3): a crop near the full frame, colour jitter (0.4), grayscale (0.15)
and blur (0.15); no flip, since actions are not mirror-symmetric. With every strength at zero and the crop
at scale 1 the output *is* the evaluation view (tested).

Another day (each applied to a sample with probability ``another_day_p``, or its own in ``probability``):

- ``exposure``: the camera's auto-exposure landing elsewhere; gain ``2**u`` with ``u`` in ``[-s, s]`` stops.
- ``white_balance``: independent red and blue gains ``2**u``, ``u`` in ``[-s, s]``: a white balance that is off.
- ``colour_temperature``: a warmer or cooler room light; red up and blue down (or the reverse) together by
  ``2**(+-u)``, ``u`` in ``[0, s]``.
- ``relight``: light from elsewhere; a smooth gain field (a 3x3 grid of ``log2`` gains, normal with std
  ``s``, bilinearly interpolated), which moves bright and dark areas as a lamp or a window would.
- ``shadow``: a cast shadow; a soft-edged wedge with its apex in the frame, darkened by ``0.3 s`` to ``s``.
  Shadows come and go between days, so the policy must not lean on one.
- ``diffuse``: an overcast day or light from many lamps, where cast shadows lighten and shading flattens; the
  log-luminance of each pixel moves a share ``a`` in ``[0.3 s, s]`` of the way to its neighbourhood's bright
  envelope (a max filter over about an eighth of the side, smoothed), colour kept. Taught only with shadows,
  a policy may read them as cues (the handle's shadow on a drawer front); this takes them away again.
- ``darkness``: the lights off or a dim room, where the colour frame is nearly black and noisy but the LiDAR,
  its own light source, still reads; darker by ``s / 2`` to ``s`` stops, with sensor noise (std 0.02) after
  the gain. It makes the depth carry the task when the colour cannot.
- ``jpeg``: compression on the way from the phone; quality drawn in ``[95 - 80 s, 95]``.
- ``shift``: the phone sitting a little differently in its mount; translation by up to ``s`` of the side.

Depth (on the 192x256 metres, before the 4x4 patch medians; each with its probability, as above):

- ``depth_noise``: per-pixel relative noise with std ``s`` and a per-frame scale error with std ``s / 2``.
- ``depth_dropout``: 1-3 rectangles (10-40 % of each side) read as no depth (0, as invalid pixels read),
  covering up to about ``s`` of the frame: dark, far or absorbing surfaces the LiDAR does not return from.
- ``depth_far``: 1-2 rectangles (15-50 % of each side) that read farther by up to ``s`` metres: a glossy
  front reflects the LiDAR's light, which then returns from what it mirrors (the multipath error of
  time-of-flight sensors).

Randomness: every parameter is drawn from one ``torch.Generator`` (``seed``) or from torch's global RNG, one
draw per sample. A sample may hold a history of ``H`` frames (``(B, H, ...)``): its frames share every draw,
since the light, the white balance and the mount do not change between one step and the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from kornia.enhance import adjust_hue
from kornia.filters import gaussian_blur2d

from stick_data.image import MODEL_FRAME_SIZE

from .preprocess import ArrayLike, PreprocessConfig, model_frames, normalize_channels, to_unit_float


@dataclass
class AugmentConfig:
    """Strengths of the per-sample augmentations (see the module's docstring for what each one models).
    Hue jitter costs about half of the paper's augmentation on CPU: ``hue=0`` where that matters."""

    crop_scale: tuple[float, float] = (0.8, 1.0)
    crop_ratio: tuple[float, float] = (0.9, 1.1)
    jitter: float = 0.4  # brightness, contrast, saturation
    hue: float = 0.1
    jitter_p: float = 0.8
    grayscale_p: float = 0.15
    blur_p: float = 0.15
    blur_sigma: tuple[float, float] = (0.1, 2.0)  # at 224 px; scaled with image_size
    another_day_p: float = 0.5  # the probability of each operation below, per sample
    exposure: float = 0.0
    white_balance: float = 0.0
    colour_temperature: float = 0.0
    relight: float = 0.0
    shadow: float = 0.0
    diffuse: float = 0.0
    darkness: float = 0.0
    jpeg: float = 0.0
    shift: float = 0.0
    depth_noise: float = 0.0
    depth_dropout: float = 0.0
    depth_far: float = 0.0
    # an operation's own probability where it should differ from another_day_p: {"darkness": 0.2}
    probability: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.probability = {str(k): float(v) for k, v in dict(self.probability).items()}
        unknown = sorted(set(self.probability) - set(ANOTHER_DAY))
        if unknown:
            raise ValueError(f"augment.probability names no operation {unknown}; the operations: {list(ANOTHER_DAY)}")
        for name, p in self.probability.items():
            if not 0 <= p <= 1:
                raise ValueError(f"augment.probability.{name} must be in [0, 1], got {p}")
        for f in fields(self):
            if f.name == "probability":
                continue
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple | list) else (value,)
            if not all(math.isfinite(float(v)) and float(v) >= 0 for v in values):
                raise ValueError(f"augment.{f.name} must be finite and >= 0, got {value!r}")
        for name in ("jitter_p", "grayscale_p", "blur_p", "another_day_p", "jpeg"):
            if getattr(self, name) > 1:
                raise ValueError(f"augment.{name} must be at most 1, got {getattr(self, name)}")

    @classmethod
    def from_dict(cls, settings: dict | None) -> AugmentConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(settings or {}) - known)
        if unknown:
            raise ValueError(f"augment has no setting(s) {unknown}; it has {sorted(known)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in (settings or {}).items()})

    def another_day(self) -> dict[str, float]:
        """The another-day operations that are on, with their strengths (what a checkpoint records)."""
        return {name: float(getattr(self, name)) for name in ANOTHER_DAY if getattr(self, name) > 0}

    def p(self, name: str) -> float:
        """The probability that operation ``name`` is applied to a sample."""
        return self.probability.get(name, self.another_day_p)

    @property
    def uses_depth_ops(self) -> bool:
        return any(getattr(self, name) > 0 for name in DEPTH_OPS)


RGB_OPS = ("exposure", "white_balance", "colour_temperature", "relight", "shadow", "diffuse", "darkness", "jpeg",
           "shift")  # fmt: skip
DEPTH_OPS = ("depth_noise", "depth_dropout", "depth_far")
ANOTHER_DAY = RGB_OPS + DEPTH_OPS


def blur_kernel(image_size: int) -> int:
    """About a tenth of the image, odd (SimCLR's rule: 23 at 224)."""
    return max(3, (image_size // 10) | 1)


class _Draws:
    """Per-sample random numbers from one generator (or the global RNG), repeated over each sample's frames;
    ``only(index)`` is the same stream with every draw cut down to those frames (what an operation on a subset
    sees)."""

    def __init__(self, samples: int, frames: int, generator: torch.Generator | None,
                 index: torch.Tensor | None = None) -> None:  # fmt: skip
        self.samples, self.frames, self.generator, self.index = samples, frames, generator, index

    def _cut(self, v: torch.Tensor) -> torch.Tensor:
        return v if self.index is None else v[self.index]

    def uniform(self, low: float = 0.0, high: float = 1.0, *shape: int) -> torch.Tensor:
        u = torch.rand(self.samples, *shape, generator=self.generator)
        return self._cut((low + (high - low) * u).repeat_interleave(self.frames, dim=0))

    def normal(self, *shape: int) -> torch.Tensor:
        v = torch.randn(self.samples, *shape, generator=self.generator)
        return self._cut(v.repeat_interleave(self.frames, dim=0))

    def chosen(self, p: float) -> torch.Tensor:
        """A boolean per frame: its sample was chosen with probability ``p``."""
        return self.uniform() < p

    def per_frame_normal(self, shape: tuple[int, ...]) -> torch.Tensor:
        return self._cut(torch.randn(self.samples * self.frames, *shape, generator=self.generator))

    def only(self, index: torch.Tensor) -> _Draws:
        return _Draws(self.samples, self.frames, self.generator, index)


def on_chosen(x: torch.Tensor, chosen: torch.Tensor, op, *args) -> torch.Tensor:
    """``op(x[chosen], *args, draws cut to them)`` written back into a copy of ``x``: the work is only done for
    the frames that were drawn. ``args``' last element is the full ``_Draws``."""
    index = torch.nonzero(chosen.cpu()).flatten()
    if len(index) == 0:
        return x
    *rest, draws = args
    out = x.clone()
    out[index.to(x.device)] = op(x[index.to(x.device)], *rest, draws.only(index))
    return out


def _view(v: torch.Tensor) -> torch.Tensor:
    return v.view(-1, 1, 1, 1)


def crop_and_shift(x: torch.Tensor, cfg: AugmentConfig, draws: _Draws) -> torch.Tensor:
    """A resized crop near the full frame (scale and aspect drawn per sample) and a translation, as one
    bilinear resampling at the same size."""
    n = len(x)
    lo, hi = cfg.crop_scale
    scale = draws.uniform(lo, hi).sqrt()  # of the side: the area's square root
    aspect = draws.uniform(math.log(cfg.crop_ratio[0]), math.log(cfg.crop_ratio[1])).exp().sqrt()
    sx, sy = (scale * aspect).clamp(max=1.0), (scale / aspect).clamp(max=1.0)
    # the crop's centre: anywhere that keeps it inside the frame, then the mount's shift on top
    cx, cy = draws.uniform(-1, 1) * (1 - sx), draws.uniform(-1, 1) * (1 - sy)
    shifted = draws.chosen(cfg.p("shift")) & (cfg.shift > 0)
    cx = cx + torch.where(shifted, draws.uniform(-2 * cfg.shift, 2 * cfg.shift), torch.zeros(n))
    cy = cy + torch.where(shifted, draws.uniform(-2 * cfg.shift, 2 * cfg.shift), torch.zeros(n))
    if bool((sx == 1).all() and (sy == 1).all() and (cx == 0).all() and (cy == 0).all()):
        return x
    theta = torch.zeros(n, 2, 3, dtype=x.dtype)
    theta[:, 0, 0], theta[:, 1, 1], theta[:, 0, 2], theta[:, 1, 2] = sx, sy, cx, cy
    grid = F.affine_grid(theta.to(x.device), list(x.shape), align_corners=False)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)


def colour_jitter(x: torch.Tensor, cfg: AugmentConfig, draws: _Draws) -> torch.Tensor:
    """The paper's brightness, contrast, saturation (and hue) jitter, factors in ``[1 - j, 1 + j]``."""
    if cfg.jitter_p <= 0 or (cfg.jitter <= 0 and cfg.hue <= 0):
        return x
    return on_chosen(x, draws.chosen(cfg.jitter_p), _jitter, cfg, draws)


def _gray(x: torch.Tensor) -> torch.Tensor:
    return 0.299 * x[:, 0:1] + 0.587 * x[:, 1:2] + 0.114 * x[:, 2:3]


def _jitter(x: torch.Tensor, cfg: AugmentConfig, draws) -> torch.Tensor:
    """torchvision's formulas: brightness scales, contrast blends with the mean gray, saturation with the gray
    image; hue turns the HSV hue (the costly one)."""
    j = cfg.jitter
    brightness, contrast, saturation = (_view(draws.uniform(1 - j, 1 + j)).to(x) for _ in range(3))
    out = (x * brightness).clamp(0, 1)
    out = (contrast * out + (1 - contrast) * _gray(out).mean(dim=(1, 2, 3), keepdim=True)).clamp(0, 1)
    out = (saturation * out + (1 - saturation) * _gray(out)).clamp(0, 1)
    if cfg.hue > 0:
        out = adjust_hue(out, draws.uniform(-cfg.hue, cfg.hue).to(x) * 2 * math.pi).clamp(0, 1)
    return out


def exposure(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    return (x * _view(2.0 ** draws.uniform(-s, s))).clamp(0, 1)


def white_balance(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    gains = torch.ones(len(x), 3)
    gains[:, 0], gains[:, 2] = 2.0 ** draws.uniform(-s, s), 2.0 ** draws.uniform(-s, s)
    return (x * gains.view(-1, 3, 1, 1).to(x)).clamp(0, 1)


def colour_temperature(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    warm = draws.uniform(-s, s)  # > 0: warmer (more red, less blue)
    gains = torch.stack([2.0**warm, torch.ones_like(warm), 2.0 ** (-warm)], dim=1)
    return (x * gains.view(-1, 3, 1, 1).to(x)).clamp(0, 1)


def relight(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    field = F.interpolate(draws.normal(1, 3, 3) * s, size=x.shape[-2:], mode="bilinear", align_corners=True)
    return (x * (2.0 ** field.to(x))).clamp(0, 1)


def shadow(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    """Darken a wedge: the region on the inner side of two lines through one point in the frame (between 45 and
    135 degrees apart), with a soft edge of about 3 % of the side."""
    size = x.shape[-1]
    axis = torch.linspace(-1, 1, size)
    yy, xx = torch.meshgrid(axis, axis, indexing="ij")
    px, py = draws.uniform(-0.6, 0.6).view(-1, 1, 1), draws.uniform(-0.6, 0.6).view(-1, 1, 1)
    first = draws.uniform(0, 2 * math.pi).view(-1, 1, 1)
    second = first + draws.uniform(math.pi / 4, 3 * math.pi / 4).view(-1, 1, 1)
    inside = torch.ones(len(x), size, size)
    for angle in (first, second):
        distance = (xx - px) * torch.cos(angle) + (yy - py) * torch.sin(angle)
        inside = inside * torch.sigmoid(distance / 0.03)
    darkness = draws.uniform(0.3 * s, s).view(-1, 1, 1)
    return x * (1 - darkness * inside).unsqueeze(1).to(x)


def diffuse(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    size = x.shape[-1]
    k = max(3, (size // 8) | 1)
    luminance = _gray(x).clamp_min(1 / 255)
    envelope = F.max_pool2d(luminance, k, stride=1, padding=k // 2)
    envelope = F.avg_pool2d(envelope, k, stride=1, padding=k // 2, count_include_pad=False).clamp_min(luminance)
    share = _view(draws.uniform(0.3 * s, s)).to(x)
    return (x * (envelope / luminance) ** share).clamp(0, 1)


def darkness(x: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    gain = _view(2.0 ** -draws.uniform(s / 2, s)).to(x)
    noise = 0.02 * draws.per_frame_normal(tuple(x.shape[1:])).to(x)
    return (x * gain + noise).clamp(0, 1)


def jpeg(frames: np.ndarray, chosen: np.ndarray, quality: np.ndarray) -> np.ndarray:
    """uint8 (N, S, S, 3) RGB, each chosen frame through a JPEG encode and decode at its quality."""
    out = frames.copy()
    for i in np.flatnonzero(chosen):
        ok, buf = cv2.imencode(".jpg", frames[i][..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality[i])])
        if ok:
            out[i] = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]
    return out


PHOTOMETRIC = {"exposure": exposure, "white_balance": white_balance, "colour_temperature": colour_temperature,
               "relight": relight, "shadow": shadow, "diffuse": diffuse, "darkness": darkness}  # fmt: skip


def _rectangles(depth: torch.Tensor, draws: _Draws, count: int, side: tuple[float, float]) -> torch.Tensor:
    """A boolean (N, H, W) mask: the union of ``count`` rectangles per sample, sides a fraction in ``side``."""
    n, h, w = depth.shape
    rows, cols = torch.arange(h).view(1, h, 1), torch.arange(w).view(1, 1, w)
    mask = torch.zeros(n, h, w, dtype=torch.bool)
    for _ in range(count):
        rh, rw = (draws.uniform(*side) * h).view(-1, 1, 1), (draws.uniform(*side) * w).view(-1, 1, 1)
        top, left = draws.uniform().view(-1, 1, 1) * (h - rh), draws.uniform().view(-1, 1, 1) * (w - rw)
        mask |= (rows >= top) & (rows < top + rh) & (cols >= left) & (cols < left + rw)
    return mask


def depth_noise(depth: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    scale = 1 + 0.5 * s * draws.normal(1, 1)
    return depth * scale * (1 + s * draws.per_frame_normal(depth.shape[1:]))


def depth_dropout(depth: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    count = max(1, min(3, round(3 * s / 0.4)))
    lo, hi = 0.1, max(0.1, min(0.4, math.sqrt(s / count)))
    return torch.where(_rectangles(depth, draws, count, (lo, hi)), torch.zeros((), dtype=depth.dtype), depth)


def depth_far(depth: torch.Tensor, s: float, draws: _Draws) -> torch.Tensor:
    extra = draws.uniform(0.3 * s, s).view(-1, 1, 1)
    second = draws.chosen(0.5).view(-1, 1, 1)
    mask = _rectangles(depth, draws, 1, (0.15, 0.5)) | (_rectangles(depth, draws, 1, (0.15, 0.5)) & second)
    return torch.where(mask, depth + extra, depth)


DEPTH = {"depth_noise": depth_noise, "depth_dropout": depth_dropout, "depth_far": depth_far}


class TrainAugment(torch.nn.Module):
    """uint8 ``(B, [H,] S', S', 3)`` dataset frames -> augmented, normalized float32 ``(B, [H,] 3, S, S)``;
    ``depth(...)`` does the same for ``(B, [H,] 192, 256)`` metres (before ``preprocess_depth``).

    ``seed`` given: the module draws from its own ``torch.Generator``, so the stream is reproducible and torch's
    global RNG is left untouched; without it, from the global RNG (``torch.manual_seed`` reproduces a run).
    """

    def __init__(self, cfg: PreprocessConfig | None = None, aug: AugmentConfig | None = None,
                 seed: int | None = None):  # fmt: skip
        super().__init__()
        self.cfg = cfg if cfg is not None else PreprocessConfig()
        self.aug = aug if aug is not None else AugmentConfig()
        self.generator = None if seed is None else torch.Generator().manual_seed(seed)

    @staticmethod
    def _split(batch: ArrayLike, frame_dims: int) -> tuple[int, int]:
        """(samples, frames per sample): a history batch has one more leading dimension, ``(B, H, ...)``."""
        return (batch.shape[0], batch.shape[1]) if batch.ndim == frame_dims + 2 else (batch.shape[0], 1)

    def forward(self, rgb: ArrayLike) -> torch.Tensor:
        size = self.cfg.image_size
        if tuple(rgb.shape[-3:-1]) not in {(MODEL_FRAME_SIZE, MODEL_FRAME_SIZE), (size, size)}:
            raise ValueError(f"dataset frames are {tuple(rgb.shape[-3:-1])}: cache them at 256 or at image_size {size}")
        samples, frames = self._split(rgb, 3)
        lead = tuple(rgb.shape[:-3])
        flat = rgb.reshape(-1, *rgb.shape[-3:])
        draws = _Draws(samples, frames, self.generator)
        a = self.aug
        uint8 = model_frames(flat, size)
        if a.jpeg > 0:
            chosen = draws.chosen(a.p("jpeg")).numpy()
            quality = (95 - 80 * a.jpeg * draws.uniform()).round().numpy()
            uint8 = torch.from_numpy(jpeg(uint8.cpu().numpy(), chosen, quality)).to(uint8.device)
        x = to_unit_float(uint8)
        x = crop_and_shift(x, a, draws)
        x = colour_jitter(x, a, draws)
        for name, op in PHOTOMETRIC.items():
            strength = getattr(a, name)
            if strength > 0:
                x = on_chosen(x, draws.chosen(a.p(name)), op, strength, draws)
        if a.grayscale_p > 0:
            x = on_chosen(x, draws.chosen(a.grayscale_p), lambda v, _: _gray(v).expand_as(v).contiguous(), draws)
        if a.blur_p > 0:
            x = self._blur(x, draws)
        return normalize_channels(x, self.cfg).reshape(*lead, 3, size, size)

    def _blur(self, x: torch.Tensor, draws: _Draws) -> torch.Tensor:
        scale, k = self.cfg.image_size / 224, blur_kernel(self.cfg.image_size)
        low, high = self.aug.blur_sigma[0] * scale, self.aug.blur_sigma[1] * scale

        def blur(v: torch.Tensor, sub) -> torch.Tensor:
            sigma = sub.uniform(low, high).to(v)
            return gaussian_blur2d(v, (k, k), torch.stack([sigma, sigma], dim=1), border_type="reflect")

        return on_chosen(x, draws.chosen(self.aug.blur_p), blur, draws)

    def depth(self, depth: torch.Tensor) -> torch.Tensor:
        """Metres ``(B, [H,] h, w)`` with the depth operations applied (NaN and invalid pixels stay invalid)."""
        samples, frames = self._split(depth, 2)
        lead = tuple(depth.shape[:-2])
        d = torch.as_tensor(depth).float().reshape(-1, *depth.shape[-2:])
        draws = _Draws(samples, frames, self.generator)
        for name, op in DEPTH.items():
            strength = getattr(self.aug, name)
            if strength > 0:
                d = on_chosen(d, draws.chosen(self.aug.p(name)), op, strength, draws)
        return d.reshape(*lead, *d.shape[-2:])
