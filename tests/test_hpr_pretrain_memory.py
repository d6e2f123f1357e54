"""hpr-pretrain estimates per-rank memory before it starts: the estimate follows what a step really allocates,
and a run that cannot fit stops in seconds with a message naming what to lower (instead of the kernel's OOM kill)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

from hpr_pretrain import memory
from hpr_pretrain.config import PretrainConfig


def small(**top) -> PretrainConfig:
    d = {"batch_size": 16, "image_size": 96, "model": {"arch": "resnet18", "mlp_hidden": 256, "dim": 64},
         "data": {"cache_size": 96, "num_workers": 0}, "optim": {"name": "adamw"}}  # fmt: skip
    return PretrainConfig.from_dict({**d, **top})


MEASURE = """
import json, psutil, torch
from hpr_pretrain import memory
from hpr_pretrain.config import PretrainConfig
from hpr_pretrain.model import MoCoV3
cfg = PretrainConfig.from_dict(json.loads(CFG))
est = memory.estimate(cfg, world=1)
torch.manual_seed(0)
model = MoCoV3(cfg.model)
x1, x2 = torch.rand(2, 16, 3, 96, 96)
process = psutil.Process()
before = process.memory_info().rss
loss = model(x1, x2, 0.99)  # the online graph of both views is alive here, as at a step's backward
print(json.dumps([process.memory_info().rss - before, est.activations, loss.requires_grad]))
"""


def test_the_activation_estimate_follows_what_a_forward_pass_keeps():
    # a fresh process: in a long-lived one the allocator reuses pages freed by earlier tests and RSS hides the growth
    cfg = json.dumps({"batch_size": 16, "image_size": 96, "model": {"arch": "resnet18", "mlp_hidden": 256, "dim": 64},
                      "data": {"cache_size": 96, "num_workers": 0}, "optim": {"name": "adamw"}})  # fmt: skip
    r = subprocess.run([sys.executable, "-c", f"CFG = {cfg!r}" + MEASURE], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    grown, estimated, graph = json.loads(r.stdout.strip().splitlines()[-1])
    assert graph and 0.75 * estimated <= grown <= 1.35 * estimated, (grown, estimated)


def test_a_run_that_fits_passes_and_one_that_does_not_names_a_batch_that_fits():
    cfg = small(batch_size=256)
    est = memory.check(cfg, world=1, device=torch.device("cpu"), available=64 * memory.GiB, source="test")
    tight = est.total // 2
    with pytest.raises(memory.MemoryBudgetExceeded) as e:
        memory.check(cfg, world=1, device=torch.device("cpu"), available=tight, source="test")
    text = str(e.value)
    assert "lower batch_size" in text.lower() and "image_size=96" in text and "model.arch=resnet18" in text
    fits = int(text.split("batch_size=")[1].split(" ")[0])
    assert 0 < fits < cfg.batch_size
    memory.check(small(batch_size=fits), world=1, device=torch.device("cpu"), available=tight, source="test")


def test_ranks_share_the_batch():
    one, four = memory.estimate(small(batch_size=64), world=1), memory.estimate(small(batch_size=64), world=4)
    assert (one.local_batch, four.local_batch) == (64, 16) and four.activations * 4 == one.activations


def test_the_cli_stops_a_run_that_cannot_fit_before_touching_the_data(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "hpr_pretrain", "--config-name", "cpu", f"data.roots=[{tmp_path}]",
                        "batch_size=1000000", f"out_dir={out}"], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2, r.stderr[-2000:]
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("hpr-pretrain: this run needs about") and "GiB per rank" in line
    assert "batch_size=" in line and "image_size=64" in line and "model.arch=resnet18" in line
    assert not (out / "last.pt").exists()
