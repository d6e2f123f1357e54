"""A network run in bfloat16 on the CPU by torch, shared by the policy's ``torch-bf16`` backend and the original
gripper labeler's ``bf16`` precision.

The module is traced under CPU autocast with channels-last weights and frozen: TorchScript folds BatchNorm into
the convolutions and oneDNN picks its bf16 kernels (AMX where the CPU has it, about 2-3x fp32 on a ResNet).
Convolutions and matrix products round their inputs to bf16 (8 significant bits), so the outputs differ from fp32:
each user measures by how much before offering it.

One graph per input shape: TorchScript's executor specialises a graph on the shapes it first sees, and a graph
that has also seen other batch sizes ran ~2x slower.
"""

from __future__ import annotations

import copy
import warnings

import torch


class Bf16Graphs:
    """``module`` (deep-copied, eval, no grad) callable on float32 tensors; returns float32 tensors."""

    def __init__(self, module: torch.nn.Module) -> None:
        self.module = copy.deepcopy(module).cpu().eval().requires_grad_(False).to(memory_format=torch.channels_last)
        self.graphs: dict[tuple, torch.jit.ScriptModule] = {}

    @staticmethod
    def _inputs(tensors: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        return tuple(t.detach().cpu().float().contiguous(memory_format=torch.channels_last) if t.dim() == 4
                     else t.detach().cpu().float() for t in tensors)  # fmt: skip

    def _graph(self, inputs: tuple[torch.Tensor, ...]) -> torch.jit.ScriptModule:
        key = tuple(tuple(t.shape) for t in inputs)
        if key not in self.graphs:
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the tracer's notes on shape checks it records as constants
                graph = torch.jit.freeze(torch.jit.trace(self.module, inputs))
                for _ in range(2):  # the profiling executor optimises after its first calls
                    graph(*inputs)
            self.graphs[key] = graph
        return self.graphs[key]

    def __call__(self, *tensors: torch.Tensor) -> torch.Tensor:
        inputs = self._inputs(tensors)
        with torch.no_grad():
            return self._graph(inputs)(*inputs).float()


def bf16_supported() -> bool:
    """Whether oneDNN has native bf16 kernels on this CPU (AVX512-BF16 or AMX); elsewhere bf16 is emulated, slower."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False
