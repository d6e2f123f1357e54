"""``policy-train``'s configuration schema: dataclasses registered in Hydra's ConfigStore.

The defaults live here once (they are the paper's recipe: ResNet34 at 224, 50 epochs, batch 256, Adam
3e-5); ``configs/finetune/*.yaml`` are presets that override some of them (``cpu``: a small CNN at 96 px).
Each policy kind's own settings are its ``Config`` dataclass, stored as an option of the ``method`` group
(``method=vinn method.k=3``). A misspelt key fails at start-up with its name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

from .augment import AugmentConfig
from .policies import KINDS

SCHEMA = "finetune_schema"  # the name presets list first in their defaults


@dataclass
class DataSection:
    root: Any = MISSING  # a dataset root (or a list of them) in the HoNY layout
    k: int = 8  # frames spanned by one action (30 fps / 8 = 3.75 Hz)
    val_fraction: float = 0.1  # used only when the dataset has no <Env>_val folders
    seed: int = 0
    cache_dir: Any = None  # None: decoded-frame caches beside each trajectory


@dataclass
class ModelSection:
    encoder: str = "resnet34"  # resnet18 | resnet34 | small_cnn
    use_depth: bool = True
    encoder_weights: Any = None  # an HPR encoder file ({"model": {"model.conv1.weight", ...}}) or None


@dataclass
class PreprocessSection:
    image_size: int = 224


@dataclass
class TrainSection:
    epochs: int = 50
    batch_size: int = 256
    lr: float = 3.0e-5
    weight_decay: float = 1.5e-6
    warmup_epochs: int = 2
    num_workers: int = 4
    seed: int = 0
    device: str = "auto"  # auto | cpu | cuda
    amp: bool = True  # on CUDA only
    # bf16 autocast on the CPU: about 3x faster for ResNet34 at 224 where the CPU has AMX or AVX512-BF16
    # (measured: 28 vs 8.7 images/s fwd+bwd on 2 cores), slower elsewhere; off keeps CPU training in float32.
    cpu_bf16: bool = False
    resume: Any = None  # path to a last.pt to continue from
    # The encoder's learning rate as a share of lr: 1 trains every layer alike (the paper), 0 freezes the encoder
    # (a pretrained one's features reach the head unchanged), between them it learns more slowly than the head.
    encoder_lr_scale: float = 1.0


@dataclass
class FinetuneConfig:
    method: Any = MISSING  # a policy kind's Config, chosen in the defaults list (method: bc)
    task: Any = None  # Task folder name filter; None: every trajectory under data.root
    out_dir: str = "runs/policy/${now:%Y-%m-%d_%H-%M-%S}"
    data: DataSection = field(default_factory=DataSection)
    model: ModelSection = field(default_factory=ModelSection)
    preprocess: PreprocessSection = field(default_factory=PreprocessSection)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    train: TrainSection = field(default_factory=TrainSection)
    gripper_threshold: float = 0.5


def register_configs() -> None:
    """Store the schema and every registered kind's config (idempotent; Hydra reads them at compose time)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name=SCHEMA, node=FinetuneConfig)
    for name, kind in KINDS.items():
        cs.store(group="method", name=name, node=kind.Config)


register_configs()
