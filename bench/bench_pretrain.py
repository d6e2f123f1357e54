"""HPR pretraining throughput (``hpr_pretrain``): the MoCo v3 step alone, the data pipeline alone, and both
together, in images (frames, two views each) per second; same run, same batch.

- model: ``MoCoV3`` ResNet34 at 224 with the paper's MLPs (4096 -> 256), LARS, batch 32, on views made once
  (forward of both views through the online and momentum encoders, backward, step, momentum update);
- pipeline: ``FrameDataset`` over the decoded uint8 cache (memory maps) -> DataLoader -> ``TwoViewAugment``
  (per-sample kornia crop, jitter, grayscale, blur, solarize), on the training device; the goal is >= 3x the
  model, so the model never waits for data;
- end to end: both, as ``Pretrainer.train_step`` runs them;
- decode: building the cache (sequential PyAV decode of every video), a one-time cost, in frames/s.

Input: 8 synthetic recordings x 120 frames converted by ``stick-data convert`` (shared with bench_loader).
On CUDA the same rows run on the GPU and GPU utilization is sampled (``torch.cuda.utilization``, needs
pynvml) during the end-to-end row.

    .venv/bin/python bench/bench_pretrain.py [--quick]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import torch
from bench_loader import make_dataset
from torch.utils.data import DataLoader

from hpr_pretrain import data
from hpr_pretrain.augment import TwoViewAugment
from hpr_pretrain.config import AugmentConfig, DataConfig, ModelConfig, OptimConfig
from hpr_pretrain.model import MoCoV3
from hpr_pretrain.optim import build_optimizer, set_lr

ARCH, SIZE, BATCH = "resnet34", 224, 32


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _model(device: torch.device) -> tuple[MoCoV3, torch.optim.Optimizer]:
    torch.manual_seed(0)
    model = MoCoV3(ModelConfig(arch=ARCH)).to(device)
    optimizer = build_optimizer(model, OptimConfig())
    set_lr(optimizer, 0.6 * BATCH / 256)
    return model, optimizer


def _step(model: MoCoV3, optimizer: torch.optim.Optimizer, x1: torch.Tensor, x2: torch.Tensor) -> None:
    with torch.autocast(x1.device.type, dtype=torch.bfloat16, enabled=x1.is_cuda):
        loss = model(x1, x2, 0.99)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


def model_images_per_s(device: torch.device, steps: int) -> float:
    model, optimizer = _model(device)
    g = torch.Generator().manual_seed(0)
    x1, x2 = (torch.randn(BATCH, 3, SIZE, SIZE, generator=g).to(device) for _ in range(2))
    _step(model, optimizer, x1, x2)  # warm-up (allocator, kernels)
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        _step(model, optimizer, x1, x2)
    _sync(device)
    return steps * BATCH / (time.perf_counter() - t0)


def _loader(root: Path, cache: Path, workers: int, device: torch.device) -> DataLoader:
    cfg = DataConfig(roots=[str(root)], cache_dir=str(cache), cache_size=256)
    found = data.discover(cfg)
    store = data.FrameStore([t for t, _ in found], [k for _, k in found], cfg)
    ds = data.FrameDataset(store, [data.Segment(j, 0, n) for j, n in enumerate(store.lengths())])
    sampler = data.GlobalBatchSampler(len(ds), BATCH, seed=0)
    return DataLoader(ds, batch_size=BATCH, sampler=sampler, num_workers=workers, pin_memory=device.type == "cuda")


def build_cache(root: Path, cache: Path) -> tuple[float, int]:
    """Seconds to decode every video into the uint8 cache, and the frame count."""
    shutil.rmtree(cache, ignore_errors=True)
    t0 = time.perf_counter()
    cfg = DataConfig(roots=[str(root)], cache_dir=str(cache), cache_size=256)
    found = data.discover(cfg)
    store = data.FrameStore([t for t, _ in found], [k for _, k in found], cfg)
    return time.perf_counter() - t0, sum(store.lengths())


def _forever(loader: DataLoader) -> Iterator[torch.Tensor]:
    """uint8 frame batches, epoch after epoch."""
    while True:
        for frames, _ in loader:
            yield frames


def pipeline_images_per_s(loader: DataLoader, device: torch.device, batches: int) -> float:
    augment = TwoViewAugment(AugmentConfig(), SIZE, seed=0).to(device)
    it = _forever(loader)
    augment(next(it).to(device))  # warm-up
    _sync(device)
    n, t0 = 0, time.perf_counter()
    for _ in range(batches):
        v1, v2 = augment(next(it).to(device, non_blocking=True))
        n += len(v1)
    _sync(device)
    return n / (time.perf_counter() - t0)


class _Utilization(threading.Thread):
    """Samples ``torch.cuda.utilization`` (percent of time a kernel ran) every 0.2 s."""

    def __init__(self, device: torch.device):
        super().__init__(daemon=True)
        self.device, self.samples, self.stop = device, [], threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.2):
            try:
                self.samples.append(torch.cuda.utilization(self.device))
            except Exception:  # no pynvml / NVML: report nothing rather than fail
                return


def end_to_end(loader: DataLoader, device: torch.device, steps: int) -> tuple[float, float | None]:
    model, optimizer = _model(device)
    augment = TwoViewAugment(AugmentConfig(), SIZE, seed=0).to(device)
    it = _forever(loader)
    _step(model, optimizer, *augment(next(it).to(device)))
    _sync(device)
    util = _Utilization(device) if device.type == "cuda" else None
    if util:
        util.start()
    t0 = time.perf_counter()
    for _ in range(steps):
        _step(model, optimizer, *augment(next(it).to(device, non_blocking=True)))
    _sync(device)
    seconds = time.perf_counter() - t0
    gpu = None
    if util:
        util.stop.set()
        util.join()
        gpu = sum(util.samples) / len(util.samples) if util.samples else None
    return steps * BATCH / seconds, gpu


def run(work_dir: Path, quick: bool = False) -> dict:
    work_dir = Path(work_dir)
    root = make_dataset(work_dir)
    cache = work_dir / "cache"
    build_s, frames = build_cache(root, cache)
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    rows = []
    for device in devices:
        cuda = device.type == "cuda"
        steps = (3 if quick else 10) if cuda else (2 if quick else 3)
        workers = 4 if cuda else 0
        loader = _loader(root, cache, workers, device)
        model = model_images_per_s(device, steps * (5 if cuda else 1))
        pipeline = pipeline_images_per_s(loader, device, steps * (5 if cuda else 2))
        e2e, gpu = end_to_end(loader, device, steps * (5 if cuda else 1))
        rows.append({"device": torch.cuda.get_device_name() if cuda else f"CPU ({torch.get_num_threads()} threads)",
                     "model": model, "pipeline": pipeline, "ratio": pipeline / model, "end_to_end": e2e,
                     "gpu_utilization": gpu, "workers": workers})  # fmt: skip
    return {"decode_fps": frames / build_s, "frames": frames, "rows": rows}


def markdown(r: dict) -> str:
    lines = [
        "## HPR pretraining (`hpr_pretrain`)",
        "",
        f"MoCo v3 {ARCH} at {SIZE} px with the paper's MLPs (4096 -> 256), LARS, batch {BATCH}; images/s counts "
        "frames (each made into two views). *model*: the training step alone on fixed views; *pipeline*: cached "
        "uint8 frames -> DataLoader -> per-sample two-view augmentation on the device (goal: >= 3x the model); "
        "*end to end*: both, as `hpr-pretrain` runs them.",
        "",
        "| device | model img/s | pipeline img/s | pipeline / model | end to end img/s | GPU utilization |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for row in r["rows"]:
        gpu = "-" if row["gpu_utilization"] is None else f"{row['gpu_utilization']:.0f} %"
        lines.append(f"| {row['device']} | {row['model']:.1f} | {row['pipeline']:.1f} | {row['ratio']:.1f}x | "
                     f"{row['end_to_end']:.1f} | {gpu} |")  # fmt: skip
    lines += [
        "",
        f"Decoding the {r['frames']} frames into the uint8 cache (once, sequential PyAV): {r['decode_fps']:.0f} frames/s.",
        "",
    ]
    return "\n".join(lines)


def main() -> int:
    print(markdown(run(Path(tempfile.gettempdir()) / "dobbe_bench" / "pretrain", quick="--quick" in sys.argv)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
