"""Per-rank memory of a pretraining run, estimated before it starts, so a run that cannot fit stops with a message
naming the settings to lower instead of being killed by the kernel's out-of-memory killer an hour in.

The estimate measures rather than guesses the dominant term: the tensors autograd keeps for the backward pass
of one online forward (backbone, projector, predictor) at the configured architecture, image size and autocast,
counted with ``torch.autograd.graph.saved_tensors_hooks`` on a two-sample probe batch. Per rank:

    weights (online + momentum + predictor) + gradients + optimizer state (LARS 1x, AdamW 2x the trained weights)
    + local batch x 2 views x saved bytes per view + the uint8 input batches (loader prefetch) and float views

times ``HEADROOM`` for the allocator and transient buffers. Available: free CUDA memory of the rank's GPU, or on
the CPU the smaller of ``MemAvailable`` and the cgroup limit, shared by the ranks on this machine
(``LOCAL_WORLD_SIZE``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import torch

from .config import PretrainConfig

GiB = 2**30
HEADROOM = 1.3  # allocator fragmentation, the momentum branch's transient activations, the k-NN probe
PREFETCH = 2  # DataLoader batches in flight per worker (its default prefetch_factor)
OPTIMIZER_COPIES = {"lars": 1, "adamw": 2}  # state tensors per trained weight


class MemoryBudgetExceeded(RuntimeError):
    """The run's estimated per-rank memory exceeds what this rank has."""


@dataclass(frozen=True)
class MemoryEstimate:
    local_batch: int
    per_view: int  # bytes autograd saves for one sample's online forward
    weights: int  # weights + gradients + optimizer state
    inputs: int  # uint8 batches in flight and the float views

    @property
    def activations(self) -> int:
        return self.local_batch * 2 * self.per_view

    @property
    def total(self) -> int:
        return round((self.weights + self.activations + self.inputs) * HEADROOM)

    def per_sample(self, cfg: PretrainConfig) -> float:
        """Bytes each extra sample of the local batch costs (with headroom)."""
        return (2 * self.per_view + _input_bytes(cfg, 1)) * HEADROOM


def _input_bytes(cfg: PretrainConfig, local_batch: int) -> int:
    uint8 = local_batch * cfg.data.cache_size**2 * 3 * (1 + PREFETCH * cfg.data.num_workers)
    views = 2 * local_batch * 3 * cfg.image_size**2 * 4
    return uint8 + views


def saved_bytes_per_view(cfg: PretrainConfig, device: torch.device | None = None) -> int:
    """Bytes autograd keeps for one sample's online forward (measured on a 2-sample batch; BN needs two)."""
    from .model import MoCoV3

    device = device or torch.device("cpu")
    model = MoCoV3(cfg.model).to(device).train()
    weights = {p.untyped_storage().data_ptr() for p in model.parameters()}  # counted with the weights
    seen: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        storage = t.untyped_storage()
        if storage.data_ptr() not in weights:
            seen[storage.data_ptr()] = storage.nbytes()  # views of one storage count once
        return t

    x = torch.rand(2, 3, cfg.image_size, cfg.image_size, device=device)
    amp = cfg.amp and device.type == "cuda"
    with (
        torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t),
        torch.autocast(device.type, dtype=torch.bfloat16, enabled=amp),
    ):
        model.predictor(model.online(x))
    return sum(seen.values()) // 2


def estimate(cfg: PretrainConfig, world: int, device: torch.device | None = None) -> MemoryEstimate:
    from .model import MoCoV3

    model = MoCoV3(cfg.model)
    total = sum(p.numel() * p.element_size() for p in model.parameters())
    trained = sum(p.numel() * p.element_size() for p in model.parameters() if p.requires_grad)
    copies = OPTIMIZER_COPIES.get(cfg.optim.name, 2)
    local = max(1, cfg.batch_size // max(1, world))
    return MemoryEstimate(local, saved_bytes_per_view(cfg, device), total + trained * (1 + copies),
                          _input_bytes(cfg, local))  # fmt: skip


def available_bytes(device: torch.device) -> tuple[int, str]:
    """Memory this rank may use and where the number comes from."""
    if device.type == "cuda":
        free, _ = torch.cuda.mem_get_info(device)
        return int(free), f"free on {torch.cuda.get_device_name(device)}"
    ranks = int(os.environ.get("LOCAL_WORLD_SIZE", "1"))
    free = _meminfo_available()
    limit = _cgroup_limit()
    machine = min(free, limit) if limit else free
    return machine // max(1, ranks), f"{machine / GiB:.1f} GiB available on this machine for {ranks} rank(s)"


def _meminfo_available() -> int:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 1 << 62  # unknown: do not refuse


def _cgroup_limit() -> int | None:
    for f in (Path("/sys/fs/cgroup/memory.max"), Path("/sys/fs/cgroup/memory/memory.limit_in_bytes")):
        try:
            text = f.read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 1 << 60:
            return int(text)
    return None


def check(cfg: PretrainConfig, world: int, device: torch.device, available: int | None = None,
          source: str = "") -> MemoryEstimate:  # fmt: skip
    """Raise ``MemoryBudgetExceeded`` naming what to lower when the run cannot fit this rank's memory."""
    est = estimate(cfg, world, device)
    if available is None:
        available, source = available_bytes(device)
    if est.total <= available:
        return est
    fixed = est.weights * HEADROOM
    fits_local = int(max(0.0, available - fixed) // est.per_sample(cfg))
    fits = (
        f"batch_size={fits_local * world} fits ({fits_local} per rank)"
        if fits_local
        else "not even 1 sample per rank fits"
    )
    raise MemoryBudgetExceeded(
        f"this run needs about {est.total / GiB:.1f} GiB per rank but {available / GiB:.1f} GiB is available "
        f"({source}): activations {est.activations / GiB:.1f} GiB ({est.local_batch} samples per rank x 2 views x "
        f"{est.per_view / 2**20:.0f} MiB at image_size={cfg.image_size}, model.arch={cfg.model.arch}), weights, "
        f"gradients and optimizer {est.weights / GiB:.2f} GiB, input batches {est.inputs / GiB:.2f} GiB. Lower "
        f"batch_size ({fits}), image_size, or use model.arch=resnet18; or run on more ranks. memory_check=false "
        "skips this check."
    )
