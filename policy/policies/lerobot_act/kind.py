"""LeRobot's own ACT as a policy kind (``method=lerobot_act``): a peer measured beside ours, not trained by us.

ACT is trained by LeRobot's trainer on a ``stick-data export-lerobot`` dataset (``train_lerobot.py``,
``scripts/lerobot_act.sh``); ``make_checkpoint.py`` writes a checkpoint of ours that points at LeRobot's
``pretrained_model`` folder. ``policy.load`` then runs it like any kind: the network is ``LeRobotProcess``, ACT
in the LeRobot venv as a child process, fed the frame our preprocessing makes (``preprocess`` in the checkpoint:
the 256x256 squash the converter wrote the dataset with, in [0, 1], no ImageNet normalization: LeRobot's
pre-processor normalizes with the statistics it trained with).

The checkpoint's action statistics are the identity: the child answers de-normalized actions (LeRobot's
post-processor), the 7 numbers of formats.md over ``action_stride`` frames, ours.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

from ...registry import PolicyKind, register
from .configuration import LeRobotACTConfig
from .process import LeRobotProcess, lerobot_python

if TYPE_CHECKING:
    from ...context import TrainContext


class LeRobotACTActor:
    """``step(image (1, 3, S, S), depth16 | None) -> (action (7,), None)`` with ACT's memory (its temporal
    ensembler, in the child) kept across the steps of an episode; ``reset()`` at the start of each."""

    def __init__(self, model: LeRobotProcess) -> None:
        self.model = model
        self.reset()

    def reset(self) -> None:
        self.model.reset()

    def step(self, image: torch.Tensor, depth16: torch.Tensor | None) -> tuple[torch.Tensor, None]:
        return self.model.select_action(image), None


@register
class LeRobotACT(PolicyKind):
    name = "lerobot_act"
    Config = LeRobotACTConfig

    def uses_depth(self, model_cfg: Mapping[str, Any]) -> bool:
        return False

    def build(self, model_cfg: Mapping[str, Any]) -> nn.Module:
        raise ValueError("lerobot_act has no untrained network of ours: LeRobot trains it (scripts/lerobot_act.sh)")

    def restore(self, model_cfg: Mapping[str, Any], payload: Mapping[str, Any], source: str) -> nn.Module:
        folder = Path(payload["model"]["pretrained_model"])
        if not folder.is_absolute():
            folder = Path(source).resolve().parent / folder
        if not (folder / "config.json").is_file():
            raise ValueError(f"{source}: no LeRobot pretrained_model folder at {folder}")
        c = self.config
        return LeRobotProcess(folder, lerobot_python(c.python), threads=torch.get_num_threads(),
                              timeout_s=c.timeout_s, start_timeout_s=c.start_timeout_s)  # fmt: skip

    def payload(self, model: nn.Module) -> dict:
        return {"model": {"pretrained_model": str(model.pretrained)}}

    def act(self, model: nn.Module, image: torch.Tensor, depth16: torch.Tensor | None) -> torch.Tensor:
        """Every sample on its own, without ACT's memory (its chunk's first row); the memory is left as it is."""
        return model(image)

    def actor(self, model: nn.Module) -> LeRobotACTActor:
        return LeRobotACTActor(model)

    def fit(self, ctx: TrainContext) -> dict:
        raise ValueError("lerobot_act is trained by LeRobot's trainer, not policy-train: see scripts/lerobot_act.sh")
