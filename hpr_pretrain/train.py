"""The pretraining loop: data -> two views -> MoCo v3 step, k-NN probe each epoch, checkpoints, export.

One process by default; under ``torchrun --nproc-per-node N`` the model is wrapped in DDP (gradients
averaged over ranks, buffers broadcast from rank 0, so every rank keeps identical weights), each rank takes
its slice of every global batch, and MoCo's keys are gathered from all ranks. Rank 0 alone prints, probes
and writes files.

Checkpoint (``out_dir/last.pt``, ``torch.load(..., weights_only=True)``-safe; see ``checkpoint``) carries the
online and momentum weights, optimizer state, step (which fixes epoch, position in the epoch, learning rate
and momentum), every RNG (torch, CUDA, numpy, Python, the augmentation generator of each rank) and the
history; resuming from it continues the loss curve exactly.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from policy.context import rng_state, set_rng_state
from policy.preprocess import PreprocessConfig, preprocess_rgb
from stick_data.progress import progress_bar

from . import checkpoint, data, dist, memory
from .augment import TwoViewAugment
from .config import PretrainConfig
from .knn import knn_accuracy
from .model import MoCoV3, momentum_at
from .optim import build_optimizer, lr_at, peak_lr, set_lr


def resolve_device(name: str) -> torch.device:
    """``auto``: this rank's GPU when CUDA is there, else the CPU."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        torch.cuda.set_device(dist.local_rank())
        return torch.device("cuda", dist.local_rank())
    return torch.device(name)


@dataclass
class Probe:
    """The k-NN probe's fixed frames: bank and query items with their class labels."""

    bank: data.FrameDataset
    bank_items: np.ndarray
    bank_labels: torch.Tensor
    queries: data.FrameDataset
    query_items: np.ndarray
    query_labels: torch.Tensor
    kind: str
    classes: int


@dataclass
class History:
    epochs: list[dict] = field(default_factory=list)
    step_losses: list[float] = field(default_factory=list)  # cross-rank mean loss of every step


class Pretrainer:
    def __init__(self, cfg: PretrainConfig):
        self.cfg = cfg
        if cfg.threads > 0:
            torch.set_num_threads(cfg.threads)
        self.device = resolve_device(cfg.device)
        dist.init(self.device)
        self.rank, self.world = dist.rank(), dist.world()
        if cfg.memory_check:  # before the caches are built: a run that cannot fit stops in seconds
            memory.check(cfg, self.world, self.device)
        cfg.out_dir = str(dist.broadcast_object(cfg.out_dir))  # ranks resolve ${now:...} a moment apart
        Path(cfg.out_dir).mkdir(parents=True, exist_ok=True)
        self.main = self.rank == 0
        torch.manual_seed(cfg.seed)  # identical initial weights on every rank (DDP broadcasts them too)

        found = data.discover(cfg.data)
        trajectories, keys = [t for t, _ in found], [k for _, k in found]
        t0 = time.perf_counter()
        store = data.FrameStore(trajectories, keys, cfg.data, build=range(self.rank, len(found), self.world))
        dist.barrier()  # every rank built its share of the caches; now all of them exist
        self.cache_seconds = time.perf_counter() - t0
        lengths = store.lengths()
        self.split = data.split(keys, lengths, cfg.data, cfg.eval.label, cfg.seed)
        self.train_set = data.FrameDataset(store, self.split.train)
        self.n_trajectories, self.n_frames = len(found), int(sum(lengths))
        self.sampler = data.GlobalBatchSampler(len(self.train_set), cfg.batch_size, self.rank, self.world, cfg.seed)
        workers = cfg.data.num_workers
        self.loader = DataLoader(self.train_set, batch_size=self.sampler.local_batch, sampler=self.sampler,
                                 num_workers=workers, pin_memory=self.device.type == "cuda",
                                 persistent_workers=workers > 0)  # fmt: skip
        self.probe = self._make_probe(store)

        self.model = MoCoV3(cfg.model).to(self.device)
        self.net: torch.nn.Module = self.model
        if self.world > 1:
            if self.device.type == "cuda" and cfg.model.sync_bn:
                self.model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(self.model)
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net = DistributedDataParallel(self.model, device_ids=ids)
        self.augment = TwoViewAugment(cfg.augment, cfg.image_size, seed=cfg.seed * 1009 + self.rank).to(self.device)
        self.optimizer = build_optimizer(self.model, cfg.optim)
        self.steps_per_epoch = self.sampler.steps_per_epoch
        self.total_steps = cfg.epochs * self.steps_per_epoch
        self.warmup_steps = round(cfg.optim.warmup_epochs * self.steps_per_epoch)
        self.peak_lr = peak_lr(cfg.optim, cfg.batch_size)
        self.use_amp = cfg.amp and self.device.type == "cuda"
        self.step = 0
        self.history = History()
        self.random_init_knn: float | None = None
        resume = self._resume_path()
        if resume is not None:
            self.load(resume)
        elif self.probe is not None and self.main:
            self.random_init_knn = self.knn()

    # ------------------------------------------------------------ set-up

    def _make_probe(self, store: data.FrameStore) -> Probe | None:
        s, e = self.split, self.cfg.eval
        bank, queries = data.FrameDataset(store, s.bank), data.FrameDataset(store, s.queries)
        if len(bank) == 0 or len(queries) == 0:
            return None
        bank_items = data.even_subsample(len(bank), e.max_bank)
        query_items = data.even_subsample(len(queries), e.max_queries)
        labels = torch.tensor(s.labels)
        return Probe(bank, bank_items, labels[bank.locate(bank_items)[0]], queries, query_items,
                     labels[queries.locate(query_items)[0]], s.label_kind, len(s.label_names))  # fmt: skip

    def _resume_path(self) -> Path | None:
        r = self.cfg.resume
        if not r:
            return None
        if r == "auto":
            path = Path(self.cfg.out_dir) / checkpoint.LAST
            return path if path.is_file() else None
        return Path(r)

    # ------------------------------------------------------------ probe

    @torch.no_grad()
    def features(self, dataset: data.FrameDataset, items: np.ndarray) -> torch.Tensor:
        """Frozen backbone features of the evaluation view (what ``policy`` feeds the encoder)."""
        backbone = self.model.backbone
        was_training = backbone.training
        backbone.eval()
        pre = PreprocessConfig(image_size=self.cfg.image_size, use_depth=False)
        out = []
        for start in range(0, len(items), self.cfg.eval.batch_size):
            frames = dataset.frames_at(items[start : start + self.cfg.eval.batch_size])
            x = preprocess_rgb(frames, pre).to(self.device, non_blocking=True)
            with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.use_amp):
                out.append(backbone(x).float())
        backbone.train(was_training)
        return torch.cat(out)

    def knn(self) -> float:
        p = self.probe
        assert p is not None
        bank = self.features(p.bank, p.bank_items)
        queries = self.features(p.queries, p.query_items)
        dev = bank.device
        return knn_accuracy(bank, p.bank_labels.to(dev), queries, p.query_labels.to(dev), self.cfg.eval.k,
                            self.cfg.eval.temperature)  # fmt: skip

    # ------------------------------------------------------------ training

    def train_step(self, frames: torch.Tensor) -> torch.Tensor:
        """One optimizer step on this rank's uint8 batch; returns the loss (cross-rank mean), on device."""
        set_lr(self.optimizer, lr_at(self.step, self.total_steps, self.warmup_steps, self.peak_lr))
        m = momentum_at(self.step, self.total_steps, self.cfg.model.momentum)
        x1, x2 = self.augment(frames.to(self.device, non_blocking=True))
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.use_amp):
            loss = self.net(x1, x2, m)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.step += 1
        loss = loss.detach().clone()
        if dist.active():
            torch.distributed.all_reduce(loss)
            loss /= self.world
        return loss

    def _done(self) -> bool:
        return self.step >= self.total_steps or (self.cfg.max_steps > 0 and self.step >= self.cfg.max_steps)

    def fit(self) -> dict:
        cfg = self.cfg
        t_start = time.perf_counter()
        if self.main:
            self._log_start()
        while not self._done():
            epoch, skip = divmod(self.step, self.steps_per_epoch)
            self.sampler.set_epoch(epoch, skip)
            t0 = time.perf_counter()
            pending: list[torch.Tensor] = []
            bar = progress_bar(self.loader, total=len(self.loader), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch",
                       file=sys.stderr, leave=False, disable=None if self.main else True)  # fmt: skip
            for frames, _ in bar:
                pending.append(self.train_step(frames))
                if len(pending) >= 20 or self.step % self.steps_per_epoch == 0 or self._done():
                    self.history.step_losses += torch.stack(pending).cpu().tolist()
                    pending = []
                    bar.set_postfix(loss=f"{self.history.step_losses[-1]:.4f}")
                every = cfg.checkpoint.every_steps
                if every and self.step % every == 0 and self.step % self.steps_per_epoch:
                    self.save()
                if self._done():
                    break
            bar.close()
            seconds = time.perf_counter() - t0
            steps = self.step - epoch * self.steps_per_epoch - skip
            if self.step % self.steps_per_epoch == 0:  # a complete epoch
                self._end_epoch(epoch, seconds, steps)
        if self.step % self.steps_per_epoch:
            self.save()  # stopped inside an epoch (max_steps)
        dist.barrier()
        return self._finish(time.perf_counter() - t_start)

    def _end_epoch(self, epoch: int, seconds: float, steps: int) -> None:
        cfg = self.cfg
        losses = self.history.step_losses[epoch * self.steps_per_epoch : self.step]
        every = cfg.eval.every_epochs
        probe = self.probe is not None and (
            (every and (epoch + 1) % every == 0) or self.step >= self.total_steps
        )  # fmt: skip
        knn = self.knn() if probe and self.main else None
        record = {"epoch": epoch + 1, "step": self.step, "loss": float(np.mean(losses)),
                  "lr": lr_at(self.step - 1, self.total_steps, self.warmup_steps, self.peak_lr),
                  "momentum": momentum_at(self.step - 1, self.total_steps, cfg.model.momentum),
                  "knn": knn, "images_per_s": steps * cfg.batch_size / max(seconds, 1e-9), "seconds": seconds}  # fmt: skip
        self.history.epochs.append(record)
        if self.main:
            self._log_epoch(record)
        self.save()
        keep = cfg.checkpoint.keep_every_epochs
        if keep and (epoch + 1) % keep == 0:
            self.save(Path(cfg.out_dir) / f"epoch_{epoch + 1:04d}.pt")
        dist.barrier()

    # ------------------------------------------------------------ output

    def _log_start(self) -> None:
        cfg, p = self.cfg, self.probe
        probe = (f"k-NN by {p.kind}: {len(p.bank_items)} bank / {len(p.query_items)} held-out frames, "
                 f"{p.classes} classes, random init {self.random_init_knn:.3f}") if p and self.random_init_knn is not None else "k-NN: none"  # fmt: skip
        print(f"hpr-pretrain: {self.n_trajectories} trajectories, {self.n_frames} frames ({len(self.train_set)} for "
              f"training), caches ready in {self.cache_seconds:.1f} s; {cfg.model.arch} at {cfg.image_size} px, "
              f"batch {cfg.batch_size} over {self.world} rank(s) on {self.device}, {self.steps_per_epoch} steps/epoch, "
              f"{cfg.optim.name} peak lr {self.peak_lr:.4g}; {probe}; from step {self.step}", file=sys.stderr)  # fmt: skip

    def _log_epoch(self, r: dict) -> None:
        knn = (
            ""
            if r["knn"] is None
            else f"  k-NN {self.probe.kind} {r['knn']:.3f} (random init {self.random_init_knn:.3f})"
        )
        print(f"epoch {r['epoch']}/{self.cfg.epochs}: loss {r['loss']:.4f}  lr {r['lr']:.4g}  m {r['momentum']:.5f}"
              f"{knn}  {r['images_per_s']:.1f} img/s  {r['seconds']:.1f} s", file=sys.stderr, flush=True)  # fmt: skip

    def _finish(self, seconds: float) -> dict:
        out = Path(self.cfg.out_dir)
        last_knn = next((r["knn"] for r in reversed(self.history.epochs) if r["knn"] is not None), None)
        summary = {"out_dir": str(out), "encoder": str(out / checkpoint.ENCODER), "arch": self.cfg.model.arch,
                   "epochs": len(self.history.epochs), "steps": self.step, "ranks": self.world,
                   "frames": self.n_frames, "train_frames": len(self.train_set),
                   "final_loss": self.history.epochs[-1]["loss"] if self.history.epochs else None,
                   "knn_label": self.probe.kind if self.probe else None, "knn": last_knn,
                   "knn_random_init": self.random_init_knn, "seconds": seconds}  # fmt: skip
        if self.main:
            checkpoint.export_encoder(out / checkpoint.ENCODER, self.model, self.cfg, summary)
            print(f"done: {summary['epochs']} epochs, {self.step} steps in {seconds:.0f} s; final loss "
                  f"{summary['final_loss'] if summary['final_loss'] is None else round(summary['final_loss'], 4)}; "
                  f"k-NN {summary['knn']} vs random init {summary['knn_random_init']}; encoder -> {summary['encoder']}",
                  file=sys.stderr)  # fmt: skip
        dist.barrier()
        return summary

    # ------------------------------------------------------------ checkpoints

    def state(self, augment_states: list[torch.Tensor] | None = None) -> dict:
        """Everything a resume needs; ``augment_states``: every rank's generator (default: this rank's)."""
        rng = rng_state()
        if self.device.type == "cuda":
            rng["cuda"] = torch.cuda.get_rng_state(self.device)
        rng["augment"] = augment_states or [self.augment.generator.get_state()]
        model = self.model.state_dict()
        return {
            "config": self.cfg.to_dict(),
            "model": {k: v for k, v in model.items() if not k.startswith("momentum.")},
            "momentum_model": {k: v for k, v in model.items() if k.startswith("momentum.")},
            "optimizer": self.optimizer.state_dict(),
            "step": self.step,
            "epoch": self.step // self.steps_per_epoch,
            "schedule": {
                "peak_lr": self.peak_lr,
                "warmup_steps": self.warmup_steps,
                "total_steps": self.total_steps,
                "steps_per_epoch": self.steps_per_epoch,
                "world": self.world,
            },  # fmt: skip
            "rng": rng,
            "history": self.history.epochs,
            "step_losses": torch.tensor(self.history.step_losses, dtype=torch.float64),
            "random_init_knn": self.random_init_knn,
        }

    def _gather_augment_states(self) -> list[torch.Tensor]:
        """Every rank's augmentation generator state (rank 0 writes them all into one file)."""
        state = self.augment.generator.get_state()
        if not dist.active():
            return [state]
        parts = [torch.empty_like(state) for _ in range(self.world)]
        torch.distributed.all_gather(parts, state.to(self.device) if self.device.type == "cuda" else state)
        return [p.cpu() for p in parts]

    def _sync_buffers(self) -> None:
        """BatchNorm statistics from rank 0 (DDP does this before each forward; the files must agree too)."""
        if dist.active():
            for b in self.model.buffers():
                torch.distributed.broadcast(b, src=0)

    def save(self, path: Path | None = None) -> None:
        """Rank 0 writes (atomically); called on every rank in step, since the state gathers from all."""
        self._sync_buffers()
        augment_states = self._gather_augment_states()  # a collective: every rank takes part
        if self.main:
            checkpoint.save(path or Path(self.cfg.out_dir) / checkpoint.LAST, self.state(augment_states))

    def load(self, path: Path) -> None:
        state = checkpoint.read(path)
        sched = state["schedule"]
        if sched["steps_per_epoch"] != self.steps_per_epoch:
            raise ValueError(f"{path}: saved with {sched['steps_per_epoch']} steps per epoch, this run has "
                             f"{self.steps_per_epoch} (different data or batch size)")  # fmt: skip
        self.model.load_state_dict({**state["model"], **state["momentum_model"]})
        self.optimizer.load_state_dict(state["optimizer"])
        self.step = int(state["step"])
        self.history = History(list(state["history"]), state["step_losses"].tolist())
        self.random_init_knn = state["random_init_knn"]
        rng = state["rng"]
        set_rng_state(rng)
        if "cuda" in rng and self.device.type == "cuda":
            torch.cuda.set_rng_state(rng["cuda"], self.device)
        augment = rng["augment"]
        if len(augment) == self.world:
            self.augment.generator.set_state(augment[self.rank])
        else:  # another number of ranks: continue with fresh, distinct streams
            self.augment.generator.manual_seed(int(self.cfg.seed * 1009 + self.rank + 7 * self.step))
        if self.main:
            print(f"resumed from {path} at step {self.step} (epoch {self.step // self.steps_per_epoch})",
                  file=sys.stderr)  # fmt: skip


def run(cfg: PretrainConfig) -> dict:
    """Train (or resume) and export; returns the summary. Joins and leaves the process group."""
    try:
        return Pretrainer(cfg).fit()
    finally:
        dist.shutdown()
