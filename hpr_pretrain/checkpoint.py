"""Pretraining checkpoints and the exported encoder file.

``last.pt`` (and kept ``epoch_XXXX.pt``): ``{"format": "dobbe-home.hpr_pretrain", "version", "config",
"model" (online backbone + projector + predictor), "momentum_model", "optimizer", "step", "epoch",
"schedule", "rng", "history", "step_losses", "random_init_knn"}``: tensors, numbers, strings, lists and
dicts only, so ``torch.load(path, weights_only=True)`` reads it. Written atomically
(``stick_data.atomic.torch_save_atomic``): a killed run never leaves a torn ``last.pt``.

``hpr_encoder.pt``: the original HPR layout ``{"model": {"model.conv1.weight", ...}}`` (torchvision
ResNet keys behind ``model.``, no ``fc``) that ``policy.loading.load_encoder_weights`` and the
original Dobb-E code load, plus a small ``"info"`` dict (arch, steps, k-NN numbers) and, under
``info["provenance"]``, the simulated scenes and numbered homes of the frames it saw (``policy.provenance``),
so that a zero-shot score never counts a home the encoder was pretrained in. It is left out when the
pretraining data can no longer be read (an export of an old checkpoint whose corpus is gone): unknown, not
"none".

    python -m hpr_pretrain.checkpoint runs/hpr/epoch_0010.pt hpr_epoch10.pt   # export any checkpoint
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

from policy.provenance import of_dataset
from stick_data.atomic import torch_save_atomic

from .config import PretrainConfig
from .model import MoCoV3

FORMAT = "dobbe-home.hpr_pretrain"
VERSION = 1
LAST = "last.pt"
ENCODER = "hpr_encoder.pt"
_BACKBONE = "online.backbone."


def save(path: str | os.PathLike, state: dict) -> Path:
    return torch_save_atomic(path, {"format": FORMAT, "version": VERSION, **state})


def read(path: str | os.PathLike) -> dict:
    """Load and check a pretraining checkpoint on the CPU; ValueError naming the file otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: pretraining checkpoint not found")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise ValueError(f"{path}: not a readable pretraining checkpoint ({e})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} checkpoint")
    if state.get("version") != VERSION:
        raise ValueError(f"{path}: checkpoint version {state.get('version')!r}, this code reads {VERSION}")
    return state


def encoder_state(model_state: dict) -> dict[str, torch.Tensor]:
    """The online backbone's tensors under HPR names (``model.conv1.weight``, ...)."""
    out = {k[len(_BACKBONE) :]: v for k, v in model_state.items() if k.startswith(_BACKBONE)}
    if not out:
        raise ValueError("no online backbone tensors in this state dict")
    return out


def export_encoder(path: str | os.PathLike, model: MoCoV3 | dict, cfg: PretrainConfig, info: dict | None = None
                   ) -> Path:  # fmt: skip
    """Write ``{"model": {...}, "info": {...}}`` for ``policy`` (``model.encoder_weights=...``) from the model or
    a checkpoint's ``"model"`` state dict."""
    tensors = model.backbone.state_dict() if isinstance(model, MoCoV3) else encoder_state(model)
    state = {k: v.detach().cpu() for k, v in tensors.items()}
    meta = {"arch": cfg.model.arch, "image_size": cfg.image_size, "source": FORMAT}
    meta.update({k: v for k, v in (info or {}).items() if isinstance(v, str | int | float | bool | type(None))})
    roots = list(cfg.data.roots)
    if roots and all(Path(r).is_dir() for r in roots):
        meta["provenance"] = of_dataset(roots)
    return torch_save_atomic(path, {"model": state, "info": meta})


def export_checkpoint(checkpoint: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Export the encoder of a saved checkpoint (any epoch) in the HPR layout."""
    state = read(checkpoint)
    info = {"step": int(state["step"]), "epoch": int(state["epoch"]), "checkpoint": str(checkpoint)}
    return export_encoder(out, state["model"], PretrainConfig.from_dict(state["config"]), info)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hpr_pretrain.checkpoint", description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a pretraining checkpoint (last.pt, epoch_XXXX.pt)")
    p.add_argument("out", help="the encoder file to write (HPR layout)")
    args = p.parse_args(argv)
    try:
        print(export_checkpoint(args.checkpoint, args.out))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
