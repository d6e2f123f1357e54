"""What a policy kind's ``fit`` works with (``TrainContext``): the data, the network, the loaders, the input path,
the checkpoint writer and ``descend``, the gradient-descent loop that trained kinds share.

It knows a kind only by the few calls it makes on it (``Fitted``), so the registry can name it in ``PolicyKind.fit``
without an import going back.
"""

from __future__ import annotations

import json
import math
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader

from stick_data.contract import ACTION_DIM
from stick_data.progress import progress_bar

from . import checkpoint, provenance
from .augment import AugmentConfig, TrainAugment
from .data import ActionStats, StickDataset
from .preprocess import PreprocessConfig, preprocess_depth, preprocess_rgb

CODE_VERSION = "0.1.0"


class Fitted(Protocol):
    """The calls the context makes on the kind it fits (a ``policy.registry.PolicyKind``)."""

    name: str

    def payload(self, model: nn.Module) -> dict: ...

    def act(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None) -> torch.Tensor: ...


class Descended(Fitted, Protocol):
    """A kind trained by gradient descent: ``descend`` minimises its ``loss``."""

    def loss(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None,
             batch: dict) -> torch.Tensor: ...  # fmt: skip


def _schedule(optimizer, warmup_steps: int, total_steps: int):
    def factor(step: int) -> float:
        if step < warmup_steps:
            return (step + 1) / warmup_steps
        progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
        return 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


def parameter_groups(model: nn.Module, lr: float, encoder_lr_scale: float) -> list[dict]:
    """Adam's parameter groups: the encoder (``model.encoder``) at ``lr * encoder_lr_scale``, the rest at ``lr``.
    At 0 the encoder is frozen: left out of the optimizer, without gradients (``hold_frozen`` keeps its batch
    statistics too), so a pretrained encoder's features reach the head unchanged."""
    if not (math.isfinite(encoder_lr_scale) and encoder_lr_scale >= 0):
        raise ValueError(f"train.encoder_lr_scale={encoder_lr_scale}: want a finite number >= 0")
    if encoder_lr_scale == 1:  # one group: a resumed last.pt must find the groups its optimizer state was saved with
        return [{"params": list(model.parameters()), "lr": lr}]
    named = list(model.named_parameters())
    encoder = [p for n, p in named if n.startswith("encoder.")]
    if not encoder:
        raise ValueError(f"train.encoder_lr_scale={encoder_lr_scale}: {type(model).__name__} has no encoder")
    rest = [{"params": [p for n, p in named if not n.startswith("encoder.")], "lr": lr}]
    if encoder_lr_scale == 0:
        for p in encoder:
            p.requires_grad_(False)
        return rest
    return rest + [{"params": encoder, "lr": lr * encoder_lr_scale}]


def hold_frozen(model: nn.Module, encoder_lr_scale: float) -> None:
    """After ``model.train()``: a frozen encoder stays in eval mode, its batch-norm statistics unchanged."""
    if encoder_lr_scale == 0:
        model.encoder.eval()


def rng_state() -> dict:
    """RNG states as tensors and numbers, so checkpoints load with ``weights_only=True``."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"torch": torch.get_rng_state(), "python": random.getstate()[1],
            "numpy": [name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached]}  # fmt: skip


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate((3, tuple(state["python"]), None))
    name, keys, pos, has_gauss, cached = state["numpy"]
    np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))


def model_inputs(batch: dict, pre: PreprocessConfig, augment: TrainAugment | None):
    """The network's inputs for a batch: ``(B, 3, S, S)`` images and ``(B, 16)`` depth features, or with one
    more leading dimension for samples that hold a history of frames (``(B, H, ...)``)."""
    rgb = batch["rgb"]
    history = rgb.shape[:2] if rgb.ndim == 5 else None
    if augment is not None:
        image = augment(rgb)
    else:
        image = preprocess_rgb(rgb.flatten(0, 1) if history else rgb, pre)
        image = image.view(*history, *image.shape[1:]) if history else image
    if not pre.use_depth:
        return image, None
    depth = batch["depth"]
    if augment is not None and augment.aug.uses_depth_ops:
        depth = augment.depth(depth)
    depth16 = preprocess_depth(depth.flatten(0, 1) if history else depth)
    return image, depth16.view(*history, -1) if history else depth16


@dataclass
class TrainContext:
    """What a policy kind's ``fit`` works with: the data, the network and how checkpoints are written."""

    cfg: dict
    kind: Fitted
    model: torch.nn.Module
    train_ds: StickDataset
    val_ds: StickDataset | None
    stats: ActionStats
    pre: PreprocessConfig
    axis: str
    device: torch.device
    out: Path
    t_start: float
    encoder_provenance: dict | None = None  # provenance.of_encoder of the pretrained weights, when there are

    def loader(self, dataset: StickDataset, shuffle: bool, drop_last: bool = False) -> DataLoader:
        tcfg = self.cfg["train"]
        return DataLoader(dataset, batch_size=int(tcfg["batch_size"]), num_workers=int(tcfg["num_workers"]),
                          pin_memory=self.device.type == "cuda", shuffle=shuffle, drop_last=drop_last)  # fmt: skip

    def batches(self, loader: DataLoader):
        for batch in loader:
            yield {k: v.to(self.device, non_blocking=True) if torch.is_tensor(v) else v for k, v in batch.items()}

    def inputs(self, batch: dict, augment: TrainAugment | None):
        return model_inputs(batch, self.pre, augment)

    def save(self, name: str, **extra) -> Path:
        """``out/name``: the shared fields, the kind's own payload and ``extra`` (epoch, optimizer, ...)."""
        return checkpoint.save(self.out / name, {
            "method": self.kind.name,
            **self.kind.payload(self.model),
            "stats": self.stats.to_dict(),
            "preprocess": self.pre.to_dict(),
            "config": self.cfg,
            "axis_change": self.axis,
            "gripper_threshold": float(self.cfg["gripper_threshold"]),
            "code_version": CODE_VERSION,
            "provenance": self.provenance(),
            "augmentation": AugmentConfig.from_dict(self.cfg.get("augment")).another_day(),
            **extra,
        })  # fmt: skip

    def provenance(self) -> dict:
        """Where the demonstrations (e.g. the simulated scene) and the pretrained encoder's frames came from."""
        found = provenance.of_dataset(self.cfg["data"]["root"])
        return {**found, "encoder": self.encoder_provenance} if self.encoder_provenance else found

    def summarize(self, **fields) -> dict:
        summary = {"out_dir": str(self.out), **fields, "seconds": time.perf_counter() - self.t_start}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1))
        return summary

    @torch.no_grad()
    def evaluate_loss(self, loader: DataLoader) -> tuple[float, float]:
        """(validation MSE on normalized actions, MSE of always predicting the training mean)."""
        self.model.eval()
        total, baseline, n = 0.0, 0.0, 0
        for batch in self.batches(loader):
            image, depth = self.inputs(batch, None)
            pred = self.kind.act(self.model, image, depth).float()
            target = batch["action"].float()
            total += torch.sum((pred - target) ** 2).item() / ACTION_DIM
            baseline += torch.sum(target**2).item() / ACTION_DIM  # normalized actions: the mean is 0
            n += len(target)
        return total / max(n, 1), baseline / max(n, 1)

    def descend(self, kind: Descended) -> dict:
        """Gradient descent on ``kind.loss`` (Adam, warmup + cosine), validating and checkpointing each epoch."""
        cfg, tcfg, model, device = self.cfg, self.cfg["train"], self.model, self.device
        bs = int(tcfg["batch_size"])
        val_loader = self.loader(self.val_ds, shuffle=False) if self.val_ds is not None and len(self.val_ds) else None
        augment = TrainAugment(self.pre, AugmentConfig.from_dict(cfg.get("augment"))).to(device)
        train_loader = self.loader(self.train_ds, shuffle=True, drop_last=len(self.train_ds) > bs)
        epochs = int(tcfg["epochs"])
        encoder_lr_scale = float(tcfg.get("encoder_lr_scale", 1.0))
        optimizer = torch.optim.Adam(parameter_groups(model, float(tcfg["lr"]), encoder_lr_scale),
                                     weight_decay=float(tcfg["weight_decay"]))  # fmt: skip
        steps = epochs * max(1, len(train_loader))
        scheduler = _schedule(optimizer, int(tcfg["warmup_epochs"]) * max(1, len(train_loader)), steps)
        use_amp = bool(tcfg["amp"]) and device.type == "cuda"
        scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
        cpu_bf16 = bool(tcfg.get("cpu_bf16", False)) and device.type == "cpu"
        autocast_dtype = torch.bfloat16 if cpu_bf16 else None  # None: the device's default (float16 on CUDA)
        start_epoch, best, history = 0, float("inf"), []
        if tcfg.get("resume"):
            state = checkpoint.read(tcfg["resume"], map_location=device)
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            scheduler.load_state_dict(state["scheduler"])
            start_epoch, best, history = state["epoch"] + 1, state["best_val_loss"], state["history"]
            set_rng_state(state["rng"])

        baseline = None
        for epoch in range(start_epoch, epochs):
            model.train()
            hold_frozen(model, encoder_lr_scale)
            losses = []
            bar = progress_bar(
                self.batches(train_loader),
                total=len(train_loader),
                desc=f"epoch {epoch + 1}/{epochs}",
                unit="batch",
                file=sys.stderr,
                leave=False,
                disable=None,
            )  # fmt: skip  (None: off without a TTY)
            for batch in bar:
                image, depth = self.inputs(batch, augment)
                with torch.autocast(device.type, dtype=autocast_dtype, enabled=use_amp or cpu_bf16):
                    loss = kind.loss(model, image, depth, batch)
                optimizer.zero_grad(set_to_none=True)
                scaler.scale(loss).backward()
                scaler.step(optimizer)
                scaler.update()
                scheduler.step()
                losses.append(loss.item())
                bar.set_postfix(loss=f"{losses[-1]:.4f}")
            val, baseline = self.evaluate_loss(val_loader) if val_loader else (float("nan"), None)
            history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": val})
            print(f"epoch {epoch + 1}/{epochs}: train {np.mean(losses):.4f}  val {val:.4f}"
                  + (f"  (predict-the-mean {baseline:.4f})" if baseline is not None else ""), file=sys.stderr)  # fmt: skip
            extra = dict(epoch=epoch, val_loss=val, best_val_loss=min(best, val), history=history,
                         optimizer=optimizer.state_dict(), scheduler=scheduler.state_dict(), rng=rng_state())  # fmt: skip
            if val_loader is None or val < best:
                best = val
                self.save("best.pt", **extra)
            self.save("last.pt", **extra)
        return self.summarize(epochs=epochs, train_samples=len(self.train_ds),
                              val_samples=len(self.val_ds) if self.val_ds is not None else 0, best_val_loss=best,
                              predict_the_mean_val_loss=baseline, axis_change=self.axis, history=history)  # fmt: skip
