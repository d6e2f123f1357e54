"""``policy-train``: fine-tune the RGB-D behaviour-cloning policy (or fit VINN) on a dataset.

    policy-train --config-name cpu data.root=data/ out_dir=runs/drawer
    policy-train --config-name paper data.root=data/ task=Drawer_Opening model.encoder_weights=hpr.pt

Hydra app: the schema and its defaults are ``policy.config`` (ConfigStore), the presets
``configs/finetune/``; the policy kind is ``method=NAME`` (``policy.policies``), which owns the loss
and the fitting (through a ``policy.context.TrainContext``). The resolved config is saved in
``out_dir/.hydra``.
Writes ``out_dir/best.pt`` (lowest validation loss) and ``out_dir/last.pt`` (the final epoch,
truly: the original saved a stale "final"), each loadable with ``policy.load``. Augmentation is
per sample on the batch; validation uses the evaluation preprocessing the robot uses.
"""

from __future__ import annotations

import json
import random
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from . import provenance
from .config import register_configs
from .context import TrainContext
from .data import DataConfig, StickDataset, load_splits
from .loading import load_encoder_weights, read_checkpoint
from .policies import kind_for
from .preprocess import PreprocessConfig


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def axis_change_of(dataset: StickDataset) -> str:
    """The orientation (axis change P) the training labels used; mixed datasets are refused,
    since the robot must undo one P for every action."""
    found = {t.conversion_info().get("axis_change", "landscape") for t in dataset.trajectories}
    if len(found) != 1:
        raise ValueError(f"training data mixes axis conventions {sorted(found)}: convert with one orientation")
    return found.pop()


def load_pretrained(encoder: torch.nn.Module, path: str) -> dict:
    """Load pretrained weights into ``encoder`` (the report goes to stderr); what the file says of its
    pretraining frames (``provenance.of_encoder``). The file is read once, for both."""
    weights = read_checkpoint(path)
    if not isinstance(weights, Mapping):
        raise ValueError(f"{path}: expected an encoder state dict or checkpoint dict, got {type(weights).__name__}")
    print(load_encoder_weights(encoder, weights, source=str(path)), file=sys.stderr)
    return provenance.of_encoder(weights, path)


def run(cfg: dict) -> dict:
    """Train (or fit) from a plain-dict config (``FinetuneConfig``'s fields); returns a summary. The Hydra
    entry point wraps it."""
    t_start = time.perf_counter()
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    tcfg, mcfg = cfg["train"], cfg["model"]
    kind = kind_for(cfg["method"])
    seed_everything(int(tcfg["seed"]))
    device = resolve_device(tcfg["device"])
    d = cfg["data"]
    use_depth = kind.uses_depth(mcfg)
    pre = PreprocessConfig(image_size=int(cfg["preprocess"]["image_size"]), use_depth=use_depth)
    train_ds, val_ds, stats = load_splits(DataConfig(root=d["root"], task=cfg.get("task"), k=int(d["k"]),
                                                     val_fraction=float(d["val_fraction"]), seed=int(d["seed"]),
                                                     cache_dir=d.get("cache_dir"), use_depth=use_depth,
                                                     image_size=pre.cache_size))  # fmt: skip
    axis = axis_change_of(train_ds)
    model = kind.build(mcfg).to(device)
    encoder_provenance = (
        load_pretrained(model.encoder, mcfg["encoder_weights"]) if mcfg.get("encoder_weights") else None
    )
    model.set_action_stats(stats.mean, stats.std)  # the original layout keeps them in the weights too
    ctx = TrainContext(cfg, kind, model, train_ds, val_ds, stats, pre, axis, device, out, t_start, encoder_provenance)
    return kind.fit(ctx)


def main() -> None:
    import hydra
    from omegaconf import OmegaConf

    from configs import config_dir as stage_configs

    config_dir = str(stage_configs("finetune"))

    register_configs()

    @hydra.main(config_path=config_dir, config_name="cpu", version_base=None)
    def _app(cfg) -> None:
        summary = run(OmegaConf.to_container(cfg, resolve=True))
        print(json.dumps({k: v for k, v in summary.items() if k != "history"}))

    _app()


if __name__ == "__main__":
    main()
