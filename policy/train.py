"""``policy-train``: fine-tune the RGB-D behaviour-cloning policy (or fit VINN) on a dataset.

    policy-train --config-name cpu data.root=data/ out_dir=runs/drawer
    policy-train --config-name paper data.root=data/ task=Drawer_Opening model.encoder_weights=hpr.pt

Hydra app (configs in ``configs/finetune/``); the resolved config is saved in ``out_dir/.hydra``.
Writes ``out_dir/best.pt`` (lowest validation loss) and ``out_dir/last.pt`` (the final epoch,
truly: the original saved a stale "final"), each loadable with ``policy.load``. Augmentation is
per sample on the batch; validation uses the evaluation preprocessing the robot uses.
"""

from __future__ import annotations

import json
import math
import random
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from stick_data.progress import progress_bar

from . import checkpoint
from .data import ActionStats, DataConfig, StickDataset, load_splits
from .models.loading import load_encoder_weights
from .preprocess import AugmentConfig, PreprocessConfig, TrainAugment, preprocess_depth, preprocess_rgb
from .runtime import build_model

CODE_VERSION = "0.1.0"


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


def _batches(loader: DataLoader, device: torch.device):
    for batch in loader:
        yield {k: v.to(device, non_blocking=True) if torch.is_tensor(v) else v for k, v in batch.items()}


def _inputs(batch: dict, pre: PreprocessConfig, augment: TrainAugment | None):
    image = augment(batch["rgb"]) if augment is not None else preprocess_rgb(batch["rgb"], pre)
    depth = preprocess_depth(batch["depth"]) if pre.use_depth else None
    return image, depth


def _forward(model, image, depth):
    return model(image, depth) if depth is not None else model(image)


@torch.no_grad()
def evaluate_loss(model, loader: DataLoader, pre: PreprocessConfig, device: torch.device) -> tuple[float, float]:
    """(validation MSE on normalized actions, MSE of always predicting the training mean)."""
    model.eval()
    total, baseline, n = 0.0, 0.0, 0
    for batch in _batches(loader, device):
        image, depth = _inputs(batch, pre, None)
        pred = _forward(model, image, depth).float()
        target = batch["action"].float()
        total += torch.sum((pred - target) ** 2).item() / 7
        baseline += torch.sum(target**2).item() / 7  # normalized actions: the mean is 0
        n += len(target)
    return total / max(n, 1), baseline / max(n, 1)


def _schedule(optimizer, warmup_steps: int, total_steps: int):
    def factor(step: int) -> float:
        if step < warmup_steps:
            return (step + 1) / warmup_steps
        progress = (step - warmup_steps) / max(1, total_steps - warmup_steps)
        return 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, factor)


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


def _payload(cfg: dict, method: str, model, stats: ActionStats, pre: PreprocessConfig, axis: str, **extra) -> dict:
    return {
        "method": method,
        "model": model.state_dict(),
        "stats": stats.to_dict(),
        "preprocess": asdict(pre),
        "config": cfg,
        "axis_change": axis,
        "gripper_threshold": float(cfg["gripper_threshold"]),
        "code_version": CODE_VERSION,
        **extra,
    }


def run(cfg: dict) -> dict:
    """Train (or fit) from a plain-dict config; returns a summary. The Hydra entry point wraps it."""
    t_start = time.perf_counter()
    out = Path(cfg["out_dir"])
    out.mkdir(parents=True, exist_ok=True)
    tcfg, mcfg = cfg["train"], cfg["model"]
    seed_everything(int(tcfg["seed"]))
    device = resolve_device(tcfg["device"])
    d = cfg["data"]
    train_ds, val_ds, stats = load_splits(DataConfig(root=d["root"], task=cfg.get("task"), k=int(d["k"]),
                                                     val_fraction=float(d["val_fraction"]), seed=int(d["seed"]),
                                                     cache_dir=d.get("cache_dir"), use_depth=bool(mcfg["use_depth"]),
                                                     image_size=int(cfg["preprocess"]["image_size"])))  # fmt: skip
    axis = axis_change_of(train_ds)
    pre = PreprocessConfig(image_size=int(cfg["preprocess"]["image_size"]), use_depth=bool(mcfg["use_depth"]))
    model = build_model(cfg["method"], mcfg).to(device)
    if mcfg.get("encoder_weights"):
        print(load_encoder_weights(model.encoder, mcfg["encoder_weights"]), file=sys.stderr)
    bs = int(tcfg["batch_size"])
    loader_kw = dict(batch_size=bs, num_workers=int(tcfg["num_workers"]), pin_memory=device.type == "cuda")
    val_loader = DataLoader(val_ds, shuffle=False, **loader_kw) if val_ds is not None and len(val_ds) else None

    model.set_action_stats(stats.mean, stats.std)  # the original layout keeps them in the weights too
    if cfg["method"] == "vinn":
        return _fit_vinn(cfg, model, train_ds, stats, pre, axis, device, loader_kw, out, t_start)

    augment = TrainAugment(pre, AugmentConfig(**cfg.get("augment", {}))).to(device)
    train_loader = DataLoader(train_ds, shuffle=True, drop_last=len(train_ds) > bs, **loader_kw)
    epochs = int(tcfg["epochs"])
    optimizer = torch.optim.Adam(model.parameters(), lr=float(tcfg["lr"]), weight_decay=float(tcfg["weight_decay"]))
    steps = epochs * max(1, len(train_loader))
    scheduler = _schedule(optimizer, int(tcfg["warmup_epochs"]) * max(1, len(train_loader)), steps)
    use_amp = bool(tcfg["amp"]) and device.type == "cuda"
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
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
        losses = []
        bar = progress_bar(
            _batches(train_loader, device),
            total=len(train_loader),
            desc=f"epoch {epoch + 1}/{epochs}",
            unit="batch",
            file=sys.stderr,
            leave=False,
            disable=None,
        )  # fmt: skip  (None: off when not a TTY)
        for batch in bar:
            image, depth = _inputs(batch, pre, augment)
            with torch.autocast(device.type, enabled=use_amp):
                loss = torch.nn.functional.mse_loss(_forward(model, image, depth).float(), batch["action"].float())
            optimizer.zero_grad(set_to_none=True)
            scaler.scale(loss).backward()
            scaler.step(optimizer)
            scaler.update()
            scheduler.step()
            losses.append(loss.item())
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
        val, baseline = evaluate_loss(model, val_loader, pre, device) if val_loader else (float("nan"), None)
        history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": val})
        print(f"epoch {epoch + 1}/{epochs}: train {np.mean(losses):.4f}  val {val:.4f}"
              + (f"  (predict-the-mean {baseline:.4f})" if baseline is not None else ""), file=sys.stderr)  # fmt: skip
        extra = dict(epoch=epoch, val_loss=val, best_val_loss=min(best, val), history=history,
                     optimizer=optimizer.state_dict(), scheduler=scheduler.state_dict(),
                     rng=rng_state())  # fmt: skip
        if val_loader is None or val < best:
            best = val
            checkpoint.save(out / "best.pt", _payload(cfg, "bc", model, stats, pre, axis, **extra))
        checkpoint.save(out / "last.pt", _payload(cfg, "bc", model, stats, pre, axis, **extra))
    summary = {"out_dir": str(out), "epochs": epochs, "train_samples": len(train_ds),
               "val_samples": len(val_ds) if val_ds is not None else 0, "best_val_loss": best,
               "predict_the_mean_val_loss": baseline, "seconds": time.perf_counter() - t_start,
               "axis_change": axis, "history": history}  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def _fit_vinn(cfg, model, train_ds, stats, pre, axis, device, loader_kw, out, t_start) -> dict:
    """VINN: embed every training frame with the (frozen) encoder, keep the bank."""
    model.eval()
    embeddings, actions = [], []
    with torch.no_grad():
        for batch in progress_bar(_batches(DataLoader(train_ds, shuffle=False, **loader_kw), device), desc="vinn bank",
                          unit="batch", file=sys.stderr, leave=False):  # fmt: skip
            image, _ = _inputs(batch, pre, None)
            embeddings.append(model.encoder(image))
            actions.append(batch["action"].float())
    model.fit(torch.cat(embeddings), torch.cat(actions))
    payload = _payload(cfg, "vinn", model, stats, pre, axis, epoch=0, val_loss=float("nan"))
    checkpoint.save(out / "best.pt", payload)
    checkpoint.save(out / "last.pt", payload)
    summary = {"out_dir": str(out), "method": "vinn", "bank": len(train_ds), "seconds": time.perf_counter() - t_start}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary


def main() -> None:
    import hydra
    from omegaconf import OmegaConf

    from configs import config_dir as stage_configs

    config_dir = str(stage_configs("finetune"))

    @hydra.main(config_path=config_dir, config_name="cpu", version_base=None)
    def _app(cfg) -> None:
        summary = run(OmegaConf.to_container(cfg, resolve=True))
        print(json.dumps({k: v for k, v in summary.items() if k != "history"}))

    _app()


if __name__ == "__main__":
    main()
