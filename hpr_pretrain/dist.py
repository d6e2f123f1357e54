"""torch.distributed when launched by torchrun (``WORLD_SIZE`` > 1), plain single-process otherwise.

The original pretraining code required torch.distributed even on one GPU; here every helper is a no-op
without a process group, so one process needs no launcher, no rendezvous and no backend.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as td


def launched() -> bool:
    return int(os.environ.get("WORLD_SIZE", "1")) > 1


def active() -> bool:
    return td.is_available() and td.is_initialized()


def rank() -> int:
    return td.get_rank() if active() else 0


def world() -> int:
    return td.get_world_size() if active() else 1


def local_rank() -> int:
    return int(os.environ.get("LOCAL_RANK", "0"))


def init(device: torch.device) -> None:
    """Join the process group torchrun describes in the environment: NCCL on CUDA, gloo on CPU."""
    if launched() and not active():
        td.init_process_group(
            "nccl" if device.type == "cuda" else "gloo", device_id=device if device.type == "cuda" else None
        )


def shutdown() -> None:
    if active():
        td.destroy_process_group()


def barrier() -> None:
    if active():
        td.barrier()


@torch.no_grad()
def all_gather_no_grad(x: torch.Tensor) -> torch.Tensor:
    """Concatenate ``x`` from every rank along dim 0, rank order (MoCo's keys need no gradient)."""
    if not active():
        return x
    parts = [torch.empty_like(x) for _ in range(world())]
    td.all_gather(parts, x.contiguous())
    return torch.cat(parts)


def broadcast_object(obj: object) -> object:
    if not active():
        return obj
    box = [obj]
    td.broadcast_object_list(box, src=0)
    return box[0]
