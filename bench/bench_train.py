"""Training throughput on 2 CPU threads: samples/s of ``policy.train``'s step (cached ``StickDataset`` batches,
per-sample ``TrainAugment``, forward, MSE, backward, Adam step) for ResNet34 RGB-D at 224 (batch 32) and for
the ``cpu`` config (small CNN RGB-D at 96, batch 64) with the paper's augmentation and with
``augment=another_day`` (the ratio between the two, measured in the same run), and what that makes of the
``cpu`` config's 10 epochs over 24 demos.

Input: the loader benchmark's dataset (8 converted synthetic recordings x 120 frames, made once and kept),
cached at each model size as ``policy-train`` caches it. The step uses training's own input path
(``policy.context.model_inputs``) and the BC kind's loss; data loading (DataLoader, 0 workers as in the cpu config) is inside the timed loop.

    .venv/bin/python bench/bench_train.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from itertools import cycle, islice
from pathlib import Path

import torch
import yaml
from bench_loader import make_dataset
from torch.utils.data import DataLoader

from configs import config_dir
from policy.augment import AugmentConfig, TrainAugment
from policy.context import model_inputs
from policy.data import DataConfig, StickDataset, discover
from policy.preprocess import PreprocessConfig
from policy.registry import kind_for

THREADS = 2
DEMO_SAMPLES = 24 * 118  # 24 drawer_open demos of the simulated Stick (~118 frames each), as `make demo` trains on
ANOTHER_DAY = yaml.safe_load((config_dir("finetune") / "augment" / "another_day.yaml").read_text())
CPU, CPU_ANOTHER_DAY = "cpu config: small CNN RGB-D 96, batch 64", "cpu config, augment=another_day"
CONFIGS = {  # name -> (model config, image size, batch, timed steps, augmentation overrides)
    "ResNet34 RGB-D 224, batch 32": ({"encoder": "resnet34", "use_depth": True}, 224, 32, 3, {}),
    CPU: ({"encoder": "small_cnn", "use_depth": True}, 96, 64, 12, {"hue": 0.0}),
    CPU_ANOTHER_DAY: ({"encoder": "small_cnn", "use_depth": True}, 96, 64, 12, {**ANOTHER_DAY, "hue": 0.0}),
}
WARMUP_STEPS = 1


def samples_per_s(root: Path, model_cfg: dict, size: int, batch: int, steps: int, aug: dict) -> float:
    """Samples/s of the training step, data loading included."""
    torch.manual_seed(0)
    cfg = DataConfig(root=str(root), image_size=size, use_depth=True)
    dataset = StickDataset([t for t, _ in discover(cfg)], cfg)
    loader = DataLoader(dataset, batch_size=batch, shuffle=True, drop_last=True, num_workers=0)
    pre = PreprocessConfig(image_size=size, use_depth=True)
    augment = TrainAugment(pre, AugmentConfig.from_dict(aug))
    kind = kind_for("bc")
    model = kind.build(model_cfg).train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    t0 = 0.0
    for i, batch_ in enumerate(islice(cycle(loader), WARMUP_STEPS + steps)):
        if i == WARMUP_STEPS:
            t0 = time.perf_counter()
        image, depth16 = model_inputs(batch_, pre, augment)
        loss = kind.loss(model, image, depth16, batch_)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return steps * batch / (time.perf_counter() - t0)


def run(workdir: Path) -> dict:
    torch.set_num_threads(THREADS)
    root = make_dataset(Path(workdir))
    rows = []
    for name, (model_cfg, size, batch, steps, aug) in CONFIGS.items():
        rows.append({"config": name, "steps": steps, "samples_per_s": samples_per_s(root, model_cfg, size, batch,
                                                                                       steps, aug)})  # fmt: skip
    return {"rows": rows}


def markdown(r: dict) -> str:
    lines = [
        "## Policy training (`policy.train`)",
        "",
        f"{THREADS} CPU threads; one step = cached batch -> per-sample `TrainAugment` -> forward -> MSE -> backward "
        f"-> Adam, data loading included (0 workers), after {WARMUP_STEPS} warm-up step.",
        "",
        "| config | timed steps | samples/s |",
        "| --- | ---: | ---: |",
    ]
    lines += [f"| {row['config']} | {row['steps']} | {row['samples_per_s']:.1f} |" for row in r["rows"]]
    rate = {row["config"]: row["samples_per_s"] for row in r["rows"]}
    cpu, another_day = rate[CPU], rate[CPU_ANOTHER_DAY]
    big = next(v for k, v in rate.items() if k.startswith("ResNet34"))
    lines += [
        "",
        f"At these rates the `cpu` config's 10 epochs over 24 demos (~{DEMO_SAMPLES} samples) take "
        f"~{10 * DEMO_SAMPLES / cpu:.0f} s of training steps (validation and checkpoints not included); "
        f"the same 10 epochs with ResNet34 at 224 would take ~{10 * DEMO_SAMPLES / big / 60:.0f} min. With "
        f"`augment=another_day` a step takes {cpu / another_day:.2f}x as long as with the paper's augmentation "
        f"(~{10 * DEMO_SAMPLES / another_day:.0f} s for the 10 epochs).",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(
        markdown(run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.gettempdir()) / "dobbe_bench" / "train"))
    )
