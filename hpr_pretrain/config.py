"""Typed configuration records for ``hpr-pretrain``; the Hydra YAML in ``configs/pretrain/`` fills them.

Keeping the run's settings in dataclasses (not a loose dict) means a typo in a config key fails at start-up
with the key's name, and the checkpoint stores exactly what the run used (``asdict``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, TypeVar

T = TypeVar("T")


@dataclass
class DataConfig:
    """Where frames come from and how they are cached (see ``hpr_pretrain.data``)."""

    roots: list[str] = field(default_factory=list)  # dataset roots in the HoNY layout
    task: list[str] | None = None  # Task folder names to use; None: every task
    cache_dir: str | None = None  # None: ``.cache/`` beside each trajectory (shared with policy-train)
    cache_size: int = 256  # side of the cached uint8 frames: 256 = the stored video frames
    num_workers: int = 4  # DataLoader workers reading the memory-mapped caches
    holdout_fraction: float = 0.1  # k-NN held-out share (of trajectories per task, or of frames per trajectory)


@dataclass
class ModelConfig:
    """MoCo v3 on a torchvision-layout ResNet (``nets.resnet``)."""

    arch: str = "resnet34"
    mlp_hidden: int = 4096  # projector / predictor hidden width
    dim: int = 256  # output width of projector and predictor
    temperature: float = 1.0
    momentum: float = 0.99  # momentum-encoder coefficient at step 0; cosine schedule to 1.0 at the end
    sync_bn: bool = True  # SyncBatchNorm across ranks (CUDA only; ignored on CPU/gloo)


@dataclass
class OptimConfig:
    name: str = "lars"  # lars | adamw
    base_lr: float = 0.6  # scaled by global batch / 256
    weight_decay: float = 1.0e-6
    momentum: float = 0.9  # LARS
    trust_coefficient: float = 0.001  # LARS
    betas: tuple[float, float] = (0.9, 0.999)  # AdamW
    warmup_epochs: float = 10.0


@dataclass
class AugmentConfig:
    """formats.md section 5: per view, per sample. Pairs are (view 1, view 2)."""

    crop_scale: tuple[float, float] = (0.6, 1.0)
    crop_ratio: tuple[float, float] = (3 / 4, 4 / 3)
    jitter: tuple[float, float, float, float] = (0.4, 0.4, 0.2, 0.1)  # brightness, contrast, saturation, hue
    jitter_p: float = 0.8
    grayscale_p: float = 0.2
    blur_sigma: tuple[float, float] = (0.1, 2.0)  # at 224 px; scaled with image_size
    blur_p: tuple[float, float] = (1.0, 0.1)
    solarize_p: tuple[float, float] = (0.0, 0.2)


@dataclass
class EvalConfig:
    """k-NN probe of frozen features on held-out frames (no labels from outside the dataset)."""

    label: str = "auto"  # task | trajectory | auto (task when there are >= 2 tasks)
    k: int = 20
    temperature: float = 0.07  # vote weight exp(cosine / T), as in instance-discrimination k-NN
    max_bank: int = 5000  # frames embedded for the bank (evenly subsampled)
    max_queries: int = 2000
    every_epochs: int = 1  # 0: only at the end
    batch_size: int = 256


@dataclass
class CheckpointConfig:
    every_steps: int = 0  # also save ``last.pt`` every this many steps (0: at epoch ends only)
    keep_every_epochs: int = 10  # keep ``epoch_XXXX.pt`` copies (0: none)


@dataclass
class PretrainConfig:
    out_dir: str = "runs/hpr"
    epochs: int = 60
    batch_size: int = 800  # global, over all ranks
    image_size: int = 224
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda
    amp: bool = True  # bf16 autocast on CUDA; ignored on CPU
    threads: int = 0  # torch intra-op CPU threads per process (0: torch's default, one per core)
    resume: str | None = None  # a checkpoint path, "auto" (out_dir/last.pt when it exists), or None
    max_steps: int = 0  # stop after this many optimizer steps (0: run all epochs); for smoke runs and benchmarks
    memory_check: bool = True  # estimate per-rank memory first and stop if the run cannot fit (hpr_pretrain.memory)
    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PretrainConfig:
        return _build(cls, d, "")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _build(cls: type[T], d: dict[str, Any], where: str) -> T:
    """Dataclass ``cls`` from a nested dict; unknown keys raise naming the full key."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"unknown config key(s) {', '.join(where + k for k in unknown)}; known: {sorted(fields)}")
    kwargs: dict[str, Any] = {}
    for name, value in d.items():
        default = fields[name].default_factory() if fields[name].default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value or {}, f"{where}{name}.")
        elif isinstance(value, list) and isinstance(fields[name].default, tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)
